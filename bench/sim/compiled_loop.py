"""The compiled closed loop (METHODS.md 3.3): the runner's steps in compiled code, for the
ideal robot and under the robot and sensing models of METHODS.md 3.1 (on a 3-D tube of
constant radius, the ideal robot: ``controllers.compiled.blocks3d``).

``runner.run`` builds its python loop (``runner._ClosedLoop``: the start state measured,
the logs begun) and, where the compiled loop can run the controller and robot model
(:func:`unsupported` says why not), hands it to :func:`prepare` (the kernel loaded
before the loop's clock starts) and :func:`run_steps`. That runs blocks of
``BLOCK_STEPS`` steps in ``controllers.compiled.loop`` (sense by cell list, control by the
controller's own kernel, integrate, measure; a compiled cbf-central's in
``controllers.compiled.central_loop``, its calls with a sparse rest or a recovery finished
by Python within the block, ``central_disturbed`` under a robot model; under a robot model
``controllers.compiled.disturbed_loop``: perception, held commands, actuation, the python
loop's random streams), updating the loop's own arrays in place, and returns to Python per
block for the progress bar, the step table, the CallInfo of each call, the trajectory
rows the run keeps (``StateSampler``, ``record_trajectory``) and, within a block, only for
what needs Python: a step whose compiled general wall search met a tie of wall samples
the KD-tree may break either way (``Tube.settle_distance`` with the leaving test,
``step_checks.outside``, run here), and the error of a velocity beyond its bound.

Every decision and figure is the python loop's with the same compiled controller, bit
for bit (tested: trajectories, steps, arrivals, metrics but the wall-clock ones): the
same neighbour sets in the same order, the same kernels, the same sums in numpy's
order. ``call_ns`` and ``sense_ns`` are read by the monotonic clock inside compiled code
around the controller kernel and the neighbour search: the kernels' own time, without
the Python of an all-robots call (its checks and allocations, a few us).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import ScenarioError
from bench.sim.sensing import CANDIDATE_SIGMAS
from bench.sim.step_checks import (
    SPEED_RTOL,
    STALL_PROGRESS_M,
    STALL_WINDOW_S,
    check_velocities,
    outside,
)
from controllers.compiled import COMPILED, PYTHON

if TYPE_CHECKING:
    from controllers.compiled.closed_loop import LoopKernel
    from controllers.compiled.loop import Block

AUTO = "auto"  # runner.run(closed_loop=...): the compiled loop where it can run, else python
LOOPS = (AUTO, PYTHON, COMPILED)
BLOCK_STEPS = 50  # steps per compiled call (the python loop's progress-bar period)
BLOCK_ROW_BYTES = float(1 << 26)  # at most this many bytes of trajectory rows per block


def unsupported(ctrl: controllers.Controller, model: RobotModel) -> str | None:
    """Why the compiled loop cannot run ``ctrl`` under ``model``; None when it can."""
    if ctrl.impl != COMPILED:
        return f"controller {ctrl.name!r} runs impl={ctrl.impl}"
    from controllers.compiled.closed_loop import kernel_kind

    if ctrl.dim == 3:
        return _unsupported_3d(ctrl, model)

    if kernel_kind(ctrl) is None:
        return f"controller {ctrl.name!r} has no compiled kernel the loop calls"
    if ctrl.command == controllers.ACCELERATION or ctrl.needs_velocities:
        return (
            f"controller {ctrl.name!r} commands accelerations or needs the robots' velocities "
            "(order=2 runs in the python loop)"
        )
    if kernel_kind(ctrl) == "central":
        return _central_unsupported(ctrl, model)
    return None


def _unsupported_3d(ctrl: controllers.Controller, model: RobotModel) -> str | None:
    """Why the compiled loop cannot run ``ctrl`` on its three-dimensional tube
    (``controllers.compiled.blocks3d``: the ideal robot, a tube of constant radius, the
    compiled apf, cbf-distributed and cbf-central)."""
    from controllers.compiled.closed_loop import THREE_D, kernel_kind

    kind = kernel_kind(ctrl)
    if kind not in (*THREE_D, "central"):
        runs = "apf, cbf-distributed and cbf-central"
        return f"on a 3-D tube the compiled loop runs {runs}, not {ctrl.name!r}"
    if not model.ideal:
        return "on a 3-D tube the compiled loop runs the ideal robot only"
    tube: Any = ctrl.tube  # a Tube3D (its walls: tube.walls3d.Walls3D)
    if not tube.walls.constant:
        return "on a 3-D tube the compiled loop needs a constant radius (the wall distance d_t)"
    return _central_unsupported(ctrl, model) if kind == "central" else None


def _central_unsupported(ctrl: controllers.Controller, model: RobotModel) -> str | None:
    """Why the compiled loop cannot run a compiled ``cbf-central`` (``central_loop``)."""
    pairs = getattr(ctrl, "pairs", None)
    if pairs not in ("neighbours", "all"):
        return f"cbf-central's pairs={pairs} runs in the python loop (neighbours and all: compiled)"
    return None


def prepare(loop: Any, dt: float) -> LoopKernel:
    """The compiled state of ``loop`` (a ``runner._ClosedLoop`` just built), its kernel
    loaded (compiled, or read from numba's disk cache) by a call that runs no step: the
    start-up the runner reports apart from the loop's time (``startup_s``)."""
    from controllers.compiled import loop as kernel

    kern = _kernel(loop, dt)
    status = kern.run(kern.block(0, np.zeros(0, dtype=bool)), 0)
    if status != kernel.BLOCK_END:  # pragma: no cover - a call of no step does nothing
        raise RuntimeError(f"the compiled loop's load call returned status {status}")
    return kern


def choose(closed_loop: str, ctrl: controllers.Controller, model: RobotModel) -> tuple[str, str]:
    """The loop that runs (``runner.run``'s ``closed_loop``), ``python`` or ``compiled``, and
    why the python loop runs a compiled controller the compiled loop cannot ("" otherwise);
    a ScenarioError for an unknown name or ``compiled`` where it cannot run."""
    if closed_loop not in LOOPS:
        raise ScenarioError(f"closed_loop must be one of {', '.join(LOOPS)}, got {closed_loop!r}")
    if closed_loop == PYTHON:
        return PYTHON, ""
    reason = unsupported(ctrl, model)
    if reason is None:
        return COMPILED, ""
    if closed_loop == COMPILED:
        raise ScenarioError(f"closed_loop=compiled cannot run this: {reason}")
    if ctrl.impl != COMPILED:  # the python loop is the only loop of a python controller
        return PYTHON, ""
    return PYTHON, f"the python closed loop ran: {reason}"


def run_steps(
    loop: Any, kern: LoopKernel, n_max: int, dt: float, t_max: float, bar: Any
) -> tuple[int, bool]:
    """Steps 1..n_max of ``loop`` (a ``runner._ClosedLoop`` just built; ``kern`` from
    :func:`prepare`) in compiled code, until no robot is active or the run stalls; (the
    last step, stalled)."""
    m = len(loop.p)
    wanted = loop.traj is not None or loop.sampler is not None
    block_steps = BLOCK_STEPS
    if wanted:
        block_steps = max(1, min(BLOCK_STEPS, int(BLOCK_ROW_BYTES // (16 * m))))
    from controllers.compiled import loop as kernel

    status = kernel.BLOCK_END
    while kern.done < n_max and status == kernel.BLOCK_END:
        first = kern.done + 1
        last = min(n_max, (kern.done // block_steps + 1) * block_steps)
        steps = range(first, last + 1)
        want = np.array([_wants(loop, k) for k in steps], dtype=bool)
        block = kern.block(len(steps), want)
        status = kern.run(block, last)
        while status == kernel.SETTLE:
            _settle(loop, kern)
            status = kern.finish(block)
            if status == kernel.CONTINUE:
                status = kern.run(block, last)
        _flush(loop, kern, block, first)
        if status == kernel.BAD_VELOCITY:
            _raise_velocity(loop, kern)
        if bar is not None:
            bar.set_postfix_str(f"active={kern.active}", refresh=False)  # not 1e+5
            bar.update(min(kern.done * dt, t_max) - bar.n)
    loop.idx = kern.state.idx[: kern.active].astype(np.intp)
    loop.t_ref = float(kern.state.t_ref[0])
    loop.motion.set_sums(kern.state.sums)
    if loop.infos:
        loop.ctrl.last = copy.copy(loop.infos[-1])
    return kern.done, status == kernel.STALLED


def _kernel(loop: Any, dt: float) -> LoopKernel:
    """The compiled state of ``loop``: its own arrays (updated in place) and the settings."""
    from controllers.compiled.closed_loop import LoopKernel
    from controllers.compiled.loop import Settings, State

    sc, ctrl = loop.scenario, loop.ctrl
    model: RobotModel | None = getattr(loop, "model", None)  # None: the ideal loop
    m = len(loop.p)
    path, prev, s_last = loop.motion.arrays()
    idx = np.zeros(m, dtype=np.int64)
    idx[: len(loop.idx)] = loop.idx
    state = State(
        p=loop.p,
        v_max=np.array(sc.v_max, dtype=float),  # a writable copy: the kernel's warm-up types
        idx=idx,
        arrival=loop.arrival,
        left=loop.left,
        path=path,
        prev=prev,
        s_last=s_last,
        s_ref=loop.s_ref,
        sums=loop.motion.sums(),
        ints=np.array([len(loop.idx), 0, 0, 0, 0], dtype=np.int64),
        t_ref=np.array([loop.t_ref]),
    )
    settings = Settings(
        dt=float(dt),
        radius=float(ctrl.sense_radius),
        length=float(loop.tube.length),
        eps_0=float(sc.eps_0),
        speed_factor=1.0 + SPEED_RTOL,
        stall_limit=STALL_WINDOW_S - 1e-9,
        stall_progress=STALL_PROGRESS_M,
    )
    if model is None:
        from controllers.compiled.central_loop import CentralKernel
        from controllers.compiled.closed_loop import kernel_kind

        kind = CentralKernel if kernel_kind(ctrl) == "central" else LoopKernel
        return kind(ctrl, settings, state)
    return _disturbed(loop, dt, settings, state, model)


def _disturbed(loop: Any, dt: float, settings: Any, state: Any, model: RobotModel) -> LoopKernel:
    """The compiled state of a ``runner._DisturbedLoop`` (METHODS.md 3.1): its perception's
    ring, removal steps and random generators, its actuator's velocity state and its held
    commands, the caller's own arrays."""
    from controllers.compiled.central_disturbed import DisturbedCentralKernel
    from controllers.compiled.closed_loop import kernel_kind
    from controllers.compiled.disturbed_loop import DisturbedKernel
    from controllers.compiled.perception import Model

    sigma = float(model.sensing_noise_m)
    consts = Model(
        every=model.control_steps(dt),
        delay=model.latency_steps(dt),
        sigma=sigma,
        observer_noise=sigma > 0 and model.noise_model == "per-observer",
        dropout=float(model.dropout),
        directed=model.per_observer,
        reach=float(loop.ctrl.sense_radius) + CANDIDATE_SIGMAS * sigma,
        lag=not model.instant,
        has_velocity=model.has_velocities,
        tau=float(model.tau_s),
        a_max=float(model.a_max_mps2),
    )
    seeing = loop.seeing
    arrays = (seeing.ring, seeing.removed_step, loop.actuator.v, loop.v_cmd)
    kind = DisturbedCentralKernel if kernel_kind(loop.ctrl) == "central" else DisturbedKernel
    return kind(loop.ctrl, settings, state, consts, arrays, seeing.noise, seeing.drops)


def _wants(loop: Any, k: int) -> bool:
    """Whether step k's trajectory row may be kept (the sampler decides again on keeping)."""
    return loop.traj is not None or (loop.sampler is not None and loop.sampler.wants(k))


def _settle(loop: Any, kern: LoopKernel) -> None:
    """A step's measurement the compiled search left ambiguous (``wall_search``): the
    general wall search of the rows the foot-point search did not settle, and the leaving
    test (as the python loop)."""
    n, x = kern.active, kern.scratch
    pos = x.pos[:n].copy()
    if kern.three_d:  # a robot outside its section: the tube's own search
        from controllers.compiled.geometry3d import frame_of as frame_of3d

        frame3d = frame_of3d(x.frames[:n])
        x.dist[:n] = loop.tube.boundary_distance(pos, frame3d)
        x.outside[:n] = outside(loop.tube, pos, frame3d)
        return
    from controllers.compiled.geometry import frame_of

    frame = frame_of(x.frames[:n])
    x.dist[:n] = loop.tube.settle_distance(pos, frame, x.dist[:n].copy(), x.ok[:n].copy())
    x.outside[:n] = outside(loop.tube, pos, frame)


def _flush(loop: Any, kern: LoopKernel, block: Block, first: int) -> None:
    """The block's rows into the loop's logs: step table, timings, CallInfo, trajectory."""
    from controllers.compiled.loop import ROWS

    done = int(kern.state.ints[ROWS])  # the block's steps done
    log = loop.log
    log.time_s.extend(block.time[:done].tolist())
    log.active.extend(block.active[:done].tolist())
    log.min_pair_distance_m.extend(block.pair[:done].tolist())
    log.min_boundary_distance_m.extend(block.bound[:done].tolist())
    calls = getattr(kern, "call_rows", done)  # a disturbed loop's calls, else one a step
    loop.call_ns.extend(block.call_ns[:calls].tolist())
    loop.sense_ns.extend(block.sense_ns[:calls].tolist())
    for c in range(calls):
        loop.infos.append(_info(kern, block, c))
    vrows = getattr(getattr(kern, "calls", None), "vrows", None)
    r = 0
    for b in range(done):
        if not block.want[b]:
            continue
        row, r = block.rows[r], r + 1
        if loop.traj is not None:
            loop.traj.append(row)
        if loop.sampler is not None and loop.sampler.wants(first + b):
            vel = vrows[r - 1].copy() if vrows is not None and len(vrows) else None
            loop.sampler.keep(first + b, row if loop.traj is not None else row.copy(), vel)


def _info(kern: LoopKernel, block: Block, b: int) -> controllers.CallInfo:
    """Step b's CallInfo, as the controller's all-robots call sets ``last``."""
    if kern.kind == "central":  # its own figures (``central_loop.CentralKernel.info``)
        return kern.info(block, b)  # type: ignore[attr-defined]
    stats = block.stats[b]
    if kern.kind in ("apf", "panel", "apf3d"):
        return controllers.CallInfo(geometry_ns=int(stats[1]), build_ns=int(stats[2]))
    from controllers.cbf_distributed import call_info

    info = call_info(stats, float(block.slack[b]))
    calls = getattr(kern, "calls", None)  # a disturbed loop: the call's own count
    robots = int(block.active[b]) if calls is None else int(calls.robot_ns[b])
    if robots >= 0:  # -1: a directed view's own calls, summed (no per-robot times)
        info.extra["robot_ns"] = block.robot_ns[b, :robots].copy()
    return info


def _raise_velocity(loop: Any, kern: LoopKernel) -> None:
    """The runner's VelocityBoundError for the step that stopped on a velocity."""
    n, x = kern.active, kern.scratch
    idx: NDArray[np.intp] = kern.state.idx[:n].astype(np.intp)
    check_velocities(loop.ctrl, x.v[:n].copy(), x.vm[:n].copy(), idx, kern.done + 1)
    raise RuntimeError("the compiled loop stopped on a velocity the bound accepts")
