"""What ``cbf-central`` and ``cbf-distributed`` share (METHODS.md 4.3-4.4): :class:`CBFBase`.

Options and their checks, the rows' parameters, the solver back ends, and the one
path every call of both takes (:meth:`CBFBase._solve`):

1. solve: the QP of this call's rows with ``solver``;
2. recover: if that gave no usable x, count it as *infeasible* or *failed*
   (:func:`outcome`) and re-solve the same rows with the l1 exact-penalty relaxation
   (relax=l1) with ``recovery_solver``, in its own workspace;
3. brake: if that failed too, the call's robots are commanded v = 0.

A failed solve never raises: the closed loop goes on, and ``CallInfo`` counts
infeasible and failed first solves, recoveries and brakes (METHODS.md 4.3).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from numbers import Real
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers import cbf_order2, defaults, solvers
from controllers.base import (
    CallInfo,
    Controller,
    ControllerError,
    checked_r_s_prime,
    strict_bool,
)
from controllers.qp_rows import CentralBuilder, OneBuilder, RowParams, row_violation

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike

FloatArray = NDArray[np.float64]


class CBFBase(Controller):
    """Options, rows, solver back ends and the solve -> recover -> brake path of the CBF-QPs.

    Parameters (defaults in ``controllers.defaults``): gamma_m, gamma_t [1/s];
    speed_sides; relax (none | quadratic | l1); w, w1 (slack weights); solver (a
    ``controllers.solvers`` name); recovery_solver (the one that re-solves a failed
    QP with relax=l1, in its own workspace); tol (solver tolerance); row_check_tol (a solution
    must satisfy its rows to this, else the solve counts as failed); cbf_sense
    (neighbour radius [m], default r_a + r_s); warm (centralized only; effective with a
    back end that keeps a workspace, i.e. OSQP; describe() reports whether it is);
    margin (delta >= 0 [m]: the pair and tube barriers are built on the radius
    r_s + delta, the tube's with r_s'(r_s + delta) of eq. rvs1; METHODS.md 4.3); hold_s
    (three-dimensional tubes: the command hold [s] the tube rows guard, default
    ``defaults.HOLD_S``, 0 to leave it out; METHODS.md 4.7).

    Subclasses set ``defaults``, ``builder_class`` (the rows' builder of
    ``controllers.qp_rows``) and ``builder_class_3d`` (its twin of ``controllers.qp_rows3d``,
    three velocity components and the speed polytope, built on a three-dimensional tube:
    METHODS.md 4.7) and call :meth:`_solve` with their builder's inputs.
    """

    defaults: ClassVar[dict[str, Any]] = {}
    builder_class: ClassVar[type[CentralBuilder] | type[OneBuilder]]
    builder_class_3d: ClassVar[type[CentralBuilder] | type[OneBuilder]]
    dims: ClassVar[tuple[int, ...]] = (2, 3)

    def __init__(self, tube: TubeLike, r_s: float, r_a: float, **params: Any) -> None:
        super().__init__(tube, r_s, r_a)
        known = {**self.defaults, **defaults.CBF_ORDER2, "cbf_sense": None, "hold_s": None}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ControllerError(
                f"unknown parameter(s) {', '.join(unknown)} for {self.name!r}; "
                f"known: {', '.join(sorted(known))}"
            )
        o = {**known, **params}
        if o["order"] == 2 and "relax" not in params:  # hard rows at order 2 (METHODS.md 4.8)
            o["relax"] = defaults.ORDER2_RELAX
        for key in ("gamma_m", "gamma_t", "w", "w1", "tol", "row_check_tol"):
            o[key] = _positive(self.name, key, o[key])
        sides = o["speed_sides"]
        if isinstance(sides, bool) or not isinstance(sides, int | np.integer) or sides < 3:
            raise ControllerError(
                f"{self.name}: speed_sides must be an integer >= 3, got {sides!r}"
            )
        if self.dim == 3 and sides % 2:
            raise ControllerError(
                f"{self.name}: speed_sides must be even in 3D (the meridians of the speed "
                f"polytope, METHODS.md 4.7), got {sides!r}"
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
        self._hold_given = o["hold_s"] is not None
        o["hold_s"] = _hold(self.name, o["hold_s"], self.dim)
        self.options = o
        checked_r_s_prime(self.name, tube, self.r_s, self.r_a)  # the robots' own radius
        r_b = self.r_s + _margin(self.name, o["margin"])  # the radius the barriers use
        r_b_prime = float(tube.modified_safety_radius(r_b))
        if not (2 * r_b < self.sense_radius and r_b_prime < self.r_a):
            raise ControllerError(
                f"{self.name}: margin {o['margin']!r} m is too large: the barriers need "
                f"2 (r_s + margin) = {2 * r_b:g} m below the neighbour radius "
                f"{self.sense_radius:g} m and r_s'(r_s + margin) = {r_b_prime:g} m below "
                f"r_a = {self.r_a:g} m, where their rows switch on"
            )
        self.rows = RowParams(
            r_s=r_b,
            r_s_prime=r_b_prime,
            r_a=self.r_a,
            gamma_m=o["gamma_m"],
            gamma_t=o["gamma_t"],
            speed_sides=int(sides),
            relax=o["relax"],
            w=o["w"],
            w1=o["w1"],
            hold_s=o["hold_s"],
        )
        builder = self.builder_class if self.dim == 2 else self.builder_class_3d
        self.builder = builder(self.rows)
        self.recovery_builder = builder(self.rows.with_relax("l1"))
        self.backend = solvers.create(str(o["solver"]), o["tol"])
        self.recovery_backend = solvers.create(str(o["recovery_solver"]), o["tol"])
        # warm start only where the back end keeps a workspace (OSQP); elsewhere every
        # solve is cold whatever was asked, and describe() says so
        warm = strict_bool(self.name, "warm", o.get("warm", False))
        self.warm = warm and self.backend.reuses_workspace
        self._warm_x: FloatArray | None = None  # the last first-attempt solution (warm)
        self.qp: Any = None  # the last QP tried and its solution (None: braked), to inspect
        self.x: FloatArray | None = None
        # order=2 (METHODS.md 4.8): the acceleration-level rows and calls
        self.order = 1
        self.o2: Any = None
        cbf_order2.setup(self)

    def bind_hold(self, hold_s: float) -> None:
        """On a 3-D tube the tube rows guard the run's command hold (METHODS.md 4.7): taken
        where hold_s was not given; a given hold_s shorter than it is a ControllerError."""
        if self.dim != 3 or hold_s == self.rows.hold_s:
            return
        if self._hold_given:
            if self.rows.hold_s and self.rows.hold_s < hold_s * (1.0 - 1e-9):
                raise ControllerError(
                    f"{self.name}: hold_s = {self.rows.hold_s:g} s guards a shorter command "
                    f"hold than this run's {hold_s:g} s (dt or the control period): pass "
                    f"hold_s={hold_s:g} or leave it out (METHODS.md 4.7)"
                )
            return
        self.options["hold_s"] = hold_s
        self.rows = replace(self.rows, hold_s=hold_s)
        for builder in (self.builder, getattr(self, "rest_builder", None)):
            if builder is not None:
                builder.params = self.rows
        self.recovery_builder.params = self.rows.with_relax("l1")
        compiled = getattr(self, "compiled", None)
        if compiled is not None:
            compiled.set_hold(hold_s)

    def bind_robot(self, a_max: float, period_s: float) -> None:
        """order=2: the robot's a_max and control period, where not given (METHODS.md 4.8)."""
        cbf_order2.bind(self, a_max, period_s)

    @property
    def sense_radius(self) -> float:
        """Neighbour radius [m]: ``cbf_sense`` if given, else r_a + r_s (section II-C); at
        order=2 at least the radius that covers the closing speed ``v_close``
        (``cbf_order2.sense_radius``, METHODS.md 4.8)."""
        sense = self.options["cbf_sense"]
        if sense is not None:
            return float(sense)
        if getattr(self, "order", 1) == 2:
            return max(self.r_a + self.r_s, cbf_order2.sense_radius(self))
        return self.r_a + self.r_s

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
            "margin": float(o["margin"]),
            **({"hold_s": o["hold_s"]} if self.dim == 3 else {}),
            **cbf_order2.describe(self),
        }

    def reset(self) -> None:
        super().reset()
        self.backend.reset()
        self.recovery_backend.reset()
        self.builder.reset()
        self.recovery_builder.reset()
        self._warm_x = None

    def _solve(
        self, rows: tuple[Any, ...], info: CallInfo, robots: int, qp: Any = None
    ) -> FloatArray | None:
        """Solve -> recover -> brake (module docstring) for the rows built from ``rows``.

        rows: the builder's inputs; robots: how many robots this call commands; qp: the
        QP of ``rows`` if already built (its build time already counted). Returns
        the solution x, or None when both solves failed: the caller commands v = 0, and
        ``info.brakes`` counts ``robots``. Build and solver times accumulate into ``info``;
        ``self.qp`` and ``self.x`` keep the last QP tried and its solution.
        """
        clock = time.perf_counter_ns
        if qp is None:
            t0 = clock()
            qp = self.builder.build(*rows)
            info.build_ns += clock() - t0
        x = self._first(qp, info, self._warm_x)
        if self.warm:  # the next first attempt starts from this one's solution
            self._warm_x = x
        if x is None:
            qp, x = self._recover(rows, info, robots, qp)
        self.qp, self.x = qp, x
        return x

    def _first(self, qp: Any, info: CallInfo, warm_x: FloatArray | None) -> FloatArray | None:
        """The first attempt at ``qp`` with ``solver``: warm (from ``warm_x``, in the same
        workspace while the pattern holds) or cold (the workspace dropped after it)."""
        if self.warm:
            return self._attempt(
                self.backend, qp, info, reuse=not qp.pattern_changed, warm_x=warm_x
            )
        x = self._attempt(self.backend, qp, info)
        if self.backend.reuses_workspace:
            self.backend.reset()
        return x

    def _recover(
        self, rows: tuple[Any, ...], info: CallInfo, robots: int, failed: Any
    ) -> tuple[Any, FloatArray | None]:
        """Recover and brake (module docstring, steps 2-3) after the first attempt at the
        QP ``failed`` (built from ``rows``, for ``robots`` robots) gave no usable x: count
        it, re-solve the rows with relax=l1. Returns the l1 QP and its x (None: braked)."""
        _count(info, failed)
        t0 = time.perf_counter_ns()
        qp = self.recovery_builder.build(*rows)
        info.build_ns += time.perf_counter_ns() - t0
        x = self._attempt(self.recovery_backend, qp, info)
        self.recovery_backend.reset()
        if x is None:
            info.brakes += robots
        else:
            info.recoveries += 1
        return qp, x

    def _attempt(
        self, backend: solvers.Backend, qp: Any, info: CallInfo, **kw: Any
    ) -> FloatArray | None:
        """Solve ``qp``; x if it is usable (found, finite, rows hold to row_check_tol), else None.

        Any exception from the solver is caught (the closed loop must go on) and the
        back end's workspace dropped. Solver time and iterations accumulate into ``info``;
        ``info.extra["outcome"]`` is this attempt's :func:`outcome` and ``"status"`` the
        solver's word for it.
        """
        info.solves += 1
        try:
            res = backend.solve(qp, **kw)
        except Exception as exc:  # noqa: BLE001 - a solver error is a failed solve, counted
            backend.reset()
            info.extra.setdefault("errors", []).append(f"{type(exc).__name__}: {exc}")
            info.extra["outcome"] = FAILED
            return None
        info.solve_ns += res.solve_ns
        info.iterations += res.iterations
        info.setup = info.setup or res.setup
        info.extra["outcome"] = outcome(res, qp)
        if res.x is None or not res.found:
            backend.reset()
            info.extra["status"] = res.status
            return None
        excess = row_violation(qp.G, qp.h, res.x)
        if excess > self.options["row_check_tol"]:
            backend.reset()
            info.extra["status"] = f"{res.status}; rows violated by {excess:.3g}"
            info.extra["outcome"] = FAILED
            return None
        return res.x


