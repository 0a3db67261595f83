"""Compiled general wall search: ``tube.walls.Walls.distance`` in numba, answer for answer.

The closed loop's measurement (METHODS.md 2.5, 3.3) of the rows the foot-point search
(``walls.near_distances``) does not certify, and of the rows outside their cross section
(the leaving test), without a return to Python. The tables are the python path's own
(``Tube.tables().search``, from ``Walls.search_table``: the wall samples, the pieces
beside each sample, the cubic pieces and their tau ranges), packed into the walls' flat
table by ``walls.wall_tables``, plus a uniform grid of the samples (a cell list: CSR
starts, the samples of each cell in index order).

- Nearest samples: the cells in rings around the point's cell (clamped to the grid), kept
  to the four nearest by squared distance dx^2 + dy^2 (cKDTree's sum, the same bits),
  until the next ring's lower bound (r - 2) h exceeds the fourth. cKDTree's order among
  equal distances is its traversal's (and its pruning may err by ulps), so the search
  says when that could matter: samples within ``TIE_RTOL`` of each other at the second
  place (which are the WALL_K = 2 nearest) or at the first (their order), where another
  choice changes the pieces searched or the sign of the answer. The wall's one-sided
  sample pairs at 0 and L lie at one point with the same pieces beside them: their tie
  changes nothing. An *ambiguous* batch is left to the caller (the python search).
- Pieces: ``Walls.distance``'s rule (the nearest sample's two pieces, the second's if it
  is not a neighbour of the first on the same wall), in its column order, the first
  smallest distance kept (``np.argmin``).
- Clamped Newton: ``Walls._on_pieces``'s operations in its order (no FMA: numba does not
  contract without fastmath; np.clip and np.maximum by their own comparisons), in
  lockstep over the batch as numpy runs it: every piece iterates until no tau step of
  the batch is ``tol`` or more, so a batch gives the numpy path's answers bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.geometry import DT, tables_of

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
TIE_RTOL = 1e-12  # squared distances this close count as tied (cKDTree's pruning errs by ulps)
CELL = 0.1  # grid cell side [m] (4 wall sample spacings) ...
CELLS_PER_SAMPLE = 16  # ... grown so that the grid has at most this many cells per sample
NEAREST = 6  # nearest samples kept: the two, and enough to see a tie group end


def search_parts(tube: Any) -> tuple[dict[str, FloatArray], dict[str, Any]]:
    """The flat parts (for ``geometry.pack``) and constants of a tube's general search."""
    t = tables_of(tube).search
    if t.nearest != 2:  # pragma: no cover - tube.walls.WALL_K
        raise ValueError(f"the compiled wall search takes the 2 nearest samples, not {t.nearest}")
    pts = np.asarray(t.points, dtype=float)
    lo_xy, hi_xy = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi_xy - lo_xy, CELL)
    h = max(CELL, float(np.sqrt(span[0] * span[1] / (CELLS_PER_SAMPLE * len(pts)))))
    nx, ny = (int(v) for v in np.floor(span / h) + 1)
    ix = np.clip(np.floor((pts[:, 0] - lo_xy[0]) / h), 0, nx - 1).astype(np.int64)
    iy = np.clip(np.floor((pts[:, 1] - lo_xy[1]) / h), 0, ny - 1).astype(np.int64)
    cell = iy * nx + ix
    order = np.argsort(cell, kind="stable")
    start = np.searchsorted(cell[order], np.arange(nx * ny + 1), "left")
    parts = {
        "g_points": pts,
        "g_side": np.asarray(t.side, dtype=float),
        "g_sides": np.asarray(t.sides, dtype=float),
        "g_pieces": np.asarray(t.pieces, dtype=float),
        "g_lo": np.asarray(t.lo, dtype=float),
        "g_hi": np.asarray(t.hi, dtype=float),
        "g_start": start.astype(float),
        "g_order": order.astype(float),
    }
    consts = {
        "g_x0": float(lo_xy[0]),
        "g_y0": float(lo_xy[1]),
        "g_h": h,
        "g_nx": nx,
        "g_ny": ny,
        "g_iters": int(t.iterations),
        "g_tol": float(t.tol),
    }
    return parts, consts


@njit(cache=True, inline="always")
def _cell_index(v: float, v0: float, h: float, n: int) -> int:
    """The grid index of coordinate v, clamped to [0, n - 1] (NaN: 0)."""
    f = math.floor((v - v0) / h)
    if not f > 0.0:
        return 0
    if f >= n - 1:
        return n - 1
    return int(f)


