"""Timing cells: one swarm x controller of the calculation-speed sweep (METHODS.md section 5).

A :class:`TimingCell` names a swarm (scenario, robots, density), a controller
(with its solver / warm start / relaxation / gains / pair form), the state family
(``states_from``: whose closed loop gave the states), the pass of a repeated sweep
(``repeat``) and the protocol settings; :meth:`TimingCell.key` resolves its
``timing.csv`` cell key from the scenario and ``controller.describe()``.
:func:`run_timing_cell` times it with the protocol of :mod:`bench.timing.protocol`
on the swarm's reference states, which :func:`reference_states` records once and
caches (per process, and as ``.npz`` in the cell's ``states_dir`` so that every
controller and a resumed sweep share them), and keeps the raw samples of its passes
in ``samples_dir`` (:mod:`bench.timing.store`). :func:`timing_cells` builds the cell
list of a sweep (what ``tubebench timing`` and ``tubebench bench`` run).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import controllers
from bench import defaults
from bench.environment import git_commit, hostname, pin_threads, utc_timestamp
from bench.tables.schema import NA, TIMING, UNITS, controller_key
from bench.tables.settings import NOT_A_SETTING, cell_settings, scenario_hash, to_columns
from bench.tables.sweep import with_impls
from bench.timing import answers
from bench.timing.protocol import (
    CENTRALIZED,
    DEFAULT_WARMUP,
    DISTRIBUTED,
    time_closed_loop,
    time_replay,
)
from bench.timing.samples import Samples
from bench.timing.states import (
    DEFAULT_STATES,
    REFERENCE_CONTROLLER,
    State,
    cached_states,
    recording_impl,
)
from bench.timing.store import save_cell_samples
from bench.timing.summary import summarize_pass

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario


# Default simulated horizon [s] of the reference run and the closed-loop view, per
# scenario (others: the scenario's own t_max, i.e. the whole run). A full pass of a
# 1000-robot dense tube takes thousands of steps, while interactions start almost at
# once: the lattice spacing 1.25 m exceeds the sensing radius r_a + r_s = 1.2 m only
# barely, so robots of different speeds are within range after about 0.1 s. Ten
# seconds (1000 steps) cover the crowded phase at every M.
# dense: 1000 steps cover its crowded phase at every M; dense-3d (a 120 s run): its first
# 5 s, the packed start meeting and spreading (METHODS.md 5)
DEFAULT_HORIZON_S = {defaults.SCALING_SCENARIO: 10.0, defaults.SCALING_SCENARIO_3D: 5.0}


def default_horizon_s(scenario_name: str) -> float | None:
    """The default horizon [s] of a scenario's timing cells (None: its whole run)."""
    return DEFAULT_HORIZON_S.get(scenario_name)


# -- cells -----------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _scenario_cached(name: str, params: tuple[tuple[str, Any], ...]) -> Scenario:
    from bench.sim import scenarios

    return scenarios.get(name, **dict(params))


def build_scenario(name: str, robots: int | None = None, density: float | None = None) -> Scenario:
    """``scenarios.get(name, robots=..., density=...)`` (only the given ones), cached."""
    params: dict[str, Any] = {}
    if robots is not None:
        params["robots"] = int(robots)
    if density is not None and not (isinstance(density, float) and math.isnan(density)):
        params["density"] = float(density)
    return _scenario_cached(name, tuple(sorted(params.items())))


