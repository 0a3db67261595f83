"""The modified safety radius r_s' of eq. rvs1 (Proposition 2), computed numerically.

As typeset, eq. rvs1 always equals r_s. Its intent (METHODS.md 2) is

    r_s' = sup { d_t(p) : p in the tube, boundary_distance(p) < r_s },

the smallest value such that d_t(p) > r_s' implies boundary_distance(p) >= r_s (eq. rvs).

Method, per cross section s and side sigma = +-1: along the section, points
q(d) = m(s) + sigma (r_t - d) n_c have d_t = d, from d = r_t (the midpoint) down to d = 0
(the wall). The LAST crossing of boundary_distance = r_s counted from the wall is the first
one met walking from the midpoint. METHODS.md 2 suggests a grid scan refined by bisection; a grid
can step over a thin excursion, so the walk uses Lipschitz steps instead: the distance is
1-Lipschitz in p and |q(d) - q(d')| = |d - d'|, so d <- d - (dist(q(d)) - r_s) never jumps
over a crossing. It stops within TRACE_TOL of boundary_distance = r_s from the safe side,
so each value is an upper bound of its section's sup (also if TRACE_ITER runs out). If the
midpoint is already closer than r_s, the section's sup is its r_t. (The tests check the
result against the grid scan of METHODS.md 2 with bisection.)

Sections are taken every min(5 cm, max(1 cm, L / 1000)) over [0, L] on both sides; the best
REFINE_PEAKS local maxima per side are refined by zooming in on s. The maximum, rounded up
to ROUND [m] (noise below 1e-12 m is not rounded up), is r_s'. Its accuracy is that of the
walls (``tube.walls``, ~1e-9 m). A straight tube of constant width gives exactly r_s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from tube.tube import Tube

FloatArray = NDArray[np.float64]

TRACE_TOL = 1e-11  # stop when dist - r_s < this [m]
TRACE_ITER = 200
ROUND = 1e-9  # r_s' is rounded up to a multiple of this [m]
_PER_ROUND = 1e9  # 1 / ROUND, exact
REFINE_PEAKS, REFINE_ROUNDS, REFINE_POINTS = 3, 5, 11
SECTION_CHUNK = 1 << 16  # sections walked at once


def _wall_distance(tube: Tube, q: FloatArray, s: FloatArray) -> FloatArray:
    """True distance of points q (M, 2) in their cross sections s (M,) to the walls [m]:
    the foot-point search where it is certified, else the general one (``tube.walls``)."""
    dist, ok = tube.walls.distance_near(q, s)
    if not ok.all():
        rest = np.flatnonzero(~ok)
        dist[rest] = tube.walls.distance(q[rest])[0]
    return dist


def section_sup(tube: Tube, r_s: float, s: FloatArray, side: FloatArray) -> FloatArray:
    """sup of d_t over points of section s on side ``side`` (+-1) closer than r_s to a wall.

    In chunks of SECTION_CHUNK sections (each section's walk is its own), which bounds
    the memory of a long tube's r_s'.
    """
    if len(s) > SECTION_CHUNK:
        parts = range(0, len(s), SECTION_CHUNK)
        return np.concatenate(
            [
                section_sup(tube, r_s, s[a : a + SECTION_CHUNK], side[a : a + SECTION_CHUNK])
                for a in parts
            ]
        )
    p, _, n, _ = tube.curve.frame(s)
    mu, r, _, _ = tube.width.section(s)
    d = r.copy()
    base = p + mu[:, None] * n
    direction = side[:, None] * n
    active = np.ones(len(s), dtype=bool)
    for _ in range(TRACE_ITER):
        q = base[active] + (r[active] - d[active])[:, None] * direction[active]
        gap = _wall_distance(tube, q, s[active]) - r_s
        idx = np.flatnonzero(active)
        if _ == 0:  # the midpoint itself is within r_s of a wall: the whole section counts
            whole = gap < 0.0
            active[idx[whole]] = False
            idx, gap = idx[~whole], gap[~whole]
        d[idx] -= np.maximum(gap, 0.0)
        active[idx[gap < TRACE_TOL]] = False
        if not active.any():
            break
    return d


def modified_safety_radius(tube: Tube, r_s: float) -> float:
    """r_s' of eq. rvs1 for ``tube`` and safety radius r_s [m] (method: module docstring)."""
    length = tube.length
    n = max(2, int(math.ceil(length / min(0.05, max(0.01, length / 1000.0)))))
    s = np.tile(np.linspace(0.0, length, n + 1), 2)
    side = np.repeat([-1.0, 1.0], n + 1)
    v = section_sup(tube, r_s, s, side)
    best = float(v.max())
    # Zoom in on the largest local maxima of each side (both sides and all peaks at once).
    centre, peak_side = [], []
    for sd in (-1.0, 1.0):
        k = np.flatnonzero(side == sd)
        vs = v[k]
        peak = (vs >= np.roll(vs, 1)) & (vs >= np.roll(vs, -1))
        peak[[0, -1]] = True
        top = np.flatnonzero(peak)[np.argsort(vs[peak])[::-1][:REFINE_PEAKS]]
        centre.extend(s[k][top].tolist())
        peak_side.extend([sd] * len(top))
    c, sd_arr = np.array(centre), np.repeat(peak_side, REFINE_POINTS)
    half = length / n
    offsets = np.linspace(-1.0, 1.0, REFINE_POINTS)
    for _ in range(REFINE_ROUNDS):
        local = np.clip((c[:, None] + half * offsets).ravel(), 0.0, length)
        lv = section_sup(tube, r_s, local, sd_arr).reshape(len(c), REFINE_POINTS)
        best = max(best, float(lv.max()))
        c = local.reshape(len(c), REFINE_POINTS)[np.arange(len(c)), np.argmax(lv, axis=1)]
        half /= 4.0
    return math.ceil(best * _PER_ROUND - 1e-3) / _PER_ROUND
