"""The compiled closed loop of a compiled ``cbf-central`` (METHODS.md 3.3, 4.6):
:class:`CentralKernel` and its block kernels (on a 3-D tube of constant radius
:func:`block_central3d`: ``decomposed3d``, the step's rest ``blocks3d.rest3d``).

Each step k of :func:`block_central`: sense (``loop.sense_step``: the cell list's CSR
neighbours), the pairs that get a row (``pairs='neighbours'``: each CSR row's neighbours
j > i, which is ``Neighbours.pairs``, sorted (i, j), since the CSR rows are
``find_neighbours``' in increasing order; ``pairs='all'``: every i < j in
``pair_forms.all_pairs``' order), then ``central_kernel.decomposed`` as
``CompiledCentral.velocities`` calls it, the warm start's copy of the velocities, the clip
(``central_kernel.clip``) and the rest of the step (``loop.advance``, ``measure``,
``finish_step``). The pair rows come in the python call's order, so every dense block is
the python call's, value for value.

A step whose kernel leaves work to Python (a component above ``dense_max``: the sparse
*rest*; or a dense solve to recover) stops the block with status :data:`CALL` before its
clip: :class:`CentralKernel` finishes that call in Python with
``CompiledCentral.finish`` (the python loop's own code: ``_python_parts``, the warm start
``ctrl._last_v`` set from the last call's velocities first, the clip, the CallInfo), then
:func:`resume_central` runs the step's rest and the block goes on. Every CallInfo is
the python call's (:meth:`CentralKernel.info` builds a compiled step's from its row).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.base import CallInfo
from controllers.compiled import loop
from controllers.compiled.blocks import sense_timed
from controllers.compiled.blocks3d import rest3d
from controllers.compiled.central_kernel import (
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
    CentralParams,
    clip,
    decomposed,
    decomposed3d,
)
from controllers.compiled.closed_loop import LoopKernel
from controllers.compiled.loop import (
    BLOCK_END,
    CONTINUE,
    K_DONE,
    N_ACTIVE,
    NEED,
    ROWS,
    SPACE,
    Block,
    Scratch,
    Settings,
    State,
    advance,
    finish_step,
    measure,
)
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CALL = 7  # a status beside ``loop``'s (and ``perception.RANDOM``): Python finishes the call
# a block row's stats: the kernel's STATS, then the clipped robots, the pairs, pair_ns and
# the robots of the call
CLIPPED, N_PAIRS, PAIR_NS, N_ROBOTS = STATS, STATS + 1, STATS + 2, STATS + 3
ROW_STATS = STATS + 4
# Buffers.ints: pairs of the call, robots of the last call's velocities (-1: none yet), the
# stopped call's sense time [ns] and start (monotonic ns), its pair search [ns]
PAIRS, LAST_N, SENSE, START, PAIR_TIME = range(5)


class Buffers(NamedTuple):
    """The call's arrays: pairs (P, 2), slack (M,), labels (M,), kind (M,), recover (M,)
    and stats (``STATS``) (the last four ``CompiledCentral``'s own, which ``finish`` reads),
    last_v (M, 2): the last call's velocities before the clip (the warm start), ints."""

    pairs: IntArray
    slack: FloatArray
    labels: IntArray
    kind: NDArray[np.int8]
    recover: IntArray
    stats: IntArray
    last_v: FloatArray
    ints: IntArray


@njit(cache=True, inline="always")
def _pairs(X: Scratch, n: int, every: bool, K: Buffers) -> int:
    """The call's pairs into K.pairs (module docstring); their count, or -(count needed)."""
    count = 0
    if every:
        need = n * (n - 1) // 2
        if need > len(K.pairs):
            return -need
        for i in range(n):
            for j in range(i + 1, n):
                K.pairs[count, 0], K.pairs[count, 1] = i, j
                count += 1
        return count
    if X.indptr[n] // 2 > len(K.pairs):
        return -(X.indptr[n] // 2)
    for i in range(n):
        for c in range(X.indptr[i], X.indptr[i + 1]):
            j = X.indices[c]
            if j > i:
                K.pairs[count, 0], K.pairs[count, 1] = i, j
                count += 1
    return count


@njit(cache=True, inline="always")
def _rest(
    F: FloatArray, T: Any, Ww: FloatArray, Cw: Any, Q: Settings, St: State, X: Scratch, B: Block
) -> int:
    status = advance(Q, St, X)
    if status == CONTINUE:
        status = measure(F, T, Ww, Cw, St, X)
    if status == CONTINUE:
        status = finish_step(Q, St, X, B)
    return status


@njit(cache=True, inline="always")
def row_stats(
    B: Block, b: int, K: Buffers, n: int, clipped: int, n_pairs: int, pair_ns: int
) -> None:
    """Block row b's figures of a compiled call of n robots (``ROW_STATS``; the largest
    slack as ``slack.max(initial=0.0)``, NaN first)."""
    for c in range(STATS):
        B.stats[b, c] = K.stats[c]
    B.stats[b, CLIPPED], B.stats[b, N_PAIRS] = clipped, n_pairs
    B.stats[b, PAIR_NS], B.stats[b, N_ROBOTS] = pair_ns, n
    top = 0.0
    for i in range(n):
        x = K.slack[i]
        if x != x:
            top = x
            break
        top = max(top, x)
    B.slack[b] = top


@njit(cache=True, inline="always")
def _sense_pairs(Q: Settings, St: State, X: Scratch, every: bool, K: Buffers) -> Any:
    """A step's sensing and pairs: (t0, t1, t2, pairs, CONTINUE), or SPACE with ints[NEED]
    (positive: the neighbour list; negative: the pair list)."""
    n = St.ints[N_ACTIVE]
    t0, t1, status = sense_timed(Q, St, X)
    if status == SPACE:
        return t0, t1, t1, 0, SPACE
    n_pairs = _pairs(X, n, every, K)
    t2 = monotonic_ns()
    if n_pairs < 0:
        St.ints[NEED] = n_pairs
        return t0, t1, t2, n_pairs, SPACE
    K.ints[PAIRS] = n_pairs
    return t0, t1, t2, n_pairs, CONTINUE


@njit(cache=True, inline="always")
def _called(St: State, X: Scratch, B: Block, K: Buffers, times: Any, n_pairs: int) -> bool:
    """After the kernel's call: False (CALL) if it left a sparse rest or a recovery, else
    True after the warm start's velocities (before the clip), the clip and the block row."""
    t0, t1, t2 = times
    n = St.ints[N_ACTIVE]
    if K.stats[S_REST] > 0 or K.stats[S_RECOVER] > 0:
        K.ints[SENSE], K.ints[START], K.ints[PAIR_TIME] = t1 - t0, t1, t2 - t1
        return False
    for i in range(n):
        for c in range(X.v.shape[1]):
            K.last_v[i, c] = X.v[i, c]
    K.ints[LAST_N] = n
    clipped = clip(X.v[:n], X.vm[:n])
    b = St.ints[ROWS]
    B.sense_ns[b], B.call_ns[b] = t1 - t0, monotonic_ns() - t1
    row_stats(B, b, K, n, clipped, n_pairs, t2 - t1)
    return True


@njit(cache=True)
def block_central(
    F: FloatArray,
    T: Any,
    C: CentralParams,
    base: FloatArray,
    I: IntArray,
    every: bool,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    K: Buffers,
    k_end: int,
) -> int:
    """Steps of a compiled ``cbf-central`` run up to step k_end (module docstring); the
    status: CALL when a call needs Python (K.ints says how far it got)."""
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, t2, n_pairs, status = _sense_pairs(Q, St, X, every, K)
        if status == SPACE:
            return SPACE
        decomposed(F, T, C, base, I, X.pos[:n], X.vm[:n], K.pairs[:n_pairs], X.frames[:n],
                   X.v[:n], K.slack[:n], K.labels[:n], K.kind[:n], K.recover, K.stats)  # fmt: skip
        if not _called(St, X, B, K, (t0, t1, t2), n_pairs):
            return CALL
        status = _rest(F, T, Ww, Cw, Q, St, X, B)
        if status != CONTINUE:
            return status
    return BLOCK_END


@njit(cache=True)
def block_central3d(
    F: FloatArray,
    T: Any,
    C: CentralParams,
    base: FloatArray,
    I: IntArray,
    every: bool,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    K: Buffers,
    k_end: int,
) -> int:
    """:func:`block_central` on a three-dimensional tube of constant radius
    (``central_kernel.decomposed3d``; the step's rest ``blocks3d.rest3d``)."""
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, t2, n_pairs, status = _sense_pairs(Q, St, X, every, K)
        if status == SPACE:
            return SPACE
        decomposed3d(
            F, T, C, base, I, X.pos[:n], X.vm[:n], K.pairs[:n_pairs], X.frames[:n], X.v[:n],
            K.slack[:n], K.labels[:n], K.kind[:n], K.recover, K.stats,
        )  # fmt: skip
        if not _called(St, X, B, K, (t0, t1, t2), n_pairs):
            return CALL
        status = rest3d(F, T, Q, St, X, B)
        if status != CONTINUE:
            return status
    return BLOCK_END


@njit(cache=True)
def resume_central(
    F: FloatArray,
    T: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    K: Buffers,
) -> int:
    """The rest of a step stopped by CALL, its call finished by Python (X.v set)."""
    b = St.ints[ROWS]
    B.sense_ns[b], B.call_ns[b] = K.ints[SENSE], monotonic_ns() - K.ints[START]
    return _rest(F, T, Ww, Cw, Q, St, X, B)


@njit(cache=True)
def resume_central3d(
    F: FloatArray, T: Any, Q: Settings, St: State, X: Scratch, B: Block, K: Buffers
) -> int:
    """:func:`resume_central` on a three-dimensional tube."""
    b = St.ints[ROWS]
    B.sense_ns[b], B.call_ns[b] = K.ints[SENSE], monotonic_ns() - K.ints[START]
    return rest3d(F, T, Q, St, X, B)


class CentralCalls:
    """The Python side of a compiled cbf-central loop kernel (a mixin of ``LoopKernel`` and
    ``DisturbedKernel``): the call's buffers, the rows, the calls Python finishes."""

    ctrl: Any
    buf: Buffers

    def _central(self, ctrl: Any, m: int, cap: int) -> None:
        """The buffers of a run of M = m robots (pairs for a list of ``cap`` entries)."""
        if ctrl.pairs not in ("neighbours", "all"):
            raise ValueError(f"{ctrl.name}: the compiled loop runs pairs neighbours or all")
        c = ctrl.compiled
        if len(c.fr) < m:
            c._grow(m)
        self.every = ctrl.pairs == "all"
        size = m * (m - 1) // 2 if self.every else cap // 2 + 1
        last = np.zeros((m, self.state.p.shape[1]))  # type: ignore[attr-defined]
        ints = np.array([0, -1, 0, 0, 0], dtype=np.int64)
        if ctrl._last_v is not None and len(ctrl._last_v) <= m:  # a warm start held
            last[: len(ctrl._last_v)] = ctrl._last_v
            ints[LAST_N] = len(ctrl._last_v)
        self.buf = Buffers(
            pairs=np.zeros((max(size, 1), 2), dtype=np.int64),
            slack=np.zeros(m),
            labels=c.labels,
            kind=c.kind,
            recover=c.recover,
            stats=c.stats,
            last_v=last,
            ints=ints,
        )
        self.called: dict[int, CallInfo] = {}  # rows of the calls Python finished

    def block(self, steps: int, want: NDArray[np.bool_]) -> loop.Block:
        """Empty rows for the next ``steps`` steps (``ROW_STATS`` figures a row)."""
        self.called = {}
        out: loop.Block = super().block(steps, want)  # type: ignore[misc]
        return out._replace(stats=np.zeros((steps, ROW_STATS), dtype=np.int64))

    def _grow_pairs(self, size: int) -> None:
        if size > len(self.buf.pairs):
            self.buf = self.buf._replace(pairs=np.zeros((size, 2), dtype=np.int64))

    def _python_call(self, pos: FloatArray, vm: FloatArray, v: FloatArray, row: int) -> None:
        """The stopped call's Python part: ``CompiledCentral.finish`` on its arrays (the n
        robots at ``pos``; it clips ``v`` in place: then the call's velocities), the warm
        start kept, its CallInfo that of ``row``."""
        ctrl, k, n = self.ctrl, self.buf, len(pos)
        self._sync()
        pairs = k.pairs[: int(k.ints[PAIRS])].astype(np.intp)
        fr = self.scratch.frames[:n].copy()  # type: ignore[attr-defined]
        call = (pos.copy(), vm.copy(), pairs, fr)
        ctrl.compiled.finish(ctrl, call, v, k.slack[:n], int(k.ints[PAIR_TIME]))
        if ctrl.warm:
            k.last_v[:n] = ctrl._last_v
            k.ints[LAST_N] = n
        self.called[row] = ctrl.last

    def _sync(self) -> None:
        """``ctrl._last_v``: the last call's velocities (as the python loop leaves it)."""
        n = int(self.buf.ints[LAST_N])
        if self.ctrl.warm and n >= 0:
            self.ctrl._last_v = self.buf.last_v[:n].copy()

    def info(self, block: loop.Block, b: int) -> CallInfo:
        """Row b's CallInfo, as ``CompiledCentral.velocities`` sets ``ctrl.last``."""
        if b in self.called:
            return self.called[b]
        s = block.stats[b].tolist()
        info = CallInfo(
            geometry_ns=s[PAIR_NS] + s[S_GEOMETRY],
            build_ns=s[S_BUILD],
            solve_ns=s[S_SOLVE],
            iterations=s[S_ITER],
            solves=s[S_SOLVES],
            infeasible=s[S_INFEASIBLE],
            infeasible_pair=s[S_PAIR],
            failed=s[S_FAILED],
        )
        relax, m = self.ctrl.rows.relax, s[N_ROBOTS]
        extra = info.extra
        extra["components"], extra["free"], extra["dense"] = s[S_COMPONENTS], s[S_FREE], s[S_DENSE]
        extra["rest"], extra["largest"] = s[S_REST], s[S_LARGEST]
        if relax != "none":
            info.max_slack = max(float(block.slack[b]), 0.0)
        extra["clipped"] = s[CLIPPED]
        sides = self.ctrl.compiled.C.sides
        extra["rows"] = s[N_PAIRS] + s[S_TUBE] + sides * m + (m if relax != "none" else 0)
        return info


class CentralKernel(CentralCalls, LoopKernel):
    """A compiled closed-loop run of a compiled ``cbf-central``, the ideal robot
    (``LoopKernel``'s state and scratch; module docstring)."""

    def __init__(self, ctrl: Any, settings: loop.Settings, state: loop.State) -> None:
        super().__init__(ctrl, settings, state)
        self._central(ctrl, len(state.p), len(self.scratch.indices))

    def run(self, block: loop.Block, k_end: int) -> int:
        """Steps until step ``k_end``, or until Python must act; the status (``loop``). A CALL
        is finished here (:meth:`_python_call`, then :func:`resume_central`)."""
        while True:
            status = self._call(block, k_end)
            if status == CALL:
                x, n = self.scratch, self.active
                self._python_call(x.pos[:n], x.vm[:n], x.v[:n], int(self.state.ints[ROWS]))
                status = self._resume(block)
                if status == loop.CONTINUE:
                    continue
            if status != loop.SPACE:
                self._sync()
                return status
            need = int(self.state.ints[loop.NEED])
            if need > 0:  # the neighbour list, and the pairs it can hold
                self.scratch = self.scratch._replace(indices=np.zeros(2 * need, dtype=np.int64))
                self._grow_pairs(need + 1)
            else:  # the pairs
                self._grow_pairs(max(-need, 2 * len(self.buf.pairs)))

    def finish(self, block: loop.Block) -> int:
        status = super().finish(block)
        self._sync()
        return status

    def _call(self, block: loop.Block, k_end: int) -> int:
        c = self.ctrl.compiled
        run = (self.settings, self.state, self.scratch, block, self.buf, k_end)
        if self.three_d:
            return int(block_central3d(self.F, self.T, c.C, c.base, c.I, self.every, *run))
        return int(block_central(self.F, self.T, c.C, c.base, c.I, self.every, self.Ww,
                                 self.Cw, *run))  # fmt: skip

    def _resume(self, block: loop.Block) -> int:
        """The rest of a step whose call Python finished (:func:`resume_central`)."""
        rest = (self.settings, self.state, self.scratch, block, self.buf)
        if self.three_d:
            return int(resume_central3d(self.F, self.T, *rest))
        return int(resume_central(self.F, self.T, self.Ww, self.Cw, *rest))


def warm_up(ctrl: Any, positions: FloatArray, v_max: FloatArray, dt: float = 0.01) -> int:
    """Compile (or load from numba's cache) the loop kernels of the compiled cbf-central
    ``ctrl`` by a step of the robots at ``positions``, then :func:`resume_central` by
    another (a throwaway state's); the status it ended on. ``controllers.compiled.warm_up``
    calls it."""
    from controllers.compiled.closed_loop import fresh

    settings, state = fresh(ctrl, positions, v_max, dt)
    kern = CentralKernel(ctrl, settings, state)
    block = kern.block(2, np.ones(2, dtype=np.bool_))
    status = kern.run(block, 1)
    if status == loop.SETTLE:  # the Python-side entry of the step's end, compiled too
        status = kern.finish(block)
    if status == loop.CONTINUE or status == BLOCK_END:  # step 2 by the resume kernel
        status = kern._resume(block)
    return status
