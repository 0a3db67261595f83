"""``daqp``: direct ``daqp.solve`` on dense arrays, for the tiny per-robot QPs (METHODS.md 4.5)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.solvers.backend import Backend, FloatArray, Solver, SolveResult, dense

DAQP_INFEASIBLE = -1  # DAQP's exit flag EXIT_INFEASIBLE (found, 1 and 2, are positive)


class DAQPBackend(Backend):
    """Direct ``daqp.solve(H, f, A, bupper, blower, sense)`` on dense arrays (cold).

    ``infeasible``: exit flag -1, DAQP's primal infeasibility (its active set certifies it).
    """

    module = "daqp"

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import daqp

        self._solve = daqp.solve
        self._lower: dict[int, FloatArray] = {}  # blower and sense per row count, kept
        self._sense: dict[int, NDArray[np.intc]] = {}

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        m = len(qp.h)
        lower = self._lower.get(m)
        if lower is None:
            lower = self._lower[m] = np.full(m, -1e30)
            self._sense[m] = np.zeros(m, dtype=np.intc)
        P, G = qp.P, qp.G
        if not (type(P) is np.ndarray and type(G) is np.ndarray):
            P, G = dense(P), dense(G)
        x, _, flag, info = self._solve(P, qp.q, G, qp.h, lower, self._sense[m], **self.settings)
        ok = flag > 0
        return SolveResult(
            x=x if ok else None,
            found=ok,
            status=f"exitflag {flag}",
            infeasible=flag == DAQP_INFEASIBLE,
            solve_ns=int(1e9 * (info["setup_time"] + info["solve_time"])),
            iterations=int(info["iterations"]),
        )
