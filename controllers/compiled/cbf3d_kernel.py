"""Compiled ``cbf-distributed`` on a three-dimensional tube (METHODS.md 4.4, 4.7): one robot's
rows in R^3 and its DAQP solve in numba.

:func:`robot` is ``CBFDistributed._velocity_one_3d`` with ``qp_rows3d.OneBuilder3D``
written out on floats, x = [v_x, v_y, v_z (, delta)]: the F = K^2 / 2 faces of the speed
polytope (``controllers.speed_polytope``) turned onto the heading t_c by the frame (a,
t_c x a, t_c), a = ``normal_of(t_c)``, with bounds v_m c_f; the slack row -delta <= 0
when relaxed; the tube row -grad d_t^T v <= gamma_t (d_t - r_s') - ``qp_rows.hold_loss``
when d_t < r_a; a pair row -2 p_ij^T v <= (gamma_m / 2) h_ij per neighbour (each relaxed
by delta); P = diag(2, 2, 2, 2 w), q = (-2 v_m t_c, w1 for l1). Then DAQP's ``daqp_quadprog`` with
``cbf_kernel.solve`` (the row check included), the l1 re-solve of a failed QP, the brake
and the clip of solver tolerance beyond v_m, as in 2-D; with ``free_check``, ``cbf_kernel.is_free``
first (x0 = (v_m t_c, 0) where every row holds there: no solve).

The rows are the python path's but for the turned face normals: numpy's ``matmul``
(the python rows) goes through BLAS, whose kernels may fuse multiply-adds, while here
each entry is (n_0 a + n_1 b) + n_2 t_c, so the two differ in the last bit (1e-16) and
DAQP's answers agree to about 1e-15 m/s (tested to 1e-12) rather than bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import RobotTimes
from controllers.compiled.apf3d_kernel import normal_of
from controllers.compiled.cbf_kernel import (
    LOWER,
    STATS,
    CBFParams,
    Layout,
    hold_loss,
    is_free,
    solve,
)
from controllers.compiled.geometry3d import (
    DT,
    GX,
    GY,
    GZ,
    RT,
    TX,
    TY,
    TZ,
    Geometry3DLayout,
    frame_one,
)
from controllers.compiled.native import DAQP, PROBLEM_WORDS, RESULT_WORDS, monotonic_ns
from controllers.defaults import FREE_TOL
from controllers.solvers.daqp_direct import DAQP_INFEASIBLE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def layout3(cap: int) -> Layout:
    """The workspace layout for ``cap`` rows of up to 4 variables."""
    G, h = 0, 4 * cap
    lower, x = h + cap, h + 2 * cap
    lam = x + 4
    H = lam + cap
    f = H + 16
    return Layout(cap, G, h, lower, x, lam, H, f, f + 4)


@njit(cache=True, inline="always")
def build(
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    poly: FloatArray,
    relax: int,
    px: float,
    py: float,
    pz: float,
    v_max: float,
    fp: Any,
    npos: FloatArray,
    k: int,
) -> tuple[int, int]:
    """Rows of the robot's QP into W (``OneBuilder3D.build``); returns (n variables, m rows).
    poly (F, 4): the base polytope's unit normals and bounds c_f."""
    n = 4 if relax else 3
    tx, ty, tz = fp[TX], fp[TY], fp[TZ]
    ax, ay, az = normal_of(tx, ty, tz)
    bx, by, bz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax
    r = 0
    for j in range(len(poly)):  # speed polytope: base @ [a; b; t]
        g = L.G + n * r
        n0, n1, n2 = poly[j, 0], poly[j, 1], poly[j, 2]
        W[g] = n0 * ax + n1 * bx + n2 * tx
        W[g + 1] = n0 * ay + n1 * by + n2 * ty
        W[g + 2] = n0 * az + n1 * bz + n2 * tz
        if relax:
            W[g + 3] = 0.0
        W[L.h + r] = v_max * poly[j, 3]
        r += 1
    if relax:  # -delta <= 0
        g = L.G + n * r
        W[g], W[g + 1], W[g + 2], W[g + 3] = 0.0, 0.0, 0.0, -1.0
        W[L.h + r] = 0.0
        r += 1
    if fp[DT] < C.r_a:  # tube row
        g = L.G + n * r
        W[g], W[g + 1], W[g + 2] = -fp[GX], -fp[GY], -fp[GZ]
        if relax:
            W[g + 3] = -1.0
        b = C.gamma_t * (fp[DT] - C.r_s_prime)
        if C.hold_half:  # qp_rows.hold_loss, rho = r_t - d_t
            b -= hold_loss(C.hold_half, v_max, fp[RT] - fp[DT])
        W[L.h + r] = b
        r += 1
    for q in range(k):  # pair rows, half the gain
        dx, dy, dz = px - npos[q, 0], py - npos[q, 1], pz - npos[q, 2]
        g = L.G + n * r
        W[g], W[g + 1], W[g + 2] = -2.0 * dx, -2.0 * dy, -2.0 * dz
        if relax:
            W[g + 3] = -1.0
        W[L.h + r] = C.half_gamma_m * ((dx * dx + dy * dy + dz * dz) - 4.0 * C.r_s * C.r_s)
        r += 1
    for j in range(n * n):  # P = diag(2, 2, 2, 2 w)
        W[L.H + j] = 0.0
    W[L.H], W[L.H + n + 1], W[L.H + 2 * n + 2] = 2.0, 2.0, 2.0
    W[L.f] = -2.0 * v_max * tx
    W[L.f + 1] = -2.0 * v_max * ty
    W[L.f + 2] = -2.0 * v_max * tz
    if relax:
        W[L.H + 15] = 2.0 * C.w
        W[L.f + 3] = C.w1 if relax == 2 else 0.0
    return n, r


