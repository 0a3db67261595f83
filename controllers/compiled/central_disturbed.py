"""The disturbed compiled closed loop of a compiled ``cbf-central`` (METHODS.md 3.1, 3.3):
:class:`DisturbedCentralKernel` and its block kernel.

The steps of ``controllers.compiled.disturbed`` (the ring, the view and its links by
``perception.perceive``, held commands, actuation, measurement), with the python loop's
centralized call at a control step: ``central_kernel.decomposed`` on every robot in view
(perceived own positions, view rows in id order), its pairs those of ``runner._DisturbedLoop``:
a shared view's neighbour pairs (each link row's j > i: ``find_neighbours`` of the view),
a directed view's mutual pairs (``View.mutual_pairs``: both links kept, in link order), or
every pair (``pairs='all'``); then the warm start's copy, the clip, and the commands of the
active robots held (``disturbed._commit``). A call that leaves work to Python stops the
block with ``central_loop.CALL`` and is finished as in the ideal loop
(``central_loop.CentralCalls``), then :func:`resume_disturbed` commits it and runs the step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import loop
from controllers.compiled.central_kernel import S_RECOVER, S_REST, CentralParams, clip, decomposed
from controllers.compiled.central_loop import (
    CALL,
    LAST_N,
    PAIR_TIME,
    PAIRS,
    SENSE,
    START,
    Buffers,
    CentralCalls,
    row_stats,
)
from controllers.compiled.disturbed import Calls, _commit, _rest
from controllers.compiled.disturbed_loop import DisturbedKernel
from controllers.compiled.loop import (
    BLOCK_END,
    CONTINUE,
    K_DONE,
    NEED,
    SPACE,
    Block,
    Scratch,
    Settings,
    State,
)
from controllers.compiled.native import monotonic_ns
from controllers.compiled.perception import (
    CALLS,
    N_VIEW,
    NEED_DROPS,
    NEED_NOISE,
    RANDOM,
    Model,
    Seen,
    perceive,
    record,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True, inline="always")
def _view_pairs(S: Seen, nv: int, directed: bool, every: bool, K: Buffers) -> int:
    """The call's pairs into K.pairs (module docstring); their count, or -(count needed)."""
    count = 0
    if every:
        need = nv * (nv - 1) // 2
        if need > len(K.pairs):
            return -need
        for i in range(nv):
            for j in range(i + 1, nv):
                K.pairs[count, 0], K.pairs[count, 1] = i, j
                count += 1
        return count
    if S.ptr[nv] // 2 + 1 > len(K.pairs):  # a mutual pair takes two links
        return -(S.ptr[nv] // 2 + 1)
    for a in range(nv):
        for c in range(S.ptr[a], S.ptr[a + 1]):
            b = S.to[c]
            if b <= a:
                continue
            if directed:  # the link back b -> a kept too
                back = False
                for e in range(S.ptr[b], S.ptr[b + 1]):
                    if S.to[e] == a:
                        back = True
                        break
                if not back:
                    continue
            K.pairs[count, 0], K.pairs[count, 1] = a, b
            count += 1
    return count


@njit(cache=True)
def block_disturbed(
    F: FloatArray,
    T: Any,
    C: CentralParams,
    base: FloatArray,
    I: IntArray,
    every: bool,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    K: Buffers,
    k_end: int,
) -> int:
    """Steps of a disturbed compiled ``cbf-central`` run up to step k_end; the status (CALL:
    Python finishes the call)."""
    while St.ints[K_DONE] < k_end:
        record(M, St, S)
        k = St.ints[K_DONE] + 1
        if (k - 1) % M.every == 0:
            t0 = monotonic_ns()
            status = perceive(Q, M, St, X, S, k)
            if status != CONTINUE:
                return status
            nv = S.cur[N_VIEW]
            n_pairs = _view_pairs(S, nv, M.directed, every, K)
            if n_pairs < 0:
                St.ints[NEED] = n_pairs
                return SPACE
            t1 = monotonic_ns()
            K.ints[PAIRS] = n_pairs
            decomposed(F, T, C, base, I, S.own[:nv], S.vm[:nv], K.pairs[:n_pairs],
                       X.frames[:nv], S.out[:nv], K.slack[:nv], K.labels[:nv], K.kind[:nv],
                       K.recover, K.stats)  # fmt: skip
            if K.stats[S_REST] > 0 or K.stats[S_RECOVER] > 0:
                K.ints[SENSE], K.ints[START], K.ints[PAIR_TIME] = t1 - t0, t1, 0
                return CALL
            for i in range(nv):  # the warm start's velocities (before the clip)
                K.last_v[i, 0], K.last_v[i, 1] = S.out[i, 0], S.out[i, 1]
            K.ints[LAST_N] = nv
            clipped = clip(S.out[:nv], S.vm[:nv])
            row_stats(B, S.cur[CALLS], K, nv, clipped, n_pairs, 0)
            status = _commit(Q, St, X, S, B, D, t0, t1, monotonic_ns(), -1)
            if status != CONTINUE:
                return status
        status = _rest(F, T, Ww, Cw, Q, M, St, X, S, B, D)
        if status != CONTINUE:
            return status
    return BLOCK_END


@njit(cache=True)
def resume_disturbed(
    F: FloatArray,
    T: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    K: Buffers,
) -> int:
    """The rest of a step stopped by CALL, its call finished by Python (S.out set): the
    commands committed, then the step."""
    t1 = K.ints[START]
    status = _commit(Q, St, X, S, B, D, t1 - K.ints[SENSE], t1, monotonic_ns(), -1)
    if status == CONTINUE:
        status = _rest(F, T, Ww, Cw, Q, M, St, X, S, B, D)
    return status


class DisturbedCentralKernel(CentralCalls, DisturbedKernel):
    """A compiled run of a compiled ``cbf-central`` under a robot and sensing model
    (``DisturbedKernel``'s state; module docstring)."""

    def __init__(self, ctrl: Any, *args: Any) -> None:
        super().__init__(ctrl, *args)
        self._central(ctrl, len(self.state.p), len(self.scratch.indices))

    def run(self, block: loop.Block, k_end: int) -> int:
        """Steps until step ``k_end``, or until Python must act; the status (``loop``)."""
        while True:
            status = self._call(block, k_end)
            if status == CALL:
                s, nv = self.seen, int(self.seen.cur[N_VIEW])
                self._python_call(s.own[:nv], s.vm[:nv], s.out[:nv], int(s.cur[CALLS]))
                status = int(resume_disturbed(self.F, self.T, self.Ww, self.Cw, self.settings,
                                              self.model, self.state, self.scratch, self.seen,
                                              block, self.calls, self.buf))  # fmt: skip
                if status == loop.CONTINUE:
                    continue
            if status == RANDOM:
                for which, slot in ((0, NEED_NOISE), (1, NEED_DROPS)):
                    if self.seen.cur[slot] > 0:
                        self._top_up(which, int(self.seen.cur[slot]), grow=True)
                        self.seen.cur[slot] = 0
                continue
            if status != loop.SPACE:
                self._sync()
                return status
            need = int(self.state.ints[loop.NEED])
            if need > 0:  # the neighbour list, the links beside it, the pairs they hold
                self.scratch = self.scratch._replace(indices=np.zeros(2 * need, dtype=np.int64))
                to, lpos = np.zeros(2 * need, dtype=np.int64), np.zeros((2 * need, 2))
                self.seen = self.seen._replace(to=to, lpos=lpos)
                self._grow_pairs(need + 1)
            else:
                self._grow_pairs(max(-need, 2 * len(self.buf.pairs)))

    def finish(self, block: loop.Block) -> int:
        status = super().finish(block)
        self._sync()
        return status

    def _call(self, block: loop.Block, k_end: int) -> int:
        c = self.ctrl.compiled
        return int(block_disturbed(self.F, self.T, c.C, c.base, c.I, self.every, self.Ww,
                                   self.Cw, self.settings, self.model, self.state,
                                   self.scratch, self.seen, block, self.calls, self.buf,
                                   k_end))  # fmt: skip


def warm_up(ctrl: Any, positions: FloatArray, v_max: FloatArray, dt: float = 0.01) -> int:
    """Compile (or load from numba's cache) the disturbed loop kernels of the compiled
    cbf-central ``ctrl`` by two steps under a model that takes every path's types
    (``disturbed_loop.warm_up``'s), then :func:`resume_disturbed` by a third (a throwaway
    state's); the status it ended on. ``controllers.compiled.warm_up`` calls it."""
    from controllers.compiled.closed_loop import fresh
    from controllers.compiled.disturbed_loop import warm_up_model

    settings, state = fresh(ctrl, positions, v_max, dt)
    model, arrays, gens = warm_up_model(ctrl, state)
    kern = DisturbedCentralKernel(ctrl, settings, state, model, arrays, *gens)
    block = kern.block(3, np.ones(3, dtype=np.bool_))
    status = kern.run(block, 2)
    while status == loop.SETTLE:  # the Python-side entry of the step's end, compiled too
        status = kern.finish(block)
        if status == loop.CONTINUE:
            status = kern.run(block, 2)
    if status == BLOCK_END:  # step 3 by the resume kernel (a call of a throwaway view)
        record(model, state, kern.seen)
        status = perceive(settings, model, state, kern.scratch, kern.seen, 3)
        if status == CONTINUE:
            status = int(resume_disturbed(kern.F, kern.T, kern.Ww, kern.Cw, settings, model,
                                          state, kern.scratch, kern.seen, block, kern.calls,
                                          kern.buf))  # fmt: skip
    return status
