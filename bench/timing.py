"""The timing protocol of SPEC section 5 (the calculation-speed figure, paper section V-C).

Same states for everyone. A timing cell first records a reference closed-loop
run of the ``apf`` controller on the scenario and keeps K states (default 40)
evenly spaced over it (:func:`record_states`), so the easy early steps, when
the swarm has not met yet, do not dominate. Every controller of that swarm
size is timed on exactly those states (:func:`time_replay`), fed in their
recorded order so that warm-started QPs see them as a run would. The
controller's own closed loop is timed too, as a second view
(:func:`time_closed_loop`).

Measurement. ``time.perf_counter_ns`` around each call, BLAS/OpenMP pinned to
one thread (``bench/__init__`` sets the environment before numpy loads;
:func:`bench.environment.pin_threads` also limits pools already loaded).
Neighbour search is timed separately (``sense``) and never mixed into a call.
After each call the controller's ``last`` (``CallInfo``) gives the split:
geometry (tube queries), build (rows, matrices, APF terms), solve (the solver's
own reported time); overhead = total - geometry - build - solve (validation,
Python glue; it can be slightly negative when a solver's own clock covers a bit
more than our window around the call).

Warm-up. The first ``warmup`` states are run untimed (imports, caches, solver
libraries and allocations warmed), then ``controller.reset()`` forgets warm-start
state and the timed pass runs over all K states from the first one: a
warm-started QP's first timed call therefore sets its workspace up, exactly as
the first step of a real run does. In the replay the states are about
(run steps / K) steps apart, so a warm start helps less than in a real run; the
closed-loop view shows the warm-start benefit of consecutive steps.

Units (SPEC 5), see :func:`summarize`:

- ``step``: centralized, one call for all robots; distributed, the maximum over
  the robots of their calls at a state (the time a step takes when each robot
  computes on its own processor).
- ``robot``: centralized, the per-step time divided by M; distributed, each
  robot's call.

Budget. ``budget_s`` bounds the wall time of each timed pass (one replay mode or
the closed-loop view, warm-up included): the replay stops after the state at
which it is exceeded (at least one state is timed), and the closed loop is
shortened beforehand from the replay's step time. Such a pass is marked
``budget_hit`` in its rows; it is never dropped.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench import io
from bench.environment import git_commit, hostname, pin_threads, utc_timestamp
from bench.schema import NA, TIMING, UNITS

if TYPE_CHECKING:
    from bench.scenarios import Scenario

CENTRALIZED = controllers.CENTRALIZED
DISTRIBUTED = controllers.DISTRIBUTED
REFERENCE_CONTROLLER = "apf"  # the reference run whose states everyone is timed on
DEFAULT_STATES = 40
DEFAULT_WARMUP = 2

# Default simulated horizon [s] of the reference run and the closed-loop view, per
# scenario (others: the scenario's own t_max, i.e. the whole run). A full pass of a
# 1000-robot dense tube takes thousands of steps, while interactions start almost at
# once: the lattice spacing 1.25 m exceeds the sensing radius r_a + r_s = 1.2 m only
# barely, so robots of different speeds are within range after about 0.1 s. Ten
# seconds (1000 steps) cover the crowded phase at every M.
DEFAULT_HORIZON_S: dict[str, float] = {"dense": 10.0}


def default_horizon_s(scenario_name: str) -> float | None:
    """The default horizon [s] of a scenario's timing cells (None: its whole run)."""
    return DEFAULT_HORIZON_S.get(scenario_name)


# -- states ----------------------------------------------------------------------


@dataclass
class State:
    """One recorded swarm state: the active robots at a step of the reference run.

    positions: (m, 2) [m]; v_max: (m,) [m/s]; step: index of the controller call in
    the reference run (0 = the start); time_s: its time [s].
    """

    positions: NDArray[np.float64]
    v_max: NDArray[np.float64]
    step: int
    time_s: float

    @property
    def robots(self) -> int:
        return len(self.positions)


def _pick_even(n: int, k: int) -> NDArray[np.intp]:
    """k indices evenly spaced over range(n), first and last included (all if n <= k)."""
    if n <= k:
        return np.arange(n, dtype=np.intp)
    if k == 1:
        return np.array([0], dtype=np.intp)
    idx = np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.intp))
    return idx


