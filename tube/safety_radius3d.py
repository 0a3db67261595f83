"""The modified safety radius r_s' of a three-dimensional tube (METHODS.md 2.10).

Its intent is that of 2-D (``tube.safety_radius``): the smallest r_s' for which
d_t(p) > r_s' implies a true wall distance >= r_s,

    r_s' = sup { d_t(p) : p in the tube, distance(p) < r_s }.

A section is a disc, so its points are reached along rays from its centre:
q(d) = c(s) + (r_t(s) - d) v(phi), v = cos phi n1 + sin phi n2, has d_t = d, and
|q(d) - q(d')| = |d - d'|. Per ray the walk of 2-D from the centre (d = r_t) toward the
wall, d <- d - (distance(q(d)) - r_s), cannot step over a crossing (the distance is
1-Lipschitz) and stops within TRACE_TOL of distance = r_s on the safe side; if the centre
is already closer than r_s, the ray counts with d = r_t. Rays: sections every
min(5 cm, max(1 cm, L / 1000)) over [0, L] times N_PHI directions; the REFINE_PEAKS
largest local maxima over (s, phi) are refined by REFINE_ROUNDS rounds of a
REFINE_POINTS x REFINE_POINTS grid in (s, phi), each round 4x narrower. The maximum,
rounded up to a multiple of 1e-9 m as in 2-D, is r_s'.

Special cases (the tests' closed forms): a constant radius gives r_s (the wall is the
level set distance-to-curve = r_t, so distance(p) = d_t exactly); a straight axis is
the 2-D problem of its meridian half plane, and a locally linear radius r_t' = tan(alpha)
gives distance ~ d_t cos(alpha), so r_s' ~ r_s sqrt(1 + r_t'^2) at the steepest place.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from tube.safety_radius import _PER_ROUND, REFINE_PEAKS, REFINE_ROUNDS, TRACE_ITER, TRACE_TOL

if TYPE_CHECKING:
    from tube.tube3d import Tube3D

FloatArray = NDArray[np.float64]

N_PHI = 16  # directions per section
REFINE_POINTS = 5  # grid points per axis of a refinement round


def ray_sup(tube: Tube3D, r_s: float, s: FloatArray, phi: FloatArray) -> FloatArray:
    """sup of d_t over the points of ray (s, phi) closer than r_s to the wall [m]."""
    c, _, n1, n2, _ = tube.curve.frame(s)
    r = tube.width.section(s)[1]
    v = np.cos(phi)[:, None] * n1 + np.sin(phi)[:, None] * n2
    d = r.copy()
    active = np.arange(len(s))
    for it in range(TRACE_ITER):
        q = c[active] + (r[active] - d[active])[:, None] * v[active]
        gap = tube.walls.distance(q, s[active], d[active]) - r_s
        if it == 0:  # the centre itself is within r_s of the wall: the whole ray counts
            whole = gap < 0.0
            active, gap = active[~whole], gap[~whole]
        d[active] -= np.maximum(gap, 0.0)
        active = active[gap >= TRACE_TOL]
        if not active.size:
            break
    return d


def modified_safety_radius(tube: Tube3D, r_s: float) -> float:
    """r_s' for ``tube`` and safety radius r_s [m] (method: module docstring)."""
    length = tube.length
    n = max(2, int(math.ceil(length / min(0.05, max(0.01, length / 1000.0)))))
    s = np.repeat(np.linspace(0.0, length, n + 1), N_PHI)
    phi = np.tile(2.0 * math.pi * np.arange(N_PHI) / N_PHI, n + 1)
    v = ray_sup(tube, r_s, s, phi)
    best = float(v.max())
    grid_v = v.reshape(n + 1, N_PHI)  # local maxima over (s, phi), phi periodic
    up = np.vstack([grid_v[:1], grid_v[:-1]])
    down = np.vstack([grid_v[1:], grid_v[-1:]])
    peak = (grid_v >= up) & (grid_v >= down)
    peak &= (grid_v >= np.roll(grid_v, 1, axis=1)) & (grid_v >= np.roll(grid_v, -1, axis=1))
    flat = np.flatnonzero(peak.ravel())
    top = flat[np.argsort(v[flat])[::-1][:REFINE_PEAKS]]
    cs, cp = s[top], phi[top]
    half_s, half_p = length / n, math.pi / N_PHI
    grid = np.linspace(-1.0, 1.0, REFINE_POINTS)
    gs, gp = (a.ravel() for a in np.meshgrid(grid, grid, indexing="ij"))
    for _ in range(REFINE_ROUNDS):
        ls = np.clip((cs[:, None] + half_s * gs).ravel(), 0.0, length)
        lp = (cp[:, None] + half_p * gp).ravel()
        lv = ray_sup(tube, r_s, ls, lp).reshape(len(cs), -1)
        best = max(best, float(lv.max()))
        pick = np.argmax(lv, axis=1)
        cs = ls.reshape(len(cs), -1)[np.arange(len(cs)), pick]
        cp = lp.reshape(len(cp), -1)[np.arange(len(cp)), pick]
        half_s, half_p = half_s / 4.0, half_p / 4.0
    return math.ceil(best * _PER_ROUND - 1e-3) / _PER_ROUND
