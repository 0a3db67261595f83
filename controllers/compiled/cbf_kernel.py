"""Compiled ``cbf-distributed`` (METHODS.md 4.4): one robot's rows and its DAQP solve in numba.

:func:`robot` is ``CBFDistributed._velocity_one`` with ``qp_rows.OneBuilder`` written
out on floats: the speed polygon rotated to the heading t_c (K rows), the slack row
-delta <= 0 when relaxed, the tube row -grad d_t^T v <= gamma_t (d_t - r_s') when
d_t < r_a, a pair row -2 p_ij^T v <= (gamma_m / 2) h_ij per neighbour (each relaxed by
delta), P = diag(2, 2, 2 w), q = (-2 v_m t_c, w1 for l1); then DAQP's ``daqp_quadprog``
(``native.DAQP``) on exactly the arrays ``daqp.solve`` receives on the python path, the
row check (max(G x - h) <= row_check_tol), the l1 re-solve of a failed QP, the brake
(v = 0) if that fails too, and the clip of solver tolerance beyond v_m. With
``free_check`` (``CBFParams.free_check``), :func:`is_free` first: a robot whose rows all
hold at x0 = (v_m t_c, 0) to ``FREE_TOL`` takes x0 without a solve
(``cbf_distributed.free_point``, METHODS.md 4.4).

Workspace: one float64 array ``W`` (G rows of width n, h, the lower bounds -1e30, x,
lam, H, f), an int64 array ``I`` (the DAQPProblem and DAQPResult structs) and the int32
``sense`` (zeros), all kept between calls; ``Layout`` holds the offsets.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import RobotTimes
from controllers.compiled.geometry import DT, GX, GY, TX, TY, GeometryLayout, frame_one
from controllers.compiled.native import (
    DAQP,
    PROBLEM_WORDS,
    RESULT_FLAGS,
    RESULT_SETUP_TIME,
    RESULT_SOLVE_TIME,
    RESULT_WORDS,
    call_void3,
    monotonic_ns,
)
from controllers.defaults import FREE_TOL
from controllers.solvers.daqp_direct import DAQP_INFEASIBLE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
LOWER = -1e30  # the lower bounds the python path gives daqp.solve (controllers.solvers)
# total, geometry, build, solve [ns], iterations, solves, infeasible, recoveries, brakes,
# failed, infeasible_pair (the outcomes of METHODS.md 4.3), free (the robot took x0, no solve)
STATS = 12


class CBFParams(NamedTuple):
    """The numbers of the rows (``qp_rows.RowParams``) and of the guarded solve."""

    r_s: float
    r_s_prime: float
    r_a: float
    half_gamma_m: float  # gamma_m / 2: each robot takes half of a pair row
    gamma_t: float
    sides: int  # K
    bound_factor: float  # cos(pi / K)
    relax: int  # 0 none, 1 quadratic, 2 l1
    w: float
    w1: float
    row_check_tol: float
    quadprog: int  # address of daqp_quadprog
    settings: int  # address of the DAQPSettings buffer
    free_check: int = 0  # 1: a robot whose rows hold at x0 takes it (``is_free``)
    free_tol: float = 0.0  # ``controllers.defaults.FREE_TOL`` [row units]
    hold_half: float = 0.0  # 0.5 hold_s of ``qp_rows.hold_loss`` (3-D only) [s]


class Layout(NamedTuple):
    """Offsets into the workspace ``W`` for rows of at most ``cap`` constraints."""

    cap: int
    G: int
    h: int
    lower: int
    x: int
    lam: int
    H: int
    f: int
    size: int


def layout(cap: int) -> Layout:
    """The workspace layout for ``cap`` rows."""
    G, h = 0, 3 * cap
    lower, x = h + cap, h + 2 * cap
    lam = x + 3
    H = lam + cap
    f = H + 9
    return Layout(cap, G, h, lower, x, lam, H, f, f + 3)


@njit(cache=True, inline="always")
def hold_loss(hold_half: float, v_max: float, rho: float) -> float:
    """``qp_rows.hold_loss`` on floats: 0.5 hold_s v_m^2 / rho [m/s] (hold_half = 0.5 hold_s),
    what a 3-D tube row's right-hand side gives up for the held command (METHODS.md 4.7)."""
    return hold_half * v_max * v_max / rho


