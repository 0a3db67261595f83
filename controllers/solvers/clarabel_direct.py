"""``clarabel``: direct Clarabel on sparse matrices (METHODS.md 4.5).

Called directly rather than through qpsolvers because qpsolvers' Clarabel solution
carries neither the iteration count nor more than the status, and converts dense
matrices with a warning on every call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from controllers.solvers.backend import Backend, FloatArray, Solver, SolveResult, csc


class ClarabelBackend(Backend):
    """``clarabel.DefaultSolver(triu(P), q, G, h, [NonnegativeCone(m)])`` (cold).

    found: status ``Solved``; ``infeasible``: status ``PrimalInfeasible`` (its
    certificate); every other status (``AlmostSolved``, ``MaxIterations``, ...) failed.
    Clarabel reads the upper triangle of P only, so that is what it is given.
    """

    module = "clarabel"

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import clarabel

        self._clarabel = clarabel
        self._options = clarabel.DefaultSettings()
        self._options.verbose = False
        for key, value in self.settings.items():
            setattr(self._options, key, value)

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        cl = self._clarabel
        h = np.asarray(qp.h, dtype=float)
        q = np.asarray(qp.q, dtype=float)
        P = sp.triu(csc(qp.P), format="csc")
        cones = [cl.NonnegativeConeT(len(h))]
        result = cl.DefaultSolver(P, q, csc(qp.G), h, cones, self._options).solve()
        status = result.status
        ok = status == cl.SolverStatus.Solved
        return SolveResult(
            x=np.array(result.x) if ok else None,
            found=ok,
            status=str(status),
            infeasible=status == cl.SolverStatus.PrimalInfeasible,
            solve_ns=int(1e9 * result.solve_time),
            iterations=int(result.iterations),
        )