@dataclass
class TimingCell:
    """One timing cell: a swarm (scenario, robots, density), a controller, K states.

    Key fields (the ``timing.csv`` cell key): scenario, density, controller, impl,
    solver, warm, relax, gamma_m, gamma_t, tol, pairs, free_check, robots, states_from,
    repeat.
    None means "the default": robots and density the scenario's (``dense`` takes
    both), impl ... pairs the controller's; :meth:`key` resolves them from the
    scenario and ``controller.describe()``. states_from: the controller whose closed
    loop gives the recorded states (its default configuration); repeat: the pass of a
    repeated sweep (METHODS.md 5; 0 for one pass). params: any further controller
    parameters (given to ``scenario.controller``; they do not enter the key, so cells
    that differ only there overwrite each other's rows).

    Protocol fields: warmup (untimed states), budget_s (wall time of each timed pass,
    None: unlimited), closed_loop_budget_s (the closed-loop view's, None: budget_s),
    horizon_s (simulated time of the reference run and the closed loop; None:
    ``DEFAULT_HORIZON_S`` of the scenario, else its whole run), closed_loop (time the
    closed-loop view), closed_loop_max_robots (QP controllers, those whose describe()
    names a solver, skip the closed-loop view above this M; such rows have calls = 0 and
    budget_hit), states_dir (folder caching the reference states as .npz, shared by
    every controller and by a resumed sweep), samples_dir (folder for the raw samples of
    every pass, ``bench.timing.store``; None: not kept).

    :meth:`settings` is everything that changes the rows (``bench.tables.settings``; states
    and the protocol fields included, a field added here joins it by itself);
    closed_loop and closed_loop_max_robots instead decide :meth:`expected_rows`.
    """

    scenario: str = defaults.SCALING_SCENARIO
    controller: str = REFERENCE_CONTROLLER
    robots: int | None = None
    density: float | None = None
    impl: str | None = None
    solver: str | None = None
    warm: bool | None = None
    relax: str | None = None
    gamma_m: float | None = None
    gamma_t: float | None = None
    tol: float | None = None
    pairs: str | None = None
    free_check: bool | None = None  # cbf-distributed's free check (None: its default, off)
    states: int = DEFAULT_STATES
    states_from: str = REFERENCE_CONTROLLER
    repeat: int = 0
    # recorded one by one through the controller's settings (bench.tables.settings)
    params: dict[str, Any] = field(default_factory=dict, metadata=NOT_A_SETTING)
    warmup: int = DEFAULT_WARMUP
    budget_s: float | None = None
    # the closed-loop view's own budget (None: budget_s); a setting only when given
    closed_loop_budget_s: float | None = field(default=None, metadata=NOT_A_SETTING)
    horizon_s: float | None = None
    # the distributed replay times this many robots of a larger state (METHODS.md 5,
    # "Robot sample"); a setting only where it applies (M above it, a distributed call)
    robot_sample: int | None = field(default=defaults.ROBOT_SAMPLE, metadata=NOT_A_SETTING)
    # which rows the cell makes (expected_rows), not how they are measured
    closed_loop: bool = field(default=True, metadata=NOT_A_SETTING)
    check_answers: bool = field(default=False, metadata=NOT_A_SETTING)  # bench.timing.answers
    closed_loop_max_robots: int | None = field(default=None, metadata=NOT_A_SETTING)
    states_dir: str | None = field(default=None, metadata=NOT_A_SETTING)
    samples_dir: str | None = field(default=None, metadata=NOT_A_SETTING)
    _key: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)
    _settings: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)
    _modes: tuple[str, ...] = field(default=(), init=False, repr=False, compare=False)

    def controller_params(self) -> dict[str, Any]:
        """Parameters for ``scenario.controller``: the given key fields, then ``params``."""
        out: dict[str, Any] = {}
        for name in TIMING.config:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return {**out, **self.params}

    def build_scenario(self) -> Scenario:
        return build_scenario(self.scenario, self.robots, self.density)

    def make_controller(self, sc: Scenario | None = None) -> controllers.Controller:
        sc = sc or self.build_scenario()
        return sc.controller(self.controller, **self.controller_params())

    def horizon(self) -> float | None:
        return self.horizon_s if self.horizon_s is not None else default_horizon_s(self.scenario)

    def _resolve(self) -> None:
        sc = self.build_scenario()
        ctrl = self.make_controller(sc)
        density = sc.options.get("density", self.density)
        key = {
            "scenario": self.scenario,
            "density": math.nan if density is None else float(density),
            "controller": self.controller,
            **controller_key(ctrl.describe(), TIMING),
            "robots": sc.robots,
            "states_from": self.states_from,
            "repeat": int(self.repeat),
        }
        self._key = {c: key[c] for c in TIMING.cell_key}
        horizon = self.horizon()
        resolved = {
            **self._key,
            "states": int(self.states),
            "dt": float(sc.dt),
            "horizon_s": float(sc.t_max if horizon is None else horizon),
            "budget_s": math.nan if self.budget_s is None else float(self.budget_s),
            "scenario_hash": scenario_hash(sc),
        }
        if self.closed_loop_budget_s is not None:
            resolved["closed_loop_budget_s"] = float(self.closed_loop_budget_s)
        if self.sampled(sc.robots, ctrl.modes):
            resolved["robot_sample"] = int(self.robot_sample or 0)
        recorded_by = recording_impl(self.states_from, sc)
        if recorded_by is not None:  # the states' reference run was not the default impl
            resolved["states_impl"] = recorded_by
        self._settings = cell_settings(self, resolved, ctrl, self.controller_params())
        self._modes = tuple(ctrl.modes)

    def sampled(self, robots: int, modes: tuple[str, ...] | list[str]) -> bool:
        """Whether the distributed replay of a swarm of ``robots`` times a sample of them."""
        return DISTRIBUTED in modes and self.robot_sample is not None and robots > self.robot_sample

    def key(self) -> dict[str, Any]:
        """The cell key, resolved from the scenario and the controller's ``describe()``."""
        if self._key is None:
            self._resolve()
        return dict(self._key or {})

    def settings(self) -> dict[str, Any]:
        """Every setting of the cell (``bench.tables.settings``): key, states, dt, horizon,
        budget, scenario hash, the controller's settings and the other fields."""
        if self._settings is None:
            self._resolve()
        return dict(self._settings or {})

    def expected_rows(self) -> list[dict[str, str]]:
        """The (mode, unit, view) of every row :func:`run_timing_cell` makes: replay rows
        per call mode; closed-loop rows (possibly skipped, calls = 0) unless closed_loop
        is off. A stored cell lacking one of them is unfinished (redone on resume)."""
        if self._settings is None:
            self._resolve()
        modes = [m for m in (CENTRALIZED, DISTRIBUTED) if m in self._modes]
        views = [("replay", m) for m in modes]
        if self.closed_loop and modes:
            views.append(("closed_loop", CENTRALIZED if CENTRALIZED in modes else DISTRIBUTED))
        return [{"mode": m, "unit": u, "view": v} for v, m in views for u in UNITS]

    def run(self) -> list[dict[str, Any]]:
        return run_timing_cell(self)


