"""``osqp``: direct OSQP 1.x with a reused workspace (METHODS.md 4.5)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from controllers.solvers.backend import Backend, FloatArray, Solver, SolveResult, csc


class OSQPBackend(Backend):
    """Direct OSQP 1.x with workspace reuse (setup once; update q, u, Ax; warm start).

    While the sparsity pattern is unchanged (``reuse``), the workspace is updated with
    ``update(q, u, Ax)`` instead of set up anew. OSQP gets the QP plus one decoupled
    variable e with cost e^2 / 2 and row e = 1, whose multiplier (-1) is always active:
    OSQP 1.1 prints "Polishing not needed" on stdout whenever polishing finds no active
    set, whatever ``verbose`` says (osqp/osqp#785), and a free-flying swarm has none.
    e leaves the solution of the rest unchanged and is dropped from x.
    """

    module = "osqp"
    reuses_workspace = True

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import osqp

        self._osqp = osqp
        # once: OSQP() looks for its CUDA and MKL algebras (failed imports, ~0.3 ms) unless told
        self._algebra = osqp.default_algebra()
        self._solver: Any = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._solver = None
        self._shape = None

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        G = csc(qp.G)
        m, n = G.shape
        setup = not (reuse and self._solver is not None and self._shape == G.shape)
        q, u = np.append(qp.q, 0.0), np.append(qp.h, 1.0)
        if setup:
            self._solver = None  # a failed setup must not leave a stale workspace
            A = sp.csc_matrix(
                (
                    np.append(G.data, 1.0),
                    np.append(G.indices, m),
                    np.append(G.indptr, len(G.data) + 1),
                ),
                shape=(m + 1, n + 1),
            )
            P0 = csc(qp.P)
            P = sp.csc_matrix(
                (
                    np.append(P0.data, 1.0),
                    np.append(P0.indices, n),
                    np.append(P0.indptr, len(P0.data) + 1),
                ),
                shape=(n + 1, n + 1),
            )
            lower = np.append(np.full(m, -np.inf), 1.0)
            solver = self._osqp.OSQP(algebra=self._algebra)
            solver.setup(P, q, A, lower, u, **self.settings)
            self._solver, self._shape = solver, G.shape
            if warm_x is not None and len(warm_x) == n:
                solver.warm_start(x=np.append(warm_x, 1.0))
        else:
            self._solver.update(q=q, u=u, Ax=np.append(G.data, 1.0))
        res = self._solver.solve(raise_error=False)
        info = res.info
        ok = info.status_val == self._osqp.SolverStatus.OSQP_SOLVED
        prep = info.setup_time if setup else info.update_time
        return SolveResult(
            x=np.array(res.x[:n]) if ok else None,
            found=bool(ok),
            status=str(info.status),
            solve_ns=int(1e9 * (prep + info.solve_time + info.polish_time)),
            iterations=int(info.iter),
            setup=setup,
            extra={"status_polish": int(info.status_polish)},
        )
