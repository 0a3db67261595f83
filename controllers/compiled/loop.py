"""The closed loop of METHODS.md 3 in compiled code, a block of steps per call (METHODS.md 3.3):
the step's pieces and statuses here, the block kernels that run them in ``blocks``.

Each step k, for the n active robots (compact, in id order, as the python runner):
sense (``cells.neighbours``: the sets and CSR order of ``controllers.find_neighbours``),
control (the compiled controller's all-robots kernel: ``apf_kernel.velocities``,
``panel_kernel.velocities`` or ``cbf_kernel.velocities``, the very functions
``impl="compiled"`` calls), the velocity
bound |v_i| <= v_m,i (1 + rtol), p <- p + v dt, then the measurement of the new state:
the frames (``geometry.frames``), the wall distances (``walls.near_rows`` of the robots
that may be the closest to a wall, :func:`wall_distances`, then ``wall_search.settle`` for
the rows it does not certify, with the leaving test), the
closest pair (``cells.closest_pair``), arrivals (s - L >= -eps_0), leaving the tube,
the motion sums of ``bench.sim.metrics.MotionLog`` (numpy's pairwise summation,
:func:`pairwise_sum`, so the sums are numpy's bit for bit) and the stall reference.
Clock reads (``native.monotonic_ns``) around the search and the controller give each
step's sense_ns and call_ns. Positions and velocities are rows of two coordinates, or of
three on a three-dimensional tube (``blocks3d``: its own measurement, this module's
sensing, motion sums, closest pair and step end).

A call runs steps until ``k_end`` and returns a status; it returns early when Python
must act: SETTLE (step k is measured but the general wall search of its rows outside
their cross section or not certified, ``wall_search.settle``, met a tie of wall samples
the python path's KD-tree may break either way: Python runs ``Tube.settle_distance`` and
the leaving test, then :func:`finish_step`), SPACE (the neighbour list or the CBF
workspace is too small: Python grows it and calls again; step k restarts from its
search, nothing of it was kept), BAD_VELOCITY (a velocity broke the bound: Python raises
the runner's error from the velocities left in the scratch). Nothing here knows the
harness: its constants come in ``Settings``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.cells import closest_pair, neighbours
from controllers.compiled.geometry import DT, S, frames
from controllers.compiled.wall_search import settle
from controllers.compiled.walls import near_distances, near_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# State.ints: active robots, last step done, block rows written, trajectory rows written,
# the capacity asked for by SPACE
N_ACTIVE, K_DONE, ROWS, KEPT, NEED = range(5)
# State.sums: MotionLog's running sums: sum |v|, robot-steps, sum |dv| / dt, reversals,
# robot-steps with a previous v, arc length gained [m], robot-time [s]
SUMS = 7
# statuses of a call
BLOCK_END, ALL_DONE, STALLED, SETTLE, SPACE, BAD_VELOCITY = range(6)
CONTINUE = -1  # finish_step: the run goes on
PAIR_SIDE_FACTOR = 1.25  # the closest pair's next first cell side over its last distance
# [m] a robot's wall distance is computed unless its lower bound exceeds the step's
# threshold by this much (the walls' own accuracy is 1e-9 m, METHODS.md 2.5)
WALL_BOUND_SLACK = 1e-6


class Settings(NamedTuple):
    """The run's constants: dt [s], the sense radius [m], the tube length L [m], eps_0 [m],
    the speed factor 1 + rtol, the stall limit [s] and the stall progress [m]."""

    dt: float
    radius: float
    length: float
    eps_0: float
    speed_factor: float
    stall_limit: float
    stall_progress: float


class State(NamedTuple):
    """The run, by robot id (M robots), kept between calls: positions, v_m, the active
    ids (first ``ints[N_ACTIVE]``), arrival and left times (NaN), MotionLog's path, last
    velocity and last arc length, the stall reference s_ref, the sums, ``ints``, and
    ``t_ref`` (1,), the time of the last progress."""

    p: FloatArray
    v_max: FloatArray
    idx: IntArray
    arrival: FloatArray
    left: FloatArray
    path: FloatArray
    prev: FloatArray
    s_last: FloatArray
    s_ref: FloatArray
    sums: FloatArray
    ints: IntArray
    t_ref: FloatArray


class Scratch(NamedTuple):
    """One step's compact arrays (M rows): positions, v_m, velocities, frames (M, 16), s,
    wall distances and certificates, outside flags, values to sum, the rows whose wall
    distance is computed, by robot id the lower bounds of the wall distances [m] (-inf:
    none yet; :func:`wall_rows`), the cells (start, order, cell), the CSR neighbours,
    the CBF per-robot figures and slacks, and (1,) the
    closest pair's first cell side [m] (the sense radius, then the last step's closest
    distance times ``PAIR_SIDE_FACTOR``: one pass of ``cells.closest_pair`` mostly; the
    value never depends on it)."""

    pos: FloatArray
    vm: FloatArray
    v: FloatArray
    frames: FloatArray
    s: FloatArray
    dist: FloatArray
    ok: NDArray[np.bool_]
    outside: NDArray[np.bool_]
    vals: FloatArray
    rows: IntArray
    wall_low: FloatArray
    start: IntArray
    order: IntArray
    cell: IntArray
    indptr: IntArray
    indices: IntArray
    stats: IntArray
    slack: FloatArray
    pair_side: FloatArray


class Block(NamedTuple):
    """One row per step of the block: time, active robots, closest pair and wall distance
    [m], call and sense time [ns], the CallInfo figures (``cbf_kernel.STATS`` order) and
    max slack, each robot's call time (CBF; (1, 1) else); ``want``: the steps whose
    trajectory row goes into ``rows`` (R, M, 2), NaN for robots no longer in the tube."""

    time: FloatArray
    active: IntArray
    pair: FloatArray
    bound: FloatArray
    call_ns: IntArray
    sense_ns: IntArray
    stats: IntArray
    slack: FloatArray
    robot_ns: IntArray
    want: NDArray[np.bool_]
    rows: FloatArray


PAIRWISE_BLOCK = 128  # numpy's PW_BLOCKSIZE: a block summed with 8 accumulators
PAIRWISE_DEPTH = 64  # the split's depth is log2(n / 128) + 1 < 64 for any int64 n


@njit(cache=True, inline="always")
def _pairwise_block(a: FloatArray, lo: int, n: int) -> float:
    """numpy's pairwise_sum of a[lo:lo + n] for n <= 128: sequential below 8, else 8
    accumulators combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), the rest
    added in turn."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0, r1, r2, r3 = r0 + a[j], r1 + a[j + 1], r2 + a[j + 2], r3 + a[j + 3]
        r4, r5, r6, r7 = r4 + a[j + 4], r5 + a[j + 5], r6 + a[j + 6], r7 + a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a: FloatArray, lo: int, n: int) -> float:
    """a[lo:lo + n].sum() as numpy adds it, bit for bit: 0.0 + pairwise(a), where pairwise
    splits n > 128 at n2 = n // 2 - (n // 2) % 8 and adds the halves' sums (left + right),
    and sums a block of up to 128 by :func:`_pairwise_block`.

    The split is walked with an explicit stack, not by recursion: numba's disk cache
    cannot hold a recursive kernel (a cached recursive function crashes when loaded)."""
    if n <= PAIRWISE_BLOCK:
        return 0.0 + _pairwise_block(a, lo, n)
    los = np.empty(PAIRWISE_DEPTH, dtype=np.int64)
    ns = np.empty(PAIRWISE_DEPTH, dtype=np.int64)
    stage = np.empty(PAIRWISE_DEPTH, dtype=np.int64)  # 0 new, 1 left pending, 2 right pending
    left = np.empty(PAIRWISE_DEPTH)
    top = 0
    los[0], ns[0], stage[0] = lo, n, 0
    val = 0.0
    while True:
        m = ns[top]
        if m > PAIRWISE_BLOCK:  # a new node: its left half first
            half = m // 2
            half -= half % 8
            stage[top] = 1
            los[top + 1], ns[top + 1], stage[top + 1] = los[top], half, 0
            top += 1
            continue
        val = _pairwise_block(a, los[top], m)
        top -= 1
        while top >= 0:  # hand val to the parents
            if stage[top] == 1:  # the left half's sum: now the right half
                half = ns[top] // 2
                half -= half % 8
                left[top], stage[top] = val, 2
                los[top + 1], ns[top + 1], stage[top + 1] = los[top] + half, ns[top] - half, 0
                top += 1
                break
            val = left[top] + val  # both halves: left + right
            top -= 1
        if top < 0:
            return 0.0 + val


