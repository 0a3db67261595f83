"""Solvers called through ``qpsolvers.solve_problem`` (METHODS.md 4.5): one back end for all.

A registry entry with ``backend=QpsolversBackend`` names the solver as qpsolvers does;
its ``read_stats`` (for example :func:`info_run_time`) reads the solver's own time and
its ``read_infeasible`` (:func:`status_is`, :func:`quadprog_inconsistent`) its certificate of primal
infeasibility.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from controllers.solvers.backend import (
    Backend,
    FloatArray,
    InfeasibleReader,
    Solver,
    SolveResult,
    StatsReader,
    dense,
)


class QpsolversBackend(Backend):
    """Any solver qpsolvers lists, through ``qpsolvers.solve_problem`` (cold: no workspace)."""

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import qpsolvers

        self._qps = qpsolvers

    @classmethod
    def available(cls, solver: Solver) -> bool:
        """Whether qpsolvers finds the solver here (``qpsolvers.available_solvers``)."""
        import qpsolvers

        return solver.name in qpsolvers.available_solvers

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        P, G = qp.P, qp.G
        if self.name not in self._qps.sparse_solvers:  # e.g. quadprog: dense arrays only
            P, G = dense(P), dense(G)
        problem = self._qps.Problem(P, qp.q, G, qp.h)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # qpsolvers warns on failures; we report them
            sol = self._qps.solve_problem(problem, solver=self.name, **self.settings)
        ok = bool(sol.found) and sol.x is not None
        read = self.solver.read_infeasible
        infeasible = not ok and read is not None and read(sol.extras or {}, _texts(caught))
        wall = sol.solve_time or 0.0
        stats = self.solver.read_stats
        seconds, iters = (wall, 0) if stats is None else stats(sol.extras or {}, wall)
        return SolveResult(
            x=np.asarray(sol.x) if ok else None,
            found=ok,
            status="found" if ok else "primal infeasible" if infeasible else "not found",
            infeasible=infeasible,
            solve_ns=int(1e9 * seconds),
            iterations=int(iters),
        )


def _texts(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught]


def info_run_time(unit_s: float) -> StatsReader:
    """Stats of a solver whose extras hold ``info`` with ``run_time`` [unit_s] and ``iter``
    (ProxQP in us, PIQP in s, both with ``compute_timings``); the wall clock without it."""

    def read(extras: dict[str, Any], wall: float) -> tuple[float, int]:
        info = extras.get("info")
        return (wall, 0) if info is None else (unit_s * info.run_time, info.iter)

    return read


def extra_iterations(extras: dict[str, Any], wall: float) -> tuple[float, int]:
    """The wall clock and the ``iterations`` that a dual active-set solver reports (quadprog)."""
    return wall, int(np.ravel(extras["iterations"])[0]) if "iterations" in extras else 0


def status_is(key: str, status: str) -> InfeasibleReader:
    """Infeasibility read from ``extras[key]``: its status (or, for an ``info`` object, its
    ``status``) is named ``status`` (ProxQP and PIQP: "PROXQP_PRIMAL_INFEASIBLE",
    "PIQP_PRIMAL_INFEASIBLE" in ``info.status``)."""

    def read(extras: dict[str, Any], messages: list[str]) -> bool:
        value = extras.get(key)
        value = getattr(value, "status", value)
        return str(value).rsplit(".", 1)[-1] == status

    return read


def quadprog_inconsistent(extras: dict[str, Any], messages: list[str]) -> bool:
    """quadprog's "constraints are inconsistent, no solution": qpsolvers catches that
    ValueError, returns no extras and, for that error alone, gives no warning."""
    return not extras and not any("quadprog raised" in m for m in messages)
