"""The Python side of the compiled ``cbf-central`` (METHODS.md 4.3, 4.6): :class:`CompiledCentral`.

One compiled call per step (``central_kernel.decomposed``: frames, components, the free
check and the dense components' DAQP solves), then in Python only what the python path
does there too: the components above ``dense_max`` (the *rest*, one sparse QP with
``solver`` in its own workspace), the l1 recovery of any part whose first solve gave no
usable x and the clip of solver tolerance beyond v_m.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers import decompose
from controllers.base import CallInfo
from controllers.compiled.central_kernel import (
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
    CentralParams,
    clip,
    decomposed,
    decomposed3d,
    params_3d,
)
from controllers.compiled.native import DAQP, PROBLEM_WORDS, RESULT_WORDS
from controllers.defaults import FREE_TOL

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class CompiledCentral:
    """The compiled calls of one ``CBFCentral`` controller (tables, DAQP, buffers) and the
    Python part of a call: the rest and the recoveries (module docstring).

    The full QP is not built (that is the python path's cost): after a call ``ctrl.qp``
    is None and ``ctrl.x`` the full QP's x (velocities, then every robot's slack when the
    rows are relaxed or a recovery ran); :meth:`full_qp` builds that QP on demand.
    """

    def __init__(self, ctrl: Any) -> None:
        from controllers.compiled import geometry, geometry3d
        from controllers.qp_rows import speed_base

        o, rows = ctrl.options, ctrl.rows
        self.dim = ctrl.dim
        self.daqp = DAQP.load(o["tol"])
        C = CentralParams(
            r_s=rows.r_s,
            r_s_prime=rows.r_s_prime,
            r_a=rows.r_a,
            gamma_m=rows.gamma_m,
            gamma_t=rows.gamma_t,
            sides=rows.speed_sides,
            bound_factor=math.cos(math.pi / rows.speed_sides),
            relax=("none", "quadratic", "l1").index(rows.relax),
            w=rows.w,
            w1=rows.w1,
            row_check_tol=float(o["row_check_tol"]),
            free_tol=float(FREE_TOL),
            dense_max=int(ctrl.dense_max),
            quadprog=self.daqp.quadprog,
            settings=int(self.daqp.settings.ctypes.data),
        )
        self.T: Any
        if self.dim == 2:
            self.F, self.T = geometry.tube_tables(ctrl.tube)
            self.base = np.ascontiguousarray(speed_base(rows.speed_sides))
            self.C, self.fields = C, 16
            self.kernel: Any = decomposed
        else:  # the polytope's normals and c_f (qp_rows3d.CentralBuilder3D's)
            self.F, self.T = geometry3d.tube_tables3d(ctrl.tube)
            poly = ctrl.builder.poly
            self.base = np.ascontiguousarray(np.column_stack([poly.normals, poly.bounds]))
            self.C = params_3d(C)._replace(hold_half=0.5 * rows.hold_s)
            self.kernel, self.fields = decomposed3d, geometry3d.FIELDS
        self.I = np.zeros(PROBLEM_WORDS + RESULT_WORDS, dtype=np.int64)
        self.stats = np.zeros(STATS, dtype=np.int64)
        self._grow(0)
        self.last_rows: tuple[Any, ...] | None = None  # the last call's builder inputs
        self.last_relax = rows.relax  # the last call's full QP's relax (l1 after a recovery)

    @property
    def hold_s(self) -> float:
        """The command hold [s] the tube rows guard (``C.hold_half`` x 2: exact)."""
        return 2.0 * self.C.hold_half

    def set_hold(self, hold_s: float) -> None:
        """The tube rows' hold guard for ``hold_s`` [s] (``CBFBase.bind_hold``)."""
        self.C = self.C._replace(hold_half=0.5 * hold_s)

    def _grow(self, m: int) -> None:
        self.fr = np.empty((m, self.fields))
        self.labels = np.empty(m, dtype=np.intp)
        self.kind = np.empty(m, dtype=np.int8)
        self.recover = np.empty(m, dtype=np.intp)

    def velocities(self, ctrl: Any, positions: FloatArray, v_max: FloatArray, sensed: Any) -> Any:
        """``CBFCentral._velocities`` decomposed (module docstring): velocities (M, dim);
        fills ``ctrl.last`` and ``ctrl.x``."""
        clock = time.perf_counter_ns
        t0 = clock()
        pairs = np.ascontiguousarray(ctrl._pairs(positions, v_max, sensed), dtype=np.intp)
        pair_ns = clock() - t0
        m = len(positions)
        if len(self.fr) < m:
            self._grow(m)
        p = np.ascontiguousarray(positions, dtype=np.float64)
        vm = np.ascontiguousarray(v_max, dtype=np.float64)
        fr, labels, kind = self.fr[:m], self.labels[:m], self.kind[:m]
        v, slack, st = np.empty((m, self.dim)), np.empty(m), self.stats
        self.kernel(self.F, self.T, self.C, self.base, self.I, p, vm, pairs.reshape(-1, 2), fr,
                    v, slack, labels, kind, self.recover, st)  # fmt: skip
        return self.finish(ctrl, (p, vm, pairs, fr), v, slack, pair_ns)

    def finish(
        self,
        ctrl: Any,
        call: tuple[FloatArray, FloatArray, IntArray, FloatArray],
        v: FloatArray,
        slack: FloatArray,
        pair_ns: int,
    ) -> FloatArray:
        """A call after its kernel (``decomposed`` on ``call``: positions, v_m, pairs, the
        frames; its outputs in v, slack and this object's buffers and ``stats``): the python
        parts, the warm start, the clip (v in place), ``ctrl.last`` and ``ctrl.x``; v.
        The compiled closed loop (``central_loop``) calls it for a step that needs Python."""
        p, vm, pairs, fr = call
        m = len(p)
        labels, kind = self.labels[:m], self.kind[:m]
        s = self.stats.tolist()
        info = CallInfo(
            geometry_ns=pair_ns + s[S_GEOMETRY],
            build_ns=s[S_BUILD],
            solve_ns=s[S_SOLVE],
            iterations=s[S_ITER],
            solves=s[S_SOLVES],
            infeasible=s[S_INFEASIBLE],
            infeasible_pair=s[S_PAIR],
            failed=s[S_FAILED],
        )
        rows = self.builder_inputs(p, vm, pairs, fr)
        recovered = False
        if s[S_REST] or s[S_RECOVER]:
            recovered = self._python_parts(ctrl, rows, v, slack, kind, labels, info)
        if ctrl.warm:
            ctrl._last_v = v.copy()
        relax = "l1" if recovered else ctrl.rows.relax
        extra = info.extra
        extra["components"], extra["free"], extra["dense"] = s[S_COMPONENTS], s[S_FREE], s[S_DENSE]
        extra["rest"], extra["largest"] = s[S_REST], s[S_LARGEST]
        if relax != "none":
            info.max_slack = max(float(slack.max(initial=0.0)), 0.0)
            ctrl.x = np.concatenate([v.ravel(), slack])
        else:
            ctrl.x = v.ravel().copy()
        extra["clipped"] = clip(v, vm)
        extra["rows"] = len(pairs) + s[S_TUBE] + len(self.base) * m + (m if relax != "none" else 0)
        self.last_rows, self.last_relax = rows, relax
        ctrl.qp, ctrl.last = None, info
        return v

    def builder_inputs(
        self, p: FloatArray, vm: FloatArray, pairs: IntArray, fr: FloatArray
    ) -> tuple[Any, ...]:
        """The python builders' inputs (positions, v_max, t, d_t, grad_d_t, pairs (, rho))
        from the kernel's frames (rho = r_t - d_t where the tube rows guard a hold)."""
        c, d = self.C, self.dim
        t, grad = fr[:, c.t0 : c.t0 + d], fr[:, c.g0 : c.g0 + d]
        rows: tuple[Any, ...] = (p, vm, t, fr[:, c.d0], grad, pairs)
        if c.hold_half:
            rows += (fr[:, c.rt] - fr[:, c.d0],)
        return rows

    def _python_parts(
        self,
        ctrl: Any,
        rows: tuple[Any, ...],
        v: FloatArray,
        slack: FloatArray,
        kind: NDArray[np.int8],
        labels: IntArray,
        info: Any,
    ) -> bool:
        """The recoveries of the dense components whose solve gave no usable x (counted by
        the kernel), then the rest: ``CBFCentral._solve_decomposed``'s steps. Returns whether
        a recovery ran."""
        clock = time.perf_counter_ns
        recovered = False
        for c in self.recover[: int(self.stats[S_RECOVER])].tolist():
            member = labels == c
            robots = np.flatnonzero(member)
            sub = decompose.restrict(rows, member)
            rqp, xb = _relaxed(ctrl, sub, info, len(robots))
            recovered = True
            _place(v, slack, robots, rqp, xb)
        info.setup = False  # DAQP keeps no workspace; setup speaks of the sparse one only
        n_rest = int(self.stats[S_REST])
        if n_rest:
            member = kind == REST
            rest = np.flatnonzero(member)
            sub = decompose.restrict(rows, member)
            t0 = clock()
            rqp = ctrl.rest_builder.build(*sub)
            info.build_ns += clock() - t0
            warm_x = None
            if ctrl.warm and ctrl._last_v is not None and len(ctrl._last_v) == len(v):
                warm_x = np.zeros(len(rqp.q))
                warm_x[: self.dim * n_rest] = ctrl._last_v[rest].ravel()
            xr = ctrl._first(rqp, info, warm_x)
            if xr is None:
                rqp, xr = ctrl._recover(sub, info, n_rest, rqp)
                recovered = True
            _place(v, slack, rest, rqp, xr)
        return recovered

    def full_qp(self) -> Any:
        """The last call's full QP (``qp_rows.CentralQP``, relax=l1 after a recovery), built
        on demand by a builder of its own; None before the first call."""
        from controllers.qp_rows import CentralBuilder, RowParams
        from controllers.qp_rows3d import CentralBuilder3D

        if self.last_rows is None:
            return None
        c = self.C
        params = RowParams(
            r_s=c.r_s,
            r_s_prime=c.r_s_prime,
            r_a=c.r_a,
            gamma_m=c.gamma_m,
            gamma_t=c.gamma_t,
            speed_sides=c.sides,
            relax=self.last_relax,
            w=c.w,
            w1=c.w1,
            hold_s=self.hold_s,
        )
        builder = CentralBuilder if self.dim == 2 else CentralBuilder3D
        return builder(params).build(*self.last_rows)


def _relaxed(ctrl: Any, rows: tuple[Any, ...], info: Any, robots: int) -> tuple[Any, Any]:
    """``CBFBase._recover`` after the count (the kernel counted the first solve): the rows
    re-solved with relax=l1 by the recovery solver; the l1 QP and its x (None: braked)."""
    t0 = time.perf_counter_ns()
    qp = ctrl.recovery_builder.build(*rows)
    info.build_ns += time.perf_counter_ns() - t0
    x = ctrl._attempt(ctrl.recovery_backend, qp, info)
    ctrl.recovery_backend.reset()
    if x is None:
        info.brakes += robots
    else:
        info.recoveries += 1
    return qp, x


def _place(v: FloatArray, slack: FloatArray, robots: IntArray, qp: Any, x: Any) -> None:
    """A part's solution into v (M, dim) and slack (M,) (``cbf_central._place``)."""
    if x is None:
        v[robots] = 0.0
        slack[robots] = 0.0
        return
    v[robots] = qp.velocities(x)
    slack[robots] = qp.slack(x) if qp.relax != "none" else 0.0
