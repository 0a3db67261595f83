"""The disturbed compiled closed loop's buffers and kernels, driven from Python
(METHODS.md 3.1 and 3.3): :class:`DisturbedKernel`.

A ``closed_loop.LoopKernel`` whose steps run ``controllers.compiled.disturbed``'s block
kernels: its robots perceive the swarm through ``perception.perceive`` (latency ring,
noise, dropouts), hold their commands over the control period and follow them through
``actuation.lag_one``. The ring, the removal steps, the velocity state and the held
commands are the caller's own arrays (``runner._DisturbedLoop``'s), updated in place. The
random buffers are drawn here from the caller's generators, in order (``perception``), and
topped up when a call finds one too short (status ``perception.RANDOM``: the step starts
again with more values, none of the first ones lost).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.compiled import disturbed, loop
from controllers.compiled.closed_loop import LoopKernel
from controllers.compiled.perception import (
    CALLS,
    CURSORS,
    DROPS,
    DROPS_NEXT,
    NEED_DROPS,
    NEED_NOISE,
    NOISE,
    NOISE_NEXT,
    RANDOM,
    Model,
    Seen,
)

FloatArray = NDArray[np.float64]
FIRST_DRAWS = 1024  # the smallest top-up of a random buffer [values]


class DisturbedKernel(LoopKernel):
    """A compiled run of ``ctrl`` under a robot and sensing model (``perception.Model``).

    ring (m + 1, M, 2), removed (M,), vel and cmd (M, 2): the perception's ring and removal
    steps, the velocity state and the held commands, by robot id (updated in place);
    noise, drops: the generators of the noise and dropout streams.
    """

    def __init__(
        self,
        ctrl: Any,
        settings: loop.Settings,
        state: loop.State,
        model: Model,
        arrays: tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray],
        noise: np.random.Generator,
        drops: np.random.Generator,
    ) -> None:
        super().__init__(ctrl, settings, state)
        self.model, self.gens = model, (noise, drops)
        ring, removed, vel, cmd = arrays
        m, cap = len(state.p), len(self.scratch.indices)
        i64 = np.int64
        self.seen = Seen(
            ring=ring,
            removed=removed,
            vel=vel,
            cmd=cmd,
            noise=np.zeros(0),
            drops=np.zeros(0),
            cur=np.zeros(CURSORS, dtype=i64),
            ids=np.zeros(m, dtype=i64),
            own=np.zeros((m, 2)),
            true=np.zeros((m, 2)),
            vm=np.zeros(m),
            out=np.zeros((m, 2)),
            mine=np.zeros(m, dtype=i64),
            ptr=np.zeros(m + 1, dtype=i64),
            to=np.zeros(cap, dtype=i64),
            lpos=np.zeros((cap, 2)),
        )
        self.calls = disturbed.Calls(np.zeros(0, dtype=i64), np.zeros((0, m, 2)))

    @property
    def call_rows(self) -> int:
        """Controller calls of the current block."""
        return int(self.seen.cur[CALLS])

    def block(self, steps: int, want: NDArray[np.bool_]) -> loop.Block:
        """Empty rows for the next ``steps`` steps (and their calls); the noise buffer topped
        up with the normals of the block's calls (2 M a call under noise)."""
        out = super().block(steps, want)
        m, first = len(self.state.p), self.done + 1
        calls = sum(1 for k in range(first, first + steps) if (k - 1) % self.model.every == 0)
        rows = int(np.count_nonzero(want)) if self.model.has_velocity else 0
        self.calls = disturbed.Calls(np.full(steps, -1, dtype=np.int64), np.empty((rows, m, 2)))
        self.seen.cur[CALLS] = 0
        if self.model.sigma > 0:
            self._top_up(0, 2 * m * calls)
        return out

    def run(self, block: loop.Block, k_end: int) -> int:
        """Steps until step ``k_end``, or until Python must act; the status (``loop``)."""
        while True:
            status = self._call(block, k_end)
            if status == RANDOM:
                for which, slot in ((0, NEED_NOISE), (1, NEED_DROPS)):
                    if self.seen.cur[slot] > 0:
                        self._top_up(which, int(self.seen.cur[slot]), grow=True)
                        self.seen.cur[slot] = 0
                continue
            if status != loop.SPACE:
                return status
            need = int(self.state.ints[loop.NEED])
            if need > 0:  # the neighbour list, and the links beside it
                self.scratch = self.scratch._replace(indices=np.zeros(2 * need, dtype=np.int64))
                to, lpos = np.zeros(2 * need, dtype=np.int64), np.zeros((2 * need, 2))
                self.seen = self.seen._replace(to=to, lpos=lpos)
            else:  # a robot with more links than the CBF workspace has rows for
                self.ctrl.compiled.fit(-need)

    def _top_up(self, which: int, need: int, grow: bool = False) -> None:
        """At least ``need`` values left in buffer ``which`` (0 noise, 1 dropouts), the values
        not yet read kept first; ``grow``: at least double it (a call found it short)."""
        s = self.seen
        at, nxt = (NOISE, NOISE_NEXT) if which == 0 else (DROPS, DROPS_NEXT)
        buf = s.noise if which == 0 else s.drops
        cur = int(s.cur[at])
        left = len(buf) - cur
        if left >= need and not grow:
            return
        extra = max(need - left, FIRST_DRAWS, len(buf) if grow else 0)
        gen = self.gens[which]
        fresh = gen.standard_normal(extra) if which == 0 else gen.random(extra)
        new = np.concatenate([buf[cur:], fresh])
        s.cur[at] = s.cur[nxt] = 0
        self.seen = s._replace(noise=new) if which == 0 else s._replace(drops=new)

    def _call(self, block: loop.Block, k_end: int) -> int:
        args = (
            self.Ww, self.Cw, self.settings, self.model, self.state, self.scratch, self.seen,
            block, self.calls, k_end,
        )  # fmt: skip
        c = self.ctrl.compiled
        if self.kind == "apf":
            return int(disturbed.block_apf(self.F, self.T, c.P, *args))
        if self.kind == "panel":
            return int(disturbed.block_panel(self.F, self.T, c.P, *args))
        return int(disturbed.block_cbf(self.F, self.T, c.C, c.L, c.W, c.I, c.sense, c.base, *args))


