"""``cbf-central``: one CBF-QP over all robots (METHODS.md 4.3; Wang, Ames, Egerstedt 2017).

    minimize  sum_i |v_i - v_hat_i|^2,   v_hat_i = v_m,i t_c(p_i)
    s.t.      -2 p_ij^T (v_i - v_j) <= gamma_m h_ij      each pair i < j in N
              -grad d_t(p_i)^T v_i  <= gamma_t h_t,i     robots with d_t,i < r_a
              n_k^T v_i <= v_m,i cos(pi/K)               the rotated speed polygon

(rows in ``controllers.qp_rows``). ``pairs`` chooses which pairs get a row
(``controllers.pair_forms``): ``neighbours`` (the sensed pairs, the default), ``all``
(every pair: Wang, Ames and Egerstedt's centralized certificate, the paper's CBF) or
``certified`` (every pair within R* of the other, the only rows of ``all`` that can
bind: the same optimum with O(M) rows). With every h >= 0 the hard QP is feasible
(v = 0 satisfies every row), so infeasibility only follows a violation already
present (Euler error, a relaxed step). A failed solve is counted, re-solved with
the l1 exact-penalty relaxation, and only if that fails too do all robots brake
(v = 0): ``controllers.cbf_base``.

``impl="compiled"`` runs the decomposed call (``decompose``, which it implies) with its
rows, components and dense solves in numba (``controllers.compiled.central_kernel``, on
2-D and 3-D tubes; METHODS.md 4.6, 4.7); ``decompose=false`` with it is an error.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from controllers import cbf_order2, decompose, defaults, solvers
from controllers.base import CENTRALIZED, CallInfo, ControllerError, strict_bool
from controllers.cbf_base import CBFBase
from controllers.compiled import IMPLS, check_impl
from controllers.defaults import IMPL as DEFAULT_IMPL
from controllers.neighbours import Neighbours
from controllers.pair_forms import all_pairs, certified_pairs
from controllers.qp_rows import CentralBuilder, CentralQP
from controllers.qp_rows3d import CentralBuilder3D

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike

FloatArray = NDArray[np.float64]


def clip_speeds(v: FloatArray, v_max: FloatArray) -> int:
    """Scale rows of v (M, 2) or (M, 3) [m/s] down to |v_i| <= v_m,i in place; returns how
    many.

    The speed polygon is inscribed in the disc, so an accepted solution (rows hold to
    row_check_tol) exceeds v_m by at most row_check_tol / cos(pi/K): solver tolerance (in
    3-D: the polytope in the ball, row_check_tol / its inscribed ratio, METHODS.md 4.7).
    """
    speed = np.sqrt((v * v).sum(axis=1))
    over = speed > v_max
    if over.any():
        v[over] *= (v_max[over] / speed[over])[:, None]
    return int(over.sum())


class CBFCentral(CBFBase):
    """``cbf-central``: one sparse QP per step (OSQP with a reused workspace by default).

    pairs (``controllers.defaults.PAIR_FORMS``): which pairs get a row (module
    docstring). With ``all`` and ``certified`` the neighbours passed in are not used:
    the call finds its own pairs, and that search counts in its geometry time.
    """

    name = "cbf-central"
    modes = (CENTRALIZED,)
    defaults = defaults.CBF_CENTRAL
    builder_class = CentralBuilder
    builder_class_3d = CentralBuilder3D
    impls = IMPLS
    compiled_dims = None  # the decomposed call runs in 2-D and 3-D (METHODS.md 4.6, 4.7)

    def __init__(
        self, tube: TubeLike, r_s: float, r_a: float, impl: str = DEFAULT_IMPL, **params: Any
    ) -> None:
        if impl == "compiled" and params.get("order", 1) == 2:
            raise ControllerError(f"{self.name}: order=2 runs impl=python only")
        if impl == "compiled":  # implies the decomposition; refuses it off
            if not strict_bool(self.name, "decompose", params.get("decompose", True)):
                raise ControllerError(
                    f"{self.name}: impl=compiled solves the decomposed QP; decompose=false "
                    "needs impl=python"
                )
            params = {**params, "decompose": True}
        super().__init__(tube, r_s, r_a, **params)
        self.impl = check_impl(self.name, impl, self.impls)
        pairs = self.options["pairs"]
        if pairs not in defaults.PAIR_FORMS:
            raise ControllerError(
                f"{self.name}: pairs must be one of {', '.join(defaults.PAIR_FORMS)}, got {pairs!r}"
            )
        if pairs != "neighbours" and self.options["cbf_sense"] is not None:
            raise ControllerError(
                f"{self.name}: cbf_sense sets the neighbour radius of pairs='neighbours'; "
                f"pairs={pairs!r} chooses its own pairs"
            )
        self.pairs = str(pairs)
        self._all: tuple[int, NDArray[np.intp]] | None = None  # (M, all_pairs(M)) cached
        self.decompose = strict_bool(self.name, "decompose", self.options["decompose"])
        dense_max = self.options["dense_max"]
        if (
            isinstance(dense_max, bool)
            or not isinstance(dense_max, int | np.integer)
            or dense_max < 0
        ):
            raise ControllerError(
                f"{self.name}: dense_max must be an integer >= 0 (robots), got {dense_max!r}"
            )
        self.dense_max = int(dense_max)
        # decompose: the dense components' solver (held only when on: a held back end's
        # settings are part of a run's settings), the larger ones' builder (its own
        # pattern, so the sparse workspace follows the rest), last call's velocities
        self.dense_backend = (
            solvers.create(defaults.DENSE_SOLVER, self.options["tol"]) if self.decompose else None
        )
        self.rest_builder = type(self.builder)(self.rows)
        self._last_v: FloatArray | None = None
        self.compiled: Any = None  # the compiled calls (impl=compiled)
        if self.impl == "compiled":
            from controllers.compiled.central import CompiledCentral

            self.compiled = CompiledCentral(self)

    def describe(self) -> dict[str, Any]:
        out = {**super().describe(), "pairs": self.pairs}
        if self.decompose:  # listed only when on, so that rows made before it match
            out |= {"decompose": True, "dense_max": self.dense_max}
        if self.impl != DEFAULT_IMPL:  # likewise (the table's impl is python without it)
            out["impl"] = self.impl
        return out

    def reset(self) -> None:
        super().reset()
        if self.dense_backend is not None:
            self.dense_backend.reset()
        self.rest_builder.reset()
        self._last_v = None

    def _pairs(self, positions: FloatArray, v_max: FloatArray, sensed: Neighbours) -> Any:
        """The pairs that get a row in this call (``pairs`` form)."""
        if self.pairs == "neighbours":
            return sensed.pairs
        if self.pairs == "certified":
            return certified_pairs(positions, v_max, self.r_s, self.rows.gamma_m)
        m = len(positions)
        if self._all is None or self._all[0] != m:
            self._all = (m, all_pairs(m))
        return self._all[1]

    def _velocities(
        self,
        positions: FloatArray,
        v_max: FloatArray,
        neighbours: Neighbours,
        robot_velocities: FloatArray | None = None,
    ) -> FloatArray:
        """All velocities [m/s] (M, 2), or (M, 3) on a 3-D tube, from one QP; fills
        ``self.last``. order=2: the accelerations [m/s^2] (``controllers.cbf_order2``)."""
        if self.compiled is not None:
            return self.compiled.velocities(self, positions, v_max, neighbours)
        if self.order == 2:
            assert robot_velocities is not None  # needs_velocities: Controller.velocities
            return cbf_order2.central(self, positions, robot_velocities, v_max, neighbours)
        info = CallInfo()
        t0 = time.perf_counter_ns()
        frame = self.tube.project(positions)
        pairs = self._pairs(positions, v_max, neighbours)
        info.geometry_ns = time.perf_counter_ns() - t0
        rows: tuple[Any, ...] = (positions, v_max, frame.t, frame.d_t, frame.grad_d_t, pairs)
        if self.rows.hold_s:  # rho = |p - c(s)|, for the held command's guard
            rows += (frame.r_t - frame.d_t,)
        if self.decompose:
            x: FloatArray | None = self._solve_decomposed(rows, info)
        else:
            x = self._solve(rows, info, len(positions))
        self.last = info
        if x is None:
            return np.zeros_like(positions)
        qp = self.qp
        v = qp.velocities(x).copy()
        if qp.relax != "none":
            info.max_slack = max(float(qp.slack(x).max(initial=0.0)), 0.0)
        info.extra["clipped"] = clip_speeds(v, v_max)
        info.extra["rows"] = len(qp.h)
        return v

    def _solve_decomposed(self, rows: tuple[Any, ...], info: CallInfo) -> FloatArray:
        """The QP of ``rows`` solved component by component (``controllers.decompose``).

        The full QP is built (its rows are what a solution must satisfy, and ``self.qp``);
        free components take x0; each dense one is solved by DAQP; the rest, the larger
        busy components, as one QP with ``solver`` in the workspace that follows its
        pattern (warm-started on a new setup from the last call's velocities while M is
        unchanged). Each solve that gives no usable x is recovered and, failing that,
        braked on its own (``_recover``): only that component's robots brake. Counts sum
        over the solves (METHODS.md 4.3); ``setup`` speaks of the sparse workspace only
        (DAQP keeps none). When a recovery ran, ``self.qp`` is the full QP with relax=l1
        and x carries every robot's slack (0 where the first solve needed none).
        """
        clock = time.perf_counter_ns
        m, d = len(rows[0]), self.dim
        t0 = clock()
        qp = self.builder.build(*rows)
        assert isinstance(qp, CentralQP)
        comps = decompose.components(m, rows[5])
        part = decompose.split(qp, comps, self.dense_max, defaults.FREE_TOL)
        info.build_ns += clock() - t0
        x = part.x
        v = x[: d * m].reshape(m, d)
        slack = x[d * m :] if qp.relax != "none" else np.zeros(m)
        recovered = False
        setup = info.setup
        dense = self.dense_backend
        assert dense is not None  # held whenever decompose is on
        for block in part.blocks:
            xb = self._attempt(dense, block, info)
            if xb is not None:
                x[block.columns] = xb
                continue
            sub = decompose.restrict(rows, _member(m, block.robots))
            rqp, xb = self._recover(sub, info, len(block.robots), block)
            recovered = True
            _place(v, slack, block.robots, rqp, xb)
        info.setup = setup
        rest = part.rest
        if len(rest):
            sub = decompose.restrict(rows, _member(m, rest))
            t0 = clock()
            rqp = self.rest_builder.build(*sub)
            info.build_ns += clock() - t0
            warm_x = None
            if self.warm and self._last_v is not None and len(self._last_v) == m:
                warm_x = np.zeros(len(rqp.q))
                warm_x[: d * len(rest)] = self._last_v[rest].ravel()
            xr = self._first(rqp, info, warm_x)
            if xr is None:
                rqp, xr = self._recover(sub, info, len(rest), rqp)
                recovered = True
            _place(v, slack, rest, rqp, xr)
        if self.warm:
            self._last_v = v.copy()
        if recovered:
            t0 = clock()
            qp = self.recovery_builder.build(*rows)
            info.build_ns += clock() - t0
            x = np.concatenate([v.ravel(), slack])
        info.extra |= {
            "components": comps.count,
            "free": part.free,
            "dense": part.dense,
            "rest": len(rest),
            "largest": int(comps.sizes.max(initial=0)),
        }
        self.qp, self.x = qp, x
        return x


def _member(m: int, robots: NDArray[np.intp]) -> NDArray[np.bool_]:
    out = np.zeros(m, dtype=bool)
    out[robots] = True
    return out


def _place(
    v: FloatArray, slack: FloatArray, robots: NDArray[np.intp], qp: Any, x: FloatArray | None
) -> None:
    """Write a part's solution (of the QP ``qp`` on ``robots``) into v (M, dim) and slack
    (M,); None (braked): v = 0 and no slack."""
    if x is None:
        v[robots] = 0.0
        slack[robots] = 0.0
        return
    v[robots] = qp.velocities(x)
    if qp.relax != "none":
        slack[robots] = qp.slack(x)