def reference_states(cell: TimingCell, sc: Scenario | None = None) -> list[State]:
    """The K reference states of the cell's swarm and state family (``cached_states``)."""
    sc = sc or cell.build_scenario()
    return cached_states(
        sc, cell.scenario, cell.states, cell.horizon(), cell.states_from, cell.states_dir
    )


def _rows(key: dict[str, Any], samples: Samples, meta: dict[str, Any]) -> list[dict[str, Any]]:
    return [
        {
            **key,
            "mode": samples.mode,
            "unit": unit,
            "view": samples.view,
            **summarize_pass(samples, unit),
            "budget_hit": bool(samples.budget_hit),
            **meta,
        }
        for unit in UNITS
    ]


def run_timing_cell(cell: TimingCell) -> list[dict[str, Any]]:
    """Time one cell; ``timing.csv`` rows for each mode x unit x view it has.

    Replay rows for every call mode of the controller (apf: centralized and distributed),
    closed-loop rows for the runner's all-robots call (mode centralized if the controller
    has that call, else distributed). A closed-loop view that is skipped (a replay pass hit
    its budget, or a QP cell above ``closed_loop_max_robots``) gives rows with calls = 0,
    NaN times and budget_hit. Every row carries the answer check (``check_answers``)."""
    pin_threads()
    key = cell.key()
    sc = cell.build_scenario()
    states = reference_states(cell, sc)
    if len(states) < cell.states:  # the rows record K: never fewer states under that name
        horizon = cell.horizon()
        within = f"within its {horizon:g} s horizon" if horizon else "in its run"
        raise ValueError(
            f"the {cell.states_from} reference run of {cell.scenario} (M = {sc.robots}) has "
            f"only {len(states)} states {within}, not the {cell.states} asked: give --states "
            f"{len(states)} or fewer, or a longer --t-max"
        )
    ctrl = cell.make_controller(sc)
    is_qp = key.get("solver", NA) != NA
    meta = {
        **to_columns(cell.settings(), TIMING),
        "commit": git_commit(),
        "host": hostname(),
        "timestamp": utc_timestamp(),
    }
    rows: list[dict[str, Any]] = []
    replays = []
    for mode in (CENTRALIZED, DISTRIBUTED):
        if mode in ctrl.modes:
            s = time_replay(
                ctrl,
                states,
                mode,
                warmup=cell.warmup,
                budget_s=cell.budget_s,
                robot_sample=cell.robot_sample,
            )
            replays.append(s)
            rows += _rows(key, s, meta)
    if cell.closed_loop:
        cl_mode = CENTRALIZED if CENTRALIZED in ctrl.modes else DISTRIBUTED
        skip = ""
        if any(s.budget_hit for s in replays):
            skip = "replay hit its budget"
        elif (
            is_qp
            and cell.closed_loop_max_robots is not None
            and key["robots"] > cell.closed_loop_max_robots
        ):
            skip = f"QP cell above closed_loop_max_robots = {cell.closed_loop_max_robots}"
        if skip:
            cl = Samples(mode=cl_mode, per="step", view="closed_loop", budget_hit=True, note=skip)
        else:
            cl = time_closed_loop(
                sc,
                ctrl,
                horizon_s=cell.horizon(),
                budget_s=cell.budget_s
                if cell.closed_loop_budget_s is None
                else cell.closed_loop_budget_s,
                warmup=cell.warmup,
            )
        rows += _rows(key, cl, meta)
        replays.append(cl)
    if cell.samples_dir:
        save_cell_samples(cell.samples_dir, key, replays)
    return answers.with_check(rows, ctrl, states, cell.check_answers, replays)