def record_states(
    scenario: Scenario, k: int = DEFAULT_STATES, horizon_s: float | None = None
) -> list[State]:
    """K states evenly spaced over a reference closed-loop run of ``apf`` on ``scenario``.

    The run lasts t_max = min(scenario.t_max, horizon_s) [s] (or until every robot
    has arrived). A state is a step at which the controller was called, with the
    robots active then (arrived ones removed). Steps with fewer than two robots are
    skipped unless no step has two. Deterministic: the runner is.
    """
    from bench import runner

    if k < 1:
        raise ValueError(f"the number of states must be at least 1, got {k}")
    t_max = scenario.t_max if horizon_s is None else min(scenario.t_max, float(horizon_s))
    ctrl = scenario.controller(REFERENCE_CONTROLLER)
    res = runner.run(scenario, ctrl, t_max=t_max, record_trajectory=True)
    assert res.trajectory is not None
    dt = float(res.times_s[1] - res.times_s[0]) if len(res.times_s) > 1 else scenario.dt
    calls = len(res.call_ns)
    # robot j is active at call c (state trajectory[c]) iff it arrived after step c
    arrived_step = np.where(
        np.isnan(res.arrival_s), np.inf, np.round(np.nan_to_num(res.arrival_s) / dt)
    )
    done_sorted = np.sort(arrived_step)
    counts = len(done_sorted) - np.searchsorted(done_sorted, np.arange(calls), side="right")
    candidates = np.flatnonzero(counts >= 2)
    if candidates.size == 0:
        candidates = np.arange(calls)
    chosen = candidates[_pick_even(len(candidates), k)]
    v_all = np.asarray(scenario.v_max, dtype=float)
    states = []
    for c in chosen:
        mask = arrived_step > c
        states.append(
            State(
                positions=np.ascontiguousarray(res.trajectory[c][mask], dtype=float),
                v_max=np.ascontiguousarray(v_all[mask]),
                step=int(c),
                time_s=float(res.times_s[c]),
            )
        )
    return states


def save_states(path: str | Path, states: list[State], meta: dict[str, Any]) -> Path:
    """Write states to an ``.npz`` atomically (positions concatenated, with offsets)."""
    offsets = np.cumsum([0] + [s.robots for s in states]).astype(np.int64)
    return io.write_npz(
        path,
        positions=np.concatenate([s.positions for s in states]) if states else np.empty((0, 2)),
        v_max=np.concatenate([s.v_max for s in states]) if states else np.empty(0),
        offsets=offsets,
        step=np.asarray([s.step for s in states], dtype=np.int64),
        time_s=np.asarray([s.time_s for s in states], dtype=float),
        meta=np.asarray(json.dumps(meta, sort_keys=True)),
    )


def load_states(path: str | Path) -> tuple[list[State], dict[str, Any]]:
    """States and metadata written by :func:`save_states`."""
    with np.load(path, allow_pickle=False) as z:
        off = z["offsets"]
        states = [
            State(
                positions=np.ascontiguousarray(z["positions"][off[i] : off[i + 1]]),
                v_max=np.ascontiguousarray(z["v_max"][off[i] : off[i + 1]]),
                step=int(z["step"][i]),
                time_s=float(z["time_s"][i]),
            )
            for i in range(len(off) - 1)
        ]
        meta = json.loads(str(z["meta"]))
    return states, meta


# -- samples ---------------------------------------------------------------------


def _i64(values: Any) -> NDArray[np.int64]:
    return np.asarray(values, dtype=np.int64).reshape(-1)


