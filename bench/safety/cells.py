"""The seeded safety sweep: closed-loop runs per (scenario, controller, seed) -> ``safety.csv``.

The closed loop is chaotic (a 1e-12 m change of a start moves minimum distances
by about 0.01 m), so one run's minimum distance is one sample. Each cell runs
one seed: seed 0 is the unperturbed preset (the paper's start), seed n > 0 is
``scenario.perturbed(n)``: every start jittered uniformly in a disc of 5 cm
(``numpy.random.default_rng(n)``), redrawn where it would break Assumption 2
(inside with its safety disc, behind the finishing line) or 3 (pairs farther
apart than 2 r_s). ``bench.safety.summary.summarize_safety`` gives the mean, a 95 %
interval and the worst and best seed.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from bench import defaults
from bench.environment import git_commit, hostname, utc_timestamp
from bench.errors import UsageError
from bench.safety.summary import series_texts
from bench.sim import robots
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import run_steps
from bench.tables.schema import SAFETY, Table, cell_key_frame, controller_key
from bench.tables.settings import (
    NOT_A_SETTING,
    cell_settings,
    scenario_hash,
    to_columns,
)
from bench.tables.sweep import with_impls

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario

# metrics.json entry of each safety column (runner.run); "total" is the swarm size, and
# "cbf_order" the controller's ``order`` (a column of its own name: the settings JSON keeps
# the parameter ``order``).
METRIC_OF = {"total": "robots", "cbf_order": "order"}
# a column's value where metrics.json has no entry: a controller without ``order`` in its
# describe() (the APFs) is velocity-level
METRIC_DEFAULT = {"cbf_order": 1}


def seed_scenario(name: str, seed: int) -> Scenario:
    """Scenario ``name`` for ``seed``: 0 the preset itself, n > 0 ``perturbed(n)``."""
    from bench.sim import scenarios

    return scenarios.get(name).perturbed(int(seed))


@dataclass
class SafetyCell:
    """One closed-loop run: scenario, controller (with impl, solver, relax, gammas,
    margin, pairs), robot and sensing model, seed.

    None means the controller's default (resolved by :meth:`key` from
    ``controller.describe()``); params: further controller parameters. t_max:
    horizon [s], default the scenario's. robot: the robot and sensing model
    (``bench.sim.robots``; the ideal robot by default), whose settings are key columns.
    :meth:`settings` is everything that changes the row (``bench.tables.settings``): a field
    added here joins it by itself.
    """

    scenario: str
    controller: str
    seed: int = 0
    impl: str | None = None
    solver: str | None = None
    relax: str | None = None
    gamma_m: float | None = None
    gamma_t: float | None = None
    margin: float | None = None
    pairs: str | None = None  # cbf-central's pair form (METHODS.md 4.3)
    # recorded one by one through the controller's settings (bench.tables.settings)
    params: dict[str, Any] = field(default_factory=dict, metadata=NOT_A_SETTING)
    t_max: float | None = None
    dt: float | None = None  # integration step [s]; None: the scenario's
    # its settings are key columns (RobotModel.settings)
    robot: RobotModel = field(default=robots.IDEAL, metadata=NOT_A_SETTING)
    _key: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)
    _settings: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)

    def controller_params(self) -> dict[str, Any]:
        out = {c: getattr(self, c) for c in SAFETY.config if getattr(self, c) is not None}
        return {**out, **self.params}

    table: ClassVar[Table] = SAFETY  # the result table of the cell's rows

    def _resolve(self) -> None:
        params = tuple(sorted(self.controller_params().items()))
        sc, ctrl = _probe(self.scenario, self.controller, params)
        dt, t_max = run_steps(sc, self.dt, self.t_max)
        key = {
            "scenario": self.scenario,
            "controller": self.controller,
            **controller_key(ctrl.describe(), self.table),
            **self.robot.settings(dt),
            "dt": dt,
            "seed": int(self.seed),
        }
        self._key = {c: key[c] for c in self.table.cell_key}
        resolved = {
            **self._key,
            "dt": dt,
            "t_max": t_max,
            "scenario_hash": scenario_hash(sc),
        }
        self._settings = cell_settings(self, resolved, ctrl, self.controller_params())

    def key(self) -> dict[str, Any]:
        if self._key is None:
            self._resolve()
        return dict(self._key or {})

    def settings(self) -> dict[str, Any]:
        """Every setting of the run (``bench.tables.settings``): key, dt, t_max, scenario hash,
        the controller's settings and any other field."""
        if self._settings is None:
            self._resolve()
        return dict(self._settings or {})

    def run(self) -> list[dict[str, Any]]:
        return run_safety_cell(self)


def run_safety_cell(cell: SafetyCell) -> list[dict[str, Any]]:
    """One ``safety.csv`` row: ``runner.run`` on the seeded scenario."""
    from bench.sim import runner

    sc = seed_scenario(cell.scenario, cell.seed)
    ctrl = sc.controller(cell.controller, **cell.controller_params())
    res = runner.run(sc, ctrl, dt=cell.dt, t_max=cell.t_max, robot=cell.robot)
    return [measured_row(cell, res.metrics)]


