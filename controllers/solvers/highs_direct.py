"""``highs``: direct HiGHS (``highspy``) on sparse matrices (METHODS.md 4.5).

Called directly rather than through qpsolvers because qpsolvers' HiGHS solution carries
neither the iteration count nor the model status (so no certificate of infeasibility),
and builds a new ``Highs`` object, which prints HiGHS's banner, on every call.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import scipy.sparse as sp

from controllers.solvers.backend import Backend, FloatArray, Solver, SolveResult, csc


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """File descriptor 1 sent to /dev/null: HiGHS prints its banner from C on the first
    ``Highs()`` of a process, before any option can turn its output off."""
    try:
        fd = os.dup(1)
    except OSError:  # no stdout to protect
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


class HiGHSBackend(Backend):
    """One ``highspy.Highs`` object, a new model per solve (cold: HiGHS's QP solver
    takes no warm start from qpsolvers' side either).

    found: model status ``kOptimal``; ``infeasible``: ``kInfeasible`` (its certificate);
    every other status failed. HiGHS reads the lower triangle of P (column-wise), so that
    is what it is given. solve time: the wall clock around ``Highs.run`` (HiGHS's own run
    clock accumulates over the object's life).
    """

    module = "highspy"

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        super().__init__(solver, tol)
        import highspy

        self._hs = highspy
        with _quiet_stdout():
            self._highs = highspy.Highs()
        self._highs.setOptionValue("output_flag", False)
        for key, value in self.settings.items():
            self._highs.setOptionValue(key, value)

    def _model(self, qp: Any) -> Any:
        hs = self._hs
        G = csc(qp.G)
        h = np.asarray(qp.h, dtype=float)
        q = np.asarray(qp.q, dtype=float)
        n, m = len(q), len(h)
        lp = hs.HighsLp()
        lp.num_col_, lp.num_row_ = n, m
        lp.col_cost_ = q
        lp.col_lower_ = np.full(n, -hs.kHighsInf)
        lp.col_upper_ = np.full(n, hs.kHighsInf)
        lp.row_lower_ = np.full(m, -hs.kHighsInf)
        lp.row_upper_ = h
        lp.a_matrix_.format_ = hs.MatrixFormat.kColwise
        lp.a_matrix_.start_ = G.indptr
        lp.a_matrix_.index_ = G.indices
        lp.a_matrix_.value_ = G.data
        lower = sp.tril(csc(qp.P), format="csc")
        lower.sort_indices()
        hessian = hs.HighsHessian()
        hessian.dim_ = n
        hessian.format_ = hs.HessianFormat.kTriangular
        hessian.start_ = lower.indptr
        hessian.index_ = lower.indices
        hessian.value_ = lower.data
        model = hs.HighsModel()
        model.lp_ = lp
        model.hessian_ = hessian
        return model

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        hs, highs = self._hs, self._highs
        highs.clearModel()
        highs.passModel(self._model(qp))
        t0 = time.perf_counter_ns()
        highs.run()
        elapsed = time.perf_counter_ns() - t0
        status = highs.getModelStatus()
        ok = status == hs.HighsModelStatus.kOptimal
        x = np.array(highs.getSolution().col_value, dtype=float) if ok else None
        if x is not None and (len(x) != len(qp.q) or not np.all(np.isfinite(x))):
            x, ok = None, False
        return SolveResult(
            x=x,
            found=ok,
            status=str(status),
            infeasible=status == hs.HighsModelStatus.kInfeasible,
            solve_ns=int(elapsed),
            iterations=int(highs.getInfo().qp_iteration_count),
        )