SOLVED, INFEASIBLE, FAILED = "solved", "infeasible", "failed"


def feasible_by_construction(qp: Any) -> bool:
    """Whether ``qp`` has a known feasible point: relaxed rows, or every barrier h >= 0.

    A relaxed QP is feasible with v = 0 and slack max(0, -h) (the speed rows, the only
    ones without slack, hold at v = 0); a hard QP with h >= 0 on every row is feasible
    with x = 0 (METHODS.md 4.3). Only a hard QP with a negative right-hand side, a state
    already past a barrier, can be infeasible. The same holds for the order-2 rows, whose
    speed and acceleration rows hold at a = 0 (METHODS.md 4.8): there a negative
    right-hand side comes from the motion as well (closing in), not only from h < 0.
    """
    return qp.relax != "none" or float(qp.h.min(initial=0.0)) >= 0.0


def outcome(res: solvers.SolveResult, qp: Any) -> str:
    """SOLVED (x found; the row check comes after), INFEASIBLE or FAILED.

    INFEASIBLE: the solver certified primal infeasibility (``res.infeasible``) of a QP
    that has no known feasible point; a certificate for a QP feasible by construction
    (:func:`feasible_by_construction`) is the solver's error, FAILED. FAILED: anything
    else (iteration limit, inaccurate, numerical trouble, NaN).
    """
    if res.x is not None and res.found:
        return SOLVED
    if res.infeasible and not feasible_by_construction(qp):
        return INFEASIBLE
    return FAILED


