"""``cbf-distributed``: one small CBF-QP per robot (METHODS.md 4.4; Wang, Ames, Egerstedt 2017).

Robot i, from its own position, its neighbours' positions and the tube only:

    minimize  |v_i - v_hat_i|^2 + w delta^2      over (v_i, delta), delta >= 0
    s.t.      -2 p_ij^T v_i <= (gamma_m / 2) h_ij + delta    j in N_i (each robot takes half)
              -grad d_t(p_i)^T v_i <= gamma_t h_t + delta    when d_t,i < r_a
              n_k^T v_i <= v_m,i cos(pi/K)                   speed polygon, not relaxed

``relax=quadratic`` is the default (w = 1e3): the slack is used at every active
row (delta* ~ multiplier / 2w), not only when the hard QP is infeasible; this is
the "decline of safety" of the paper's section V-C. ``l1`` adds w1 delta (an exact
penalty); ``none`` drops delta. Half-split soundness (both robots' halves imply
the centralized row) holds for the hard rows only.

The default solver is DAQP called directly (``daqp.solve``, dense, ~3 us per
call). A failed solve is counted, re-solved with the l1 relaxation, and only if
that fails too does the robot brake (v = 0): ``controllers.cbf_base``.

``free_check=true`` (off by default; METHODS.md 4.4): a robot whose rows all hold at
x0 = (v_hat_i, 0) to ``controllers.defaults.FREE_TOL`` takes x0 without a solve. x0
minimizes the objective over every v and delta >= 0, so where it is feasible it is the
exact optimum (for order=2 the nominal acceleration a_hat_i, the order-2 rows checked).
``CallInfo.free`` counts such robots; they make no solve.

``impl="compiled"`` runs the same rows, the same DAQP routine and the same
solve -> recover -> brake path in numba (``controllers.compiled.cbf_kernel``; on a
three-dimensional tube ``cbf3d_kernel``), DAQP as solver and recovery solver, the free
check included.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers import cbf_order2, defaults
from controllers.base import DISTRIBUTED, CallInfo, ControllerError, strict_bool
from controllers.cbf_base import CBFBase
from controllers.compiled import IMPLS, check_impl
from controllers.defaults import IMPL as DEFAULT_IMPL
from controllers.neighbours import Neighbours
from controllers.qp_rows import OneBuilder
from controllers.qp_rows3d import OneBuilder3D

FloatArray = NDArray[np.float64]


class CBFDistributed(CBFBase):
    """``cbf-distributed``: each robot's QP; the all-robots call runs each robot's call."""

    name = "cbf-distributed"
    modes = (DISTRIBUTED,)
    defaults = defaults.CBF_DISTRIBUTED
    builder_class = OneBuilder
    builder_class_3d = OneBuilder3D
    impls = IMPLS

    def __init__(
        self, tube: Any, r_s: float, r_a: float, impl: str = DEFAULT_IMPL, **params: Any
    ) -> None:
        super().__init__(tube, r_s, r_a, **params)
        self.impl = check_impl(self.name, impl, self.impls)
        self.free_check = strict_bool(self.name, "free_check", self.options["free_check"])
        if self.order == 2 and self.impl != "python":
            raise ControllerError(f"{self.name}: order=2 runs impl=python only")
        self.compiled: Any = None  # the compiled calls (impl=compiled)
        if self.impl == "compiled" and self.dim == 3:
            from controllers.compiled.cbf3d_kernel import CompiledCBF3D

            self.compiled = CompiledCBF3D(self)
        elif self.impl == "compiled":
            from controllers.compiled.cbf_kernel import CompiledCBF

            self.compiled = CompiledCBF(self)

    def describe(self) -> dict[str, Any]:
        out = {**super().describe(), "impl": self.impl}
        if self.free_check:  # listed only when on, so that rows made before it match
            out["free_check"] = True
        return out

    def _solve_one(self, rows: tuple[Any, ...], info: CallInfo) -> FloatArray | None:
        """One robot's solve -> recover -> brake (``CBFBase._solve``) for the rows built from
        ``rows``; with ``free_check``, x0 = (v_hat, 0) where it satisfies every row
        (:func:`free_point`): no solve, ``info.free`` = 1."""
        if not self.free_check:
            return self._solve(rows, info, 1)
        t0 = time.perf_counter_ns()
        qp = self.builder.build(*rows)
        x0 = free_point(qp, defaults.FREE_TOL)
        info.build_ns += time.perf_counter_ns() - t0
        if x0 is None:
            return self._solve(rows, info, 1, qp)
        info.free = 1
        self.qp, self.x = qp, x0
        return x0

    def _velocity_one(
        self,
        position: FloatArray,
        v_max: float,
        neighbour_positions: FloatArray,
        velocity: FloatArray | None = None,
        neighbour_velocities: FloatArray | None = None,
    ) -> FloatArray:
        """Robot velocity [m/s] (2,) from its position (2,) [m] and neighbours (k, 2) [m];
        (3,) and (k, 3) on a three-dimensional tube (:meth:`_velocity_one_3d`). order=2: its
        acceleration [m/s^2] from its and its neighbours' velocities too
        (``controllers.cbf_order2``)."""
        if self.order == 2:
            assert velocity is not None and neighbour_velocities is not None
            return cbf_order2.one(
                self, position, velocity, v_max, neighbour_positions, neighbour_velocities
            )
        if self.compiled is not None:
            v, stats, slack = self.compiled.velocity_one(position, v_max, neighbour_positions)
            self.last = call_info(stats, slack)
            return v
        if self.dim == 3:
            return self._velocity_one_3d(position, v_max, neighbour_positions)
        info = CallInfo()
        t0 = time.perf_counter_ns()
        fp = self.tube.project_one(float(position[0]), float(position[1]))
        info.geometry_ns = time.perf_counter_ns() - t0
        x = self._solve_one((position, fp, v_max, neighbour_positions), info)
        self.last = info
        if x is None:
            return np.zeros(2)
        vx, vy, *slack = x.tolist()
        if slack:
            info.max_slack = max(slack[0], 0.0)
        speed = math.hypot(vx, vy)
        if speed > v_max:  # solver tolerance only: see cbf_central.clip_speeds
            vx, vy = vx * v_max / speed, vy * v_max / speed
        return np.array((vx, vy))

    def _velocity_one_3d(
        self, position: FloatArray, v_max: float, neighbour_positions: FloatArray
    ) -> FloatArray:
        """``_velocity_one`` on a three-dimensional tube (METHODS.md 4.7): the frame of
        ``project_one(x, y, z)``, the rows of ``qp_rows3d.OneBuilder3D``."""
        info = CallInfo()
        t0 = time.perf_counter_ns()
        px, py, pz = position.tolist()
        fp = self.tube.project_one(px, py, pz)  # type: ignore[call-arg]
        info.geometry_ns = time.perf_counter_ns() - t0
        x = self._solve_one((position, fp, v_max, neighbour_positions), info)
        self.last = info
        if x is None:
            return np.zeros(3)
        vx, vy, vz, *slack = x.tolist()
        if slack:
            info.max_slack = max(slack[0], 0.0)
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed > v_max:  # solver tolerance only: see cbf_central.clip_speeds
            vx, vy, vz = vx * v_max / speed, vy * v_max / speed, vz * v_max / speed
        return np.array((vx, vy, vz))

    def _velocities(
        self,
        positions: FloatArray,
        v_max: FloatArray,
        neighbours: Neighbours,
        robot_velocities: FloatArray | None = None,
    ) -> FloatArray:
        """Each robot's own call in turn; ``last`` sums them, ``extra["robot_ns"]`` has
        each call's wall time [ns] (the per-step figure of METHODS.md 5 is their max)."""
        if self.order == 2:
            assert robot_velocities is not None  # needs_velocities: Controller.velocities
            return cbf_order2.distributed(self, positions, robot_velocities, v_max, neighbours)
        m = len(positions)
        if self.compiled is not None:
            v, stats, slack = self.compiled.velocities(positions, v_max, neighbours)
            self.last = call_info(stats.sum(axis=0), float(slack.max(initial=0.0)))
            self.last.extra["robot_ns"] = stats[:, 0].copy()
            return v
        out = np.empty((m, self.dim))
        total = CallInfo()
        robot_ns = np.empty(m, dtype=np.int64)
        clock = time.perf_counter_ns
        for i in range(m):
            nb = positions[neighbours.of(i)]
            t0 = clock()
            out[i] = self._velocity_one(positions[i], float(v_max[i]), nb)
            robot_ns[i] = clock() - t0
            total.add(self.last)
        total.extra["robot_ns"] = robot_ns
        self.last = total
        return out


