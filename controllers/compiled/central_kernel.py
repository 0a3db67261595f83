"""Compiled ``cbf-central`` (METHODS.md 4.3, 4.6): the decomposed QP's rows, components and
dense solves in numba.

:func:`decomposed` is ``CBFCentral._solve_decomposed`` of the python path up to its sparse
part, written out on floats, in one compiled call per step:

1. the frames of every robot (``geometry.frames``: ``tube.project``'s, bit for bit);
2. the components of the pair-row graph by union-find over the pair rows (a larger root
   is linked under a smaller one, so a root is its component's smallest robot), numbered
   by their smallest robot (``decompose.components``' order);
3. each row's excess at x0 = (v_hat, 0) (``decompose.split``): a component with a row
   above ``FREE_TOL`` is busy; a free one takes v_hat;
4. each busy component of at most ``dense_max`` robots: its dense QP (``decompose.DenseBlock``:
   the full QP's rows of the component in their order, pair, tube, speed, slack, and
   its columns, velocities of its robots in increasing order, then their slacks), solved
   by DAQP's ``daqp_quadprog`` (``native.DAQP``) on exactly the arrays ``daqp.solve``
   receives on the python path, then the row check (max(G x - h) <= row_check_tol, NaN
   fails) and, for a solve that gave no usable x, its outcome (``cbf_base.outcome``:
   infeasible when DAQP certified it, exit flag -1, for a hard QP with a negative
   right-hand side, with ``infeasible_pair`` when a pair row's is; else failed).

What is left to Python (``controllers.compiled.central.CompiledCentral``): the
components above ``dense_max``
(the *rest*, one sparse QP with ``solver`` in its own workspace, as on the python path),
the l1 recovery of any part whose first solve gave no usable x and the clip of solver
tolerance beyond v_m. Both paths therefore run the same algorithm; the rows of a dense
block are the python path's, value for value, up to the round-off of the operations'
order.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.geometry import DT, GX, GY, TX, TY, GeometryLayout, frames
from controllers.compiled.native import (
    PROBLEM_WORDS,
    RESULT_FLAGS,
    RESULT_SETUP_TIME,
    RESULT_SOLVE_TIME,
    RESULT_WORDS,
    call_void3,
    monotonic_ns,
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


class CentralParams(NamedTuple):
    """The numbers of the rows (``qp_rows.RowParams``), the split and the guarded solve."""

    r_s: float
    r_s_prime: float
    r_a: float
    gamma_m: float
    gamma_t: float
    sides: int  # K
    bound_factor: float  # cos(pi / K)
    relax: int  # 0 none, 1 quadratic, 2 l1
    w: float
    w1: float
    row_check_tol: float
    free_tol: float  # decompose's FREE_TOL
    dense_max: int
    quadprog: int  # address of daqp_quadprog
    settings: int  # address of the DAQPSettings buffer


@njit(cache=True, inline="always")
def _find(parent: IntArray, a: int) -> int:
    """The root of a, with path halving."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def components(m: int, pairs: IntArray, labels: IntArray) -> int:
    """Components of the graph on m robots with edges ``pairs`` (P, 2): labels (M,) numbered
    by their smallest robot (``decompose.components``); returns their count."""
    parent = np.arange(m)
    for p in range(len(pairs)):
        a, b = _find(parent, pairs[p, 0]), _find(parent, pairs[p, 1])
        if a < b:
            parent[b] = a
        elif b < a:
            parent[a] = b
    count = 0
    for i in range(m):  # roots are smallest robots: a root's label comes before its members'
        r = _find(parent, i)
        if r == i:
            labels[i] = count
            count += 1
        else:
            labels[i] = labels[r]
    return count