@njit(cache=True, inline="always")
def build(
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    base: FloatArray,
    relax: int,
    px: float,
    py: float,
    v_max: float,
    fp: Any,
    npos: FloatArray,
    k: int,
) -> tuple[int, int]:
    """Rows of the robot's QP into W (``OneBuilder.build``); returns (n variables, m rows)."""
    n = 3 if relax else 2
    tx, ty = fp[TX], fp[TY]
    bound = v_max * C.bound_factor
    r = 0
    for j in range(C.sides):  # speed polygon: base @ [[tx, ty], [-ty, tx]]
        g = L.G + n * r
        W[g] = base[j, 0] * tx + base[j, 1] * -ty
        W[g + 1] = base[j, 0] * ty + base[j, 1] * tx
        if relax:
            W[g + 2] = 0.0
        W[L.h + r] = bound
        r += 1
    if relax:  # -delta <= 0
        g = L.G + n * r
        W[g], W[g + 1], W[g + 2] = 0.0, 0.0, -1.0
        W[L.h + r] = 0.0
        r += 1
    if fp[DT] < C.r_a:  # tube row
        g = L.G + n * r
        W[g], W[g + 1] = -fp[GX], -fp[GY]
        if relax:
            W[g + 2] = -1.0
        W[L.h + r] = C.gamma_t * (fp[DT] - C.r_s_prime)
        r += 1
    for q in range(k):  # pair rows, half the gain
        dx, dy = px - npos[q, 0], py - npos[q, 1]
        g = L.G + n * r
        W[g], W[g + 1] = -2.0 * dx, -2.0 * dy
        if relax:
            W[g + 2] = -1.0
        W[L.h + r] = C.half_gamma_m * ((dx * dx + dy * dy) - 4.0 * C.r_s * C.r_s)
        r += 1
    for j in range(n * n):  # P = diag(2, 2, 2 w)
        W[L.H + j] = 0.0
    W[L.H], W[L.H + n + 1] = 2.0, 2.0
    W[L.f] = -2.0 * v_max * tx
    W[L.f + 1] = -2.0 * v_max * ty
    if relax:
        W[L.H + 8] = 2.0 * C.w
        W[L.f + 2] = C.w1 if relax == 2 else 0.0
    return n, r


@njit(cache=True, inline="always")
def is_free(L: Layout, W: FloatArray, n: int, m: int, n_v: int, tol: float) -> bool:
    """Whether every row in W holds to ``tol`` at x0 = (-f / 2 of the n_v velocity columns,
    slack 0), the objective's minimizer (``cbf_distributed.free_point``); x0 then goes to
    the solution's place in W. NaN is not free."""
    for r in range(m):
        excess = -W[L.h + r]
        for c in range(n_v):
            excess += W[L.G + n * r + c] * (-0.5 * W[L.f + c])
        if not excess <= tol:
            return False
    for c in range(n):
        W[L.x + c] = -0.5 * W[L.f + c] if c < n_v else 0.0
    return True


@njit(cache=True, inline="always")
def solve(
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    I: NDArray[np.int64],
    sense: NDArray[np.int32],
    n: int,
    m: int,
) -> tuple[bool, int, int, int]:
    """DAQP on the rows in W, then the row check: (usable, iterations, solve_ns, exit flag)."""
    base = W.ctypes.data
    I[0] = n | (m << 32)  # DAQPProblem: n, m; ms = 0; H, f, A, bupper, blower, sense
    I[1] = 0
    I[2], I[3], I[4] = base + 8 * L.H, base + 8 * L.f, base + 8 * L.G
    I[5], I[6], I[7] = base + 8 * L.h, base + 8 * L.lower, sense.ctypes.data
    I[8] = I[9] = 0  # break_points, nh, problem_type
    res = PROBLEM_WORDS  # DAQPResult: x, lam, then zeros
    I[res], I[res + 1] = base + 8 * L.x, base + 8 * L.lam
    for j in range(2, RESULT_WORDS):
        I[res + j] = 0
    call_void3(C.quadprog, I.ctypes.data + 8 * res, I.ctypes.data, C.settings)
    times = I[res:].view(np.float64)
    flags = I[res + RESULT_FLAGS]
    flag = flags & 0xFFFFFFFF
    if flag >= 0x80000000:
        flag -= 0x100000000
    iterations = (flags >> 32) & 0xFFFFFFFF
    solve_ns = int(1e9 * (times[RESULT_SETUP_TIME] + times[RESULT_SOLVE_TIME]))
    ok = flag > 0
    if ok:  # rows must hold to row_check_tol (``qp_rows.row_violation``; NaN fails)
        worst = 0.0
        for r in range(m):
            excess = -W[L.h + r]
            for c in range(n):
                excess += W[L.G + n * r + c] * W[L.x + c]
            if not excess <= worst:
                worst = excess if excess == excess else math.inf
        ok = worst <= C.row_check_tol
    return ok, iterations, solve_ns, flag