def _count(info: CallInfo, qp: Any) -> None:
    """Count a first solve that gave no usable x: infeasible (with ``infeasible_pair`` when a
    pair row was already negative) or failed, by ``info.extra["outcome"]``."""
    if info.extra.get("outcome") == INFEASIBLE:
        info.infeasible += 1
        pair_h = getattr(qp, "pair_h", None)  # order 2: the barriers, not the right-hand sides
        negative = qp.h[qp.rows["pair"]] if pair_h is None else pair_h
        info.infeasible_pair += int(bool((negative < 0.0).any()))
    else:
        info.failed += 1


def _margin(name: str, value: Any) -> float:
    """The robust margin delta [m]: a finite number >= 0."""
    ok = isinstance(value, Real) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value)) and float(value) >= 0):
        raise ControllerError(f"{name}: margin must be a number >= 0 m, got {value!r}")
    return float(value)


def _hold(name: str, value: Any, dim: int) -> float:
    """hold_s [s]: a finite number >= 0 on a three-dimensional tube (None: ``HOLD_S``);
    only 0 (or None) in the plane, whose rows keep their first-order form (METHODS.md 4.7)."""
    if value is None:
        return float(defaults.HOLD_S) if dim == 3 else 0.0
    ok = isinstance(value, Real) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value)) and float(value) >= 0):
        raise ControllerError(f"{name}: hold_s must be a number >= 0 s, got {value!r}")
    if dim == 2 and float(value) != 0.0:
        raise ControllerError(
            f"{name}: hold_s guards the tube rows of a three-dimensional tube (METHODS.md "
            f"4.7); a plane tube's rows keep their first-order form, got hold_s={value!r}"
        )
    return float(value)


def _positive(name: str, key: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ControllerError(f"{name}: {key} must be a positive number, got {value!r}")
    return v