@njit(cache=True, inline="always")
def outcome(L: Layout, W: FloatArray, n: int, m: int, k: int, flag: int) -> tuple[int, int]:
    """(infeasible, infeasible_pair) of a first solve that gave no usable x, as
    ``cbf_kernel.outcome`` (a relaxed QP, n = 4, is feasible by construction)."""
    if flag != DAQP_INFEASIBLE or n == 4:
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
    T: Geometry3DLayout,
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    I: NDArray[np.int64],
    sense: NDArray[np.int32],
    poly: FloatArray,
    px: float,
    py: float,
    pz: float,
    v_max: float,
    npos: FloatArray,
    k: int,
    stats: NDArray[np.int64],
) -> tuple[float, float, float, float]:
    """One robot's call: (v_x, v_y, v_z [m/s], max_slack); its figures into stats."""
    t0 = monotonic_ns()
    fp = frame_one(F, T, px, py, pz)
    t1 = monotonic_ns()
    n, m = build(C, L, W, poly, C.relax, px, py, pz, v_max, fp, npos, k)
    free = C.free_check != 0 and is_free(L, W, n, m, 3, C.free_tol)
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
        n, m = build(C, L, W, poly, 2, px, py, pz, v_max, fp, npos, k)
        build_ns += monotonic_ns() - t3
        ok, it2, ns2, _ = solve(C, L, W, I, sense, n, m)
        solves, iterations, solve_ns = 2, iterations + it2, solve_ns + ns2
        recoveries, brakes = (1, 0) if ok else (0, 1)
    vx = vy = vz = slack = 0.0
    if ok:
        vx, vy, vz = W[L.x], W[L.x + 1], W[L.x + 2]
        if n == 4:
            slack = max(W[L.x + 3], 0.0)
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed > v_max:  # solver tolerance only: see cbf_central.clip_speeds
            vx, vy, vz = vx * v_max / speed, vy * v_max / speed, vz * v_max / speed
    stats[0], stats[1], stats[2], stats[3] = monotonic_ns() - t0, t1 - t0, build_ns, solve_ns
    stats[4], stats[5], stats[6], stats[7], stats[8] = (
        iterations, solves, infeasible, recoveries, brakes,
    )  # fmt: skip
    stats[9], stats[10], stats[11] = failed, pair, int(free)
    return vx, vy, vz, slack


@njit(cache=True)
def velocities(
    F: FloatArray,
    T: Geometry3DLayout,
    C: CBFParams,
    L: Layout,
    W: FloatArray,
    I: NDArray[np.int64],
    sense: NDArray[np.int32],
    poly: FloatArray,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    out: FloatArray,
    stats: NDArray[np.int64],
    slack: FloatArray,
) -> None:
    """The calls of the first len(out) robots in turn (``cbf_kernel.velocities`` in R^3):
    a robot's neighbours' positions gathered before its clock starts."""
    width = 0
    for i in range(len(out)):
        width = max(width, indptr[i + 1] - indptr[i])
    npos = np.empty((width, 3))
    for i in range(len(out)):
        k = 0
        for c in range(indptr[i], indptr[i + 1]):
            j = indices[c]
            npos[k, 0], npos[k, 1], npos[k, 2] = positions[j, 0], positions[j, 1], positions[j, 2]
            k += 1
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        out[i, 0], out[i, 1], out[i, 2], slack[i] = robot(
            F, T, C, L, W, I, sense, poly, px, py, pz, v_max[i], npos, k, stats[i]
        )