@njit(cache=True, inline="always")
def outcome(L: Layout, W: FloatArray, n: int, m: int, k: int, flag: int) -> tuple[int, int]:
    """(infeasible, infeasible_pair) of a first solve that gave no usable x
    (``cbf_base.outcome``): infeasible when DAQP certified it (exit flag -1) for a hard QP
    with a negative right-hand side, pair when one of the last k rows (the pairs) is."""
    if flag != DAQP_INFEASIBLE or n == 3:  # relaxed: feasible by construction
        return 0, 0
    negative = pair = False
    for r in range(m):
        if W[L.h + r] < 0.0:
            negative = True
            pair = pair or r >= m - k
    return (1, int(pair)) if negative else (0, 0)


@njit(cache=True, inline="always")
def robot(
    F: FloatArray,
    T: GeometryLayout,
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    I: NDArray[np.int64],
    sense: NDArray[np.int32],
    base: FloatArray,
    px: float,
    py: float,
    v_max: float,
    npos: FloatArray,
    k: int,
    stats: NDArray[np.int64],
) -> tuple[float, float, float]:
    """One robot's call: (v_x, v_y [m/s], max_slack); its figures into stats (``STATS``)."""
    t0 = monotonic_ns()
    fp = frame_one(F, T, px, py)
    t1 = monotonic_ns()
    n, m = build(C, L, W, base, C.relax, px, py, v_max, fp, npos, k)
    free = C.free_check != 0 and is_free(L, W, n, m, 2, C.free_tol)
    t2 = monotonic_ns()
    if free:  # x0 is the optimum (in W's x): no solve
        ok, iterations, solve_ns, flag, solves = True, 0, 0, 1, 0
    else:
        ok, iterations, solve_ns, flag = solve(C, L, W, I, sense, n, m)
        solves = 1
    infeasible, recoveries, brakes, build_ns = 0, 0, 0, t2 - t1
    failed = pair = 0
    if not ok:  # count it, re-solve with the l1 relaxation, else brake
        infeasible, pair = outcome(L, W, n, m, k, flag)
        failed = 1 - infeasible
        t3 = monotonic_ns()
        n, m = build(C, L, W, base, 2, px, py, v_max, fp, npos, k)
        build_ns += monotonic_ns() - t3
        ok, it2, ns2, _ = solve(C, L, W, I, sense, n, m)
        solves, iterations, solve_ns = 2, iterations + it2, solve_ns + ns2
        recoveries, brakes = (1, 0) if ok else (0, 1)
    vx = vy = slack = 0.0
    if ok:
        vx, vy = W[L.x], W[L.x + 1]
        if n == 3:
            slack = max(W[L.x + 2], 0.0)
        speed = math.hypot(vx, vy)
        if speed > v_max:  # solver tolerance only: see cbf_central.clip_speeds
            vx, vy = vx * v_max / speed, vy * v_max / speed
    stats[0], stats[1], stats[2], stats[3] = monotonic_ns() - t0, t1 - t0, build_ns, solve_ns
    stats[4], stats[5], stats[6], stats[7], stats[8] = (
        iterations, solves, infeasible, recoveries, brakes,
    )  # fmt: skip
    stats[9], stats[10], stats[11] = failed, pair, int(free)
    return vx, vy, slack


@njit(cache=True)
def velocities(
    F: FloatArray,
    T: GeometryLayout,
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    I: NDArray[np.int64],
    sense: NDArray[np.int32],
    base: FloatArray,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    out: FloatArray,
    stats: NDArray[np.int64],
    slack: FloatArray,
) -> None:
    """The calls of the first len(out) robots in turn, per-robot figures in stats (., STATS).

    A robot's neighbours' positions are gathered before its clock starts (its sensed
    input); its call is then timed inside compiled code. One robot's distributed call is
    this with its neighbours as the other rows.
    """
    width = 0
    for i in range(len(out)):
        width = max(width, indptr[i + 1] - indptr[i])
    npos = np.empty((width, 2))
    for i in range(len(out)):
        k = 0
        for c in range(indptr[i], indptr[i + 1]):
            j = indices[c]
            npos[k, 0], npos[k, 1] = positions[j, 0], positions[j, 1]
            k += 1
        px, py = positions[i, 0], positions[i, 1]
        out[i, 0], out[i, 1], slack[i] = robot(
            F, T, C, L, W, I, sense, base, px, py, v_max[i], npos, k, stats[i]
        )