@dataclass
class Samples:
    """The timed calls of one pass (one mode of one view), in nanoseconds.

    per: ``"step"`` when each sample is one call for all robots (centralized
    calls, and the runner's all-robots call of a distributed controller) or
    ``"robot"`` when each is one robot's distributed call. Per call: total_ns,
    geometry_ns, build_ns, solve_ns, iterations, setup, infeasible, robots (robots
    in the swarm at that state), step (index of the state / step the call belongs
    to, 0-based in the pass). Per state / step: sense_ns (the neighbour search) and
    state_robots. budget_hit: the pass stopped early or was skipped to keep within
    its budget; note says why a pass was cut or skipped.
    """

    mode: str
    per: str
    view: str = "replay"
    total_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    geometry_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    build_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    solve_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    iterations: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    setup: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    infeasible: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    robots: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    step: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    sense_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    state_robots: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    budget_hit: bool = False
    note: str = ""

    def __post_init__(self) -> None:
        if self.per not in ("step", "robot"):
            raise ValueError(f"per must be 'step' or 'robot', got {self.per!r}")
        for name in ("total_ns", "geometry_ns", "build_ns", "solve_ns", "iterations"):
            setattr(self, name, _i64(getattr(self, name)))
        for name in ("infeasible", "robots", "step", "sense_ns", "state_robots"):
            setattr(self, name, _i64(getattr(self, name)))
        self.setup = np.asarray(self.setup, dtype=bool).reshape(-1)
        n = len(self.total_ns)
        for name in ("geometry_ns", "build_ns", "solve_ns", "iterations", "setup", "infeasible"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"Samples.{name} has {len(getattr(self, name))} entries, not {n}")
        for name in ("robots", "step"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"Samples.{name} has {len(getattr(self, name))} entries, not {n}")
        if len(self.state_robots) != len(self.sense_ns):
            raise ValueError("Samples.state_robots must have one entry per sense_ns entry")

    @property
    def calls(self) -> int:
        return len(self.total_ns)

    @property
    def overhead_ns(self) -> NDArray[np.int64]:
        """total - geometry - build - solve per call [ns]."""
        return self.total_ns - self.geometry_ns - self.build_ns - self.solve_ns

    def per_step(self) -> Samples:
        """One sample per step. For per-robot calls: the slowest robot's call at each step.

        The slowest robot's split (geometry, build, solve) is kept with its total so
        that the parts still add up; iterations, setup and infeasible are those of the
        same call.
        """
        if self.per == "step":
            return self
        if self.calls == 0:
            return replace(self, per="step")
        order = np.lexsort((-self.total_ns, self.step))  # by step, slowest first
        first = np.ones(len(order), dtype=bool)
        first[1:] = self.step[order][1:] != self.step[order][:-1]
        pick = order[first]
        return Samples(
            mode=self.mode,
            per="step",
            view=self.view,
            total_ns=self.total_ns[pick],
            geometry_ns=self.geometry_ns[pick],
            build_ns=self.build_ns[pick],
            solve_ns=self.solve_ns[pick],
            iterations=self.iterations[pick],
            setup=self.setup[pick],
            infeasible=self.infeasible[pick],
            robots=self.robots[pick],
            step=self.step[pick],
            sense_ns=self.sense_ns,
            state_robots=self.state_robots,
            budget_hit=self.budget_hit,
            note=self.note,
        )

    @property
    def step_total_ns(self) -> NDArray[np.int64]:
        """Per-step time [ns]: the call (centralized) or the max over robots (distributed)."""
        return self.per_step().total_ns


class _Builder:
    """Accumulates calls into lists; ``samples()`` makes the arrays."""

    def __init__(self) -> None:
        self.cols: dict[str, list[Any]] = {
            k: []
            for k in (
                "total_ns",
                "geometry_ns",
                "build_ns",
                "solve_ns",
                "iterations",
                "setup",
                "infeasible",
                "robots",
                "step",
            )
        }
        self.sense_ns: list[int] = []
        self.state_robots: list[int] = []

    def call(self, total: int, info: controllers.CallInfo, robots: int, step: int) -> None:
        c = self.cols
        c["total_ns"].append(total)
        c["geometry_ns"].append(info.geometry_ns)
        c["build_ns"].append(info.build_ns)
        c["solve_ns"].append(info.solve_ns)
        c["iterations"].append(info.iterations)
        c["setup"].append(info.setup)
        c["infeasible"].append(info.infeasible)
        c["robots"].append(robots)
        c["step"].append(step)

    def state(self, sense_ns: int, robots: int) -> None:
        self.sense_ns.append(sense_ns)
        self.state_robots.append(robots)

    def samples(self, mode: str, per: str, view: str, budget_hit: bool, note: str) -> Samples:
        c = self.cols
        return Samples(
            mode=mode,
            per=per,
            view=view,
            total_ns=_i64(c["total_ns"]),
            geometry_ns=_i64(c["geometry_ns"]),
            build_ns=_i64(c["build_ns"]),
            solve_ns=_i64(c["solve_ns"]),
            iterations=_i64(c["iterations"]),
            setup=np.asarray(c["setup"], dtype=bool),
            infeasible=_i64(c["infeasible"]),
            robots=_i64(c["robots"]),
            step=_i64(c["step"]),
            sense_ns=_i64(self.sense_ns),
            state_robots=_i64(self.state_robots),
            budget_hit=budget_hit,
            note=note,
        )


