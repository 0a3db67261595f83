"""The closed loop of METHODS.md section 3: sense, control, integrate, measure.

Single integrators p_dot = v, forward Euler with step dt. Each step, for the
robots still in the tube (the *active* ones):

1. sense: neighbour sets within ``controller.sense_radius`` by KD-tree
   (``controllers.find_neighbours``), timed -> ``sense_ns``;
2. control: ``controller.velocities(...)`` for all active robots, timed ->
   ``call_ns``; its ``CallInfo`` is kept -> ``call_infos``. Every velocity must be
   finite with |v_i| <= v_m,i (relative tolerance ``SPEED_RTOL``): a controller that
   breaks this is a bug, reported as :class:`VelocityBoundError`;
3. integrate: p += v dt;
4. measure the new state: one ``tube.project`` of the active robots (for a compiled
   controller, its compiled twin, bit for bit; the metrics' wall distance then by
   ``controllers.compiled.walls``), whose frame serves both the metrics
   (``bench.sim.metrics``) and the arrival test: a robot with
   l(p_i) = s - L >= -eps_0 has arrived and is removed (Assumption 4, eq.
   arrivialairway). A robot outside the walls (true boundary distance < 0) has
   *left the tube*: it is removed too, counted in ``left_tube`` and never as arrived
   (a coarse step can carry a robot far outside, where l(p) means nothing).

A non-ideal ``bench.sim.robots.RobotModel`` (noise, latency, dropouts, a control period,
lag) runs :class:`_DisturbedLoop` (METHODS.md 3.1; 2-D and 3-D), the ideal one the loop
above. Where a compiled loop kernel runs the controller (``bench.sim.compiled_loop``, 2-D;
METHODS.md 3.3) the steps run in compiled code, bit for bit; else this loop calls a
compiled controller (3-D: its frames).

The run ends when every robot has arrived, at t_max (``timeout``), or when no
active robot advanced ``STALL_PROGRESS_M`` of arc length within
``STALL_WINDOW_S`` (``stalled``; measured from the last time one did).
"""

from __future__ import annotations

import copy
import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

import controllers
from bench.sim import compiled_loop, metrics, robots, sensing, step_checks, stepping
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import run_steps
from bench.sim.state_sampler import StateSampler
from bench.sim.step_checks import SPEED_RTOL as SPEED_RTOL  # the runner's names, as before
from bench.sim.step_checks import STALL_PROGRESS_M, STALL_WINDOW_S, check_velocities, outside
from bench.sim.step_checks import VelocityBoundError as VelocityBoundError
from controllers.compiled import COMPILED

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario

# Wall-clock entries of metrics.json; every other entry is deterministic.
TIMING_KEYS = (
    "call_median_us",
    "sense_median_us",
    "wall_s",
    "startup_s",
    "recovery_time_share",
    "recovery_cost_factor",
)
AUTO, LOOPS = compiled_loop.AUTO, compiled_loop.LOOPS  # run(closed_loop=...)


@dataclass
class RunResult:
    """One closed-loop run. Times in seconds, positions in metres.

    metrics: the metrics.json content (see :func:`run`); steps: one row per
    recorded state (``bench.sim.metrics.STEP_COLUMNS``), t = 0 first; arrival_s: (M,)
    arrival times, NaN where not arrived; times_s: (T+1,); trajectory: (T+1, M, 2)
    with NaN after a robot arrived, or None; call_ns, sense_ns: (T,) wall time of
    each controller call and neighbour search [ns]; call_infos: the controller's
    ``CallInfo`` of each step; loop_note: why the python loop ran a controller that has a
    compiled kernel (``closed_loop="auto"``), "" otherwise.
    """

    metrics: dict[str, Any]
    steps: pd.DataFrame
    arrival_s: NDArray[np.float64]
    times_s: NDArray[np.float64]
    trajectory: NDArray[np.float64] | None
    call_ns: NDArray[np.int64]
    sense_ns: NDArray[np.int64]
    call_infos: list[controllers.CallInfo]
    loop_note: str = ""


