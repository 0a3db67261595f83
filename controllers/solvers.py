"""QP solver back ends by name (METHODS.md 4.5), for  min 0.5 x^T P x + q^T x  s.t.  G x <= h.

A back end takes a built QP (anything with ``P, q, G, h``: ``qp_rows.CentralQP``
or ``qp_rows.DenseQP``) and returns a :class:`SolveResult`; it never raises for a
failed solve (``found`` is False). Names:

- ``osqp``: direct OSQP with a reused workspace: set up once, then, while the
  sparsity pattern is unchanged, ``update(q, u, Ax)`` and warm start.
- ``daqp``: direct ``daqp.solve`` on dense arrays (tiny per-robot QPs).
- ``clarabel``, ``proxqp``, ``quadprog``, ``piqp``: through ``qpsolvers.solve_problem``.
- ``cvxpy``: the independent reference formulation (cvxpy + Clarabel, 1e-10).

Tolerances: absolute and relative ``tol`` (default 1e-6) wherever the solver
takes them (``settings``). ``solve_ns`` is the solver's own reported time where
it reports one (OSQP setup/update + solve + polish, DAQP setup + solve,
Clarabel solve_time, ProxQP and PIQP run_time, cvxpy solver_stats), else the
wall clock that qpsolvers measures around the bare solver call (quadprog);
``SOLVE_TIME_SOURCE`` names which.
"""

from __future__ import annotations

import abc
import functools
import importlib
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from controllers.base import ControllerError

FloatArray = NDArray[np.float64]

# name -> pip package that brings it (all are project dependencies; see pyproject.toml)
PIP_PACKAGE = {
    "osqp": "osqp",
    "daqp": "daqp",
    "clarabel": "clarabel",
    "proxqp": "proxsuite",
    "quadprog": "quadprog",
    "piqp": "piqp",
    "cvxpy": "cvxpy",
}
SOLVE_TIME_SOURCE = {
    "osqp": "osqp info: setup or update + solve + polish time",
    "daqp": "daqp info: setup_time + solve_time",
    "clarabel": "clarabel result.solve_time",
    "proxqp": "proxqp info.run_time (compute_timings)",
    "quadprog": "qpsolvers wall clock around quadprog.solve_qp",
    "piqp": "piqp info.run_time (compute_timings)",
    "cvxpy": "cvxpy solver_stats.solve_time (Clarabel)",
}
_QPSOLVERS_BACKED = ("clarabel", "proxqp", "quadprog", "piqp")


@dataclass
class SolveResult:
    """Outcome of one solve: x (None when nothing usable came back) and diagnostics."""

    x: FloatArray | None
    found: bool
    status: str
    solve_ns: int = 0  # solver's own time [ns], see SOLVE_TIME_SOURCE
    iterations: int = 0
    setup: bool = True  # workspace set up anew (always, for cold back ends)
    extra: dict[str, Any] = field(default_factory=dict)


class Backend(abc.ABC):
    """A solver by name; ``settings`` are what it was given (recorded with timings)."""

    name: ClassVar[str] = ""
    reuses_workspace: ClassVar[bool] = False

    def __init__(self, tol: float = 1e-6) -> None:
        self.tol = float(tol)
        self.settings: dict[str, Any] = self._settings(self.tol)

    def _settings(self, tol: float) -> dict[str, Any]:
        return {}

    @abc.abstractmethod
    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        """Solve ``qp``. ``reuse``: the sparsity pattern equals the previous call's, so a
        workspace may be updated; ``warm_x``: a primal guess of the right size."""

    def reset(self) -> None:  # noqa: B027 - optional hook; cold back ends keep nothing
        """Drop any workspace kept between calls."""


def _csc(m: Any) -> sp.csc_matrix:
    return m if isinstance(m, sp.csc_matrix) else sp.csc_matrix(m)


def _dense(m: Any) -> FloatArray:
    return m.toarray() if sp.issparse(m) else np.ascontiguousarray(m, dtype=float)


class OSQPBackend(Backend):
    """Direct OSQP 1.x with workspace reuse (setup once; update q, u, Ax; warm start).

    OSQP gets the QP plus one decoupled variable e with cost e^2 / 2 and row e = 1,
    whose multiplier (-1) is always active: OSQP 1.1 prints "Polishing not needed"
    on stdout whenever polishing finds no active set, whatever ``verbose`` says
    (osqp/osqp#785), and a free-flying swarm has none. e leaves the solution of the
    rest unchanged and is dropped from x.
    """

    name = "osqp"
    reuses_workspace = True

    def __init__(self, tol: float = 1e-6) -> None:
        super().__init__(tol)
        import osqp

        self._osqp = osqp
        # once: OSQP() looks for its CUDA and MKL algebras (failed imports, ~0.3 ms) unless told
        self._algebra = osqp.default_algebra()
        self._solver: Any = None
        self._shape: tuple[int, int] | None = None

    def _settings(self, tol: float) -> dict[str, Any]:
        # polishing: an active-set refinement, so the rows that bind hold to ~1e-10
        return {
            "eps_abs": tol,
            "eps_rel": tol,
            "polishing": True,
            "max_iter": 20000,
            # OSQP's default interval 0 picks the rho-update interval from the measured
            # setup time, so iterates (and closed-loop runs) would depend on machine load;
            # a fixed interval keeps runs bit-for-bit repeatable.
            "adaptive_rho_interval": 25,
            "verbose": False,
        }

    def reset(self) -> None:
        self._solver = None
        self._shape = None

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        G = _csc(qp.G)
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
            P0 = _csc(qp.P)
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