# -- replay ----------------------------------------------------------------------


def _call_centralized(ctrl: controllers.Controller, st: State, nb: controllers.Neighbours) -> int:
    t0 = time.perf_counter_ns()
    ctrl.velocities(st.positions, st.v_max, nb)
    return time.perf_counter_ns() - t0


def time_replay(
    controller: controllers.Controller,
    states: list[State],
    mode: str,
    *,
    warmup: int = DEFAULT_WARMUP,
    budget_s: float | None = None,
    sense_radius: float | None = None,
) -> Samples:
    """Time ``controller`` on the recorded ``states``, in order, in call ``mode``.

    centralized: one timed ``velocities(positions, v_max, neighbours)`` per state.
    distributed: per state, one timed ``velocity_one(p_i, v_m,i, p[N_i])`` per robot
    (the neighbour positions are gathered before the clock starts: they are the
    robot's sensed input). Neighbours come from ``controllers.find_neighbours``
    with ``sense_radius`` (default ``controller.sense_radius``), timed apart as
    sensing. Warm-up and budget: see the module docstring.
    """
    if mode not in controller.modes:
        raise ValueError(
            f"controller {controller.name!r} has no {mode} call; its modes: {controller.modes}"
        )
    if not states:
        raise ValueError("no states to time")
    radius = float(controller.sense_radius if sense_radius is None else sense_radius)
    wall0 = time.perf_counter()

    # warm-up: untimed, then forget warm-start state so the timed pass starts as a run
    controller.reset()
    for st in states[: max(0, warmup)]:
        nb = controllers.find_neighbours(st.positions, radius)
        if mode == CENTRALIZED:
            controller.velocities(st.positions, st.v_max, nb)
        else:
            for i in range(st.robots):
                controller.velocity_one(st.positions[i], st.v_max[i], st.positions[nb.of(i)])
    controller.reset()

    acc = _Builder()
    budget_hit = False
    note = ""
    clock = time.perf_counter_ns
    for k, st in enumerate(states):
        t0 = clock()
        nb = controllers.find_neighbours(st.positions, radius)
        acc.state(clock() - t0, st.robots)
        if mode == CENTRALIZED:
            total = _call_centralized(controller, st, nb)
            acc.call(total, controller.last, st.robots, k)
        else:
            p, v = st.positions, st.v_max
            for i in range(st.robots):
                p_i, v_i, p_n = p[i], v[i], p[nb.of(i)]
                t0 = clock()
                controller.velocity_one(p_i, v_i, p_n)
                total = clock() - t0
                acc.call(total, controller.last, st.robots, k)
        over = budget_s is not None and time.perf_counter() - wall0 > budget_s
        if over and k + 1 < len(states):
            budget_hit = True
            note = f"budget {budget_s:g} s hit after {k + 1} of {len(states)} states"
            break
    return acc.samples(mode, "step" if mode == CENTRALIZED else "robot", "replay", budget_hit, note)


# -- closed loop -----------------------------------------------------------------