def _probe(scenario: str, controller: str, params: tuple[tuple[str, Any], ...]) -> tuple[Any, Any]:
    """The scenario and the controller with ``params`` that a cell's key and settings are
    read from; cached for presets (a sweep keys thousands of cells on a few
    configurations), read anew for a TOML file (it may change between calls)."""
    from bench.sim import scenarios

    if str(scenario).endswith(".toml"):
        sc = scenarios.get(scenario)
        return sc, sc.controller(controller, **dict(params))
    return _preset_probe(scenario, controller, params)


@functools.lru_cache(maxsize=256)
def _preset_probe(
    scenario: str, controller: str, params: tuple[tuple[str, Any], ...]
) -> tuple[Any, Any]:
    from bench.sim import scenarios

    sc = scenarios.get(scenario)
    return sc, sc.controller(controller, **dict(params))


def measured_row(cell: SafetyCell, metrics: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """A result row of ``cell.table``: the cell's key and settings, each measure from the
    run's metrics.json content (``extra`` where given), where and when it was measured."""
    table = cell.table
    row: dict[str, Any] = {**cell.key(), **to_columns(cell.settings(), table)}
    for col in table.measures:
        name = METRIC_OF.get(col, col)
        if col in extra:
            row[col] = extra[col]
        else:
            row[col] = metrics[name] if name in metrics else METRIC_DEFAULT[col]
    row.update(commit=git_commit(), host=hostname(), timestamp=utc_timestamp())
    return row


def safety_cells(
    *,
    scenarios_: list[str],
    controllers_: list[str],
    seeds: int = defaults.SAFETY_SEEDS,
    solvers: list[str] | None = None,
    relax: list[str] | None = None,
    gamma_m: list[float] | None = None,
    gamma_t: list[float] | None = None,
    t_max: float | None = None,
    params: dict[str, dict[str, Any]] | None = None,
    impls: list[str] | None = None,
    robot: RobotModel = robots.IDEAL,
    margin: list[float] | None = None,
    pairs: list[str] | None = None,
) -> list[SafetyCell]:
    """The cells of ``tubebench safety``: scenarios x controllers x variants x seeds 0..N-1.

    solvers, relax, gamma_m, gamma_t apply to the controllers whose describe() has
    that parameter (the CBF-QPs; margin too), impls to the controllers that have that
    impl (``bench.tables.sweep.with_impls``: a controller with none of them is left out); None
    keeps each controller's default. pairs: cbf-central's pair forms (METHODS.md 4.3); a
    controller without one is a UsageError. robot: the robot and sensing model of every
    cell.
    """
    from bench.sim import scenarios

    params = params or {}
    if not scenarios_:
        return []
    probe = scenarios.get(scenarios_[0])
    cells: list[SafetyCell] = []
    for name in controllers_:
        impl_axis = [impl for _, impl in with_impls([name], impls)]
        if not impl_axis:
            continue
        extra = dict(params.get(name, {}))
        desc = probe.controller(name, **extra).describe()
        if pairs and "pairs" not in desc:
            raise UsageError(
                f"pairs {','.join(pairs)}: controller {name} has no pair form (only "
                "cbf-central has one, METHODS.md 4.3): run the pair forms on cbf-central "
                "alone (--controllers cbf-central)"
            )
        given = {
            "solver": solvers,
            "relax": relax,
            "gamma_m": gamma_m,
            "gamma_t": gamma_t,
            "margin": margin,
            "pairs": pairs,
        }
        axes: list[list[Any]] = [
            impl_axis if col == "impl" else list(given[col] or []) if col in desc else []
            for col in SAFETY.config
        ]
        axes = [axis or [None] for axis in axes]
        for sc_name in scenarios_:
            for variant in itertools.product(*axes):
                config: dict[str, Any] = dict(zip(SAFETY.config, variant, strict=True))
                cells += [
                    SafetyCell(
                        sc_name, name, seed, params=extra, t_max=t_max, robot=robot, **config
                    )
                    for seed in range(int(seeds))
                ]
    return cells


def check_robot_model(model: RobotModel, scenarios_: list[str], controllers_: list[str]) -> None:
    """Raise UsageError before any run if ``model`` does not fit a scenario's dt (T_c, tau_d
    multiples) or a controller (per-observer noise needs a distributed call)."""
    from bench.sim import scenarios

    for sc_name in scenarios_:
        sc = scenarios.get(sc_name)
        for name in controllers_:
            model.check(sc.dt, sc.controller(name))


def planned_seeds(cells: Sequence[SafetyCell]) -> dict[str, int]:
    """How many seeds ``cells`` plan per series (:func:`series_texts`)."""
    frame = cell_key_frame([c.key() for c in cells], SAFETY)
    seeds: dict[str, set[int]] = {}
    for text, seed in zip(series_texts(frame), frame["seed"], strict=True):
        seeds.setdefault(text, set()).add(int(seed))
    return {text: len(s) for text, s in seeds.items()}
