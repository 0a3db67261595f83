"""``cbf-central``: one CBF-QP over all robots (METHODS.md 4.3; Wang, Ames, Egerstedt 2017).

    minimize  sum_i |v_i - v_hat_i|^2,   v_hat_i = v_m,i t_c(p_i)
    s.t.      -2 p_ij^T (v_i - v_j) <= gamma_m h_ij      each pair i < j in N
              -grad d_t(p_i)^T v_i  <= gamma_t h_t,i     robots with d_t,i < r_a
              n_k^T v_i <= v_m,i cos(pi/K)               the rotated speed polygon

(rows in ``controllers.qp_rows``). With every h >= 0 the hard QP is feasible
(v = 0 satisfies every row), so infeasibility only follows a violation already
present (Euler error, a relaxed step). A failed solve (infeasible, solver error,
NaN, or rows violated beyond ``row_check_tol``) never raises: it is counted,
re-solved with the l1 exact-penalty relaxation, and only if that fails too do
the robots brake (v = 0).

:class:`CBFBase` holds what the centralized and distributed CBF controllers share:
options, solver creation, the guarded solve with its row check, speed clipping.
"""

from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers import defaults, solvers
from controllers.base import CENTRALIZED, CallInfo, Controller, ControllerError
from controllers.neighbours import Neighbours
from controllers.qp_rows import CentralBuilder, RowParams, row_violation

FloatArray = NDArray[np.float64]


class CBFBase(Controller):
    """Options, solver back ends and the guarded solve shared by the CBF controllers.

    Parameters (defaults in ``controllers.defaults``): gamma_m, gamma_t [1/s];
    speed_sides; relax (none | quadratic | l1); w, w1 (slack weights); solver (a
    ``controllers.solvers`` name); recovery_solver (the one that re-solves a failed
    QP with relax=l1, in its own workspace); tol (solver tolerance); row_check_tol (a solution
    must satisfy its rows to this, else the solve counts as failed); cbf_sense
    (neighbour radius [m], default r_a + r_s); warm (centralized only; effective with a
    back end that keeps a workspace, i.e. OSQP; describe() reports whether it is).
    """

    defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, tube: Any, r_s: float, r_a: float, **params: Any) -> None:
        super().__init__(tube, r_s, r_a)
        known = {**self.defaults, "cbf_sense": None}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ControllerError(
                f"unknown parameter(s) {', '.join(unknown)} for {self.name!r}; "
                f"known: {', '.join(sorted(known))}"
            )
        o = {**known, **params}
        for key in ("gamma_m", "gamma_t", "w", "w1", "tol", "row_check_tol"):
            o[key] = _positive(self.name, key, o[key])
        sides = o["speed_sides"]
        if isinstance(sides, bool) or not isinstance(sides, int | np.integer) or sides < 3:
            raise ControllerError(
                f"{self.name}: speed_sides must be an integer >= 3, got {sides!r}"
            )
        if o["relax"] not in defaults.RELAX_MODES:
            raise ControllerError(
                f"{self.name}: relax must be one of {', '.join(defaults.RELAX_MODES)}, "
                f"got {o['relax']!r}"
            )
        if o["cbf_sense"] is not None:
            o["cbf_sense"] = _positive(self.name, "cbf_sense", o["cbf_sense"])
            if o["cbf_sense"] <= 2 * self.r_s:
                raise ControllerError(
                    f"{self.name}: cbf_sense must exceed 2 r_s = {2 * self.r_s} m, "
                    f"got {o['cbf_sense']}"
                )
        self.options = o
        self.rows = RowParams(
            r_s=self.r_s,
            r_s_prime=float(tube.modified_safety_radius(self.r_s)),
            r_a=self.r_a,
            gamma_m=o["gamma_m"],
            gamma_t=o["gamma_t"],
            speed_sides=int(sides),
            relax=o["relax"],
            w=o["w"],
            w1=o["w1"],
        )
        self.backend = solvers.create(str(o["solver"]), o["tol"])
        self.recovery_backend = solvers.create(str(o["recovery_solver"]), o["tol"])
        # warm start only where the back end keeps a workspace (OSQP); elsewhere every
        # solve is cold whatever was asked, and describe() says so
        self.warm = bool(o.get("warm", False)) and self.backend.reuses_workspace

    @property
    def sense_radius(self) -> float:
        """Neighbour radius [m]: ``cbf_sense`` if given, else r_a + r_s (section II-C)."""
        sense = self.options["cbf_sense"]
        return float(sense) if sense is not None else self.r_a + self.r_s

    def describe(self) -> dict[str, Any]:
        o = self.options
        return {
            "controller": self.name,
            "solver": self.backend.name,
            "warm": self.warm,
            "relax": self.rows.relax,
            "gamma_m": self.rows.gamma_m,
            "gamma_t": self.rows.gamma_t,
            "tol": o["tol"],
            "cbf_sense": self.sense_radius,
            "speed_sides": self.rows.speed_sides,
            "recovery_solver": self.recovery_backend.name,
        }

    def reset(self) -> None:
        super().reset()
        self.backend.reset()
        self.recovery_backend.reset()

    def _attempt(
        self, backend: solvers.Backend, qp: Any, info: CallInfo, **kw: Any
    ) -> FloatArray | None:
        """Solve ``qp``; x if it is usable (found, finite, rows hold to row_check_tol), else None.

        Any exception from the solver is caught (the closed loop must go on) and the
        back end's workspace dropped. Solver time and iterations accumulate into ``info``.
        """
        info.solves += 1
        try:
            res = backend.solve(qp, **kw)
        except Exception as exc:  # noqa: BLE001 - a solver error is a failed solve, counted
            backend.reset()
            info.extra.setdefault("errors", []).append(f"{type(exc).__name__}: {exc}")
            return None
        info.solve_ns += res.solve_ns
        info.iterations += res.iterations
        info.setup = info.setup or res.setup
        if res.x is None or not res.found:
            backend.reset()
            info.extra["status"] = res.status
            return None
        excess = row_violation(qp.G, qp.h, res.x)
        if excess > self.options["row_check_tol"]:
            backend.reset()
            info.extra["status"] = f"{res.status}; rows violated by {excess:.3g}"
            return None
        return res.x