class DAQPBackend(Backend):
    """Direct ``daqp.solve(H, f, A, bupper, blower, sense)`` on dense arrays."""

    name = "daqp"

    def __init__(self, tol: float = 1e-6) -> None:
        super().__init__(tol)
        import daqp

        self._solve = daqp.solve
        self._lower: dict[int, FloatArray] = {}
        self._sense: dict[int, NDArray[np.intc]] = {}

    def _settings(self, tol: float) -> dict[str, Any]:
        return {"primal_tol": tol}  # an active-set method: the dual side is exact to 1e-12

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
            P, G = _dense(P), _dense(G)
        x, _, flag, info = self._solve(P, qp.q, G, qp.h, lower, self._sense[m], **self.settings)
        ok = flag > 0
        return SolveResult(
            x=x if ok else None,
            found=ok,
            status=f"exitflag {flag}",
            solve_ns=int(1e9 * (info["setup_time"] + info["solve_time"])),
            iterations=int(info["iterations"]),
        )


class QpsolversBackend(Backend):
    """Any other solver through ``qpsolvers.solve_problem`` (cold: no workspace kept)."""

    def __init__(self, name: str, tol: float = 1e-6) -> None:
        self.name = name  # type: ignore[misc]
        super().__init__(tol)
        import qpsolvers

        self._qps = qpsolvers

    def _settings(self, tol: float) -> dict[str, Any]:
        return {
            "clarabel": {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol},
            # ProxQP's residuals are relative to |q|, which w1 = 1e4 (relax=l1) inflates;
            # its duality-gap check at tol / 10 keeps the objective within 1e-5 there.
            "proxqp": {
                "eps_abs": tol,
                "eps_rel": tol,
                "check_duality_gap": True,
                "eps_duality_gap_abs": tol / 10,
                "eps_duality_gap_rel": tol / 10,
                "compute_timings": True,
            },
            "piqp": {"eps_abs": tol, "eps_rel": tol, "compute_timings": True},
            "quadprog": {},  # dual active set, no tolerance to set
        }[self.name]

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        P, G = qp.P, qp.G
        if self.name not in self._qps.sparse_solvers:  # quadprog takes dense arrays only
            P, G = _dense(P), _dense(G)
        problem = self._qps.Problem(P, qp.q, G, qp.h)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # qpsolvers warns on failures; we report them
            sol = self._qps.solve_problem(problem, solver=self.name, **self.settings)
        ok = bool(sol.found) and sol.x is not None
        ex = sol.extras or {}
        info = ex.get("info")
        seconds, iters = sol.solve_time or 0.0, 0
        if self.name == "clarabel":
            seconds = ex.get("solve_time", seconds)
        elif self.name == "proxqp" and info is not None:
            seconds, iters = 1e-6 * info.run_time, info.iter  # proxsuite times are in us
        elif self.name == "piqp" and info is not None:
            seconds, iters = info.run_time, info.iter
        elif self.name == "quadprog" and "iterations" in ex:
            iters = int(np.ravel(ex["iterations"])[0])
        return SolveResult(
            x=np.asarray(sol.x) if ok else None,
            found=ok,
            status="found" if ok else "not found",
            solve_ns=int(1e9 * seconds),
            iterations=int(iters),
        )


class CvxpyBackend(Backend):
    """The reference: the same QP written in cvxpy, solved by Clarabel at 1e-10."""

    name = "cvxpy"

    def __init__(self, tol: float = 1e-6) -> None:
        super().__init__(tol)
        import cvxpy

        self._cp = cvxpy

    def _settings(self, tol: float) -> dict[str, Any]:
        t = min(tol, 1e-10)
        return {"tol_gap_abs": t, "tol_gap_rel": t, "tol_feas": t, "max_iter": 500}

    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        cp = self._cp
        x = cp.Variable(len(qp.q))
        objective = 0.5 * cp.quad_form(x, cp.psd_wrap(_csc(qp.P))) + qp.q @ x
        prob = cp.Problem(cp.Minimize(objective), [_csc(qp.G) @ x <= qp.h])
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
            solve_ns=int(1e9 * (stats.solve_time or 0.0)),
            iterations=int(stats.num_iters or 0),
        )


def installed() -> list[str]:
    """Solver names usable here (their package imports, or qpsolvers lists them)."""
    return list(_installed())


@functools.cache
def _installed() -> tuple[str, ...]:
    out = []
    for name in PIP_PACKAGE:
        if name in _QPSOLVERS_BACKED:
            import qpsolvers

            if name in qpsolvers.available_solvers:
                out.append(name)
        elif _importable(name):
            out.append(name)
    return tuple(out)


def _importable(module: str) -> bool:
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


def create(name: str, tol: float = 1e-6) -> Backend:
    """The back end ``name`` with tolerance ``tol``; unknown or missing names are errors."""
    if name not in PIP_PACKAGE:
        raise ControllerError(
            f"unknown solver {name!r}; known: {', '.join(PIP_PACKAGE)}; "
            f"installed: {', '.join(installed())}"
        )
    if name not in installed():
        import qpsolvers

        raise ControllerError(
            f"solver {name!r} is not installed (pip install {PIP_PACKAGE[name]}); installed: "
            f"{', '.join(installed())}; qpsolvers.available_solvers: "
            f"{', '.join(qpsolvers.available_solvers)}"
        )
    if name == "osqp":
        return OSQPBackend(tol)
    if name == "daqp":
        return DAQPBackend(tol)
    if name == "cvxpy":
        return CvxpyBackend(tol)
    return QpsolversBackend(name, tol)
