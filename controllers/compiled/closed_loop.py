"""The compiled closed loop's buffers and kernels, driven from Python (METHODS.md 3.3).

:class:`LoopKernel` holds a run's state by robot id (``loop.State``: the caller's own
arrays, updated in place), one step's scratch, and the controller's compiled tables
(``CompiledAPF``, ``CompiledPanel`` or ``CompiledCBF``, on a 3-D tube ``CompiledAPF3D`` or
``CompiledCBF3D``: the same objects ``impl="compiled"`` calls). It runs
blocks of steps (:meth:`run`, which grows the neighbour list or the CBF workspace itself
when a step asks), and hands everything else back: ``loop.SETTLE``, ``loop.BAD_VELOCITY``
and the ends of a run. Nothing here knows the harness (``bench.sim.compiled_loop`` is
the runner's side).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.base import ControllerError
from controllers.compiled import blocks, blocks3d, loop
from controllers.compiled.apf3d_kernel import CompiledAPF3D
from controllers.compiled.apf_kernel import CompiledAPF
from controllers.compiled.cbf3d_kernel import CompiledCBF3D
from controllers.compiled.cbf_kernel import STATS, CompiledCBF
from controllers.compiled.cells import cell_capacity
from controllers.compiled.central import CompiledCentral
from controllers.compiled.geometry import tube_tables
from controllers.compiled.geometry3d import FIELDS as FIELDS_3D
from controllers.compiled.geometry3d import tube_tables3d
from controllers.compiled.panel_kernel import CompiledPanel
from controllers.compiled.walls import wall_tables

FloatArray = NDArray[np.float64]
NEIGHBOURS_PER_ROBOT = 16  # the neighbour list's first capacity (it grows when a step asks)
THREE_D = ("apf3d", "cbf3d")  # kinds on a 3-D tube only (``blocks3d``; and ``central``)
PER_ROBOT = ("cbf", "cbf3d")  # kinds with per-robot call figures


def kernel_kind(ctrl: Any) -> str | None:
    """``apf``, ``panel`` (``apf-panel``), ``cbf`` or ``central`` (``cbf-central``, whose
    kernel ``central_loop.CentralKernel`` runs), on a 3-D tube ``apf3d`` or ``cbf3d``
    (``blocks3d``), when ``ctrl`` runs a compiled kernel this loop can call, else None."""
    compiled = getattr(ctrl, "compiled", None)
    if isinstance(compiled, CompiledAPF3D):
        return "apf3d"
    if isinstance(compiled, CompiledCBF3D):
        return "cbf3d"
    if isinstance(compiled, CompiledCentral):
        return "central"
    if isinstance(compiled, CompiledAPF):
        return "apf"
    if isinstance(compiled, CompiledPanel):
        return "panel"
    if isinstance(compiled, CompiledCBF):
        return "cbf"
    return None


class LoopKernel:
    """A compiled run of ``ctrl``: its state (``loop.State``), scratch and kernels.

    state: the run's arrays by robot id (``loop.State`` fields), kept and updated in place;
    settings: ``loop.Settings``.
    """

    def __init__(self, ctrl: Any, settings: loop.Settings, state: loop.State) -> None:
        kind = kernel_kind(ctrl)
        if kind is None:
            raise ControllerError(
                f"{ctrl.name}: the compiled closed loop needs a compiled apf, apf-panel or "
                "cbf-distributed controller"
            )
        self.kind, self.ctrl, self.settings, self.state = kind, ctrl, settings, state
        m, dim = state.p.shape
        self.three_d = dim == 3  # blocks3d's measurement (a tube of constant radius)
        self.T: Any  # the tube's layout: geometry's or geometry3d's
        if self.three_d:
            self.F, self.T = tube_tables3d(ctrl.tube)
            fields = FIELDS_3D
        else:
            self.F, self.T = tube_tables(ctrl.tube)
            self.Ww, self.Cw = wall_tables(ctrl.tube)
            fields = 16
        i64 = np.int64
        self.scratch = loop.Scratch(
            pos=np.zeros((m, dim)),
            vm=np.zeros(m),
            v=np.zeros((m, dim)),
            frames=np.zeros((m, fields)),
            s=np.zeros(m),
            dist=np.zeros(m),
            ok=np.zeros(m, dtype=np.bool_),
            outside=np.zeros(m, dtype=np.bool_),
            vals=np.zeros(m),
            rows=np.zeros(m, dtype=i64),
            wall_low=np.full(m, -np.inf),
            start=np.zeros(cell_capacity(m) + 1, dtype=i64),
            order=np.zeros(m, dtype=i64),
            cell=np.zeros(m, dtype=i64),
            indptr=np.zeros(m + 1, dtype=i64),
            indices=np.zeros(NEIGHBOURS_PER_ROBOT * m + 64, dtype=i64),
            stats=np.zeros((m if kind in PER_ROBOT else 1, STATS), dtype=i64),
            slack=np.zeros(m if kind in PER_ROBOT else 1),
            pair_side=np.array([settings.radius]),
        )

    @property
    def active(self) -> int:
        """Robots in the tube."""
        return int(self.state.ints[loop.N_ACTIVE])

    @property
    def done(self) -> int:
        """Steps done."""
        return int(self.state.ints[loop.K_DONE])

    def block(self, steps: int, want: NDArray[np.bool_]) -> loop.Block:
        """Empty rows for the next ``steps`` steps; ``want``: which keep a trajectory row."""
        m = len(self.state.p)
        self.state.ints[loop.ROWS] = self.state.ints[loop.KEPT] = 0
        i64 = np.int64
        return loop.Block(
            time=np.zeros(steps),
            active=np.zeros(steps, dtype=i64),
            pair=np.zeros(steps),
            bound=np.zeros(steps),
            call_ns=np.zeros(steps, dtype=i64),
            sense_ns=np.zeros(steps, dtype=i64),
            stats=np.zeros((steps, STATS), dtype=i64),
            slack=np.zeros(steps),
            robot_ns=np.zeros((steps, m) if self.kind in PER_ROBOT else (1, 1), dtype=i64),
            want=np.ascontiguousarray(want, dtype=np.bool_),
            rows=np.empty((int(np.count_nonzero(want)), m, self.state.p.shape[1])),
        )

    def run(self, block: loop.Block, k_end: int) -> int:
        """Steps until step ``k_end``, or until Python must act; the status (``loop``)."""
        while True:
            status = self._call(block, k_end)
            if status != loop.SPACE:
                return status
            need = int(self.state.ints[loop.NEED])
            if need > 0:  # the neighbour list
                grown = np.zeros(2 * need, dtype=np.int64)
                self.scratch = self.scratch._replace(indices=grown)
            else:  # a robot with more neighbours than the CBF workspace has rows for
                self.ctrl.compiled.fit(-need)

    def finish(self, block: loop.Block) -> int:
        """Finish a step measured up to SETTLE (scratch ``dist`` and ``outside`` set)."""
        return int(loop.finish_step(self.settings, self.state, self.scratch, block))

    def _call(self, block: loop.Block, k_end: int) -> int:
        c = self.ctrl.compiled
        if self.kind in THREE_D:
            run = (self.settings, self.state, self.scratch, block, k_end)
            if self.kind == "apf3d":
                return int(blocks3d.block_apf3d(self.F, self.T, c.P, *run))
            tables = (c.C, c.L, c.W, c.I, c.sense, c.poly)
            return int(blocks3d.block_cbf3d(self.F, self.T, *tables, *run))
        args = (self.Ww, self.Cw, self.settings, self.state, self.scratch, block, k_end)
        if self.kind == "apf":
            return int(blocks.block_apf(self.F, self.T, c.P, *args))
        if self.kind == "panel":
            return int(blocks.block_panel(self.F, self.T, c.P, *args))
        return int(blocks.block_cbf(self.F, self.T, c.C, c.L, c.W, c.I, c.sense, c.base, *args))


def warm_up(ctrl: Any, positions: FloatArray, v_max: FloatArray, dt: float = 0.01) -> int:
    """Compile (or load from numba's cache) the loop kernel of ``ctrl`` by one step of the
    robots at ``positions`` (a fresh state of the runner's types); the status it ended on.
    ``controllers.compiled.warm_up`` calls it, so no run pays the compilation."""
    settings, state = fresh(ctrl, positions, v_max, dt)
    kern = LoopKernel(ctrl, settings, state)
    block = kern.block(1, np.ones(1, dtype=np.bool_))
    status = kern.run(block, 1)
    if status == loop.SETTLE:  # the Python-side entry of the step's end, compiled too
        status = kern.finish(block)
    return status


def fresh(
    ctrl: Any, positions: FloatArray, v_max: FloatArray, dt: float
) -> tuple[loop.Settings, loop.State]:
    """The settings and a fresh state of a run of ``ctrl`` from ``positions`` (the runner's
    types), for the warm-up calls."""
    m = len(positions)
    state = loop.State(
        p=np.array(positions, dtype=float),
        v_max=np.array(v_max, dtype=float),
        idx=np.arange(m, dtype=np.int64),
        arrival=np.full(m, np.nan),
        left=np.full(m, np.nan),
        path=np.zeros(m),
        prev=np.full(np.shape(positions), np.nan),
        s_last=np.full(m, np.nan),
        s_ref=np.zeros(m),
        sums=np.zeros(loop.SUMS),
        ints=np.array([m, 0, 0, 0, 0], dtype=np.int64),
        t_ref=np.zeros(1),
    )
    settings = loop.Settings(
        dt=float(dt),
        radius=float(ctrl.sense_radius),
        length=float(ctrl.tube.length),
        eps_0=0.0,
        speed_factor=1.0 + 1e-9,
        stall_limit=5.0,
        stall_progress=0.01,
    )
    return settings, state
