"""Compiled ``cbf-central`` (METHODS.md 4.3, 4.6, 4.7): the decomposed QP's rows, components
and dense solves in numba, in the plane and in 3-D.

:func:`decomposed` (2-D) and :func:`decomposed3d` are ``CBFCentral._solve_decomposed`` of the
python path up to its sparse part, written out on floats, in one compiled call per step:

1. the frames of every robot (``geometry.frames``: ``tube.project``'s, bit for bit; in 3-D
   ``geometry3d.frames``);
2. the components of the pair-row graph by union-find over the pair rows (a larger root
   is linked under a smaller one, so a root is its component's smallest robot), numbered
   by their smallest robot (``decompose.components``' order);
3. each row's excess at x0 = (v_hat, 0) (``decompose.split``): a component with a row
   above ``FREE_TOL`` is busy; a free one takes v_hat;
4. each busy component of at most ``dense_max`` robots: its dense QP (``decompose.DenseBlock``),
   solved by DAQP's ``daqp_quadprog`` (``native.DAQP``) on exactly the arrays ``daqp.solve``
   receives on the python path, then the row check (max(G x - h) <= row_check_tol, NaN
   fails) and, for a solve that gave no usable x, its outcome (``cbf_base.outcome``:
   infeasible when DAQP certified it, exit flag -1, for a hard QP with a negative
   right-hand side, with ``infeasible_pair`` when a pair row's is; else failed)
   (``central_rows.solve_dense``, where the rows of either dimension are written).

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

from controllers.compiled import geometry3d
from controllers.compiled.central_rows import (  # noqa: F401 (re-exported: the kinds, stats)
    DENSE,
    FREE,
    LOWER,
    RECOVER,
    REST,
    S_BUILD,
    S_COMPONENTS,
    S_DENSE,
    S_FAILED,
    S_FREE,
    S_GEOMETRY,
    S_INFEASIBLE,
    S_ITER,
    S_LARGEST,
    S_PAIR,
    S_RECOVER,
    S_REST,
    S_SOLVE,
    S_SOLVES,
    S_TUBE,
    STATS,
    face,
    heading,
    offset,
    solve_dense,
    tube_bound,
)
from controllers.compiled.geometry import DT, GX, RT, TX, GeometryLayout, frames
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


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
    dim: int = 2  # velocity components per robot (3: a three-dimensional tube)
    t0: int = TX  # the frame's columns (``central_rows``): t_c, grad d_t, d_t, r_t
    g0: int = GX
    d0: int = DT
    rt: int = RT
    hold_half: float = 0.0  # 0.5 hold_s of ``qp_rows.hold_loss`` (3-D) [s]


def params_3d(C: CentralParams) -> CentralParams:
    """``C`` for a three-dimensional tube's frames (``geometry3d``'s columns)."""
    G = geometry3d
    return C._replace(dim=3, t0=G.TX, g0=G.GX, d0=G.DT, rt=G.RT)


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
    t0 = monotonic_ns()
    frames(F, T, positions, fr)
    _decide(C, base, I, positions, v_max, pairs, fr, v, slack, labels, kind, recover,
            stats, t0)  # fmt: skip


@njit(cache=True)
def decomposed3d(
    F: FloatArray,
    T: geometry3d.Geometry3DLayout,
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
    """:func:`decomposed` on a three-dimensional tube (C: :func:`params_3d`; base: the
    speed polytope's (F, 4) normals and c_f): fr (M, 28), v (M, 3)."""
    t0 = monotonic_ns()
    geometry3d.frames(F, T, positions, fr)
    _decide(C, base, I, positions, v_max, pairs, fr, v, slack, labels, kind, recover,
            stats, t0)  # fmt: skip


@njit(cache=True)
def _decide(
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
    t0: int,
) -> None:
    """Steps 2-4 after the frames (computed from t0 [ns] on)."""
    m, n_pairs, k, dim = len(positions), len(pairs), len(base), C.dim
    for s in range(STATS):
        stats[s] = 0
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
        dx, dy, dz, sq = offset(C, positions, i, j)
        ax, ay, az = -2.0 * dx, -2.0 * dy, -2.0 * dz
        b = C.gamma_m * (sq - four_rs2)
        vi, vj = v_max[i], v_max[j]
        y = ax * (vi * fr[i, C.t0])
        y += ay * (vi * fr[i, C.t0 + 1])
        if dim == 3:
            y += az * (vi * fr[i, C.t0 + 2])
        y += -ax * (vj * fr[j, C.t0])
        y += -ay * (vj * fr[j, C.t0 + 1])
        if dim == 3:
            y += -az * (vj * fr[j, C.t0 + 2])
        if y - b > C.free_tol:
            busy[labels[i]] = True
    n_tube = 0
    for i in range(m):
        vm = v_max[i]
        h = heading(C, fr, i)
        vx, vy, vz = vm * h[0], vm * h[1], vm * h[2]
        if fr[i, C.d0] < C.r_a:
            n_tube += 1
            b = tube_bound(C, fr, i, vm)
            y = (-fr[i, C.g0]) * vx + (-fr[i, C.g0 + 1]) * vy
            if dim == 3:
                y += (-fr[i, C.g0 + 2]) * vz
            if y - b > C.free_tol:
                busy[labels[i]] = True
        for q in range(k):  # the speed rows (``central_rows.face``)
            nx, ny, nz, factor = face(C, base, q, h)
            y = nx * vx + ny * vy
            if dim == 3:
                y += nz * vz
            if y - vm * factor > C.free_tol:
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
            for d in range(dim):
                v[i, d] = v_max[i] * fr[i, C.t0 + d]
        else:
            for d in range(dim):
                v[i, d] = 0.0
            if sizes[c] <= C.dense_max:
                kind[i] = DENSE
            else:
                kind[i] = REST
                n_rest += 1
    stats[S_COMPONENTS], stats[S_FREE], stats[S_DENSE] = n_comp, n_free, n_dense
    stats[S_REST], stats[S_LARGEST], stats[S_TUBE] = n_rest, largest, n_tube
    if n_dense:
        solve_dense(C, base, I, positions, v_max, pairs, fr, v, slack, labels, kind, sizes,
                    busy, n_comp, recover, stats)  # fmt: skip
    stats[S_GEOMETRY] = t1 - t0
    stats[S_BUILD] = monotonic_ns() - t1 - stats[S_SOLVE]


@njit(cache=True)
def clip(v: FloatArray, v_max: FloatArray) -> int:
    """``cbf_central.clip_speeds``: v (M, 2) or (M, 3) scaled to |v_i| <= v_m,i in place;
    how many."""
    count = 0
    for i in range(len(v)):
        sq = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        if v.shape[1] == 3:
            sq += v[i, 2] * v[i, 2]
        speed = math.sqrt(sq)
        if speed > v_max[i]:
            f = v_max[i] / speed
            for d in range(v.shape[1]):
                v[i, d] *= f
            count += 1
    return count