@njit(cache=True, inline="always")
def _daqp(
    C: CentralParams,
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
def decomposed(
    F: FloatArray,
    T: GeometryLayout,
    C: CentralParams,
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
    recover: IntArray,
    stats: NDArray[np.int64],
) -> None:
    """One decomposed call (module docstring, steps 1-4) for M robots at ``positions``.

    Outputs: fr (M, 16) the frames; v (M, 2) the velocities of free and solved dense
    components (0 elsewhere); slack (M,) their slacks (0 when hard); labels (M,) the
    components; kind (M,) FREE, DENSE, REST or RECOVER; recover[:stats[S_RECOVER]] the
    components whose dense solve gave no usable x; stats (``STATS``).
    """
    m, n_pairs, k = len(positions), len(pairs), C.sides
    for s in range(STATS):
        stats[s] = 0
    t0 = monotonic_ns()
    frames(F, T, positions, fr)
    t1 = monotonic_ns()
    # -- components, numbered by their smallest robot
    n_comp = components(m, pairs, labels)
    sizes = np.zeros(n_comp, dtype=np.intp)
    for i in range(m):
        sizes[labels[i]] += 1
    # -- busy: a row above free_tol at x0 = (v_hat, 0) (decompose.split; G x - h, CSC order)
    busy = np.zeros(n_comp, dtype=np.bool_)
    four_rs2 = 4.0 * C.r_s * C.r_s
    for p in range(n_pairs):
        i, j = pairs[p, 0], pairs[p, 1]
        dx, dy = positions[i, 0] - positions[j, 0], positions[i, 1] - positions[j, 1]
        ax, ay = -2.0 * dx, -2.0 * dy
        b = C.gamma_m * ((dx * dx + dy * dy) - four_rs2)
        vi, vj = v_max[i], v_max[j]
        y = ax * (vi * fr[i, TX])
        y += ay * (vi * fr[i, TY])
        y += -ax * (vj * fr[j, TX])
        y += -ay * (vj * fr[j, TY])
        if y - b > C.free_tol:
            busy[labels[i]] = True
    n_tube = 0
    for i in range(m):
        tx, ty, vm = fr[i, TX], fr[i, TY], v_max[i]
        vx, vy = vm * tx, vm * ty
        if fr[i, DT] < C.r_a:
            n_tube += 1
            b = C.gamma_t * (fr[i, DT] - C.r_s_prime)
            if ((-fr[i, GX]) * vx + (-fr[i, GY]) * vy) - b > C.free_tol:
                busy[labels[i]] = True
        bound = vm * C.bound_factor
        for q in range(k):  # speed polygon: base @ [[tx, ty], [-ty, tx]]
            nx = base[q, 0] * tx + base[q, 1] * -ty
            ny = base[q, 0] * ty + base[q, 1] * tx
            if (nx * vx + ny * vy) - bound > C.free_tol:
                busy[labels[i]] = True
    # -- sort: free take v_hat; dense (size <= dense_max) solved below; the rest to Python
    largest = 0
    n_free = n_dense = n_rest = 0
    for c in range(n_comp):
        largest = max(largest, sizes[c])
        if not busy[c]:
            n_free += 1
        elif sizes[c] <= C.dense_max:
            n_dense += 1
    for i in range(m):
        c = labels[i]
        slack[i] = 0.0
        if not busy[c]:
            kind[i] = FREE
            v[i, 0], v[i, 1] = v_max[i] * fr[i, TX], v_max[i] * fr[i, TY]
        else:
            v[i, 0] = v[i, 1] = 0.0
            if sizes[c] <= C.dense_max:
                kind[i] = DENSE
            else:
                kind[i] = REST
                n_rest += 1
    stats[S_COMPONENTS], stats[S_FREE], stats[S_DENSE] = n_comp, n_free, n_dense
    stats[S_REST], stats[S_LARGEST], stats[S_TUBE] = n_rest, largest, n_tube
    if n_dense:
        _dense(C, base, I, positions, v_max, pairs, fr, v, slack, labels, kind, sizes,
               busy, n_comp, recover, stats)  # fmt: skip
    stats[S_GEOMETRY] = t1 - t0
    stats[S_BUILD] = monotonic_ns() - t1 - stats[S_SOLVE]


@njit(cache=True)
def _dense(
    C: CentralParams,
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
    """Every busy component of at most dense_max robots: its block, DAQP, the row check."""
    m, n_pairs, k = len(positions), len(pairs), C.sides
    relaxed = C.relax != 0
    per = 3 if relaxed else 2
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
        nv = 2 * s
        nc = per * s
        r0, r1 = start[c], start[c + 1]
        # rows: pair, tube, speed, slack (the full QP's order within the component)
        n_tube = 0
        for a in range(r0, r1):
            if fr[order[a], DT] < C.r_a:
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
            dx, dy = positions[i, 0] - positions[j, 0], positions[i, 1] - positions[j, 1]
            g = o_G + nc * r
            ci, cj = 2 * rank[i], 2 * rank[j]
            W[g + ci], W[g + ci + 1] = -2.0 * dx, -2.0 * dy
            W[g + cj], W[g + cj + 1] = -(-2.0 * dx), -(-2.0 * dy)
            if relaxed:
                W[g + nv + rank[i]] = -1.0
                W[g + nv + rank[j]] = -1.0
            b = C.gamma_m * ((dx * dx + dy * dy) - four_rs2)
            W[o_h + r] = b
            if b < 0.0:
                neg = pair_neg = True
            r += 1
        for a in range(r0, r1):
            i = order[a]
            if fr[i, DT] < C.r_a:
                g = o_G + nc * r
                W[g + 2 * rank[i]], W[g + 2 * rank[i] + 1] = -fr[i, GX], -fr[i, GY]
                if relaxed:
                    W[g + nv + rank[i]] = -1.0
                b = C.gamma_t * (fr[i, DT] - C.r_s_prime)
                W[o_h + r] = b
                neg = neg or b < 0.0
                r += 1
        for a in range(r0, r1):
            i = order[a]
            tx, ty = fr[i, TX], fr[i, TY]
            bound = v_max[i] * C.bound_factor
            for q in range(k):
                g = o_G + nc * r
                W[g + 2 * rank[i]] = base[q, 0] * tx + base[q, 1] * -ty
                W[g + 2 * rank[i] + 1] = base[q, 0] * ty + base[q, 1] * tx
                W[o_h + r] = bound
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
            W[o_f + 2 * rank[i]] = -2.0 * (v_max[i] * fr[i, TX])
            W[o_f + 2 * rank[i] + 1] = -2.0 * (v_max[i] * fr[i, TY])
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
                v[i, 0], v[i, 1] = W[o_x + 2 * rank[i]], W[o_x + 2 * rank[i] + 1]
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


@njit(cache=True)
def clip(v: FloatArray, v_max: FloatArray) -> int:
    """``cbf_central.clip_speeds``: v (M, 2) scaled to |v_i| <= v_m,i in place; how many."""
    count = 0
    for i in range(len(v)):
        speed = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
        if speed > v_max[i]:
            f = v_max[i] / speed
            v[i, 0] *= f
            v[i, 1] *= f
            count += 1
    return count
