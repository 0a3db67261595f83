"""The timing protocol of METHODS.md section 5 (the calculation-speed figure, paper section V-C).

Same states for everyone. A timing cell first records a reference closed-loop
run of the ``apf`` controller on the scenario and keeps K states
(``bench.defaults.STATES``) evenly spaced over it (:func:`record_states`), so the
easy early steps, when the swarm has not met yet, do not dominate. Every
controller of that swarm size is timed on exactly those states (:func:`time_replay`), fed in their
recorded order so that warm-started QPs see them as a run would. The
controller's own closed loop is timed too, as a second view
(:func:`time_closed_loop`).

Measurement. ``time.perf_counter_ns`` around each call, BLAS/OpenMP pinned to
one thread (``bench/__init__`` sets the environment before numpy loads;
:func:`bench.environment.pin_threads` also limits pools already loaded).
Neighbour search is timed separately (``sense``) and never mixed into a call.
Compiled distributed calls (``impl="compiled"``) are timed by a clock read inside
compiled code instead, one sample per robot as here (:mod:`bench.timing.compiled`).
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

Units (METHODS.md 5), see :func:`bench.timing.summary.summarize_pass`:

- ``step``: centralized, one call for all robots; distributed, the maximum over
  the robots of their calls at a state (the time a step takes when each robot
  computes on its own processor).
- ``robot``: centralized, the per-step time divided by M; distributed, each
  robot's call.

Budget. ``budget_s`` bounds the wall time of each timed pass (one replay mode or
the closed-loop view, warm-up included): the replay stops after the state at
which it is exceeded (at least one state is timed), and the closed loop after the
step at which it is (after its warm-up steps). Such a pass is marked
``budget_hit`` in its rows; it is never dropped.

This module is the two timed views; the other parts of the protocol have a module
each: :mod:`bench.timing.states` (recording the states), :mod:`bench.timing.samples`
(the timed calls of a pass), :mod:`bench.timing.summary` (a pass's statistics in a
unit) and :mod:`bench.timing.cells` (the cells that apply the protocol to a swarm and
a controller, their key, the cache of reference states and a sweep's cell list).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench import defaults
from bench.timing import compiled
from bench.timing.samples import SampleRecorder, Samples
from bench.timing.states import State, record_states

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario

__all__ = ["State", "record_states", "time_closed_loop", "time_replay"]

CENTRALIZED = controllers.CENTRALIZED
DISTRIBUTED = controllers.DISTRIBUTED
DEFAULT_WARMUP = defaults.WARMUP
SAMPLE_SEED = 20_261_224  # the seed of the robot sample's draws (sampled_robots)


# -- replay ----------------------------------------------------------------------


def sampled_robots(m: int, sample: int | None, state: int) -> NDArray[np.intp] | None:
    """The robots whose distributed calls a replay times at state ``state`` of a swarm of
    ``m``: None (all of them) when ``sample`` is None or ``m <= sample``; else ``sample``
    of them, drawn without replacement by a generator seeded with (``SAMPLE_SEED``, m,
    state), in index order. The draw depends on nothing else, so every controller and
    impl is timed on the same robots of a state (METHODS.md 5, "Robot sample")."""
    if sample is None or m <= sample:
        return None
    rng = np.random.default_rng([SAMPLE_SEED, m, state])
    return np.sort(rng.choice(m, size=sample, replace=False))


def _robots(st: State, sample: int | None, state: int) -> Any:
    idx = sampled_robots(st.robots, sample, state)
    return range(st.robots) if idx is None else idx.tolist()


def _velocity_kw(ctrl: controllers.Controller, st: State) -> dict[str, Any]:
    """``robot_velocities=`` for a controller that needs velocities (METHODS.md 4.8), else
    nothing; ValueError when the state has none (recorded under the ideal robot)."""
    if not ctrl.needs_velocities:
        return {}
    if st.velocities is None:
        raise ValueError(
            f"controller {ctrl.name!r} needs the robots' velocities: record the states under a "
            "robot model with a velocity state (record_states(..., robot=...))"
        )
    return {"robot_velocities": st.velocities}


def _one_kw(kw: dict[str, Any], i: int, near: Any) -> dict[str, Any]:
    """``velocity=``, ``neighbour_velocities=`` of robot i from :func:`_velocity_kw`'s."""
    if not kw:
        return {}
    v = kw["robot_velocities"]
    return {"velocity": v[i], "neighbour_velocities": v[near]}


def call_centralized(ctrl: controllers.Controller, st: State, nb: controllers.Neighbours) -> int:
    kw = _velocity_kw(ctrl, st)
    t0 = time.perf_counter_ns()
    ctrl.velocities(st.positions, st.v_max, nb, **kw)
    return time.perf_counter_ns() - t0


def _warm_up(
    controller: controllers.Controller,
    states: list[State],
    mode: str,
    radius: float,
    robot_sample: int | None = None,
) -> None:
    """Untimed calls on ``states``, then ``reset()``: the timed pass starts as a run does."""
    controller.reset()
    timer = compiled.robot_timer(controller) if mode == DISTRIBUTED else None
    for k, st in enumerate(states):
        nb = controllers.find_neighbours(st.positions, radius)
        kw = _velocity_kw(controller, st)
        if mode == CENTRALIZED:
            controller.velocities(st.positions, st.v_max, nb, **kw)
        elif timer is not None:  # compiled: the in-kernel clock (bench.timing.compiled)
            timer(st.positions, st.v_max, nb)
        else:
            for i in _robots(st, robot_sample, k):
                near = nb.of(i)
                controller.velocity_one(
                    st.positions[i], st.v_max[i], st.positions[near], **_one_kw(kw, i, near)
                )
    controller.reset()