class _ClosedLoop:
    """A run in progress: positions, the active robots, the logs; :meth:`step` advances it."""

    def __init__(
        self,
        scenario: Scenario,
        ctrl: controllers.Controller,
        record: bool,
        sampler: StateSampler | None = None,
    ) -> None:
        self.scenario, self.ctrl, self.tube = scenario, ctrl, scenario.tube
        m = scenario.robots
        self.p = np.array(scenario.positions, dtype=float)
        self.dim = self.p.shape[1]  # 2, or 3 on a three-dimensional tube
        self.idx = np.arange(m)  # the active robots
        self.arrival = np.full(m, np.nan)
        self.left = np.full(m, np.nan)  # time a robot left the tube
        self.log = metrics.StepLog.empty()
        self.motion = metrics.MotionLog(m, self.dim)
        self.project: Callable[[Any], Any] = self.tube.project
        self.wall_distance: metrics.WallDistance | None = None  # Tube.boundary_distance
        if ctrl.impl == COMPILED and self.dim == 3:  # the compiled 3-D frames (the same,
            from controllers.compiled.geometry3d import project as project3d  # tested)

            self.project = functools.partial(project3d, self.tube)  # walls: Tube3D's own
        elif ctrl.impl == COMPILED:  # the tube's compiled queries: the same frames, and wall
            from controllers.compiled import walls  # distances within 1e-9 m
            from controllers.compiled.geometry import project

            self.project = functools.partial(project, self.tube)
            self.wall_distance = functools.partial(walls.boundary_distance, self.tube)
        frame: Any = self.project(self.p)
        self.log.record(0.0, self.tube, self.p, frame, self.wall_distance)
        self.traj = [self.p.copy()] if record else None
        self.sampler = sampler  # the rows of some steps, without the whole trajectory
        if sampler is not None and sampler.wants(0):
            sampler.keep(0, self.p.copy())
        self.call_ns: list[int] = []
        self.sense_ns: list[int] = []
        self.infos: list[controllers.CallInfo] = []
        # stall detection: arc length to go at the last progress, and its time
        self.s_ref = np.array(self.tube.length_to_finish(self.p, frame), dtype=float)
        self.t_ref = 0.0
        self.motion.arc(self.idx, self.s_ref, 0.0)

    def step(self, k: int, dt: float) -> None:
        """Step k (time k dt): sense, control, integrate, measure, remove the arrived."""
        ctrl, idx = self.ctrl, self.idx
        pos, vmax = self.p[idx], self.scenario.v_max[idx]
        t0 = time.perf_counter_ns()
        nb = controllers.find_neighbours(pos, ctrl.sense_radius)
        t1 = time.perf_counter_ns()
        v = ctrl.velocities(pos, vmax, nb)
        t2 = time.perf_counter_ns()
        self.sense_ns.append(t1 - t0)
        self.call_ns.append(t2 - t1)
        self.infos.append(copy.copy(ctrl.last))
        v = check_velocities(ctrl, v, vmax, idx, k, self.dim)
        pos = pos + v * dt
        self.advance(k, dt, idx, pos, v)

    def advance(
        self, k: int, dt: float, idx: NDArray[np.intp], pos: NDArray[np.float64], v: Any
    ) -> NDArray[np.intp]:
        """Robots ``idx`` moved to ``pos`` at velocity ``v`` in step k: record, measure,
        remove the arrived and those that left the tube; returns the ids removed."""
        tube = self.tube
        self.p[idx] = pos
        self.motion.record(idx, v, dt)
        t = k * dt
        frame = self.project(pos)  # once per step: metrics and arrivals
        self.log.record(t, tube, pos, frame, self.wall_distance)
        keep = self.sampler is not None and self.sampler.wants(k)
        if self.traj is not None or keep:
            here = np.isnan(self.arrival) & np.isnan(self.left)
            row = np.where(here[:, None], self.p, np.nan)
            if self.traj is not None:
                self.traj.append(row)
            if keep:
                assert self.sampler is not None
                vel = self.state_velocities()
                if vel is not None:
                    vel = np.where(here[:, None], vel, np.nan)
                self.sampler.keep(k, row, vel)

        ell = np.asarray(tube.length_to_finish(pos, frame), dtype=float)
        self.motion.arc(idx, ell, dt)
        if np.any(ell - self.s_ref[idx] >= STALL_PROGRESS_M):
            self.s_ref[idx], self.t_ref = ell, t
        left = outside(tube, pos, frame)
        done = (ell >= -self.scenario.eps_0) & ~left
        if done.any():
            self.arrival[idx[done]] = t
            self.t_ref = t  # an arrival is progress
        if left.any():
            self.left[idx[left]] = t
        if done.any() or left.any():
            self.idx = idx[~(done | left)]
        return idx[done | left]

    def state_velocities(self) -> NDArray[np.float64] | None:
        """The robots' velocity state by id (M, dim) [m/s]; None: the ideal robot has none."""
        return None

    def stalled(self, t: float) -> bool:
        """No active robot advanced ``STALL_PROGRESS_M`` within ``STALL_WINDOW_S`` up to t."""
        return t - self.t_ref >= STALL_WINDOW_S - 1e-9