# -- sweeps ----------------------------------------------------------------------


def split_list(values: list[str] | None) -> list[str]:
    """``["a,b", "c"]`` -> ``["a", "b", "c"]`` (repeated and comma-separated options)."""
    out: list[str] = []
    for v in values or []:
        out += [x.strip() for x in str(v).split(",") if x.strip()]
    return out


def timing_cells(
    *,
    scenario: str = defaults.SCALING_SCENARIO,
    robots: list[int] | None = None,
    controllers_: list[str] | None = None,
    solvers: list[str] | None = None,
    cold: bool = False,
    states: int = DEFAULT_STATES,
    densities: list[float] | None = None,
    warmup: int = DEFAULT_WARMUP,
    budget_s: float | None = None,
    horizon_s: float | None = None,
    closed_loop: bool = True,
    closed_loop_max_robots: int | None = None,
    states_dir: str | None = None,
    samples_dir: str | None = None,
    params: dict[str, dict[str, Any]] | None = None,
    impls: list[str] | None = None,
    states_from: str = REFERENCE_CONTROLLER,
    repeat: int = 0,
    robot_sample: int | None = defaults.ROBOT_SAMPLE,
) -> list[TimingCell]:
    """The cells of a timing sweep, what ``tubebench timing`` runs.

    For each density x robots x controller x impl in ``impls`` (default: the
    controller's own; an impl a controller does not have is skipped for it, see
    ``Controller.impls``): one cell per solver in ``solvers`` for
    controllers that have a solver (describe() names one; default: the controller's
    own), and for controllers that warm-start by default, with ``cold`` a cold-start
    cell (warm=False) next to each warm one. ``params`` gives extra parameters per
    controller name (``pairs`` among them enters the key as a column); every cell
    takes ``states_from``, ``repeat`` and ``robot_sample``. Controllers are inspected on
    the smallest swarm, so a controller registered later runs without changes here.
    """
    names = controllers_ or list(defaults.CONTROLLERS)
    sizes: list[int | None] = list(robots) if robots else [None]
    dens: list[float | None] = list(densities) if densities else [None]
    params = params or {}
    probe_robots = min((r for r in sizes if r is not None), default=None)
    probe = build_scenario(scenario, probe_robots, dens[0])
    common = dict(
        states=states,
        warmup=warmup,
        budget_s=budget_s,
        horizon_s=horizon_s,
        closed_loop=closed_loop,
        closed_loop_max_robots=closed_loop_max_robots,
        states_dir=states_dir,
        samples_dir=samples_dir,
        states_from=states_from,
        repeat=repeat,
        robot_sample=robot_sample,
    )
    cells: list[TimingCell] = []
    for density in dens:
        for m in sizes:
            for name, impl in with_impls(names, impls):
                extra = dict(params.get(name, {}))
                desc = probe.controller(name, **extra).describe()
                has_solver = "solver" in desc
                variants: list[dict[str, Any]] = []
                choices: list[str | None] = list(solvers) if (solvers and has_solver) else [None]
                for solver in choices:
                    variants.append({"solver": solver})
                    if cold and desc.get("warm") is True:
                        variants.append({"solver": solver, "warm": False})
                for v in variants:
                    cells.append(
                        TimingCell(
                            scenario=scenario,
                            controller=name,
                            robots=m,
                            density=density,
                            params=extra,
                            impl=impl,
                            **v,
                            **common,  # type: ignore[arg-type]
                        )
                    )
    return cells
