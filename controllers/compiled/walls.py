"""Compiled true wall distance from foot points: ``tube.walls.Walls.distance_near`` in numba.

The runner's per-step metric (METHODS.md 2.5, 3) at 10^4-10^5 robots: the same tables
(``Tube.tables().walls``: both walls' cubic pieces in Horner form, the pieces' starts,
the clean flags, the certificate's constants and bend levels) and the same Newton
iteration and certificate, one point at a time instead of in lockstep: each wall's
Newton stops when its own step is below NEAR_TOL, where the numpy path iterates every
point until all have. The
distances therefore agree with the python path to the last bits of Newton's converged
iterate (tested within 1e-9 m, the accuracy METHODS.md 2.5 states for the walls), not
bit for bit. Rows not certified, or outside (d_t < 0), take the python general search
(``Tube.settle_distance``), as in ``Tube.boundary_distance``; the compiled closed loop
takes the compiled one (``wall_search``; :func:`general_distance` runs it on points).

Layout: one float array ``W`` (pieces' starts, the (2K, 9) piece rows, the clean flags,
the bend radii and levels, then the general search's tables, ``wall_search``) and a
NamedTuple ``C`` of offsets and constants.
"""

from __future__ import annotations

import math
import weakref
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.cache import check_cache
from controllers.compiled.geometry import AHEAD, pack, tables_of
from controllers.compiled.native import prefetch
from controllers.compiled.wall_search import search, search_parts

FloatArray = NDArray[np.float64]
ROW = 9  # a piece (``WallTable.pieces``): its cubic in u = s - s_j, b3 b2 b1 b0 (x, y each), s_j


class WallLayout(NamedTuple):
    """Offsets into the flat table ``W`` and the constants of ``distance_near``."""

    start: int  # n_start piece starts of one wall [m] (piece k: start_k <= s < start_k+1)
    n_start: int
    bins: int  # n_bins lookup bins of s: bin b holds bisect_right(start, bin_lo + b / bin_scale)
    n_bins: int
    bin_lo: float  # [m]
    bin_scale: float  # bins per metre: about one piece each
    pieces: int  # 2K rows of ROW floats: the lam_min wall's K pieces, then the lam_max wall's
    k: int  # pieces per wall
    clean: int  # K flags (1.0: certifiable)
    radii: int  # NEAR_LEVELS window radii [m]
    n_radii: int
    bends: int  # (NEAR_LEVELS + 1) x 2K bend bounds K [1/m]; none for a constant width
    tilt: float
    kappa_max: float
    stretch_min: float
    speed_max: float
    iters: int
    tol: float
    step: float
    slack: float
    far: float
    # where the distance to the walls is d_t (a constant width: METHODS.md 3.3), the
    # longest run of clean pieces, dt_lo <= s < dt_hi [m]; empty for a varying width
    dt_lo: float
    dt_hi: float
    # the general search (``wall_search``): samples (x, y), their walls (-1, +1), the pieces
    # beside each (left, right; -1 none), the pieces (8 each) and their tau ranges, the
    # grid's CSR starts and samples; its origin, cell side [m], cells, Newton's settings
    g_points: int
    g_side: int
    g_sides: int
    g_pieces: int
    g_lo: int
    g_hi: int
    g_start: int
    g_order: int
    g_x0: float
    g_y0: float
    g_h: float
    g_nx: int
    g_ny: int
    g_iters: int
    g_tol: float


_CACHE: weakref.WeakKeyDictionary[Any, tuple[FloatArray, WallLayout]] = weakref.WeakKeyDictionary()


def wall_tables(tube: Any) -> tuple[FloatArray, WallLayout]:
    """(W, C) of a tube's walls (``Tube.tables().walls``), cached per tube; the kernel
    cache is checked first (``check_cache``: no kernel runs without these tables)."""
    check_cache()
    try:
        return _CACHE[tube]
    except (KeyError, TypeError):
        pass
    walls = tables_of(tube).walls
    k = walls.pieces.shape[1] // 2  # (ROW, 2K)
    bins, bin_lo, bin_scale = _lookup_bins(np.asarray(walls.start, dtype=float))
    parts = {
        "start": walls.start,
        "bins": bins,
        "pieces": np.ascontiguousarray(walls.pieces.T),
        "clean": np.asarray(walls.clean, dtype=float),
        "radii": walls.bend_radii,
        "bends": walls.bend_levels,
    }
    search, consts = search_parts(tube)
    W, offsets = pack({**parts, **search})
    dt_lo, dt_hi = _dt_range(walls)
    C = WallLayout(
        **offsets,
        **consts,
        n_start=len(parts["start"]),
        n_bins=len(bins),
        bin_lo=bin_lo,
        bin_scale=bin_scale,
        k=k,
        n_radii=len(parts["radii"]),
        tilt=walls.tilt,
        kappa_max=walls.kappa_max,
        stretch_min=walls.stretch_min,
        speed_max=walls.speed_max,
        iters=walls.iterations,
        tol=walls.tol,
        step=walls.max_step,
        slack=walls.slack,
        far=walls.far,
        dt_lo=dt_lo,
        dt_hi=dt_hi,
    )
    _CACHE[tube] = (W, C)
    return W, C