class _DisturbedLoop(_ClosedLoop):
    """A run under a non-ideal :class:`bench.sim.robots.RobotModel` (METHODS.md 3.1).

    The controller runs every T_c / dt steps on the perceived swarm (``bench.sim.sensing``)
    and its command is held between calls (zero-order hold, by robot id); the robots
    follow it through ``bench.sim.robots.Actuator``. Directed views (per-observer noise,
    dropouts) run each robot's own distributed call; a controller without one
    (cbf-central) gets the pairs whose two links both survived. Metrics, arrivals and
    violations use the true positions, as in the ideal loop.
    """

    def __init__(
        self,
        scenario: Scenario,
        ctrl: controllers.Controller,
        record: bool,
        model: RobotModel,
        dt: float,
        sampler: StateSampler | None = None,
    ) -> None:
        super().__init__(scenario, ctrl, record, sampler)
        self.model = model
        self.every = model.control_steps(dt)
        self.seeing = sensing.Perception(
            model, self.p, ctrl.sense_radius, int(scenario.seed or 0), model.latency_steps(dt)
        )
        self.actuator = robots.Actuator(model, scenario.robots, self.dim)
        self.v_cmd = np.zeros((scenario.robots, self.dim))  # the held command, by robot id
        # an acceleration-level controller (its commands are accelerations, METHODS.md 4.8)
        self.accelerations = ctrl.command == controllers.ACCELERATION
        self.velocities = ctrl.needs_velocities  # the views carry the robots' velocities
        if sampler is not None and 0 in sampler.rows and model.has_velocities:
            sampler.velocity_rows[0] = np.zeros_like(sampler.rows[0])  # at rest

    def state_velocities(self) -> NDArray[np.float64] | None:
        return self.actuator.v.copy() if self.model.has_velocities else None

    def step(self, k: int, dt: float) -> None:
        """Step k: (at a control step) perceive and control, then actuate and measure."""
        idx = self.idx
        if (k - 1) % self.every == 0:
            self.v_cmd[idx] = self._control(k)
        pos, v = self.actuator.advance(idx, self.p[idx], self.v_cmd[idx], dt, self.accelerations)
        removed = self.advance(k, dt, idx, pos, v)
        self.seeing.record(k, self.p, removed, self.actuator.v if self.velocities else None)

    def _control(self, k: int) -> NDArray[np.float64]:
        """Commands of the robots in the tube from the state perceived at time (k - 1) dt."""
        ctrl, idx = self.ctrl, self.idx
        t0 = time.perf_counter_ns()
        view = self.seeing.view(k - 1, self.velocities)
        vmax = self.scenario.v_max[view.ids]
        mine = np.searchsorted(view.ids, idx)  # the robots commanded, within the view
        distributed = controllers.DISTRIBUTED in ctrl.modes
        if view.directed and not distributed:
            view.neighbours = view.mutual_pairs()
        t1 = time.perf_counter_ns()
        if view.neighbours is not None:
            kw = {"robot_velocities": view.velocities} if self.velocities else {}
            v = np.asarray(ctrl.velocities(view.positions, vmax, view.neighbours, **kw))[mine]
        else:
            v = self._each_robot(view, vmax, mine)
        t2 = time.perf_counter_ns()
        self.sense_ns.append(t1 - t0)
        self.call_ns.append(t2 - t1)
        self.infos.append(copy.copy(ctrl.last))
        if self.accelerations:
            return step_checks.check_accelerations(ctrl, v, self.model.a_max_mps2, idx, k, self.dim)
        return check_velocities(ctrl, v, self.scenario.v_max[idx], idx, k, self.dim)

    def _each_robot(
        self, view: sensing.View, vmax: NDArray[np.float64], mine: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Each commanded robot's own distributed call on its own view; CallInfo summed."""
        ctrl = self.ctrl
        ptr, to, seen = view.links_ptr, view.links_to, view.links_pos
        assert ptr is not None and to is not None and seen is not None
        out = np.empty((len(mine), self.dim))
        total = controllers.CallInfo()
        for row, a in enumerate(mine.tolist()):
            lo, hi = ptr[a], ptr[a + 1]
            kw = {}
            if self.velocities:  # the robot's own velocity and its neighbours' as it sees them
                assert view.velocities is not None and view.links_vel is not None
                kw = {"velocity": view.velocities[a], "neighbour_velocities": view.links_vel[lo:hi]}
            out[row] = ctrl.velocity_one(
                view.positions[a],
                float(vmax[a]),
                seen[lo:hi],
                index=int(view.ids[a]),
                neighbour_indices=view.ids[to[lo:hi]],
                **kw,
            )
            total.add(ctrl.last)
        ctrl.last = total
        return out


def run(
    scenario: Scenario,
    controller: controllers.Controller | str,
    *,
    dt: float | None = None,
    t_max: float | None = None,
    record_trajectory: bool = False,
    sampler: StateSampler | None = None,
    progress: bool = False,
    robot: RobotModel | None = None,
    closed_loop: str = AUTO,
    stop: Callable[[int, float], bool] | None = None,
) -> RunResult:
    """Run ``controller`` (an instance, or a name built by ``scenario.controller``) on ``scenario``.

    dt, t_max: step and horizon [s], the scenario's by default
    (``scenario_checks.run_steps``). metrics (the metrics.json content): scenario and
    controller identity (with ``controller.describe()``), robots, arrivals
    (``bench.sim.metrics.arrival_summary``),
    ``left_tube`` (robots that left the tube), ``status`` ("arrived", "timeout",
    "stalled" or "left_tube": the run ended with robots outside) and its flags
    ``timeout`` and ``stalled``, steps, dt_s, t_max_s, the robot model's settings
    (``RobotModel.settings``), safety figures
    (``bench.sim.metrics.safety_summary``), motion (``MotionLog.summary``), CallInfo
    totals (solves, infeasible, infeasible_pair, failed, recoveries, brakes summed;
    max_slack maxed), the recovery path's cost (``metrics.recovery_cost``) and the wall-clock
    figures ``TIMING_KEYS``, the only entries that
    differ between identical runs.

    record_trajectory: keep the whole trajectory (``RunResult.trajectory``). sampler: keeps
    the rows of the steps it wants while the run goes, bit for bit, without the whole
    trajectory (``bench.sim.state_sampler``); None keeps none.

    robot: the robot and sensing model (``bench.sim.robots``; None: the ideal robot, run
    by the loop below unchanged). Its noise is seeded by ``scenario.seed`` (0 for the
    preset's start). Under a model with T_c > dt, ``call_ns``, ``sense_ns`` and
    ``call_infos`` have one entry per controller call, not per step.

    closed_loop: ``auto`` (the compiled loop, ``bench.sim.compiled_loop``, where it can run
    this: a compiled apf, apf-panel or cbf-distributed on a 2-D tube, any robot model, or a
    compiled cbf-central (``compiled_loop.unsupported`` says what not); else the python
    loop), ``python`` or ``compiled`` (else a ScenarioError); ``loop`` in metrics.json.

    stop: called after each step k of the python loop with the wall time since the loop
    started [s]; True ends the run there, as a timeout (the timing's budget, METHODS.md 5).
    Python loop only: with the compiled loop it is a ValueError.
    """
    start = time.perf_counter()
    ctrl = scenario.controller(controller) if isinstance(controller, str) else controller
    steps = run_steps(scenario, dt, t_max)
    dt, t_max, n_max = steps.dt, steps.t_max, steps.steps
    model = robots.IDEAL if robot is None else robot
    model.check(dt, ctrl)
    ctrl.bind_hold(held := model.control_steps(dt) * dt)  # the command hold (METHODS.md 4.7)
    if model.accelerations:  # the robot's limit and the control period (METHODS.md 4.8)
        ctrl.bind_robot(model.a_max_mps2, held)
    loop = (
        _ClosedLoop(scenario, ctrl, record_trajectory, sampler)
        if model.ideal
        else _DisturbedLoop(scenario, ctrl, record_trajectory, model, dt, sampler)
    )
    use, note = compiled_loop.choose(closed_loop, ctrl, model)
    ctrl.reset()
    if stop is not None and use == COMPILED:
        raise ValueError("runner.run: stop= needs the python loop (closed_loop='python')")
    kern = compiled_loop.prepare(loop, dt) if use == COMPILED else None
    startup = time.perf_counter() - start
    bar = stepping.progress_bar(t_max) if progress else None
    wall0 = time.perf_counter()

    if kern is not None:
        k, stalled = compiled_loop.run_steps(loop, kern, n_max, dt, t_max, bar)
    else:
        k, stalled = stepping.python_steps(loop, n_max, dt, t_max, bar, stop)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - wall0

    steps = pd.DataFrame(loop.log.arrays(), columns=list(metrics.STEP_COLUMNS))
    c_ns = np.asarray(loop.call_ns, dtype=np.int64)
    s_ns = np.asarray(loop.sense_ns, dtype=np.int64)
    left = int(np.count_nonzero(~np.isnan(loop.left)))
    status = "stalled" if stalled else "timeout" if loop.idx.size else "arrived"
    if status == "arrived" and left:
        status = "left_tube"  # the run ended because no robot is left in the tube
    out: dict[str, Any] = {
        **_identity(scenario, ctrl),
        **metrics.arrival_summary(loop.arrival, k * dt),
        "left_tube": left,
        "status": status,
        "timeout": status == "timeout",
        "stalled": stalled,
        "steps": k,
        "dt_s": dt,
        "t_max_s": t_max,
        "loop": use,
        **model.settings(dt),
        **metrics.safety_summary(
            steps["min_pair_distance_m"].to_numpy(),
            steps["min_boundary_distance_m"].to_numpy(),
            scenario.r_s,
        ),
        **loop.motion.summary(),
        **metrics.call_totals(loop.infos),
        **metrics.recovery_cost(loop.infos, c_ns),
        "call_median_us": metrics.median_us(c_ns),
        "sense_median_us": metrics.median_us(s_ns),
        "wall_s": wall,
        "startup_s": startup,
    }
    return RunResult(
        metrics=out,
        steps=steps,
        arrival_s=loop.arrival,
        times_s=steps["time_s"].to_numpy(),
        trajectory=np.stack(loop.traj) if loop.traj is not None else None,
        call_ns=c_ns,
        sense_ns=s_ns,
        call_infos=loop.infos,
        loop_note=note,
    )


def _identity(scenario: Scenario, ctrl: controllers.Controller) -> dict[str, Any]:
    """What was run: the scenario (name, seed, options, robots, radii) and ``describe()``."""
    return {
        "scenario": scenario.name,
        **ctrl.describe(),
        "seed": scenario.seed,
        **{f"scenario_{key}": val for key, val in scenario.options.items()},
        "robots": scenario.robots,
        "r_s_m": scenario.r_s,
        "r_a_m": scenario.r_a,
    }
