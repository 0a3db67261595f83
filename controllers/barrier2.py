"""Second-order barrier terms of the acceleration-level CBF-QPs (METHODS.md 4.8).

For robots p_dot = v, v_dot = a, each barrier h of METHODS.md 4.3 (the pair barrier
h_ij of eq. Vmij's safety set, the tube barrier h_t of eq. Vti) is differentiated twice
along the motion; h_ddot is affine in the accelerations, so the exponential (high-order)
CBF condition

    h_ddot + k1 h_dot + k0 h >= 0        (k1 = alpha_1 + alpha_2, k0 = alpha_1 alpha_2)

is one linear row in a. This module computes h, h_dot and the parts of h_ddot that do
not depend on a; ``controllers.qp_rows2`` turns them into rows.

- pair: h = |p_ij|^2 - (2 r_s)^2, h_dot = 2 p_ij^T v_ij, h_ddot = 2 |v_ij|^2 + 2 p_ij^T a_ij.
- tube: h_t = d_t - r_s' (d_t of eq. Vti, r_s' of eq. rvs1), h_t_dot = grad d_t^T v,
  h_t_ddot = v^T (Hess d_t) v + grad d_t^T a.

Hess d_t (METHODS.md 4.8). With B = 1 - kappa lam, sigma = sign(lam - mu) (held on its
side), A(s) = r_t'(s) + sigma mu'(s), grad d_t = (A / B) t_c - sigma n_c (METHODS.md 2.4),
ds/dp = t_c^T / B, dlam/dp = n_c^T, dt_c/ds = kappa n_c, dn_c/ds = -kappa t_c:

    v^T Hess v = (t.v)^2 (A' / B^2 + A kappa' lam / B^3 + sigma kappa / B)
                 + 2 (t.v)(n.v) A kappa / B^2,

A' = r_t'' + sigma mu'' and kappa' by central differences in s (step ``DS_M``) of the
width profile and the curvature (one-dimensional, no projection; the width's derivatives
and kappa are held beyond the tube's ends, so there A' and kappa' are 0).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DS_M = 1e-4  # step of the central differences in s of A(s) and kappa(s) [m]
DENOM_MIN = 1e-9  # lower clip of B = 1 - kappa lam, as grad d_t's (METHODS.md 2.4)


def pair_terms(
    p_i: FloatArray, p_j: FloatArray, v_i: FloatArray, v_j: FloatArray, r_s: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(p_ij, h, h_dot, 2 |v_ij|^2) of the pair barrier; arrays (P, 2) / (P,) broadcast as
    ``p_i - p_j`` [m, m^2, m^2/s, m^2/s^2]."""
    d = p_i - p_j
    w = v_i - v_j
    h = (d * d).sum(axis=-1) - 4.0 * r_s * r_s
    h_dot = 2.0 * (d * w).sum(axis=-1)
    return d, h, h_dot, 2.0 * (w * w).sum(axis=-1)


def tube_curvature(
    tube: Any,
    s: FloatArray,
    t: FloatArray,
    n: FloatArray,
    lam: FloatArray,
    kappa: FloatArray,
    mu: FloatArray,
    v: FloatArray,
) -> FloatArray:
    """v^T (Hess d_t) v [m/s^2] at M points of a plane tube (module docstring).

    s, lam, kappa, mu: (M,) frame entries (``tube.Frame``); t, n: (M, 2); v: (M, 2) [m/s].
    """
    s = np.asarray(s, dtype=float)
    sig = np.where(lam - mu >= 0.0, 1.0, -1.0)
    both = np.concatenate([s - DS_M, s + DS_M])
    _, _, dmu, dr = tube.width.section(both)
    kap = tube.curve.kappa(both)
    m = len(s)
    a_lo, a_hi = dr[:m] + sig * dmu[:m], dr[m:] + sig * dmu[m:]
    _, _, dmu0, dr0 = tube.width.section(s)
    b = np.maximum(1.0 - kappa * lam, DENOM_MIN)
    tv, nv = (t * v).sum(axis=-1), (n * v).sum(axis=-1)
    return _hessian_form(tv, nv, dr0 + sig * dmu0, a_lo, a_hi, kap[:m], kap[m:], sig, lam, kappa, b)


def tube_curvature_one(tube: Any, fp: Any, vx: float, vy: float) -> float:
    """:func:`tube_curvature` of one robot from its ``tube.FramePoint`` ``fp`` [m/s^2], in
    plain floats (the per-robot path: ``Width.section_one``, ``Curve.eval_one``); the same
    terms as the array path, to round-off (tested)."""
    s, lam, kappa = fp.s, fp.lam, fp.kappa
    sig = 1.0 if lam - fp.mu >= 0.0 else -1.0
    section = tube.width.section_one
    _, _, dmu_lo, dr_lo = section(s - DS_M)
    _, _, dmu_hi, dr_hi = section(s + DS_M)
    _, _, dmu0, dr0 = section(s)
    k_lo, k_hi = _kappa_one(tube.curve, s - DS_M), _kappa_one(tube.curve, s + DS_M)
    b = max(1.0 - kappa * lam, DENOM_MIN)
    tv, nv = fp.tx * vx + fp.ty * vy, fp.nx * vx + fp.ny * vy
    a_lo, a_hi = dr_lo + sig * dmu_lo, dr_hi + sig * dmu_hi
    return float(
        _hessian_form(tv, nv, dr0 + sig * dmu0, a_lo, a_hi, k_lo, k_hi, sig, lam, kappa, b)
    )


def _kappa_one(curve: Any, s: float) -> float:
    """``Curve.kappa`` at one s, plain floats (0 on the straight extensions)."""
    _, _, dx, dy, ddx, ddy = curve.eval_one(s)
    speed = math.hypot(dx, dy)
    return (dx * ddy - dy * ddx) / math.pow(speed, 3.0)  # as Curve.frame


def _hessian_form(
    tv: Any, nv: Any, a0: Any, a_lo: Any, a_hi: Any, k_lo: Any, k_hi: Any,
    sig: Any, lam: Any, kappa: Any, b: Any,
) -> Any:  # fmt: skip
    """v^T Hess v (module docstring) from t.v, n.v, A at s and s -+ DS_M, kappa at s -+ DS_M,
    sigma, lam, kappa and B (floats, or arrays of one shape)."""
    a1 = (a_hi - a_lo) / (2.0 * DS_M)
    k1 = (k_hi - k_lo) / (2.0 * DS_M)
    return tv * tv * (a1 / b**2 + a0 * k1 * lam / b**3 + sig * kappa / b) + 2.0 * tv * nv * (
        a0 * kappa / b**2
    )