def warm_up(ctrl: Any, positions: FloatArray, v_max: FloatArray, dt: float = 0.01) -> int:
    """Compile (or load from numba's cache) the disturbed loop kernel of ``ctrl`` by two steps
    of the robots at ``positions`` under a model that takes every path's types (latency,
    noise, dropouts, a lag; the types do not depend on the values); the status it ended on.
    ``controllers.compiled.warm_up`` calls it with the ideal loop's."""
    from controllers.compiled.closed_loop import fresh

    settings, state = fresh(ctrl, positions, v_max, dt)
    model, arrays, gens = warm_up_model(ctrl, state)
    kern = DisturbedKernel(ctrl, settings, state, model, arrays, *gens)
    block = kern.block(2, np.ones(2, dtype=np.bool_))
    status = kern.run(block, 2)
    while status == loop.SETTLE:  # the Python-side entry of the step's end, compiled too
        status = kern.finish(block)
        if status == loop.CONTINUE:
            status = kern.run(block, 2)
    return status


def warm_up_model(ctrl: Any, state: loop.State) -> tuple[Model, Any, list[np.random.Generator]]:
    """The warm-up's model (latency, noise, dropouts, a lag: every path's types), its
    arrays (ring, removal steps, velocity state, held commands) and generators, for the
    robots of ``state``."""
    m = len(state.p)
    model = Model(
        every=1,
        delay=1,
        sigma=0.01,
        observer_noise=False,
        dropout=0.1,
        directed=True,
        reach=float(ctrl.sense_radius),
        lag=True,
        has_velocity=True,
        tau=0.1,
        a_max=5.0,
    )
    ring = np.repeat(np.asarray(state.p, dtype=float)[None], 2, axis=0)
    arrays = (ring, np.full(m, -1, dtype=np.int64), np.zeros((m, 2)), np.zeros((m, 2)))
    gens = [np.random.default_rng(np.random.SeedSequence(0, spawn_key=(k,))) for k in (1, 2)]
    return model, arrays, gens
