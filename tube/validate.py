"""Assumption 1 (a proper tube), checked when a Tube is built.

A tube is rejected with a TubeError naming the place (arc length s and coordinates) if

1. the generating curve self-intersects;
2. r_t <= 0 somewhere;
3. cross sections intersect locally: the offset on the concave side reaches the radius of
   curvature, i.e. kappa lam >= 1 for lam = lam_min or lam_max. This refines METHODS.md 2's
   max(|lam_min|, |lam_max|) >= 1/|kappa| to the side where sections meet (the two agree
   for a tube centred on its curve); on the convex side offsets never collide;
4. cross sections intersect globally: a wall crosses itself, the other wall or the curve,
   or an end cross section crosses any of them (a U-turn whose far sides overlap is
   improper).

Inputs are checked finite by the constructors (``tube.curve``, ``tube.width``). Checks
1 and 4 run on polylines sampled every CROSS_DS along the curve, with candidate segment
pairs from a KD-tree of segment midpoints and a vectorized proper-crossing test (touching
without crossing, within a relative 1e-9, is not counted); checks 2 and 3 on samples every CHECK_DS.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve import Curve
from tube.errors import TubeError
from tube.width import Width

FloatArray = NDArray[np.float64]

CHECK_DS = 0.02  # sampling of the local checks [m]
CROSS_DS = 0.05  # sampling of the polylines of the crossing checks [m]
LOCAL_TOL = 1e-9  # kappa lam must stay below 1 - LOCAL_TOL
COMPILED_SEGMENTS = 1 << 17  # from this many segments on, a compiled check goes first


def _where(p: FloatArray) -> str:
    return f"(x, y) = ({p[0]:.6g}, {p[1]:.6g})"


def _grid(curve: Curve, width: Width, ds: float) -> FloatArray:
    """Arc lengths every ~ds over [0, L] and the profile's knots; L itself read from below."""
    n = max(2, int(np.ceil(curve.length / ds)))
    s = np.union1d(np.linspace(0.0, curve.length, n + 1), width.knots())
    s[-1] = np.nextafter(curve.length, 0.0)  # the curve's own end, not its extension
    return s


def validate(curve: Curve, width: Width) -> None:
    """Raise TubeError unless curve and width form a proper tube (Assumption 1)."""
    s = _grid(curve, width, CROSS_DS)
    p, _, n, _ = curve.frame(s)
    _crossings([("the generating curve", p, s)])
    s_fine = _grid(curve, width, CHECK_DS)
    q, _, _, kappa = curve.frame(s_fine)
    lo, hi, _, _ = width.bounds(s_fine)
    r_t = 0.5 * (hi - lo)
    bad = np.flatnonzero(r_t <= 0.0)
    if bad.size:
        k = bad[0]
        raise TubeError(
            f"half width r_t = {r_t[k]:.6g} m <= 0 at s = {s_fine[k]:.6g} m, {_where(q[k])} "
            f"(lam_min = {lo[k]:.6g} m, lam_max = {hi[k]:.6g} m)"
        )
    for lam, name, side in ((hi, "lam_max", "left"), (lo, "lam_min", "right")):
        bad = np.flatnonzero(kappa * lam >= 1.0 - LOCAL_TOL)
        if bad.size:
            k = bad[0]
            raise TubeError(
                f"cross sections intersect locally (Assumption 1) at s = {s_fine[k]:.6g} m, "
                f"{_where(q[k])}: {name} = {lam[k]:.6g} m on the concave ({side}) side reaches "
                f"the radius of curvature 1/|kappa| = {1.0 / abs(kappa[k]):.6g} m"
            )
    lo, hi, _, _ = width.bounds(s)
    w_lo, w_hi = p + lo[:, None] * n, p + hi[:, None] * n
    # The end cross sections, cut into pieces as short as the others (for the KD-tree).
    k = int(np.ceil(2.0 * float(np.max(r_t)) / CROSS_DS)) + 1
    frac = np.linspace(0.0, 1.0, k)[:, None]
    start, finish = (w_lo[e] + frac * (w_hi[e] - w_lo[e]) for e in (0, -1))
    _crossings(
        [
            ("the generating curve", p, s),
            ("wall lam_min", w_lo, s),
            ("wall lam_max", w_hi, s),
            ("the start cross section", start, np.full(k, s[0])),
            ("the finishing line", finish, np.full(k, s[-1])),
        ]
    )


