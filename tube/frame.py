"""Foot-point frames: what a tube query returns about a point (Proposition 1).

For a point p with foot point c(s) on the generating curve:
p = c(s) + lam n_c(s), and the cross section there spans
lam_min(s) <= lam <= lam_max(s) along n_c (METHODS.md section 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Frame:
    """Foot-point frame of M points; every array has M rows.

    s: arc length of the foot point [m]; below 0 or above L on the straight
        extensions of the end cross sections.
    t, n: unit tangent t_c and left normal n_c (t_c rotated +90 deg), (M, 2).
    lam: signed offset of the point along n_c [m].
    kappa: signed curvature of the curve at the foot point [1/m] (0 beyond the ends).
    r_t: half width (lam_max - lam_min) / 2 [m].
    mu: offset of the midpoint, (lam_min + lam_max) / 2 [m].
    m: midpoint c(s) + mu n_c of the cross section, (M, 2) [m].
    d_t: r_t - |p - m|, the in-section margin of eq. Vti [m].
    grad_d_t: gradient of d_t with respect to p, (M, 2) [-].
    u: (p - m) / |p - m|, zero where p = m, (M, 2) [-].
    """

    s: NDArray[np.float64]
    t: NDArray[np.float64]
    n: NDArray[np.float64]
    lam: NDArray[np.float64]
    kappa: NDArray[np.float64]
    r_t: NDArray[np.float64]
    mu: NDArray[np.float64]
    m: NDArray[np.float64]
    d_t: NDArray[np.float64]
    grad_d_t: NDArray[np.float64]
    u: NDArray[np.float64]


class FramePoint(NamedTuple):
    """The frame of one point as plain floats (the distributed, per-robot path)."""

    s: float
    tx: float
    ty: float
    nx: float
    ny: float
    lam: float
    kappa: float
    r_t: float
    mu: float
    mx: float
    my: float
    d_t: float
    gx: float  # grad d_t, x component
    gy: float  # grad d_t, y component
    ux: float
    uy: float


@dataclass(frozen=True)
class Frame3D:
    """Foot-point frame of M points of a three-dimensional tube (``tube.tube3d``).

    The cross section at s is the disc of radius r_t(s) about c(s) in the normal plane
    (METHODS.md 2.10); every array has M rows.

    s: arc length of the foot point [m] (below 0 or above L on the straight extensions).
    t: unit tangent t_c, (M, 3).
    n1, n2: the rotation-minimizing normals (t, n1, n2 right-handed), (M, 3).
    offset: (p - c(s)) in (n1, n2) coordinates, (M, 2) [m].
    rho: |p - c(s)|, the distance from the centre line [m].
    kappa: curvature |c''(s)| at the foot point [1/m] (0 beyond the ends).
    c2: c''(s) = kappa times the principal normal, (M, 3) [1/m].
    r_t: radius of the cross section [m].
    m: the section's centre c(s), (M, 3) [m].
    d_t: r_t - |p - c(s)|, the in-section margin of eq. Vti [m].
    grad_d_t: gradient of d_t with respect to p, (M, 3) [-].
    u: (p - c) / |p - c|, zero where p = c, (M, 3) [-].
    """

    s: NDArray[np.float64]
    t: NDArray[np.float64]
    n1: NDArray[np.float64]
    n2: NDArray[np.float64]
    offset: NDArray[np.float64]
    rho: NDArray[np.float64]
    kappa: NDArray[np.float64]
    c2: NDArray[np.float64]
    r_t: NDArray[np.float64]
    m: NDArray[np.float64]
    d_t: NDArray[np.float64]
    grad_d_t: NDArray[np.float64]
    u: NDArray[np.float64]


class FramePoint3D(NamedTuple):
    """The frame of one point of a three-dimensional tube, as plain floats."""

    s: float
    tx: float
    ty: float
    tz: float
    kappa: float
    r_t: float
    mx: float
    my: float
    mz: float
    d_t: float
    gx: float  # grad d_t, x component
    gy: float
    gz: float
    ux: float
    uy: float
    uz: float