def time_replay(
    controller: controllers.Controller,
    states: list[State],
    mode: str,
    *,
    warmup: int = DEFAULT_WARMUP,
    budget_s: float | None = None,
    sense_radius: float | None = None,
    robot_sample: int | None = None,
) -> Samples:
    """Time ``controller`` on the recorded ``states``, in order, in call ``mode``.

    centralized: one timed ``velocities(positions, v_max, neighbours)`` per state.
    distributed: per state, one timed ``velocity_one(p_i, v_m,i, p[N_i])`` per robot
    (the neighbour positions are gathered before the clock starts: they are the
    robot's sensed input), or per robot of :func:`sampled_robots` when
    ``robot_sample`` is given and a state has more robots. Neighbours come from
    ``controllers.find_neighbours`` with ``sense_radius`` (default
    ``controller.sense_radius``), timed apart as sensing. Warm-up and budget: see the
    module docstring.
    """
    if mode not in controller.modes:
        raise ValueError(
            f"controller {controller.name!r} has no {mode} call; its modes: {controller.modes}"
        )
    if not states:
        raise ValueError("no states to time")
    radius = float(controller.sense_radius if sense_radius is None else sense_radius)
    wall0 = time.perf_counter()

    _warm_up(controller, states[: max(0, warmup)], mode, radius, robot_sample)

    acc = SampleRecorder()
    budget_hit = False
    note = ""
    clock = time.perf_counter_ns
    timer = compiled.robot_timer(controller) if mode == DISTRIBUTED else None
    for k, st in enumerate(states):
        t0 = clock()
        nb = controllers.find_neighbours(st.positions, radius)
        acc.state(clock() - t0, st.robots, len(nb.pairs))
        if mode == CENTRALIZED:
            total = call_centralized(controller, st, nb)
            acc.call(total, controller.last, st.robots, k)
        elif timer is not None:
            compiled.time_state(acc, timer, st, nb, k, sampled_robots(st.robots, robot_sample, k))
        else:
            p, v = st.positions, st.v_max
            kw = _velocity_kw(controller, st)
            for i in _robots(st, robot_sample, k):
                near = nb.of(i)
                p_i, v_i, p_n, one = p[i], v[i], p[near], _one_kw(kw, i, near)
                t0 = clock()
                controller.velocity_one(p_i, v_i, p_n, **one)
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
) -> Samples:
    """Time the controller's own closed-loop run (``runner.run`` up to ``horizon_s``).

    The runner makes one all-robots call per step (``controller.velocities``); its
    ``call_ns``, ``call_infos`` and ``sense_ns`` are the samples, the first ``warmup``
    steps left out. For a controller without a centralized call, that call runs each
    robot's call in turn and reports each one's wall time (``CallInfo.extra
    ["robot_ns"]``): those are the samples (per = "robot"), so the units are the
    replay's (a step is the slowest robot's call, METHODS.md 5), not a sum over
    robots. Only the wall time of each robot's call is known there, not its split
    (``Samples.split`` False); the step's solver counts go with its first robot.

    Budget: with ``budget_s``, the run stops after the first step past that much wall
    time (the runner's whole step: sensing, the call and its own bookkeeping), once more
    than ``warmup`` steps ran; the samples are then marked ``budget_hit``.
    """
    from bench.sim import runner

    horizon = scenario.t_max if horizon_s is None else min(float(horizon_s), scenario.t_max)
    stopped: list[int] = []

    def stop(k: int, wall_s: float) -> bool:
        if budget_s is not None and k > warmup and wall_s > budget_s:
            stopped.append(k)
            return True
        return False

    # the python loop: its call_ns and sense_ns are the Python calls this view times
    # (METHODS.md 5), also for a compiled controller (METHODS.md 3.3)
    res = runner.run(scenario, controller, t_max=horizon, closed_loop="python", stop=stop)
    budget_hit = bool(stopped)
    note = (
        f"budget {budget_s:g} s hit after {stopped[0]} of "
        f"{math.ceil(horizon / scenario.dt - 1e-9)} steps"
        if stopped
        else ""
    )
    central = CENTRALIZED in controller.modes
    if not central and any("robot_ns" not in info.extra for info in res.call_infos):
        raise ValueError(
            f"the closed-loop view of {controller.name!r} needs each robot's call time "
            "(CallInfo.extra['robot_ns'] of its all-robots call); time its replay view only "
            "(closed_loop off)"
        )
    active = res.steps["active"].to_numpy()[1:]  # robots commanded at each call
    acc = SampleRecorder()
    for k in range(max(0, warmup), len(res.call_ns)):
        step, info, m = k - max(0, warmup), res.call_infos[k], int(active[k])
        acc.state(int(res.sense_ns[k]), m)
        if central:
            acc.call(int(res.call_ns[k]), info, m, step)
            continue
        counts = controllers.CallInfo(
            setup=info.setup, infeasible=info.infeasible, failed=info.failed, free=info.free
        )
        for i, ns in enumerate(info.extra["robot_ns"]):
            acc.call(int(ns), counts if i == 0 else None, m, step)
    if central:
        return acc.samples(CENTRALIZED, "step", "closed_loop", budget_hit, note)
    return acc.samples(DISTRIBUTED, "robot", "closed_loop", budget_hit, note, split=False)