@njit(cache=True, inline="always")
def sense_step(Q: Settings, St: State, X: Scratch) -> int:
    """The active robots' compact positions and v_m, and their neighbours; the CSR entries
    (minus those needed when the list is too short)."""
    n = St.ints[N_ACTIVE]
    for i in range(n):
        r = St.idx[i]
        for c in range(X.pos.shape[1]):
            X.pos[i, c] = St.p[r, c]
        X.vm[i] = St.v_max[r]
    return neighbours(X.pos, n, Q.radius, X.start, X.order, X.cell, X.indptr, X.indices)


@njit(cache=True, inline="always")
def norm(x: float, y: float, z: float, three: bool) -> float:
    """|(x, y)| or |(x, y, z)| as ``bench.sim.metrics.row_norms``: hypot in the plane,
    the square root of the summed squares in R^3."""
    if three:
        return math.sqrt(x * x + y * y + z * z)
    return math.hypot(x, y)


@njit(cache=True, inline="always")
def row_norm(a: FloatArray, i: int) -> float:
    """|a_i| of a row of 2 or 3 (:func:`norm`)."""
    three = a.shape[1] == 3
    return norm(a[i, 0], a[i, 1], a[i, 2] if three else 0.0, three)


@njit(cache=True, inline="always")
def advance(Q: Settings, St: State, X: Scratch) -> int:
    """Check the velocities in X.v, record them (``MotionLog.record``) and integrate:
    BAD_VELOCITY (nothing changed) or CONTINUE."""
    n = St.ints[N_ACTIVE]
    for i in range(n):
        speed = row_norm(X.v, i)
        if not speed <= X.vm[i] * Q.speed_factor:  # NaN, inf or too fast
            return BAD_VELOCITY
        X.vals[i] = speed
    move(Q, St, X)
    return CONTINUE


