"""The robustness sweep (METHODS.md 3.2): closed-loop runs under one disturbance at a time.

Axes (``AXES``), each a family of robot models with every other disturbance at zero:
sensing noise sigma (with the chosen noise model), latency tau_d, dropout p, control
period T_c (at the fine integration step ``fine_dt``: the step-size study), the
first-order lag tau, and the acceleration limit a_max of the double integrator (tau
= 0). Every controller runs with every relaxation form it has, over seeds 0..N-1
(seed 0 the preset's start; the seed also draws the noise and dropouts). The ideal
robot at the scenario's dt is every axis's reference (level 0). Rows go to
``robustness.csv`` (``bench.tables.schema.ROBUSTNESS``: safety.csv's columns with dt in the
key), resumable like every sweep.

The margin search (:func:`margin_cells`): for each CBF configuration and disturbance
level, the robust margins delta of a grid are tried in increasing order, a round at
a time, until one keeps every seed free of violations (``bench.robustness.summary``
reads the answer). Each round's cells are the next delta of every group not yet
settled, so the smallest such delta of the grid is found without assuming that a
larger delta is safer, and a rerun resumes from the file.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import pandas as pd

from bench import defaults
from bench.safety.cells import SafetyCell
from bench.sim.robots import RobotModel
from bench.tables.schema import NA, ROBUSTNESS, Table
from controllers import ControllerError
from controllers.base import DISTRIBUTED
from controllers.defaults import RELAX_MODES


@dataclass(frozen=True)
class Axis:
    """One disturbance axis: its name (the CLI option without --), unit and label."""

    name: str
    unit: str
    label: str

    def model(self, level: float, noise_model: str = "shared") -> RobotModel:
        """The robot model at ``level`` of this axis, every other disturbance at zero."""
        level = float(level)
        if self.name == "sensing-noise":
            return RobotModel(sensing_noise_m=level, noise_model=noise_model)
        if self.name == "latency":
            return RobotModel(latency_s=level)
        if self.name == "dropout":
            return RobotModel(dropout=level)
        if self.name == "control-period":
            return RobotModel(control_period_s=level)
        if self.name == "tau":
            return RobotModel(robot_model="first-order", tau_s=level)
        return RobotModel(robot_model="double", a_max_mps2=level)


AXES = {
    a.name: a
    for a in (
        Axis("sensing-noise", "m", "sensing noise sigma [m]"),
        Axis("latency", "s", "latency tau_d [s]"),
        Axis("dropout", "-", "dropout probability p"),
        Axis("control-period", "s", "control period T_c [s]"),
        Axis("tau", "s", "first-order lag tau [s]"),
        Axis("a-max", "m/s^2", "acceleration limit a_max [m/s^2]"),
    )
}


@dataclass
class RobustnessCell(SafetyCell):
    """A :class:`bench.safety.SafetyCell` into ``robustness.csv``, with ``dt`` in its key."""

    table: ClassVar[Table] = ROBUSTNESS


# -- what a sweep runs ------------------------------------------------------------------


@dataclass(frozen=True)
class RobustnessPlan:
    """A robustness sweep: scenarios, controllers with their relaxation forms, levels per
    axis, noise model, fine step of the control-period axis [s], seeds 0..N-1, horizon
    (None: the scenario's) and the margins of the margin search (empty: none)."""

    scenarios: tuple[str, ...] = defaults.ROBUSTNESS_SCENARIOS
    controllers: tuple[str, ...] = defaults.CONTROLLERS
    relax: tuple[str, ...] = RELAX_MODES
    levels: dict[str, tuple[float, ...]] = field(
        default_factory=lambda: dict(defaults.ROBUSTNESS_LEVELS)
    )
    noise_model: str = "shared"
    fine_dt: float = defaults.ROBUSTNESS_FINE_DT
    seeds: int = defaults.ROBUSTNESS_SEEDS
    t_max: float | None = None
    margins: tuple[float, ...] = ()


def variants(plan: RobustnessPlan) -> list[tuple[str, str | None]]:
    """(controller, relax) of every configuration run: each relaxation of ``plan.relax``
    (empty: its default only) of the controllers that have one; None for a controller
    without a relax parameter (the APF)."""
    from bench.sim import scenarios

    probe = scenarios.get(plan.scenarios[0])
    out: list[tuple[str, str | None]] = []
    for name in plan.controllers:
        own = probe.controller(name).describe().get("relax")
        forms = plan.relax or (own,)
        out += [(name, r) for r in forms] if own is not None else [(name, None)]
    return out


def axis_points(plan: RobustnessPlan) -> list[tuple[RobotModel, float | None]]:
    """(robot model, dt) of every point: the ideal reference, then each axis's levels."""
    points: list[tuple[RobotModel, float | None]] = [(RobotModel(), None)]
    for name, levels in plan.levels.items():
        axis = AXES[name]
        for level in levels:
            if name == "control-period":
                fine = abs(level - plan.fine_dt) <= 1e-12 * plan.fine_dt
                model = RobotModel() if fine else axis.model(level)
                points.append((model, plan.fine_dt))
            else:
                points.append((axis.model(level, plan.noise_model), None))
    return points


def check_plan(plan: RobustnessPlan) -> None:
    """UsageError naming the option before any run: a latency that is not a multiple of a
    scenario's dt, a control period not a multiple of the fine step."""
    from bench.sim import scenarios

    for sc_name in plan.scenarios:
        dt = scenarios.get(sc_name).dt
        for model, fine in axis_points(plan):
            model.check(dt if fine is None else fine)


def _fits(controller: str, model: RobotModel) -> bool:
    """Per-observer noise needs a distributed call (``RobotModel.check``)."""
    noisy = model.sensing_noise_m > 0 and model.noise_model == "per-observer"
    return not noisy or DISTRIBUTED in _modes(controller)


@functools.lru_cache(maxsize=64)
def _modes(controller: str) -> tuple[str, ...]:
    import controllers

    return tuple(controllers.get_class(controller).modes)


def robustness_cells(plan: RobustnessPlan, margin: float | None = None) -> list[RobustnessCell]:
    """Every cell of the axis sweep (margin None: each controller's default), costliest
    first; a controller that cannot take a model (cbf-central with per-observer noise)
    is left out of that point."""
    cells: list[RobustnessCell] = []
    for model, dt in axis_points(plan):
        for controller, relax in variants(plan):
            if not _fits(controller, model):
                continue
            for sc_name in plan.scenarios:
                cells += [
                    RobustnessCell(
                        sc_name,
                        controller,
                        seed,
                        relax=relax,
                        margin=margin,
                        t_max=plan.t_max,
                        robot=model,
                        dt=dt,
                    )
                    for seed in range(plan.seeds)
                ]
    return sorted(cells, key=_cost, reverse=True)


_COST = {"apf": 1.0, "cbf-central": 2.0, "cbf-distributed": 1.5}  # rough, for packing
# a 3-D scenario's disturbed runs stay in the python loop (METHODS.md 3.3): several
# times a 2-D run
_COST_3D = 5.0


def _cost(cell: RobustnessCell) -> float:
    from bench.sim import scenarios

    fine = 10.0 if cell.dt is not None else 1.0
    three_d = scenarios.is_3d(cell.scenario)
    scen = 2.0 if cell.scenario == "paper-sine" else _COST_3D if three_d else 1.0
    return _COST.get(cell.controller, 2.0) * fine * scen


def left_out(plan: RobustnessPlan) -> list[str]:
    """Points left out because a controller cannot take them, as text (for the output)."""
    out = []
    for model, _ in axis_points(plan):
        for controller, _relax in variants(plan):
            if not _fits(controller, model):
                out.append(f"{controller} at sensing noise {model.sensing_noise_m:g} m")
    return sorted(set(out))


# -- the margin search ----------------------------------------------------------------------


def margin_cells(plan: RobustnessPlan, done: pd.DataFrame) -> list[RobustnessCell]:
    """The next round of the margin search, given the rows in ``robustness.csv``.

    For each CBF configuration at each point of the axis sweep, the margins
    0 < plan.margins are tried in order (0: the sweep's own rows): a margin whose seeds
    are all in ``done`` with no violation settles the group; one with a violation moves
    it to the next margin; the first margin with seeds missing is this round's. A
    margin too large for a scenario (ControllerError) ends its group unsettled.
    """
    base = [c for c in robustness_cells(plan) if c.relax is not None]
    groups: dict[tuple[Any, ...], list[RobustnessCell]] = {}
    for c in base:
        groups.setdefault(_group(c), []).append(c)
    violations = _violations_by_cell(done)
    todo: list[RobustnessCell] = []
    for cells in groups.values():
        for delta in (0.0, *plan.margins):
            trial = [replace(c, margin=float(delta)) for c in cells]
            try:
                texts = [_text(c) for c in trial]
            except ControllerError:
                break  # this margin does not fit the scenario: no larger one does
            if any(t not in violations for t in texts):
                todo += trial
                break
            if not any(violations[t] for t in texts):
                break  # settled: violation-free over every seed
    return sorted(todo, key=_cost, reverse=True)


def _group(c: RobustnessCell) -> tuple[Any, ...]:
    return (c.scenario, c.controller, c.relax, c.pairs, c.robot, c.dt)


def _text(cell: RobustnessCell) -> str:
    from bench.tables import schema

    return schema.cell_key_strings([cell.key()], ROBUSTNESS)[0]


def _violations_by_cell(df: pd.DataFrame) -> dict[str, bool]:
    """Cell-key text -> whether that run had a violation step."""
    from bench.tables import schema

    if df.empty:
        return {}
    texts = schema.key_strings(df, ROBUSTNESS.cell_key)
    return dict(zip(texts, (df["violation_steps"] > 0).tolist(), strict=True))


def plan_levels(given: dict[str, Sequence[float] | None]) -> dict[str, tuple[float, ...]]:
    """The levels per axis: the axes given (any given: only those), else the default grid."""
    chosen = {k: tuple(float(x) for x in v) for k, v in given.items() if v}
    return chosen or dict(defaults.ROBUSTNESS_LEVELS)


def config_text(controller: str, relax: str) -> str:
    """'apf', 'cbf-central none': a configuration as tables and legends name it."""
    return controller if relax in (NA, "", None) else f"{controller} {relax}"