@njit(cache=True, inline="always")
def _scan(W: FloatArray, C: Any, c: int, x: float, y: float, jj: IntArray, dd: FloatArray) -> None:
    """The samples of cell c into the NEAREST nearest so far (jj, dd: ascending)."""
    for q in range(int(W[C.g_start + c]), int(W[C.g_start + c + 1])):
        j = int(W[C.g_order + q])
        dx = W[C.g_points + 2 * j] - x
        dy = W[C.g_points + 2 * j + 1] - y
        d = dx * dx + dy * dy
        k = NEAREST - 1
        if d < dd[k]:
            while k > 0 and d < dd[k - 1]:  # an earlier sample stays ahead of a tie
                dd[k], jj[k] = dd[k - 1], jj[k - 1]
                k -= 1
            dd[k], jj[k] = d, j


@njit(cache=True)
def nearest(W: FloatArray, C: Any, x: float, y: float, jj: IntArray, dd: FloatArray) -> None:
    """The NEAREST nearest wall samples of (x, y) into jj, their squared distances
    ascending into dd (an earlier scan wins a tie; -1, inf: none)."""
    for k in range(NEAREST):
        jj[k], dd[k] = -1, math.inf
    nx, ny, h = C.g_nx, C.g_ny, C.g_h
    cx = _cell_index(x, C.g_x0, h, nx)
    cy = _cell_index(y, C.g_y0, h, ny)
    last = max(max(cx, nx - 1 - cx), max(cy, ny - 1 - cy))
    for r in range(last + 1):  # ring r: the cells r cells away (max norm) from (cx, cy)
        lb = (r - 2) * h if r > 2 else 0.0  # below any distance from (x, y) to ring r
        if jj[NEAREST - 1] >= 0 and lb * lb > dd[NEAREST - 1]:
            break
        x_lo, x_hi = max(cx - r, 0), min(cx + r, nx - 1)
        for gy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            if gy == cy - r or gy == cy + r:  # a whole row of the ring
                for gx in range(x_lo, x_hi + 1):
                    _scan(W, C, gy * nx + gx, x, y, jj, dd)
            else:  # its two ends
                if cx - r >= 0:
                    _scan(W, C, gy * nx + cx - r, x, y, jj, dd)
                if r > 0 and cx + r <= nx - 1:
                    _scan(W, C, gy * nx + cx + r, x, y, jj, dd)


@njit(cache=True, inline="always")
def _choices(jj: IntArray, dd: FloatArray) -> Any:
    """The ordered pairs (j1, j2) cKDTree may give as the two nearest, as the index range
    of jj they are drawn from: (first, last, all ordered pairs of [first, last] or
    (jj[0], one of [first, last])); last = NEAREST - 1: the group may go on (unknown)."""
    tie = 1.0 + TIE_RTOL
    last = 0
    while last + 1 < NEAREST and dd[last + 1] <= dd[0] * tie:
        last += 1
    if last >= 1:  # tied for the first place: any two of them, in either order
        return 0, last, True
    last = 1
    while last + 1 < NEAREST and dd[last + 1] <= dd[1] * tie:
        last += 1
    return 1, last, False


@njit(cache=True, inline="always")
def _columns(W: FloatArray, C: Any, j1: int, j2: int) -> Any:
    """``Walls.distance``'s pieces for nearest samples j1, j2: left(j1), left(j2),
    right(j1), right(j2), j2's only if it is no neighbour of j1 on its wall (-1: none)."""
    new = abs(j2 - j1) > 1 or W[C.g_side + j2] != W[C.g_side + j1]
    l1, r1 = int(W[C.g_sides + 2 * j1]), int(W[C.g_sides + 2 * j1 + 1])
    l2, r2 = int(W[C.g_sides + 2 * j2]), int(W[C.g_sides + 2 * j2 + 1])
    return (l1, l2 if new else -1, r1, r2 if new else -1), new