def _dt_range(walls: Any) -> tuple[float, float]:
    """dt_lo, dt_hi of ``WallLayout`` from the tube's wall table: for a constant width
    (tilt 0) the s-range of its longest run of clean pieces, else empty (inf, -inf)."""
    clean = np.asarray(walls.clean, dtype=np.int8)
    if walls.tilt != 0.0 or not clean.any():
        return math.inf, -math.inf
    edges = np.flatnonzero(np.diff(np.concatenate([[0], clean, [0]])))
    first, stop = edges[::2], edges[1::2]  # runs of clean pieces first..stop - 1
    # piece k holds start[k - 1] <= s < start[k]; the outermost pieces are never clean
    start = np.concatenate([[-math.inf], np.asarray(walls.start, dtype=float), [math.inf]])
    lo, hi = start[first], start[stop]
    k = int(np.argmax(hi - lo))
    return float(lo[k]), float(hi[k])


def _lookup_bins(start: FloatArray) -> tuple[FloatArray, float, float]:
    """Bins of s of about one piece each over the pieces' starts, each holding the
    ``bisect_right`` of its left edge (as floats, for the packed table), their first edge
    and bins per metre: a piece lookup reads one bin and walks a step or two."""
    if len(start) < 2 or not start[-1] > start[0]:
        return np.zeros(1), float(start[0]) if len(start) else 0.0, 1.0
    scale = (len(start) - 1) / float(start[-1] - start[0])
    edges = start[0] + np.arange(len(start)) / scale
    return np.searchsorted(start, edges, side="right").astype(float), float(start[0]), scale


@njit(cache=True, inline="always")
def _lookup(W: FloatArray, C: WallLayout, s: float) -> int:
    """``bisect_right`` of s on the pieces' starts from its bin: the bin's count, then a
    walk down while the start below is above s and up while the next is not (either way,
    so a bin edge rounded across s still gives bisect_right exactly)."""
    n, a = C.n_start, C.start
    b = (s - C.bin_lo) * C.bin_scale
    k = int(W[C.bins + int(min(max(b, 0.0), C.n_bins - 1.0))])
    while k > 0 and W[a + k - 1] > s:
        k -= 1
    while k < n and W[a + k] <= s:
        k += 1
    return k


@njit(cache=True, inline="always")
def _horner(W: FloatArray, r: int, u: float) -> Any:
    """w, w' and w'' of one axis of a piece row at u = s - s_j [m], the numpy path's
    operations in order (``tube.walls._horner``)."""
    b3, b2, b1 = W[r], W[r + 2], W[r + 4]
    w = ((b3 * u + b2) * u + b1) * u + W[r + 6]
    d = ((3.0 * b3) * u + 2.0 * b2) * u + b1
    return w, d, (6.0 * b3) * u + 2.0 * b2


@njit(cache=True, inline="always")
def _piece(W: FloatArray, C: WallLayout, s: float, last: int) -> int:
    """``bisect_right`` of s on the pieces' starts, from the piece ``last`` when s still lies
    in it (the same index: start[last - 1] <= s < start[last]); -1: none known."""
    n, a = C.n_start, C.start
    if last >= 0 and (last == 0 or W[a + last - 1] <= s) and (last == n or s < W[a + last]):
        return last
    return _lookup(W, C, s)


@njit(cache=True, inline="always")
def _newton(
    W: FloatArray, C: WallLayout, x: float, y: float, s: float, wall: int, first: int
) -> Any:
    """One wall's Newton from s, as ``distance_near``: (converged, s, |w - p|, first
    piece, |w - p| at s). first: the piece index of s (both walls share it)."""
    sw = s
    ex = ey = dx = dy = ddx = ddy = ds = 0.0
    col0, e0 = 0, 0.0
    size = math.inf
    local = first
    for it in range(C.iters):
        local = _piece(W, C, sw, local)
        col = local + wall * C.k
        r = C.pieces + ROW * col
        u = sw - W[r + 8]
        ex, dx, ddx = _horner(W, r, u)
        ey, dy, ddy = _horner(W, r + 1, u)
        ex -= x
        ey -= y
        if it == 0:
            col0, e0 = col, math.hypot(ex, ey)
        sp2 = dx * dx + dy * dy
        gp = sp2 + (ex * ddx + ey * ddy)
        lim = 0.05 * sp2
        ds = -(dx * ex + dy * ey) / (gp if gp > lim else lim)
        ds = max(min(ds, C.step), -C.step)
        sw = sw + ds
        size = abs(ds)
        if size < C.tol:
            break
    ex += (dx + 0.5 * ds * ddx) * ds  # the last step by Taylor
    ey += (dy + 0.5 * ds * ddy) * ds
    conv = size < C.tol
    return conv, sw, (math.hypot(ex, ey) if conv else C.far), col0, e0


