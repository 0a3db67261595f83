"""The checks a scenario passes before it runs (METHODS.md 2.9): the controller's
parameters, the integration step against r_s, and Assumptions 2 and 3 for a start.

Each failure is a :class:`ScenarioError` (or a ``ControllerError`` for a parameter)
naming the robots, the parameter or the step at fault; :func:`step_problem` returns its
message instead, for the caller to raise or warn. :func:`run_steps` is the one place
that resolves a run's dt and t_max from the scenario and the values given.
"""

from __future__ import annotations

import inspect
import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import controllers
from bench.errors import UsageError
from controllers.base import name_robots

if TYPE_CHECKING:
    from bench.sim.scenario import Scenario
    from tube import Tube, Tube3D


class ScenarioError(ValueError):
    """A scenario that cannot be built; the message names the robots or parameter at fault."""


def check_controller_params(name: str, params: dict[str, Any]) -> None:
    """ControllerError naming the parameters that controller ``name``'s class cannot take.

    A class whose ``__init__`` takes ``**params`` checks them itself (the built-ins
    list the accepted ones); otherwise its signature says what it accepts.
    """
    cls = controllers.get_class(name)
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):  # pragma: no cover - a C-level __init__
        return
    kinds = {p.kind for p in sig.parameters.values()}
    if inspect.Parameter.VAR_KEYWORD in kinds:
        return
    accepted = [
        p
        for p, spec in sig.parameters.items()
        if p not in ("self", "tube", "r_s", "r_a")
        and spec.kind in (spec.POSITIONAL_OR_KEYWORD, spec.KEYWORD_ONLY)
    ]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = f"accepted: {', '.join(accepted)}" if accepted else "it takes none"
        raise controllers.ControllerError(
            f"controller {name!r} has no parameter {', '.join(unknown)}; {takes}"
        )


class RunSteps(NamedTuple):
    """The integration step dt and the horizon t_max of a run [s]."""

    dt: float
    t_max: float

    @property
    def steps(self) -> int:
        """The most steps the run takes: t_max / dt rounded up (a relative 1e-9 below an
        integer counts as that integer), at least one (METHODS.md 3)."""
        return max(1, math.ceil(self.t_max / self.dt - 1e-9))


def run_steps(sc: Scenario, dt: float | None = None, t_max: float | None = None) -> RunSteps:
    """dt and t_max [s] of a run of ``sc``: those given, None the scenario's (METHODS.md 2.9).

    UsageError unless both are positive, finite seconds. Every caller resolves them here:
    the runner, the safety cells' keys, the step check and ``simulate``'s memory estimate.
    """
    dt_s = float(sc.dt if dt is None else dt)
    t_max_s = float(sc.t_max if t_max is None else t_max)
    if not (math.isfinite(dt_s) and dt_s > 0 and math.isfinite(t_max_s) and t_max_s > 0):
        raise UsageError(
            f"dt and t_max must be positive seconds, got dt={dt_s!r}, t_max={t_max_s!r}"
        )
    return RunSteps(dt_s, t_max_s)


def step_problem(sc: Scenario, dt: float | None = None) -> str | None:
    """Why the integration step is too coarse for ``sc``, or None if it is not.

    In one step of ``dt`` [s] (None: the scenario's, ``run_steps``) the fastest robot
    moves v_m dt; beyond r_s it can cross another robot's safety disc or the wall between
    two recorded states, unseen by the metrics (METHODS.md 3). Returns the message, for
    the caller to raise or warn (``bench.commands.checks.check_step`` does either).
    """
    dt = run_steps(sc, dt).dt
    step = float(np.max(sc.v_max)) * dt
    if step <= sc.r_s:
        return None
    return (
        f"dt = {dt:g} s lets the fastest robot (v_m = {float(np.max(sc.v_max)):g} m/s) move "
        f"{step:.4g} m per step, more than r_s = {sc.r_s:g} m, so collisions and exits "
        f"between steps go unseen; use dt <= {sc.r_s / float(np.max(sc.v_max)):.4g} s"
    )


def tube_faults(t: Tube | Tube3D, p: NDArray[np.float64], r_s: float) -> NDArray[np.bool_]:
    """Robots breaking Assumption 2: not inside with margin r_s, or l(p) >= 0."""
    return ~np.asarray(t.contains(p, margin=r_s), dtype=bool) | (
        np.asarray(t.length_to_finish(p)) >= 0
    )


def close_pairs(p: NDArray[np.float64], r_s: float) -> NDArray[np.intp]:
    """Pairs (i < j) with |p_i - p_j| <= 2 r_s, by KD-tree (Assumption 3 broken)."""
    pairs = cKDTree(p).query_pairs(2.0 * r_s, output_type="ndarray")
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs


def check_assumptions(t: Tube | Tube3D, p: NDArray[np.float64], r_s: float, name: str = "") -> None:
    """Raise ScenarioError naming the robots if a start breaks Assumption 2 or 3.

    Assumption 2: every robot inside the tube with its safety disc
    (``t.contains(p, margin=r_s)``) and behind the finishing line (l(p) = s - L < 0,
    eq. arrivialairway). Assumption 3: every pair farther apart than 2 r_s.
    """
    where = f"scenario {name!r}: " if name else ""
    frame = t.project(p)
    behind = np.flatnonzero(np.asarray(frame.s) < 0)
    if behind.size:
        raise ScenarioError(
            f"{where}robots behind the start of the tube (Assumption 2): "
            f"{name_robots(behind, p)}; {np.round(-np.asarray(frame.s)[behind[:5]], 4).tolist()} m "
            "before its first cross section"
        )
    inside = np.asarray(t.contains(p, margin=r_s), dtype=bool)
    bad = np.flatnonzero(~inside)
    if bad.size:
        dist = np.asarray(t.boundary_distance(p[bad]))
        raise ScenarioError(
            f"{where}robots not inside the tube with their safety disc r_s = {r_s} m "
            f"(Assumption 2): {name_robots(bad, p)}; boundary distances "
            f"{np.round(dist[:5], 4).tolist()} m"
        )
    ell = np.asarray(t.length_to_finish(p))
    bad = np.flatnonzero(ell >= 0)
    if bad.size:
        raise ScenarioError(
            f"{where}robots on or beyond the finishing line (l = s - L >= 0, Assumption 2): "
            f"{name_robots(bad, p)}; l = {np.round(ell[bad[:5]], 4).tolist()} m"
        )
    pairs = close_pairs(p, r_s)
    if len(pairs):
        gap = p[pairs[:, 0]] - p[pairs[:, 1]]
        d = np.hypot(*gap.T) if p.shape[1] == 2 else np.sqrt(np.sum(gap * gap, axis=1))
        listed = ", ".join(
            f"robots {i} and {j} at {d_ij:.4g} m"
            for (i, j), d_ij in zip(pairs[:5], d, strict=False)
        )
        more = f" and {len(pairs) - 5} more pairs" if len(pairs) > 5 else ""
        raise ScenarioError(
            f"{where}robots not farther apart than 2 r_s = {2 * r_s} m (Assumption 3): "
            f"{listed}{more}"
        )