def _positive(name: str, key: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ControllerError(f"{name}: {key} must be a positive number, got {value!r}")
    return v


def clip_speeds(v: FloatArray, v_max: FloatArray) -> int:
    """Scale rows of v (M, 2) [m/s] down to |v_i| <= v_m,i in place; returns how many.

    The speed polygon is inscribed in the disc, so an accepted solution (rows hold to
    row_check_tol) exceeds v_m by at most row_check_tol / cos(pi/K): solver tolerance.
    """
    speed = np.sqrt((v * v).sum(axis=1))
    over = speed > v_max
    if over.any():
        v[over] *= (v_max[over] / speed[over])[:, None]
    return int(over.sum())


class CBFCentral(CBFBase):
    """``cbf-central``: one sparse QP per step (OSQP with a reused workspace by default)."""

    name = "cbf-central"
    modes = (CENTRALIZED,)
    defaults = defaults.CBF_CENTRAL

    def __init__(self, tube: Any, r_s: float, r_a: float, **params: Any) -> None:
        super().__init__(tube, r_s, r_a, **params)
        self.builder = CentralBuilder(self.rows)
        self.recovery_builder = CentralBuilder(self.rows.with_relax("l1"))
        self._prev_x: FloatArray | None = None
        self.qp: Any = None  # the last QP solved and its solution, for inspection
        self.x: FloatArray | None = None

    def reset(self) -> None:
        super().reset()
        self.builder.reset()
        self.recovery_builder.reset()
        self._prev_x = None

    def _velocities(
        self, positions: FloatArray, v_max: FloatArray, neighbours: Neighbours
    ) -> FloatArray:
        """All velocities [m/s] (M, 2) from one QP; fills ``self.last``."""
        info = CallInfo()
        clock = time.perf_counter_ns
        t0 = clock()
        frame = self.tube.project(positions)
        t1 = clock()
        geom = (positions, v_max, frame.t, frame.d_t, frame.grad_d_t, neighbours.pairs)
        qp = self.builder.build(*geom)
        t2 = clock()
        info.geometry_ns, info.build_ns = t1 - t0, t2 - t1
        reuse = self.warm and not qp.pattern_changed
        x = self._attempt(
            self.backend, qp, info, reuse=reuse, warm_x=self._prev_x if self.warm else None
        )
        if not self.warm:
            self.backend.reset()
        self._prev_x = x
        if x is None:
            info.infeasible += 1
            t3 = clock()
            qp = self.recovery_builder.build(*geom)
            info.build_ns += clock() - t3
            x = self._attempt(self.recovery_backend, qp, info)
            self.recovery_backend.reset()
            if x is None:
                info.brakes += len(positions)
                self.qp, self.x, self.last = qp, None, info
                return np.zeros_like(positions)
            info.recoveries += 1
        self.qp, self.x = qp, x
        v = qp.velocities(x).copy()
        if qp.relax != "none":
            info.max_slack = max(float(qp.slack(x).max(initial=0.0)), 0.0)
        info.extra["clipped"] = clip_speeds(v, v_max)
        info.extra["rows"] = len(qp.h)
        self.last = info
        return v
