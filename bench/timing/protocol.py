"""The timing protocol of METHODS.md section 5 (the calculation-speed figure, paper section V-C).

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

Units (METHODS.md 5), see :func:`summarize`:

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

This module is the measurement itself (states, samples, the two timed views,
summaries); the cells that apply it to a swarm and a controller, their key, the
cache of reference states and the sweep's cell list are in :mod:`bench.timing.cells`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench import defaults, io
from bench.schema import UNITS

if TYPE_CHECKING:
    from bench.scenarios import Scenario

CENTRALIZED = controllers.CENTRALIZED
DISTRIBUTED = controllers.DISTRIBUTED
REFERENCE_CONTROLLER = defaults.REFERENCE_CONTROLLER
DEFAULT_STATES = defaults.STATES
DEFAULT_WARMUP = defaults.WARMUP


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