Lines = list[tuple[str, FloatArray, FloatArray]]


@functools.cache
def _kernel_module() -> Any:
    """``tube.crossings_kernel`` if numba can be imported, else None."""
    try:
        from tube import crossings_kernel
    except ImportError:  # no numba: the numpy check alone
        return None
    return crossings_kernel


def _segments(lines: Lines) -> tuple[FloatArray, ...]:
    """The polylines' segments: starts, ends (S, 2), polyline, index on it, s, length."""
    a = np.vstack([pts[:-1] for _, pts, _ in lines])
    b = np.vstack([pts[1:] for _, pts, _ in lines])
    line = np.concatenate([np.full(len(pts) - 1, k) for k, (_, pts, _) in enumerate(lines)])
    seg = np.concatenate([np.arange(len(pts) - 1) for _, pts, _ in lines])
    s_seg = np.concatenate([s[:-1] for _, _, s in lines])
    return a, b, line, seg, s_seg, np.hypot(*(b - a).T)


def _crossings(lines: Lines) -> None:
    """``_check_crossings``; from COMPILED_SEGMENTS segments on, only if the compiled check
    (``tube.crossings_kernel``: the same pairs and more, the same test) finds one."""
    kernel = _kernel_module() if sum(len(p) - 1 for _, p, _ in lines) >= COMPILED_SEGMENTS else None
    if kernel is not None:
        a, b, line, seg, _, length = _segments(lines)
        if not kernel.any_crossing(a, b, line, seg, length, 1.0001 * float(length.max())):
            return
    _check_crossings(lines)


def _check_crossings(lines: Lines) -> None:
    """Raise on the first proper crossing among the polylines (name, points, arc lengths)."""
    a, b, line, seg, s_seg, length = _segments(lines)
    tree = cKDTree(0.5 * (a + b))
    pairs = tree.query_pairs(1.0001 * float(length.max()), output_type="ndarray")
    if not len(pairs):
        return
    i, j = pairs[:, 0], pairs[:, 1]
    keep = (line[i] != line[j]) | (np.abs(seg[i] - seg[j]) > 1)
    i, j = i[keep], j[keep]

    def orient(p: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    # Signs with a relative tolerance: an end point on the other segment is touching.
    tol = 1e-9 * length[i] * length[j]
    o1, o2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
    o3, o4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
    sg = [np.where(o > tol, 1, np.where(o < -tol, -1, 0)) for o in (o1, o2, o3, o4)]
    hit = np.flatnonzero((sg[0] * sg[1] < 0) & (sg[2] * sg[3] < 0))
    if not hit.size:
        return
    k = hit[np.argmin(np.minimum(s_seg[i[hit]], s_seg[j[hit]]))]
    ii, jj = i[k], j[k]
    at = a[ii] + o3[k] / (o3[k] - o4[k]) * (b[ii] - a[ii])
    si, sj = sorted((s_seg[ii], s_seg[jj]))
    if line[ii] == line[jj] == 0:
        raise TubeError(
            f"the generating curve self-intersects between s = {si:.6g} m and s = {sj:.6g} m "
            f"at {_where(at)}"
        )
    first, second = sorted((ii, jj), key=lambda m: (line[m], s_seg[m]))
    raise TubeError(
        f"cross sections intersect globally (Assumption 1): {lines[line[first]][0]} near "
        f"s = {s_seg[first]:.6g} m crosses {lines[line[second]][0]} near "
        f"s = {s_seg[second]:.6g} m at {_where(at)}"
    )