def free_point(qp: Any, tol: float) -> FloatArray | None:
    """x0 = (v_hat, 0) of a robot's QP (``qp_rows.DenseQP``; order 2: a_hat) if every row
    holds there to ``tol`` [row units], else None. The objective is |v - v_hat|^2 (+ the
    slack's cost, least at delta = 0), q = -2 v_hat: x0 is its unconstrained minimizer
    over delta >= 0, so a feasible x0 is the QP's exact optimum (METHODS.md 4.4)."""
    n_v = qp.n_v
    v_hat = -0.5 * qp.q[:n_v]
    worst = float((qp.G[:, :n_v] @ v_hat - qp.h).max())  # the slack column meets delta = 0
    if not worst <= tol:  # NaN is not free
        return None
    x0 = np.zeros(len(qp.q))
    x0[:n_v] = v_hat
    return x0


def call_info(stats: NDArray[np.int64], max_slack: float) -> CallInfo:
    """CallInfo from compiled figures (``cbf_kernel.STATS`` order; DAQP sets up every solve,
    a free robot makes none)."""
    _, geometry, build, solve, iterations, solves, infeasible, recoveries, brakes = (
        int(x) for x in stats[:9]
    )
    return CallInfo(
        geometry_ns=geometry,
        build_ns=build,
        solve_ns=solve,
        iterations=iterations,
        setup=not (solves == 0 and stats[11] > 0),  # a call of free robots only: none
        solves=solves,
        infeasible=infeasible,
        infeasible_pair=int(stats[10]),
        failed=int(stats[9]),
        recoveries=recoveries,
        brakes=brakes,
        free=int(stats[11]),
        max_slack=max_slack,
    )
