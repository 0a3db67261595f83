"""QP solver back ends by name (METHODS.md 4.5), for  min 0.5 x^T P x + q^T x  s.t.  G x <= h.

Every solver is one :class:`Solver` entry of ``REGISTRY``: its name, the pip package
that brings it, its tolerance settings, where its solve time comes from, and the
back end class that calls it (one per module of this package):

- ``osqp``: direct OSQP with a reused workspace (``osqp_direct``): set up once,
  then, while the sparsity pattern is unchanged, ``update(q, u, Ax)`` and warm start.
- ``daqp``: direct ``daqp.solve`` on dense arrays (``daqp_direct``; tiny per-robot QPs).
- ``clarabel``: direct Clarabel on sparse matrices (``clarabel_direct``), which reports
  its iterations.
- ``highs``: direct HiGHS (``highs_direct``) on sparse matrices, which reports its
  iterations and its certificate of infeasibility.
- ``proxqp``, ``quadprog``, ``piqp``: through ``qpsolvers.solve_problem`` (``via_qpsolvers``).
- ``cvxpy``: the independent reference formulation (``cvxpy_reference``; cvxpy +
  Clarabel at 1e-10).

Tolerances: absolute and relative ``tol`` (default 1e-6) wherever the solver takes
them (``Backend.settings``). ``solve_ns`` is the solver's own reported time where it
reports one, else the wall clock that qpsolvers measures around the bare solver call
(quadprog); each entry's ``solve_time`` says which.
"""

from __future__ import annotations

import functools
from typing import Any

from controllers.base import ControllerError
from controllers.solvers.backend import Backend, Solver, SolveResult
from controllers.solvers.clarabel_direct import ClarabelBackend
from controllers.solvers.cvxpy_reference import CvxpyBackend
from controllers.solvers.daqp_direct import DAQPBackend
from controllers.solvers.highs_direct import HiGHSBackend
from controllers.solvers.osqp_direct import OSQPBackend
from controllers.solvers.via_qpsolvers import (
    QpsolversBackend,
    extra_iterations,
    info_run_time,
    quadprog_inconsistent,
    status_is,
)

__all__ = ["REGISTRY", "Backend", "SolveResult", "Solver", "create", "installed"]


def _clarabel_tols(tol: float) -> dict[str, Any]:
    return {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}


_SOLVERS = (
    Solver(
        name="osqp",
        package="osqp",
        backend=OSQPBackend,
        # polishing: an active-set refinement, so the rows that bind hold to ~1e-10.
        # adaptive_rho_interval: OSQP's default 0 picks the rho-update interval from the
        # measured setup time, so iterates (and closed-loop runs) would depend on machine
        # load; a fixed interval keeps runs bit-for-bit repeatable.
        # eps_prim_inf: OSQP's default 1e-4 certified warm-started l1 QPs, which are
        # feasible by construction, as infeasible; tol / 10 certifies only what is.
        settings=lambda tol: {
            "eps_abs": tol,
            "eps_rel": tol,
            "eps_prim_inf": tol / 10,
            "polishing": True,
            "max_iter": 20000,
            "adaptive_rho_interval": 25,
            "verbose": False,
        },
        solve_time="osqp info: setup or update + solve + polish time",
    ),
    Solver(
        name="daqp",
        package="daqp",
        backend=DAQPBackend,
        # an active-set method: the dual side is exact to 1e-12
        settings=lambda tol: {"primal_tol": tol},
        solve_time="daqp info: setup_time + solve_time",
    ),
    Solver(
        name="clarabel",
        package="clarabel",
        backend=ClarabelBackend,
        settings=_clarabel_tols,
        solve_time="clarabel result.solve_time",
    ),
    Solver(
        name="proxqp",
        package="proxsuite",
        backend=QpsolversBackend,
        # ProxQP's residuals are relative to |q|, which w1 = 1e4 (relax=l1) inflates;
        # its duality-gap check at tol / 10 keeps the objective within 1e-5 there.
        settings=lambda tol: {
            "eps_abs": tol,
            "eps_rel": tol,
            "check_duality_gap": True,
            "eps_duality_gap_abs": tol / 10,
            "eps_duality_gap_rel": tol / 10,
            "compute_timings": True,
        },
        solve_time="proxqp info.run_time (compute_timings)",
        read_stats=info_run_time(1e-6),  # proxsuite times are in us
        read_infeasible=status_is("info", "PROXQP_PRIMAL_INFEASIBLE"),
    ),
    Solver(
        name="quadprog",
        package="quadprog",
        backend=QpsolversBackend,
        settings=lambda tol: {},  # dual active set, no tolerance to set
        solve_time="qpsolvers wall clock around quadprog.solve_qp",
        read_stats=extra_iterations,
        read_infeasible=quadprog_inconsistent,
    ),
    Solver(
        name="piqp",
        package="piqp",
        backend=QpsolversBackend,
        settings=lambda tol: {"eps_abs": tol, "eps_rel": tol, "compute_timings": True},
        solve_time="piqp info.run_time (compute_timings)",
        read_stats=info_run_time(1.0),
        read_infeasible=status_is("info", "PIQP_PRIMAL_INFEASIBLE"),
    ),
    Solver(
        name="highs",
        package="highspy",
        backend=HiGHSBackend,
        settings=lambda tol: {
            "primal_feasibility_tolerance": tol,
            "dual_feasibility_tolerance": tol,
        },
        solve_time="wall clock around Highs.run",
    ),
    Solver(
        name="cvxpy",
        package="cvxpy",
        backend=CvxpyBackend,
        settings=lambda tol: {**_clarabel_tols(min(tol, 1e-10)), "max_iter": 500},
        solve_time="cvxpy solver_stats.solve_time (Clarabel)",
    ),
)
REGISTRY: dict[str, Solver] = {s.name: s for s in _SOLVERS}
"""Every solver by name; all are project dependencies (pyproject.toml)."""


def installed() -> list[str]:
    """Solver names usable here (their back end finds them), in ``REGISTRY`` order."""
    return list(_installed())


@functools.cache
def _installed() -> tuple[str, ...]:
    return tuple(name for name in REGISTRY if is_installed(name))


@functools.cache
def is_installed(name: str) -> bool:
    """Whether the registered solver ``name`` is usable here (its back end finds it). One
    solver's check imports its package alone: creating ``osqp`` does not import cvxpy
    (seconds per worker process)."""
    solver = REGISTRY[name]
    return solver.backend.available(solver)


def create(name: str, tol: float = 1e-6) -> Backend:
    """The back end ``name`` with tolerance ``tol``; unknown or missing names are errors."""
    solver = REGISTRY.get(name)
    if solver is None:
        raise ControllerError(
            f"unknown solver {name!r}; known: {', '.join(REGISTRY)}; "
            f"installed: {', '.join(installed())}"
        )
    if not is_installed(name):
        import qpsolvers

        raise ControllerError(
            f"solver {name!r} is not installed (pip install {solver.package}); installed: "
            f"{', '.join(installed())}; qpsolvers.available_solvers: "
            f"{', '.join(qpsolvers.available_solvers)}"
        )
    return solver.backend(solver, tol)