@njit(cache=True)
def near_distances(
    W: FloatArray,
    C: WallLayout,
    pts: FloatArray,
    s: FloatArray,
    dist: FloatArray,
    ok: NDArray[np.bool_],
) -> None:
    """Distance of points (M, 2) in their cross sections s (M,) to the walls [m] into
    ``dist``, and whether it is certified into ``ok`` (``Walls.distance_near``): every
    row by :func:`near_rows`."""
    n = len(pts)
    near_rows(W, C, pts, s, np.arange(n), n, dist, ok)


@njit(cache=True)
def near_rows(
    W: FloatArray,
    C: WallLayout,
    pts: FloatArray,
    s: FloatArray,
    rows: NDArray[np.int64],
    n_rows: int,
    dist: FloatArray,
    ok: NDArray[np.bool_],
) -> None:
    """:func:`near_distances` of the rows ``rows[:n_rows]`` of ``pts`` and ``s`` only, into
    the same rows of ``dist`` and ``ok``; each row's figures do not depend on the others.
    Two passes over them: each one's piece from the lookup bins (independent reads the
    CPU overlaps), then the distances, with a cache hint for both walls' piece rows of the
    row 2 AHEAD places on. A long swarm's points lie in pieces far apart in a table of
    tens of MB (on ``dense`` at M = 10^4, 151,239 pieces a wall, 22 MB of rows): without
    them each point waited on its bisection and its rows (METHODS.md 3.3)."""
    n = n_rows
    piece = np.empty(n, dtype=np.int64)
    for a in range(n):
        piece[a] = _lookup(W, C, s[rows[a]])
    for a in range(n):
        j = a + 2 * AHEAD
        if j < n:
            for wall in range(2):
                r = C.pieces + ROW * (piece[j] + wall * C.k)
                prefetch(W, r)  # the row's 72 bytes: its first and last lines
                prefetch(W, r + ROW - 1)
        i = rows[a]
        x, y, si, first = pts[i, 0], pts[i, 1], s[i], piece[a]
        c0, s0, d0, col0, e00 = _newton(W, C, x, y, si, 0, first)
        c1, s1, d1, col1, e01 = _newton(W, C, x, y, si, 1, first)
        best = min(d0, d1)
        if C.tilt == 0.0:
            window = C.slack
            ok0 = c0 and abs(s0 - si) <= window
            ok1 = c1 and abs(s1 - si) <= window
        else:
            k, grow = C.kappa_max, best * (C.kappa_max / C.stretch_min)
            if k:
                window = (C.tilt / k) * math.expm1(min(grow, 50.0)) + C.slack
            else:
                window = best * (C.tilt / C.stretch_min) + C.slack
            level = 0  # the first radius >= window (searchsorted "left"), of 16
            while level < C.n_radii and W[C.radii + level] < window:
                level += 1
            level *= 2 * C.k
            reach = 2.0 * C.speed_max * window
            ok0 = c0 and abs(s0 - si) <= window and grow < 50.0
            ok0 = ok0 and (d0 + reach) * W[C.bends + level + col0] < 1.0
            ok1 = c1 and abs(s1 - si) <= window and grow < 50.0
            ok1 = ok1 and (d1 + reach) * W[C.bends + level + col1] < 1.0
        far = C.speed_max * window  # a wall with no certified minimum: too far anyway?
        ok0 = ok0 or e00 - far >= best
        ok1 = ok1 or e01 - far >= best
        dist[i] = best
        ok[i] = ok0 and ok1 and W[C.clean + col0] != 0.0


def boundary_distance(tube: Any, points: FloatArray, frame: Any) -> FloatArray:
    """``tube.boundary_distance(points, frame)`` (M,) [m] with the compiled near search;
    within 1e-9 m of the python path (module docstring)."""
    W, C = wall_tables(tube)
    pts = np.ascontiguousarray(points, dtype=float)
    dist, ok = np.empty(len(pts)), np.empty(len(pts), dtype=np.bool_)
    near_distances(W, C, pts, np.ascontiguousarray(frame.s, dtype=float), dist, ok)
    return np.asarray(tube.settle_distance(pts, frame, dist, ok))


def general_distance(tube: Any, points: FloatArray) -> tuple[FloatArray, FloatArray, bool]:
    """``tube.walls.distance(points)`` (M, 2) by the compiled search (``wall_search``), one
    batch: distance [m], inner-side sign, and whether the batch was ambiguous (then the
    two mean nothing); otherwise the python path's answers bit for bit."""
    W, C = wall_tables(tube)
    pts = np.ascontiguousarray(points, dtype=float)
    far, side = np.empty(len(pts)), np.empty(len(pts))
    amb = search(W, C, pts, np.arange(len(pts), dtype=np.int64), far, side)
    return far, side, bool(amb)
