"""``cvxpy``: the independent reference the QP tests check against (METHODS.md 4.5)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from controllers.solvers.backend import Backend, FloatArray, Solver, SolveResult, csc


class CvxpyBackend(Backend):
    """The same QP written in cvxpy (its own formulation), solved by Clarabel."""

    module = "cvxpy"

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import cvxpy

        self._cp = cvxpy

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        cp = self._cp
        x = cp.Variable(len(qp.q))
        objective = 0.5 * cp.quad_form(x, cp.psd_wrap(csc(qp.P))) + qp.q @ x
        prob = cp.Problem(cp.Minimize(objective), [csc(qp.G) @ x <= qp.h])
        t0 = time.perf_counter_ns()
        try:
            prob.solve(solver=cp.CLARABEL, **self.settings)
        except cp.error.SolverError as exc:
            return SolveResult(None, False, f"solver error: {exc}", time.perf_counter_ns() - t0)
        ok = prob.status == cp.OPTIMAL and x.value is not None
        stats = prob.solver_stats
        return SolveResult(
            x=np.asarray(x.value) if ok else None,
            found=ok,
            status=str(prob.status),
            infeasible=prob.status == cp.INFEASIBLE,
            solve_ns=int(1e9 * (stats.solve_time or 0.0)),
            iterations=int(stats.num_iters or 0),
        )