def time_closed_loop(
    scenario: Scenario,
    controller: controllers.Controller,
    *,
    horizon_s: float | None,
    budget_s: float | None = None,
    warmup: int = DEFAULT_WARMUP,
    step_estimate_s: float | None = None,
) -> Samples:
    """Time the controller's own closed-loop run (``runner.run`` up to ``horizon_s``).

    The runner makes one all-robots call per step (``controller.velocities``); its
    ``call_ns``, ``call_infos`` and ``sense_ns`` are the samples (per = "step"), the
    first ``warmup`` steps left out. For a distributed controller that call runs each
    robot's call in turn, so a step is the *sum* over robots (one processor for
    all), not the max of :func:`time_replay`; its robot unit is that sum / M.

    Budget: with ``budget_s`` and ``step_estimate_s`` (the expected wall time of one
    step, e.g. from the replay), the horizon is shortened beforehand so that the
    run fits the budget, and the samples are marked ``budget_hit``.
    """
    from bench import runner

    horizon = scenario.t_max if horizon_s is None else min(float(horizon_s), scenario.t_max)
    budget_hit = False
    note = ""
    if budget_s is not None and step_estimate_s is not None and step_estimate_s > 0:
        steps_fit = int(budget_s / step_estimate_s)
        steps_horizon = math.ceil(horizon / scenario.dt - 1e-9)
        if steps_fit < steps_horizon:
            steps = max(steps_fit, warmup + 1)
            horizon = steps * scenario.dt
            budget_hit = True
            note = (
                f"horizon cut to {horizon:g} s ({steps} steps) to fit budget {budget_s:g} s "
                f"at an estimated {step_estimate_s * 1e3:.3g} ms per step"
            )
    res = runner.run(scenario, controller, t_max=horizon)
    mode = CENTRALIZED if CENTRALIZED in controller.modes else DISTRIBUTED
    active = res.steps["active"].to_numpy()[1:]  # robots commanded at each call
    acc = _Builder()
    for k in range(max(0, warmup), len(res.call_ns)):
        step = k - max(0, warmup)
        acc.state(int(res.sense_ns[k]), int(active[k]))
        acc.call(int(res.call_ns[k]), res.call_infos[k], int(active[k]), step)
    return acc.samples(mode, "step", "closed_loop", budget_hit, note)


# -- summaries -------------------------------------------------------------------

SUMMARY_KEYS = (
    "calls",
    "median_us",
    "mean_us",
    "p5_us",
    "p95_us",
    "max_us",
    "geometry_median_us",
    "build_median_us",
    "solve_median_us",
    "overhead_median_us",
    "sense_median_us",
    "iterations_median",
    "setups",
    "infeasible",
)


def _median_us(values: NDArray[np.float64]) -> float:
    return float(np.median(values)) / 1e3 if len(values) else float("nan")


def summarize(samples: Samples, unit: str) -> dict[str, Any]:
    """Statistics of a pass in ``unit`` (``"step"`` or ``"robot"``), times in microseconds.

    step: per-step values (centralized: the call; distributed per-robot calls: the
    slowest robot's call at each step). robot: per-robot values (calls for all
    robots: each divided by its M; per-robot calls: each call). Percentiles are
    numpy's linear ones. The split medians (geometry, build, solve, overhead) are
    medians of each part, so they need not add up to the median total. Sensing is
    per state, divided by M in the robot unit (each robot's share). iterations_median,
    setups and infeasible count the calls as made (one solve per centralized call, one
    per robot call), whatever the unit. ``calls`` is the number of values summarized.
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
    if unit == "step":
        s = samples.per_step()
        scale = np.ones(s.calls)
        sense = samples.sense_ns.astype(float)
    else:
        s = samples
        if samples.per == "step":
            scale = 1.0 / np.maximum(samples.robots, 1)
        else:
            scale = np.ones(samples.calls)
        sense = samples.sense_ns / np.maximum(samples.state_robots, 1)
    total = s.total_ns * scale
    out: dict[str, Any] = {"calls": int(len(total))}
    if len(total):
        out.update(
            median_us=float(np.median(total)) / 1e3,
            mean_us=float(np.mean(total)) / 1e3,
            p5_us=float(np.percentile(total, 5)) / 1e3,
            p95_us=float(np.percentile(total, 95)) / 1e3,
            max_us=float(np.max(total)) / 1e3,
        )
    else:
        out.update(median_us=math.nan, mean_us=math.nan, p5_us=math.nan, p95_us=math.nan)
        out["max_us"] = math.nan
    out["geometry_median_us"] = _median_us(s.geometry_ns * scale)
    out["build_median_us"] = _median_us(s.build_ns * scale)
    out["solve_median_us"] = _median_us(s.solve_ns * scale)
    out["overhead_median_us"] = _median_us(s.overhead_ns * scale)
    out["sense_median_us"] = _median_us(sense)
    out["iterations_median"] = float(np.median(samples.iterations)) if samples.calls else math.nan
    out["setups"] = int(samples.setup.sum())
    out["infeasible"] = int(samples.infeasible.sum())
    return out


# -- cells -----------------------------------------------------------------------

# Key columns a controller's describe() fills (others come from the scenario / cell).
CONTROLLER_KEY_COLUMNS = ("solver", "warm", "relax", "gamma_m", "gamma_t", "tol")


def key_value(column: str, value: Any) -> Any:
    """A describe() value in its result-table form (warm: "warm"/"cold"; missing: NA/NaN)."""
    if column == "warm" and isinstance(value, bool | np.bool_):
        return "warm" if value else "cold"
    if value is None:
        return math.nan if TIMING.columns.get(column) == "float" else NA
    return value


def controller_key(describe: dict[str, Any], columns: tuple[str, ...]) -> dict[str, Any]:
    """The key columns a controller's ``describe()`` gives (NA / NaN where it has none)."""
    return {c: key_value(c, describe.get(c)) for c in columns}


