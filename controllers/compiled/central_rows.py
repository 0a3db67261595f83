"""The rows of the compiled ``cbf-central``'s QP on floats, in the plane and in 3-D
(METHODS.md 4.3, 4.7): the heading's speed rows, the tube row's bound, and every busy
dense component's block and DAQP solve (:func:`solve_dense`).

A robot's rows are ``qp_rows.CentralBuilder``'s (2-D) or ``qp_rows3d.CentralBuilder3D``'s
(3-D): pair rows -2 p_ij^T (v_i - v_j) <= gamma_m h_ij, the tube row -grad d_t^T v_i <=
gamma_t (d_t - r_s') - ``qp_rows.hold_loss`` where d_t < r_a (the guard is 0 in the
plane), the speed rows (the K-gon turned onto t_c; in 3-D the polytope's F faces turned
by the frame (a, t_c x a, t_c), a = ``apf3d_kernel.normal_of(t_c)``), each relaxed rows'
slack. Its frame's columns are the params' ``t0`` (t_c, ``dim`` of them), ``g0`` (grad
d_t), ``d0`` (d_t) and ``rt`` (r_t). In the plane every value is the python path's, bit
for bit; in 3-D the turned normals differ in the last bit (``cbf3d_kernel``'s note).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.apf3d_kernel import normal_of
from controllers.compiled.cbf_kernel import hold_loss
from controllers.compiled.native import (
    PROBLEM_WORDS,
    RESULT_FLAGS,
    RESULT_SETUP_TIME,
    RESULT_SOLVE_TIME,
    RESULT_WORDS,
    call_void3,
)
from controllers.solvers.daqp_direct import DAQP_INFEASIBLE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
LOWER = -1e30  # the lower bounds the python path gives daqp.solve (controllers.solvers)

# robot kinds (``kind`` output): free, solved dense, in the rest, dense and to recover
FREE, DENSE, REST, RECOVER = 0, 1, 2, 3
# stats: geometry, build, solve [ns], iterations, solves, infeasible, infeasible_pair,
# failed, components, free, dense, rest robots, largest, tube rows, components to recover
(
    S_GEOMETRY, S_BUILD, S_SOLVE, S_ITER, S_SOLVES, S_INFEASIBLE, S_PAIR, S_FAILED,
    S_COMPONENTS, S_FREE, S_DENSE, S_REST, S_LARGEST, S_TUBE, S_RECOVER,
) = range(15)  # fmt: skip
STATS = 15


@njit(cache=True, inline="always")
def heading(C: Any, fr: FloatArray, i: int) -> tuple[float, ...]:
    """Robot i's t_c and, in 3-D, the axes a, b = t_c x a that turn the speed polytope
    onto it: (tx, ty, tz, ax, ay, az, bx, by, bz), zeros where unused."""
    tx, ty = fr[i, C.t0], fr[i, C.t0 + 1]
    if C.dim == 2:
        return tx, ty, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    tz = fr[i, C.t0 + 2]
    ax, ay, az = normal_of(tx, ty, tz)
    bx, by, bz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax
    return tx, ty, tz, ax, ay, az, bx, by, bz


@njit(cache=True, inline="always")
def face(C: Any, base: FloatArray, q: int, h: tuple[float, ...]) -> tuple[float, ...]:
    """The q-th speed row of a robot with ``heading`` h: its normal (nx, ny, nz) and the
    factor of v_m in its bound: base @ [[tx, ty], [-ty, tx]] and cos(pi / K) in the plane;
    the face (n0 a + n1 b) + n2 t_c and its c_f (base: the polytope's (F, 4)) in 3-D."""
    tx, ty, tz, ax, ay, az, bx, by, bz = h
    if C.dim == 2:
        nx = base[q, 0] * tx + base[q, 1] * -ty
        ny = base[q, 0] * ty + base[q, 1] * tx
        return nx, ny, 0.0, C.bound_factor
    n0, n1, n2 = base[q, 0], base[q, 1], base[q, 2]
    nx = n0 * ax + n1 * bx + n2 * tx
    ny = n0 * ay + n1 * by + n2 * ty
    return nx, ny, n0 * az + n1 * bz + n2 * tz, base[q, 3]


@njit(cache=True, inline="always")
def tube_bound(C: Any, fr: FloatArray, i: int, vm: float) -> float:
    """The tube row's right-hand side gamma_t (d_t - r_s') - ``qp_rows.hold_loss``."""
    b = C.gamma_t * (fr[i, C.d0] - C.r_s_prime)
    if C.hold_half:
        b -= hold_loss(C.hold_half, vm, fr[i, C.rt] - fr[i, C.d0])
    return b


@njit(cache=True, inline="always")
def offset(C: Any, positions: FloatArray, i: int, j: int) -> tuple[float, float, float, float]:
    """p_ij = p_i - p_j (dz = 0 in the plane) and |p_ij|^2 (``qp_rows.pair_rows``' sum)."""
    dx, dy = positions[i, 0] - positions[j, 0], positions[i, 1] - positions[j, 1]
    sq = dx * dx + dy * dy
    dz = 0.0
    if C.dim == 3:
        dz = positions[i, 2] - positions[j, 2]
        sq += dz * dz
    return dx, dy, dz, sq


@njit(cache=True, inline="always")
def _daqp(
    C: Any,
    I: NDArray[np.int64],
    W: FloatArray,
    sense: NDArray[np.int32],
    lower: FloatArray,
    o_H: int,
    o_f: int,
    o_G: int,
    o_h: int,
    o_x: int,
    o_lam: int,
    n: int,
    m: int,
) -> tuple[int, int, int]:
    """``daqp_quadprog`` on the QP in W at the offsets: (exit flag, iterations, solve_ns)."""
    base = W.ctypes.data
    I[0] = n | (m << 32)  # DAQPProblem: n, m; ms = 0; H, f, A, bupper, blower, sense
    I[1] = 0
    I[2], I[3], I[4] = base + 8 * o_H, base + 8 * o_f, base + 8 * o_G
    I[5], I[6], I[7] = base + 8 * o_h, lower.ctypes.data, sense.ctypes.data
    I[8] = I[9] = 0  # break_points, nh, problem_type
    res = PROBLEM_WORDS  # DAQPResult: x, lam, then zeros
    I[res], I[res + 1] = base + 8 * o_x, base + 8 * o_lam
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
    return flag, iterations, solve_ns


@njit(cache=True)
def solve_dense(
    C: Any,
    base: FloatArray,
    I: NDArray[np.int64],
    positions: FloatArray,
    v_max: FloatArray,
    pairs: IntArray,
    fr: FloatArray,
    v: FloatArray,
    slack: FloatArray,
    labels: IntArray,
    kind: NDArray[np.int8],
    sizes: IntArray,
    busy: NDArray[np.bool_],
    n_comp: int,
    recover: IntArray,
    stats: NDArray[np.int64],
) -> None:
    """Every busy component of at most dense_max robots: its block (the full QP's rows of
    the component in their order, pair, tube, speed, slack; its columns, the velocities of
    its robots in increasing order, then their slacks), DAQP, the row check."""
    m, n_pairs, k, dim = len(positions), len(pairs), len(base), C.dim
    relaxed = C.relax != 0
    per = dim + 1 if relaxed else dim
    # robots by component (increasing within one), pairs by component (in their order)
    start = np.zeros(n_comp + 1, dtype=np.intp)
    for i in range(m):
        start[labels[i] + 1] += 1
    for c in range(n_comp):
        start[c + 1] += start[c]
    order = np.empty(m, dtype=np.intp)
    rank = np.empty(m, dtype=np.intp)
    fill = start[:-1].copy()
    for i in range(m):
        c = labels[i]
        rank[i] = fill[c] - start[c]
        order[fill[c]] = i
        fill[c] += 1
    pstart = np.zeros(n_comp + 1, dtype=np.intp)
    for p in range(n_pairs):
        pstart[labels[pairs[p, 0]] + 1] += 1
    for c in range(n_comp):
        pstart[c + 1] += pstart[c]
    porder = np.empty(n_pairs, dtype=np.intp)
    fill = pstart[:-1].copy()
    for p in range(n_pairs):
        c = labels[pairs[p, 0]]
        porder[fill[c]] = p
        fill[c] += 1
    # the largest block: workspace G (rows x cols), h, H, f, x, lam
    cap_r = cap_c = 0
    for c in range(n_comp):
        if busy[c] and sizes[c] <= C.dense_max:
            s = sizes[c]
            rows = (pstart[c + 1] - pstart[c]) + s + k * s + (s if relaxed else 0)
            cap_r = max(cap_r, rows)
            cap_c = max(cap_c, per * s)
    o_G = 0
    o_h = o_G + cap_r * cap_c
    o_H = o_h + cap_r
    o_f = o_H + cap_c * cap_c
    o_x = o_f + cap_c
    o_lam = o_x + cap_c
    W = np.empty(o_lam + cap_r + cap_c)
    sense = np.zeros(cap_r, dtype=np.int32)
    lower = np.full(cap_r, LOWER)
    four_rs2 = 4.0 * C.r_s * C.r_s
    n_recover = 0
    for c in range(n_comp):
        if not (busy[c] and sizes[c] <= C.dense_max):
            continue
        s = sizes[c]
        nv = dim * s
        nc = per * s
        r0, r1 = start[c], start[c + 1]
        # rows: pair, tube, speed, slack (the full QP's order within the component)
        n_tube = 0
        for a in range(r0, r1):
            if fr[order[a], C.d0] < C.r_a:
                n_tube += 1
        n_p = pstart[c + 1] - pstart[c]
        nr = n_p + n_tube + k * s + (s if relaxed else 0)
        for e in range(nr * nc):
            W[o_G + e] = 0.0
        r = 0
        neg = pair_neg = False
        for e in range(pstart[c], pstart[c + 1]):
            p = porder[e]
            i, j = pairs[p, 0], pairs[p, 1]
            dx, dy, dz, sq = offset(C, positions, i, j)
            g = o_G + nc * r
            ci, cj = dim * rank[i], dim * rank[j]
            W[g + ci], W[g + ci + 1] = -2.0 * dx, -2.0 * dy
            W[g + cj], W[g + cj + 1] = -(-2.0 * dx), -(-2.0 * dy)
            if dim == 3:
                W[g + ci + 2], W[g + cj + 2] = -2.0 * dz, -(-2.0 * dz)
            if relaxed:
                W[g + nv + rank[i]] = -1.0
                W[g + nv + rank[j]] = -1.0
            b = C.gamma_m * (sq - four_rs2)
            W[o_h + r] = b
            if b < 0.0:
                neg = pair_neg = True
            r += 1
        for a in range(r0, r1):
            i = order[a]
            if fr[i, C.d0] < C.r_a:
                g = o_G + nc * r + dim * rank[i]
                for d in range(dim):
                    W[g + d] = -fr[i, C.g0 + d]
                if relaxed:
                    W[o_G + nc * r + nv + rank[i]] = -1.0
                b = tube_bound(C, fr, i, v_max[i])
                W[o_h + r] = b
                neg = neg or b < 0.0
                r += 1
        for a in range(r0, r1):
            i = order[a]
            h = heading(C, fr, i)
            for q in range(k):
                g = o_G + nc * r + dim * rank[i]
                nx, ny, nz, factor = face(C, base, q, h)
                W[g], W[g + 1] = nx, ny
                if dim == 3:
                    W[g + 2] = nz
                W[o_h + r] = v_max[i] * factor
                r += 1
        if relaxed:
            for a in range(s):
                W[o_G + nc * r + nv + a] = -1.0
                W[o_h + r] = 0.0
                r += 1
        # cost: P = diag(2 .. 2, 2 w ..), q = (-2 v_hat, w1 for l1)
        for e in range(nc * nc):
            W[o_H + e] = 0.0
        for a in range(nc):
            W[o_H + a * nc + a] = 2.0 if a < nv else 2.0 * C.w
        for a in range(r0, r1):
            i = order[a]
            for d in range(dim):
                W[o_f + dim * rank[i] + d] = -2.0 * (v_max[i] * fr[i, C.t0 + d])
        for a in range(nv, nc):
            W[o_f + a] = C.w1 if C.relax == 2 else 0.0
        flag, iterations, solve_ns = _daqp(C, I, W, sense, lower, o_H, o_f, o_G, o_h, o_x,
                                           o_lam, nc, nr)  # fmt: skip
        stats[S_SOLVES] += 1
        stats[S_ITER] += iterations
        stats[S_SOLVE] += solve_ns
        ok = flag > 0
        if ok:  # rows must hold to row_check_tol (``qp_rows.row_violation``; NaN fails)
            worst = 0.0
            for rr in range(nr):
                excess = -W[o_h + rr]
                g = o_G + nc * rr
                for cc in range(nc):
                    excess += W[g + cc] * W[o_x + cc]
                if not excess <= worst:
                    worst = excess if excess == excess else math.inf
            ok = worst <= C.row_check_tol
        if ok:
            for a in range(r0, r1):
                i = order[a]
                for d in range(dim):
                    v[i, d] = W[o_x + dim * rank[i] + d]
                if relaxed:
                    slack[i] = W[o_x + nv + rank[i]]
            continue
        # no usable x: count it (cbf_base.outcome), Python recovers it
        if flag == DAQP_INFEASIBLE and not relaxed and neg:
            stats[S_INFEASIBLE] += 1
            stats[S_PAIR] += 1 if pair_neg else 0
        else:
            stats[S_FAILED] += 1
        for a in range(r0, r1):
            kind[order[a]] = RECOVER
        recover[n_recover] = c
        n_recover += 1
    stats[S_RECOVER] = n_recover