@njit(cache=True, inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    """np.clip(v, lo, hi): min(max(v, lo), hi) by ``>`` and ``<``, NaN kept."""
    if math.isnan(v):
        return v
    t = v if v > lo else lo
    return t if t < hi else hi


@njit(cache=True, inline="always")
def _maximum(a: float, b: float) -> float:
    """np.maximum(a, b), NaN propagated."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return a if a >= b else b


@njit(cache=True, inline="always")
def _poly(W: FloatArray, o: int, tau: float) -> Any:
    """w - 0 and w' of piece row o at tau (the numpy path's expressions)."""
    wx = ((W[o] * tau + W[o + 2]) * tau + W[o + 4]) * tau + W[o + 6]
    wy = ((W[o + 1] * tau + W[o + 3]) * tau + W[o + 5]) * tau + W[o + 7]
    dx = (3.0 * W[o] * tau + 2.0 * W[o + 2]) * tau + W[o + 4]
    dy = (3.0 * W[o + 1] * tau + 2.0 * W[o + 3]) * tau + W[o + 5]
    return wx, wy, dx, dy


@njit(cache=True)
def _on_pieces(
    W: FloatArray, C: Any, qx: FloatArray, qy: FloatArray, piece: IntArray, dist: FloatArray,
    sign: FloatArray,
) -> None:  # fmt: skip
    """``Walls._on_pieces`` for the pairs (qx[p], qy[p], piece[p]), in lockstep."""
    n = len(piece)
    tau = np.empty(n)
    for p in range(n):
        o = C.g_pieces + 8 * piece[p]
        cx = W[o] + W[o + 2] + W[o + 4]  # chord w(1) - w(0)
        cy = W[o + 1] + W[o + 3] + W[o + 5]
        t = ((qx[p] - W[o + 6]) * cx + (qy[p] - W[o + 7]) * cy) / (cx * cx + cy * cy)
        lo, hi = W[C.g_lo + piece[p]], W[C.g_hi + piece[p]]
        tau[p] = _clip(t, lo if lo > -1.0 else -1.0, hi if hi < 2.0 else 2.0)
    for _ in range(C.g_iters):
        done = True
        for p in range(n):
            o, t = C.g_pieces + 8 * piece[p], tau[p]
            wx, wy, dx, dy = _poly(W, o, t)
            ex, ey = wx - qx[p], wy - qy[p]
            speed2 = dx * dx + dy * dy
            ddx, ddy = 6.0 * W[o] * t + 2.0 * W[o + 2], 6.0 * W[o + 1] * t + 2.0 * W[o + 3]
            gp = speed2 + ex * ddx + ey * ddy
            step = -(ex * dx + ey * dy) / _maximum(gp, 0.05 * speed2)
            new = _clip(t + step, W[C.g_lo + piece[p]], W[C.g_hi + piece[p]])
            done = done and abs(new - t) < C.g_tol
            tau[p] = new
        if done:
            break
    for p in range(n):
        j = piece[p]
        wx, wy, dx, dy = _poly(W, C.g_pieces + 8 * j, tau[p])
        ex, ey = qx[p] - wx, qy[p] - wy
        inner = W[C.g_side + j] * (ex * dy - ey * dx)
        dist[p] = math.hypot(ex, ey)
        sign[p] = 1.0 if inner >= 0.0 else -1.0


@njit(cache=True, inline="always")
def _has(piece: IntArray, f: int, e: int, c: int) -> bool:
    """Whether piece c is among piece[f:e]."""
    found = False
    for p in range(f, e):
        found = found or piece[p] == c
    return found


@njit(cache=True, inline="always")
def _pick(dist: FloatArray, sign: FloatArray, f: int, e: int, piece: IntArray, cols: Any) -> Any:
    """np.argmin over the columns ``cols`` (pieces, -1: none) of a row whose pairs are
    f .. e - 1: the first NaN, else the first smallest; (distance, sign) (inf, 1.0: no
    piece, as the numpy path's empty columns)."""
    best_d, best_s, started = math.inf, 1.0, False
    for c in cols:
        d, sg = math.inf, 1.0
        if c >= 0:
            for p in range(f, e):
                if piece[p] == c:
                    d, sg = dist[p], sign[p]
                    break
        if math.isnan(d):
            return d, sg
        if not started or d < best_d:
            best_d, best_s, started = d, sg, True
    return best_d, best_s


@njit(cache=True)
def search(
    W: FloatArray, C: Any, pos: FloatArray, rows: IntArray, far: FloatArray, side: FloatArray
) -> bool:
    """``Walls.distance(pos[rows])`` into ``far`` and ``side`` (len(rows),), one batch; True
    when it is ambiguous (module docstring: the outputs then mean nothing)."""
    m = len(rows)
    first = np.empty(m + 1, dtype=np.int64)  # row a's distinct pieces: first[a] ...
    ref = np.empty((m, 4), dtype=np.int64)  # its columns (cKDTree's choice if not tied)
    tied = np.zeros(m, dtype=np.bool_)  # more than one choice of the two nearest
    piece = np.empty(4 * m, dtype=np.int64)
    qx, qy = np.empty(4 * m), np.empty(4 * m)
    jj, dd = np.empty(NEAREST, dtype=np.int64), np.empty(NEAREST)
    n = 0
    for a in range(m):
        x, y = pos[rows[a], 0], pos[rows[a], 1]
        nearest(W, C, x, y, jj, dd)
        lo, hi, both = _choices(jj, dd)
        if hi == NEAREST - 1 or jj[hi] < 0:  # a tie group longer than seen
            return True
        tied[a] = hi > 1 or both
        first[a] = n
        cols = _columns(W, C, jj[0], jj[1])[0]
        for k in range(4):
            c = cols[k]
            ref[a, k] = c
            if c >= 0 and not _has(piece, first[a], n, c):  # a repeated piece repeats
                piece[n], qx[n], qy[n] = c, x, y  # the same answer: once is enough
                n += 1
    first[m] = n
    dist, sign = np.empty(n), np.empty(n)
    _on_pieces(W, C, qx[:n], qy[:n], piece[:n], dist, sign)
    for a in range(m):
        f, e = first[a], first[a + 1]
        r = ref[a]
        far[a], side[a] = _pick(dist, sign, f, e, piece, (r[0], r[1], r[2], r[3]))
        if not tied[a]:
            continue
        nearest(W, C, pos[rows[a], 0], pos[rows[a], 1], jj, dd)
        lo, hi, both = _choices(jj, dd)  # every other choice: the same pieces and answer?
        for u in range(0, hi + 1 if both else 1):
            for v in range(lo, hi + 1):
                if v == u:
                    continue
                alt = _columns(W, C, jj[u], jj[v])[0]
                same = True  # the same set of pieces (the numpy path's lockstep), ...
                for c in alt:
                    same = same and (c < 0 or _has(piece, f, e, c))
                for p in range(f, e):
                    c = piece[p]
                    same = same and (alt[0] == c or alt[1] == c or alt[2] == c or alt[3] == c)
                d, sg = _pick(dist, sign, f, e, piece, alt)  # ... and the same answer
                if not (same and d == far[a] and sg == side[a]):
                    return True
    return False


@njit(cache=True)
def settle(
    W: FloatArray, C: Any, pos: FloatArray, frames: FloatArray, dist: FloatArray,
    ok: NDArray[np.bool_], outside: NDArray[np.bool_],
) -> bool:  # fmt: skip
    """``Tube.settle_distance`` and ``step_checks.outside`` for the rows (M,) of ``pos``
    with frames (M, 16), foot-point distances ``dist`` and certificates ``ok``: ``dist``
    and ``outside`` set in place; True (nothing set) when a search was ambiguous."""
    n = len(pos)
    na = 0
    for i in range(n):
        outside[i] = False
        if not (ok[i] and frames[i, DT] >= 0.0):  # outside, or not certified
            na += 1
    if na == 0:  # the common step: nothing to search, nothing allocated
        return False
    rows = np.empty(na, dtype=np.int64)
    a = 0
    for i in range(n):
        if not (ok[i] and frames[i, DT] >= 0.0):
            rows[a] = i
            a += 1
    far, side = np.empty(na), np.empty(na)
    if search(W, C, pos, rows[:na], far, side):
        return True
    out = np.empty(na, dtype=np.int64)  # the leaving test's own batch: d_t < 0
    nb = 0
    for a in range(na):
        if frames[rows[a], DT] < 0.0:
            out[nb] = rows[a]
            nb += 1
    far_b, side_b = far, side
    if 0 < nb < na:
        far_b, side_b = np.empty(nb), np.empty(nb)
        if search(W, C, pos, out[:nb], far_b, side_b):
            return True
    for b in range(nb):
        outside[out[b]] = far_b[b] * side_b[b] < 0.0
    for a in range(na):
        i = rows[a]
        dist[i] = far[a] * (1.0 if frames[i, DT] >= 0.0 else side[a])
    return False