@njit(cache=True, inline="always")
def move(Q: Settings, St: State, X: Scratch) -> None:
    """Record the velocities X.v (their lengths in X.vals; ``MotionLog.record``) and
    integrate p <- p + v dt from X.pos (the python loop's arithmetic)."""
    n, dt = St.ints[N_ACTIVE], Q.dt
    s = St.sums
    s[0] += pairwise_sum(X.vals, 0, n)  # MotionLog.record
    s[1] += n
    seen = reversals = 0
    three = X.v.shape[1] == 3
    for i in range(n):
        r = St.idx[i]
        vx, vy = X.v[i, 0], X.v[i, 1]
        vz = X.v[i, 2] if three else 0.0
        St.path[r] += X.vals[i] * dt
        X.wall_low[r] -= X.vals[i] * dt  # the distance to a wall is 1-Lipschitz
        px, py = St.prev[r, 0], St.prev[r, 1]
        if not math.isnan(px):
            pz = St.prev[r, 2] if three else 0.0
            X.vals[seen] = norm(vx - px, vy - py, vz - pz, three)  # row_norms of v - v_prev
            dot = vx * px + vy * py  # (v * v_prev).sum(axis=1)
            if three:
                dot += vz * pz
            seen += 1
            if dot < 0.0:
                reversals += 1
        for c in range(X.v.shape[1]):  # p <- p + v dt
            St.prev[r, c] = X.v[i, c]
            X.pos[i, c] = X.pos[i, c] + X.v[i, c] * dt
            St.p[r, c] = X.pos[i, c]
    s[2] += pairwise_sum(X.vals, 0, seen) / dt
    s[3] += reversals
    s[4] += seen


@njit(cache=True, inline="always")
def wall_bound(moved: float, s: float, d_t: float, lo: float, hi: float) -> float:
    """A lower bound on a robot's wall distance [m]: ``moved`` (its last distance less the
    path since), or where the tube's wall distance is d_t (a constant width, lo <= s < hi:
    ``WallLayout.dt_lo``, ``dt_hi``) its d_t less ``WALL_BOUND_SLACK``, whichever is larger
    (METHODS.md 3.3)."""
    if lo <= s < hi:
        return max(moved, d_t - WALL_BOUND_SLACK)
    return moved


@njit(cache=True, inline="always")
def wall_rows(Ww: FloatArray, Cw: Any, St: State, X: Scratch) -> int:
    """The rows whose wall distance the step computes, into X.rows, the first of them
    computed already; their count. The others cannot hold the step's smallest wall
    distance: they take their lower bound as distance (certified, and above the
    smallest). A robot's bound is its last distance less the path it has moved since
    (``move``: the distance to the walls is 1-Lipschitz in the position), or its d_t where
    that is the distance (:func:`wall_bound`; the bounds pass through X.vals). The robot of the
    smallest bound is computed first: its distance d* bounds the smallest from above, so
    a robot whose bound exceeds d* + ``WALL_BOUND_SLACK`` is skipped; every other one,
    and every robot outside its cross section (d_t < 0: the leaving test's), is
    computed (METHODS.md 3.3)."""
    n = St.ints[N_ACTIVE]
    first, low = 0, np.inf
    lo, hi = Cw.dt_lo, Cw.dt_hi
    for i in range(n):
        b = wall_bound(X.wall_low[St.idx[i]], X.s[i], X.frames[i, DT], lo, hi)
        X.vals[i] = b
        if b < low:
            first, low = i, b
    X.rows[0] = first
    near_rows(Ww, Cw, X.pos[:n], X.s[:n], X.rows, 1, X.dist, X.ok)
    cut = X.dist[first] + WALL_BOUND_SLACK
    count = 1
    for i in range(n):
        b = X.vals[i]
        if i == first:
            continue
        if b > cut and X.frames[i, DT] >= 0.0:
            X.dist[i], X.ok[i] = b, True
        else:
            X.rows[count] = i
            count += 1
    return count