class CompiledCBF:
    """The compiled calls of one ``CBFDistributed`` controller (tables, rows, DAQP workspace)."""

    def __init__(self, ctrl: Any) -> None:
        from controllers.base import ControllerError
        from controllers.compiled.geometry import tube_tables
        from controllers.qp_rows import speed_base

        o, rows = ctrl.options, ctrl.rows
        if not (o["solver"] == "daqp" and o["recovery_solver"] == "daqp"):
            raise ControllerError(
                f"{ctrl.name}: impl=compiled solves with DAQP; got solver={o['solver']!r}, "
                f"recovery_solver={o['recovery_solver']!r}"
            )
        self.F, self.T = tube_tables(ctrl.tube)
        self.daqp = DAQP.load(o["tol"])
        self.base = np.ascontiguousarray(speed_base(rows.speed_sides))
        self.C = CBFParams(
            r_s=rows.r_s,
            r_s_prime=rows.r_s_prime,
            r_a=rows.r_a,
            half_gamma_m=0.5 * rows.gamma_m,
            gamma_t=rows.gamma_t,
            sides=rows.speed_sides,
            bound_factor=math.cos(math.pi / rows.speed_sides),
            relax=("none", "quadratic", "l1").index(rows.relax),
            w=rows.w,
            w1=rows.w1,
            row_check_tol=float(o["row_check_tol"]),
            quadprog=self.daqp.quadprog,
            settings=int(self.daqp.settings.ctypes.data),
            free_check=int(ctrl.free_check),
            free_tol=float(FREE_TOL),
        )
        self.I = np.zeros(PROBLEM_WORDS + RESULT_WORDS, dtype=np.int64)
        self._grow(16)

    def _grow(self, neighbours: int) -> None:
        cap = self.C.sides + 2 + neighbours
        self.L = layout(cap)
        self.W = np.zeros(self.L.size)
        self.W[self.L.lower : self.L.lower + cap] = LOWER
        self.sense = np.zeros(cap, dtype=np.int32)

    def fit(self, neighbours: int) -> None:
        """Grow the workspace for robots of up to ``neighbours`` neighbours (results do not
        depend on its size)."""
        if self.C.sides + 2 + neighbours > self.L.cap:
            self._grow(2 * neighbours)

    def velocity_one(self, position: FloatArray, v_max: float, npos: FloatArray) -> Any:
        """One robot's call: (velocity (2,), stats (STATS,), max_slack)."""
        npos = np.asarray(npos, dtype=float).reshape(-1, 2)
        k = len(npos)
        self.fit(k)
        rows = np.vstack([np.asarray(position, dtype=float).reshape(1, 2), npos])
        out, stats, slack = np.empty((1, 2)), np.empty((1, STATS), dtype=np.int64), np.empty(1)
        args = (self.F, self.T, self.C, self.L, self.W, self.I, self.sense, self.base)
        indptr = np.array([0, k], dtype=np.intp)
        indices = np.arange(1, k + 1, dtype=np.intp)
        velocities(*args, rows, np.array([float(v_max)]), indptr, indices, out, stats, slack)
        return out[0], stats[0], float(slack[0])

    def velocities(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """Every robot's call: (velocities (M, 2), stats (M, STATS), max_slack (M,))."""
        m = len(positions)
        self.fit(int(np.diff(nb.indptr).max(initial=0)))
        out, stats, slack = np.empty((m, 2)), np.empty((m, STATS), dtype=np.int64), np.empty(m)
        args = (self.F, self.T, self.C, self.L, self.W, self.I, self.sense, self.base)
        velocities(*args, positions, v_max, nb.indptr, nb.indices, out, stats, slack)
        return out, stats, slack

    def timed_distributed(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """Every robot's distributed call at one state: (velocities, ``RobotTimes``)."""
        out, stats, _ = self.velocities(positions, v_max, nb)
        return out, RobotTimes(
            total_ns=stats[:, 0].copy(),
            geometry_ns=stats[:, 1].copy(),
            build_ns=stats[:, 2].copy(),
            solve_ns=stats[:, 3].copy(),
            iterations=stats[:, 4].copy(),
            infeasible=stats[:, 6].copy(),
            failed=stats[:, 9].copy(),
            setup=True,
            free=stats[:, 11].copy(),
        )
