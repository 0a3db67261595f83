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
TIE_RTOL = 1e-9  # squared distances this close count as tied (cKDTree's pruning: ulps)
CELL = 0.1  # grid cell side [m] (4 wall sample spacings) ...
CELLS_PER_SAMPLE = 16  # ... grown so that the grid has at most this many cells per sample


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
def _scan(W: FloatArray, C: Any, c: int, x: float, y: float, best: Any) -> Any:
    """The samples of cell c into the four nearest ``best`` (j1..j4, d1..d4)."""
    j1, j2, j3, j4, d1, d2, d3, d4 = best
    for q in range(int(W[C.g_start + c]), int(W[C.g_start + c + 1])):
        j = int(W[C.g_order + q])
        dx = W[C.g_points + 2 * j] - x
        dy = W[C.g_points + 2 * j + 1] - y
        d = dx * dx + dy * dy
        if d < d4:
            d4, j4 = d, j
            if d4 < d3:
                d3, j3, d4, j4 = d4, j4, d3, j3
                if d3 < d2:
                    d2, j2, d3, j3 = d3, j3, d2, j2
                    if d2 < d1:
                        d1, j1, d2, j2 = d2, j2, d1, j1
    return j1, j2, j3, j4, d1, d2, d3, d4


@njit(cache=True)
def nearest4(W: FloatArray, C: Any, x: float, y: float) -> Any:
    """The four nearest wall samples of (x, y): (j1, ..., j4, d1, ..., d4), squared
    distances ascending (an earlier scan wins a tie)."""
    inf = math.inf
    best = (-1, -1, -1, -1, inf, inf, inf, inf)
    nx, ny, h = C.g_nx, C.g_ny, C.g_h
    cx = _cell_index(x, C.g_x0, h, nx)
    cy = _cell_index(y, C.g_y0, h, ny)
    last = max(max(cx, nx - 1 - cx), max(cy, ny - 1 - cy))
    for r in range(last + 1):  # ring r: the cells r cells away (max norm) from (cx, cy)
        lb = (r - 2) * h if r > 2 else 0.0  # below any distance from (x, y) to ring r
        if best[3] >= 0 and lb * lb > best[7]:
            break
        x_lo, x_hi = max(cx - r, 0), min(cx + r, nx - 1)
        for gy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            if gy == cy - r or gy == cy + r:  # a whole row of the ring
                for gx in range(x_lo, x_hi + 1):
                    best = _scan(W, C, gy * nx + gx, x, y, best)
            else:  # its two ends
                if cx - r >= 0:
                    best = _scan(W, C, gy * nx + cx - r, x, y, best)
                if r > 0 and cx + r <= nx - 1:
                    best = _scan(W, C, gy * nx + cx + r, x, y, best)
    return best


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
def _argmin(dist: FloatArray, cols: IntArray, order: Any) -> int:
    """np.argmin over the columns in ``order`` (pair -1: inf): the first NaN, else the
    first smallest; its pair (-1: none searched)."""
    best, val = -1, math.inf
    for c in order:
        p = cols[c]
        d = dist[p] if p >= 0 else math.inf
        if math.isnan(d):
            return p
        if best == -1 or d < val:
            best, val = c, d
    return cols[best]


@njit(cache=True)
def search(
    W: FloatArray, C: Any, pos: FloatArray, rows: IntArray, far: FloatArray, side: FloatArray
) -> bool:
    """``Walls.distance(pos[rows])`` into ``far`` and ``side`` (len(rows),), one batch; True
    when it is ambiguous (module docstring: the outputs then mean nothing)."""
    m = len(rows)
    cols = np.full(4 * m, -1, dtype=np.int64)  # per row: pieces left(j1), left(j2), right...
    swap = np.zeros(m, dtype=np.bool_)  # j1, j2 tied: argmin in the other order too
    piece = np.empty(4 * m, dtype=np.int64)
    qx, qy = np.empty(4 * m), np.empty(4 * m)
    n = 0
    for a in range(m):
        x, y = pos[rows[a], 0], pos[rows[a], 1]
        j1, j2, j3, j4, d1, d2, d3, d4 = nearest4(W, C, x, y)
        tie = 1.0 + TIE_RTOL
        if j4 < 0 or d4 <= d2 * tie:  # three samples tied for the second place
            return True
        cols_a, new = _columns(W, C, j1, j2)
        if d3 <= d2 * tie:  # j2 or j3 second: the same pieces either way?
            if d2 <= d1 * tie or _columns(W, C, j1, j3)[0] != cols_a:
                return True
        elif d2 <= d1 * tie and _columns(W, C, j2, j1)[0] != cols_a:  # j1, j2 in either order
            if not new:  # the pieces of the one or the other
                return True
            swap[a] = True  # the same pieces, in the order (1, 0, 3, 2)
        for k in range(4):
            if cols_a[k] >= 0:
                cols[4 * a + k] = n
                piece[n], qx[n], qy[n] = cols_a[k], x, y
                n += 1
    dist, sign = np.empty(n), np.empty(n)
    _on_pieces(W, C, qx[:n], qy[:n], piece[:n], dist, sign)
    for a in range(m):
        c = cols[4 * a : 4 * a + 4]
        p = _argmin(dist, c, (0, 1, 2, 3))
        far[a], side[a] = (dist[p], sign[p]) if p >= 0 else (math.inf, 1.0)
        if swap[a]:  # the other order of the tied j1, j2: the same sign?
            q = _argmin(dist, c, (1, 0, 3, 2))
            if (sign[q] if q >= 0 else 1.0) != side[a]:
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
    rows = np.empty(n, dtype=np.int64)
    na = 0
    for i in range(n):
        outside[i] = False
        if not (ok[i] and frames[i, DT] >= 0.0):  # outside, or not certified
            rows[na] = i
            na += 1
    if na == 0:
        return False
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
