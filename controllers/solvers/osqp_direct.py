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

    Slack columns with a linear cost (relax=l1: w1 = 1e4) are measured in units of that
    cost (:func:`slack_scale`): OSQP scales its cost by 1 / max |q|, which w1 would make
    1e-4, flattening the velocities' curvature until ADMM stalls (METHODS.md 4.5).
    ``infeasible``: OSQP's status is primal infeasible (its certificate, at
    eps_prim_inf); "primal infeasible inaccurate" counts as a failure.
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
        d = slack_scale(qp)
        P0, q0 = csc(qp.P), qp.q
        if d is not None:  # OSQP solves for z = x / d: G D, D P D, D q
            G, P0, q0 = _scale(G, None, d), _scale(P0, d, d), q0 * d
            if warm_x is not None and len(warm_x) == n:
                warm_x = warm_x / d
        q, u = np.append(q0, 0.0), np.append(qp.h, 1.0)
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
        status = self._osqp.SolverStatus
        ok = info.status_val == status.OSQP_SOLVED
        prep = info.setup_time if setup else info.update_time
        x = None
        if ok:
            x = np.array(res.x[:n]) if d is None else res.x[:n] * d
        return SolveResult(
            x=x,
            found=bool(ok),
            status=str(info.status),
            infeasible=info.status_val == status.OSQP_PRIMAL_INFEASIBLE,
            solve_ns=int(1e9 * (prep + info.solve_time + info.polish_time)),
            iterations=int(info.iter),
            setup=setup,
            extra={"status_polish": int(info.status_polish)},
        )


def _scale(m: sp.csc_matrix, rows: FloatArray | None, cols: FloatArray) -> sp.csc_matrix:
    """diag(rows) m diag(cols) with m's sparsity pattern and entry order (rows None: 1)."""
    data = m.data * np.repeat(cols, np.diff(m.indptr))
    if rows is not None:
        data = data * rows[m.indices]
    return sp.csc_matrix((data, m.indices, m.indptr), shape=m.shape)


def slack_scale(qp: Any) -> FloatArray | None:
    """Column scale d of the QP that OSQP is given (x = d z), or None for no scaling.

    d is 1 except on the QP's slack columns (``qp.slack_columns``) with a linear cost
    q_j > 1 (relax=l1), where d_j = 1 / q_j: the slack in units of its cost [cost], so
    that q is of the order of the velocities' 2 v_m. Without a linear slack cost
    (relax none, quadratic) OSQP gets the QP unchanged.
    """
    cols = getattr(qp, "slack_columns", None)
    if cols is None:
        return None
    cost = np.asarray(qp.q[cols], dtype=float)
    if not (cost > 1.0).any():
        return None
    d = np.ones(len(qp.q))
    d[cols] = np.where(cost > 1.0, 1.0 / np.maximum(cost, 1.0), 1.0)
    return d