@functools.lru_cache(maxsize=32)
def _scenario_cached(name: str, params: tuple[tuple[str, Any], ...]) -> Scenario:
    from bench import scenarios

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

    Key fields (the ``timing.csv`` cell key): scenario, density, controller, solver,
    warm, relax, gamma_m, gamma_t, tol, robots, states. None means "the default":
    robots and density the scenario's (``dense`` takes both), solver ... tol the
    controller's; :meth:`key` resolves them from the scenario and
    ``controller.describe()``. params: any further controller parameters (given to
    ``scenario.controller``; they do not enter the key, so cells that differ only
    there overwrite each other's rows).

    Protocol fields: warmup (untimed states), budget_s (wall time of each timed pass,
    None: unlimited), horizon_s (simulated time of the reference run and the closed
    loop; None: ``DEFAULT_HORIZON_S`` of the scenario, else its whole run),
    closed_loop (time the closed-loop view), closed_loop_max_robots (QP controllers,
    those whose describe() names a solver, skip the closed-loop view above this M;
    such rows have calls = 0 and budget_hit), states_dir (folder caching the
    reference states as .npz, shared by every controller and by a resumed sweep).
    """

    scenario: str = "dense"
    controller: str = REFERENCE_CONTROLLER
    robots: int | None = None
    density: float | None = None
    solver: str | None = None
    warm: bool | None = None
    relax: str | None = None
    gamma_m: float | None = None
    gamma_t: float | None = None
    tol: float | None = None
    states: int = DEFAULT_STATES
    params: dict[str, Any] = field(default_factory=dict)
    warmup: int = DEFAULT_WARMUP
    budget_s: float | None = None
    horizon_s: float | None = None
    closed_loop: bool = True
    closed_loop_max_robots: int | None = None
    states_dir: str | None = None
    _key: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)

    def controller_params(self) -> dict[str, Any]:
        """Parameters for ``scenario.controller``: the given key fields, then ``params``."""
        out: dict[str, Any] = {}
        for name in CONTROLLER_KEY_COLUMNS:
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

    def key(self) -> dict[str, Any]:
        """The cell key, resolved from the scenario and the controller's ``describe()``."""
        if self._key is None:
            sc = self.build_scenario()
            desc = self.make_controller(sc).describe()
            density = sc.options.get("density", self.density)
            key = {
                "scenario": self.scenario,
                "density": math.nan if density is None else float(density),
                "controller": self.controller,
                **controller_key(desc, CONTROLLER_KEY_COLUMNS),
                "robots": sc.robots,
                "states": int(self.states),
            }
            self._key = {c: key[c] for c in TIMING.cell_key}
        return dict(self._key)

    def run(self) -> list[dict[str, Any]]:
        return run_timing_cell(self)


_STATES_CACHE: dict[str, list[State]] = {}


def _states_meta(cell: TimingCell, sc: Scenario) -> dict[str, Any]:
    return {
        "scenario": cell.scenario,
        "robots": sc.robots,
        "density": sc.options.get("density"),
        "states": int(cell.states),
        "horizon_s": cell.horizon(),
        "dt": sc.dt,
        "reference": REFERENCE_CONTROLLER,
    }


def reference_states(cell: TimingCell, sc: Scenario | None = None) -> list[State]:
    """The K reference states of the cell's swarm: from this process's cache, the cell's
    ``states_dir`` (``.npz``), or a new reference run (then saved to both)."""
    sc = sc or cell.build_scenario()
    meta = _states_meta(cell, sc)
    text = json.dumps(meta, sort_keys=True)
    if text in _STATES_CACHE:
        return _STATES_CACHE[text]
    path = None
    if cell.states_dir:
        digest = hashlib.sha1(text.encode()).hexdigest()[:12]
        stem = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in cell.scenario)[-40:]
        path = Path(cell.states_dir) / f"{stem}-M{sc.robots}-K{cell.states}-{digest}.npz"
        if path.exists():
            try:
                states, saved = load_states(path)
                if json.dumps(saved, sort_keys=True) == text:
                    _STATES_CACHE[text] = states
                    return states
            except (OSError, ValueError, KeyError):
                pass  # unreadable: record anew
    states = record_states(sc, cell.states, cell.horizon())
    if path is not None:
        save_states(path, states, meta)
    _STATES_CACHE[text] = states
    return states