class CompiledCBF3D:
    """The compiled calls of one ``CBFDistributed`` controller on a three-dimensional tube."""

    def __init__(self, ctrl: Any) -> None:
        from controllers.base import ControllerError
        from controllers.compiled.geometry3d import tube_tables3d

        o, rows = ctrl.options, ctrl.rows
        if not (o["solver"] == "daqp" and o["recovery_solver"] == "daqp"):
            raise ControllerError(
                f"{ctrl.name}: impl=compiled solves with DAQP; got solver={o['solver']!r}, "
                f"recovery_solver={o['recovery_solver']!r}"
            )
        self.F, self.T = tube_tables3d(ctrl.tube)
        self.daqp = DAQP.load(o["tol"])
        base = ctrl.builder.poly  # qp_rows3d.OneBuilder3D's speed_polytope.Polytope
        self.poly = np.ascontiguousarray(np.column_stack([base.normals, base.bounds]))
        self.C = CBFParams(
            r_s=rows.r_s,
            r_s_prime=rows.r_s_prime,
            r_a=rows.r_a,
            half_gamma_m=0.5 * rows.gamma_m,
            gamma_t=rows.gamma_t,
            sides=len(self.poly),
            bound_factor=0.0,  # per face: poly[:, 3]
            relax=("none", "quadratic", "l1").index(rows.relax),
            w=rows.w,
            w1=rows.w1,
            row_check_tol=float(o["row_check_tol"]),
            quadprog=self.daqp.quadprog,
            settings=int(self.daqp.settings.ctypes.data),
            free_check=int(ctrl.free_check),
            free_tol=float(FREE_TOL),
            hold_half=0.5 * rows.hold_s,
        )
        self.I = np.zeros(PROBLEM_WORDS + RESULT_WORDS, dtype=np.int64)
        self._grow(16)

    def set_hold(self, hold_s: float) -> None:
        """The tube row's hold guard for ``hold_s`` [s] (``CBFBase.bind_hold``)."""
        self.C = self.C._replace(hold_half=0.5 * hold_s)

    def _grow(self, neighbours: int) -> None:
        cap = len(self.poly) + 2 + neighbours
        self.L = layout3(cap)
        self.W = np.zeros(self.L.size)
        self.W[self.L.lower : self.L.lower + cap] = LOWER
        self.sense = np.zeros(cap, dtype=np.int32)

    def fit(self, neighbours: int) -> None:
        """Grow the workspace for robots of up to ``neighbours`` neighbours."""
        if len(self.poly) + 2 + neighbours > self.L.cap:
            self._grow(2 * neighbours)

    def velocity_one(self, position: FloatArray, v_max: float, npos: FloatArray) -> Any:
        """One robot's call: (velocity (3,), stats (STATS,), max_slack)."""
        npos = np.asarray(npos, dtype=float).reshape(-1, 3)
        k = len(npos)
        self.fit(k)
        rows = np.vstack([np.asarray(position, dtype=float).reshape(1, 3), npos])
        out, stats, slack = np.empty((1, 3)), np.empty((1, STATS), dtype=np.int64), np.empty(1)
        indptr = np.array([0, k], dtype=np.intp)
        indices = np.arange(1, k + 1, dtype=np.intp)
        args = (self.F, self.T, self.C, self.L, self.W, self.I, self.sense, self.poly)
        velocities(*args, rows, np.array([float(v_max)]), indptr, indices, out, stats, slack)
        return out[0], stats[0], float(slack[0])

    def velocities(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """Every robot's call: (velocities (M, 3), stats (M, STATS), max_slack (M,))."""
        m = len(positions)
        self.fit(int(np.diff(nb.indptr).max(initial=0)))
        out, stats, slack = np.empty((m, 3)), np.empty((m, STATS), dtype=np.int64), np.empty(m)
        pos = np.ascontiguousarray(positions, dtype=float)
        vm = np.ascontiguousarray(v_max, dtype=float)
        args = (self.F, self.T, self.C, self.L, self.W, self.I, self.sense, self.poly)
        velocities(*args, pos, vm, nb.indptr, nb.indices, out, stats, slack)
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
