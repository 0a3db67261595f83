"""What every QP solver back end shares: its registry entry, its result, its base class.

A back end solves  min 0.5 x^T P x + q^T x  s.t.  G x <= h  for a built QP (anything
with ``P, q, G, h``: ``qp_rows.CentralQP`` or ``qp_rows.DenseQP``) and returns a
:class:`SolveResult`; it never raises for a failed solve (``found`` is False). A solve
that did not find x is *infeasible* when the solver certified primal infeasibility
(``SolveResult.infeasible``), else it *failed* (iteration limit, inaccurate, numerical
trouble): METHODS.md 4.5.
"""

from __future__ import annotations

import abc
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
StatsReader = Callable[[dict[str, Any], float], tuple[float, int]]
"""(extras, wall [s]) -> (solve time [s], iterations), from a qpsolvers Solution's extras."""
InfeasibleReader = Callable[[dict[str, Any], list[str]], bool]
"""(extras, warnings) -> whether the solver certified primal infeasibility, from a qpsolvers
Solution's extras and the warnings qpsolvers gave while solving."""


@dataclass(frozen=True)
class Solver:
    """One QP solver as tubebench offers it: an entry of ``controllers.solvers.REGISTRY``.

    name: the ``--solver`` name (for a qpsolvers back end, qpsolvers' own name);
    package: the pip package that brings it; backend: the class that calls it;
    settings: its options for a tolerance tol (what ``Backend.settings`` records);
    solve_time: where ``SolveResult.solve_ns`` comes from; read_stats: for the
    qpsolvers back end, how solve time and iterations are read from the solution
    (default: qpsolvers' wall clock around the bare solver call, 0 iterations);
    read_infeasible: for the qpsolvers back end, how its certificate of primal
    infeasibility is read (default: never certified, every miss is a failure).
    """

    name: str
    package: str
    backend: type[Backend]
    settings: Callable[[float], dict[str, Any]]
    solve_time: str
    read_stats: StatsReader | None = None
    read_infeasible: InfeasibleReader | None = None


@dataclass
class SolveResult:
    """Outcome of one solve: x (None when nothing usable came back) and diagnostics."""

    x: FloatArray | None
    found: bool
    status: str
    solve_ns: int = 0  # solver's own time [ns], see Solver.solve_time
    iterations: int = 0
    setup: bool = True  # workspace set up anew (always, for cold back ends)
    infeasible: bool = False  # not found, and the solver certified primal infeasibility
    extra: dict[str, Any] = field(default_factory=dict)


class Backend(abc.ABC):
    """A solver's caller; ``settings`` are what it was given (recorded with timings).

    Subclasses set ``module`` (what must import for the solver to be installed) or
    override :meth:`available`, and implement :meth:`solve`.
    """

    module: ClassVar[str] = ""
    reuses_workspace: ClassVar[bool] = False

    def __init__(self, solver: Solver, tol: float = 1e-6) -> None:
        self.solver = solver
        self.name = solver.name
        self.tol = float(tol)
        self.settings: dict[str, Any] = solver.settings(self.tol)

    @classmethod
    def available(cls, solver: Solver) -> bool:
        """Whether ``solver`` can run here: the back end's ``module`` imports."""
        try:
            importlib.import_module(cls.module)
        except ImportError:
            return False
        return True

    @abc.abstractmethod
    def solve(
        self, qp: Any, *, reuse: bool = False, warm_x: FloatArray | None = None
    ) -> SolveResult:
        """Solve ``qp``. ``reuse``: the sparsity pattern equals the previous call's, so a
        workspace may be updated; ``warm_x``: a primal guess of the right size."""

    def reset(self) -> None:  # noqa: B027 - optional hook; cold back ends keep nothing
        """Drop any workspace kept between calls."""


def csc(m: Any) -> sp.csc_matrix:
    """``m`` as a CSC matrix (not copied if it is one)."""
    return m if isinstance(m, sp.csc_matrix) else sp.csc_matrix(m)


def dense(m: Any) -> FloatArray:
    """``m`` as a C-contiguous float array (sparse matrices densified)."""
    return m.toarray() if sp.issparse(m) else np.ascontiguousarray(m, dtype=float)