@njit(cache=True, inline="always")
def wall_distances(Ww: FloatArray, Cw: Any, St: State, X: Scratch) -> None:
    """The step's wall distances and certificates (X.dist, X.ok) before the general
    search: those of :func:`wall_rows`, or every row's when a row the general search
    takes (not certified, or d_t < 0) is among them. That search runs in lockstep over its
    batch (``wall_search``), so its answers' last bits depend on the batch: with every row
    measured it is the all-rows batch, and the smallest distance is the python loop's bit
    for bit; without, no row of it is searched, and the smallest is a computed row's."""
    n = St.ints[N_ACTIVE]
    if n == 0:
        return
    count = wall_rows(Ww, Cw, St, X)
    near_rows(Ww, Cw, X.pos[:n], X.s[:n], X.rows[1:], count - 1, X.dist, X.ok)
    if count == n:
        return
    for a in range(count):
        i = X.rows[a]
        if not (X.ok[i] and X.frames[i, DT] >= 0.0):
            near_distances(Ww, Cw, X.pos[:n], X.s[:n], X.dist[:n], X.ok[:n])
            return


@njit(cache=True, inline="always")
def measure(F: FloatArray, T: Any, Ww: FloatArray, Cw: Any, St: State, X: Scratch) -> int:
    """Frames and wall distances of the new state, and the leaving test: the foot-point
    search, then the general search (``wall_search.settle``) of the rows outside their
    cross section or not certified; SETTLE if that search was ambiguous (Python then
    settles the step), else CONTINUE."""
    n = St.ints[N_ACTIVE]
    frames(F, T, X.pos[:n], X.frames[:n])
    for i in range(n):
        X.s[i] = X.frames[i, S]
    wall_distances(Ww, Cw, St, X)
    ambiguous = settle(Ww, Cw, X.pos[:n], X.frames[:n], X.dist[:n], X.ok[:n], X.outside[:n])
    return SETTLE if ambiguous else CONTINUE


@njit(cache=True)
def finish_step(Q: Settings, St: State, X: Scratch, B: Block) -> int:
    """Step k = ints[K_DONE] + 1 measured (X.dist settled, X.outside set): its block row,
    trajectory row, progress, arrivals and removals (the python runner's ``advance``; the
    frames rows compacted as the ids, so X.frames holds the projections of the next
    step's positions); ALL_DONE, STALLED or CONTINUE."""
    n, k, b = St.ints[N_ACTIVE], St.ints[K_DONE] + 1, St.ints[ROWS]
    t = k * Q.dt
    B.time[b], B.active[b] = t, n
    d2 = closest_pair(X.pos, n, X.pair_side[0], X.start, X.order, X.cell)
    B.pair[b] = math.sqrt(d2) if n >= 2 else np.nan
    if d2 > 0.0 and d2 < np.inf:  # the next first cell side: this distance and a margin
        X.pair_side[0] = math.sqrt(d2) * PAIR_SIDE_FACTOR
    low = np.inf
    for i in range(n):
        low = min(low, X.dist[i])
    B.bound[b] = low if n else np.nan
    if B.want[b]:
        r = St.ints[KEPT]
        B.rows[r] = np.nan
        for i in range(n):
            j = St.idx[i]
            for c in range(St.p.shape[1]):
                B.rows[r, j, c] = St.p[j, c]
        St.ints[KEPT] = r + 1
    seen, moved = 0, False  # MotionLog.arc and the stall reference
    for i in range(n):
        r = St.idx[i]
        X.s[i] -= Q.length  # l(p) = s - L
        if not math.isnan(St.s_last[r]):
            X.vals[seen] = X.s[i] - St.s_last[r]
            seen += 1
        St.s_last[r] = X.s[i]
        X.wall_low[r] = X.dist[i]
        moved = moved or X.s[i] - St.s_ref[r] >= Q.stall_progress
    St.sums[5] += pairwise_sum(X.vals, 0, seen)
    St.sums[6] += float(seen) * Q.dt
    if moved:
        for i in range(n):
            St.s_ref[St.idx[i]] = X.s[i]
        St.t_ref[0] = t
    kept = 0
    for i in range(n):
        r = St.idx[i]
        if X.outside[i]:
            St.left[r] = t
        elif X.s[i] >= -Q.eps_0:
            St.arrival[r] = t
            St.t_ref[0] = t  # an arrival is progress
        else:
            St.idx[kept] = r
            if kept < i:  # the frames follow (the next step's projections, METHODS.md 3.3)
                X.frames[kept] = X.frames[i]
            kept += 1
    St.ints[N_ACTIVE], St.ints[K_DONE], St.ints[ROWS] = kept, k, b + 1
    if kept == 0:
        return ALL_DONE
    if t - St.t_ref[0] >= Q.stall_limit:
        return STALLED
    return CONTINUE