def _rows(key: dict[str, Any], samples: Samples, meta: dict[str, Any]) -> list[dict[str, Any]]:
    return [
        {
            **key,
            "mode": samples.mode,
            "unit": unit,
            "view": samples.view,
            **summarize(samples, unit),
            "budget_hit": bool(samples.budget_hit),
            **meta,
        }
        for unit in UNITS
    ]


def run_timing_cell(cell: TimingCell) -> list[dict[str, Any]]:
    """Time one cell; ``timing.csv`` rows for each mode x unit x view it has.

    Replay rows for every call mode of the controller (apf: centralized and
    distributed), closed-loop rows for the runner's all-robots call (mode
    centralized if the controller has that call, else distributed). A closed-loop
    view that is skipped (a replay pass hit its budget, or a QP cell above
    ``closed_loop_max_robots``) gives rows with calls = 0, NaN times and budget_hit.
    """
    pin_threads()
    key = cell.key()
    sc = cell.build_scenario()
    states = reference_states(cell, sc)
    ctrl = cell.make_controller(sc)
    is_qp = key.get("solver", NA) != NA
    meta = {"commit": git_commit(), "host": hostname(), "timestamp": utc_timestamp()}
    rows: list[dict[str, Any]] = []
    replays = []
    for mode in (CENTRALIZED, DISTRIBUTED):
        if mode in ctrl.modes:
            s = time_replay(ctrl, states, mode, warmup=cell.warmup, budget_s=cell.budget_s)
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
            ref = next((s for s in replays if s.mode == cl_mode), replays[0])
            est = _step_estimate_s(ref)
            cl = time_closed_loop(
                sc,
                ctrl,
                horizon_s=cell.horizon(),
                budget_s=cell.budget_s,
                warmup=cell.warmup,
                step_estimate_s=est,
            )
        rows += _rows(key, cl, meta)
    return rows


def _step_estimate_s(replay: Samples) -> float | None:
    """Wall time of one closed-loop step [s] estimated from a replay pass.

    The runner's step = sensing + the all-robots call (for per-robot samples, the sum
    over robots at a state); median over the states.
    """
    if replay.calls == 0:
        return None
    per_state = np.bincount(replay.step, weights=replay.total_ns.astype(float))
    n = min(len(per_state), len(replay.sense_ns))
    if n == 0:
        return None
    return float(np.median(per_state[:n] + replay.sense_ns[:n])) / 1e9


# -- sweeps ----------------------------------------------------------------------


def split_list(values: list[str] | None) -> list[str]:
    """``["a,b", "c"]`` -> ``["a", "b", "c"]`` (repeated and comma-separated options)."""
    out: list[str] = []
    for v in values or []:
        out += [x.strip() for x in str(v).split(",") if x.strip()]
    return out


def timing_cells(
    *,
    scenario: str = "dense",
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
    params: dict[str, dict[str, Any]] | None = None,
) -> list[TimingCell]:
    """The cells of a timing sweep, what ``tubebench timing`` runs.

    For each density x robots x controller: one cell per solver in ``solvers`` for
    controllers that have a solver (describe() names one; default: the controller's
    own), and for controllers that warm-start by default, with ``cold`` a cold-start
    cell (warm=False) next to each warm one. ``params`` gives extra parameters per
    controller name. Controllers are inspected on the smallest swarm, so a
    controller registered later runs without changes here.
    """
    names = controllers_ or ["apf", "cbf-central", "cbf-distributed"]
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
    )
    cells: list[TimingCell] = []
    for density in dens:
        for m in sizes:
            for name in names:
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
                            **v,
                            **common,  # type: ignore[arg-type]
                        )
                    )
    return cells
