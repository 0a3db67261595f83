"""``tubebench simulate``: one closed-loop run, its metrics, step table and figures."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, Any

from bench import defaults
from bench.commands import checks, parsers, robot_args
from bench.commands import common_args as ca
from bench.commands.parsers import count, name, positive_float

if TYPE_CHECKING:
    from bench.sim.scenario_checks import RunSteps
    from bench.sim.scenarios import Scenario

HELP = "run one controller on one scenario and write its metrics and figures"
CLOSED_LOOPS = ("auto", "python", "compiled")  # bench.sim.runner.LOOPS

DESCRIPTION = """\
Run one controller on one scenario in the closed loop (single integrators,
forward Euler) until every robot has crossed the finishing line, the horizon
is reached, or the swarm stalls. The robot and sensing options make the robots
non-ideal: noisy, late or missing perceptions, a slower control rate, velocity
or acceleration lag (docs/METHODS.md 3.1). Writes into --out:

  metrics.json           per-run figures: arrivals, min distances, violations,
                         throughput, chatter, solver counts, step-time medians
  steps.csv              one row per step: time_s, active, min_pair_distance_m,
                         min_boundary_distance_m
  figures/distances.png  minimum distances over time with the 2 r_s and r_s limits
  figures/snapshots.png  the swarm in the tube at four times
  trajectory.npz         positions (T+1, M, 2) [m] ((T+1, M, 3) in 3D), with
                         --save-trajectory
  animation.mp4          the run as a video (animation.gif without an encoder), with --animate
"""

EPILOG = """\
examples:
  tubebench simulate --scenario paper-sine --controller apf
  tubebench simulate --scenario tello-lab --controller cbf-central --solver clarabel --relax l1
  tubebench simulate --scenario examples/scenario.toml --controller apf --seed 3
  tubebench simulate --scenario dense --robots 200 --controller apf --t-max 20
  tubebench simulate --scenario helix-3d --controller apf
  tubebench simulate --scenario paper-sine --controller apf --param k2=2 --param k3=0.5
  tubebench simulate --scenario paper-sine --controller cbf-central --sensing-noise 0.02 --seed 1
  tubebench simulate --scenario tello-lab --controller apf --latency 0.1 --control-period 0.05 \\
      --robot-model double --tau 0.1 --a-max 4
  tubebench simulate --scenario paper-sine --controller cbf-central --param order=2 \\
      --robot-model acceleration --a-max 5
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "simulate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenario_options(p, sweep=False, default=None, robots="the scenario's")
    p.add_argument(
        "--controller",
        type=name,
        required=True,
        metavar="NAME",
        help="controller name (see `tubebench list`)",
    )
    p.add_argument(
        "--dt",
        type=positive_float,
        metavar="S",
        help="integration step [s] (default the scenario's)",
    )
    ca.add_t_max(p, "the scenario's")
    p.add_argument(
        "--seed",
        type=count,
        metavar="N",
        help="seeded start: 0 the preset's own (default), N > 0 every start jittered by up "
        "to 5 cm, as in `tubebench safety`",
    )
    ca.add_out(p, None, f"{defaults.SIM_OUT}/<scenario>-<controller>")
    p.add_argument(
        "--save-trajectory",
        action="store_true",
        help="also write trajectory.npz (times_s, positions, arrival_s, v_max)",
    )
    p.add_argument(
        "--animate",
        action="store_true",
        help="also write animation.mp4 (10 frames per simulated second; see `tubebench animate`)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the two PNG figures")
    p.add_argument(
        "--closed-loop",
        choices=CLOSED_LOOPS,
        default=CLOSED_LOOPS[0],
        help="the loop that runs the steps: auto (default) the compiled loop where it can "
        "run (a compiled apf, apf-panel, cbf-distributed or cbf-central, --param "
        "impl=compiled; on a 3-D tube of constant radius apf, cbf-distributed and "
        "cbf-central with the ideal robot), else the python loop, saying why; python; "
        "compiled (an error where it cannot run). Both give the same bits (docs/METHODS.md "
        "3.3)",
    )
    ca.add_allow_large_dt(p)
    ca.add_yes(p, f"{defaults.MAX_STEPS:,} steps (t_max / dt)")
    ca.add_progress(p, None)
    ca.add_controller_options(p, sweep=False)
    ca.add_interrupted(
        p, "interrupted; nothing was written (simulate writes its files when the run ends)"
    )
    robot_args.add_robot_options(p)
    p.set_defaults(func=run)
    return p


def controller_params(args: argparse.Namespace) -> dict[str, Any]:
    """The --param settings and the named controller options given, for ``args.controller``."""
    named = ca.named_given(args)
    params = parsers.controller_params(args.param, [args.controller], named)[args.controller]
    return {**params, **{key: getattr(args, key) for key in named}}


def recorded_states(args: argparse.Namespace, steps: RunSteps) -> int:
    """States of the whole swarm the run keeps: every step of ``steps`` (the run's dt and
    t_max, ``scenario_checks.run_steps``) and the start when it records a trajectory
    (figures, --save-trajectory, --animate), else none."""
    if args.no_figures and not args.save_trajectory and not args.animate:
        return 0
    return steps.steps + 1


def scenario_and_steps(args: argparse.Namespace) -> tuple[Scenario, RunSteps]:
    """The scenario of ``args`` and its run's dt and t_max, once the memory check passed.

    The check (``bench.sim.memory``, the ``dense`` family only) counts the recorded states at
    the scenario's own dt and t_max with --dt and --t-max over them. A ``dense`` tube
    grows with M, and building it is what the check guards: its dt and t_max are read
    from the family's one-robot swarm (the same at every M) before the swarm is built.
    """
    from bench.sim import memory, scenarios
    from bench.sim.scenario_checks import run_steps

    options = {
        k: v for k, v in (("robots", args.robots), ("density", args.density)) if v is not None
    }
    dense = args.scenario == defaults.SCALING_SCENARIO
    probe = scenarios.get(args.scenario, **({**options, "robots": 1} if dense else options))
    steps = run_steps(probe, args.dt, args.t_max)
    states = recorded_states(args, steps)
    kept = "keeping every step for the figures (see --no-figures, --t-max)" if states else ""
    robots = [args.robots or scenarios.DENSE_ROBOTS]
    memory.check(args.scenario, robots, [args.density or 1.0], states, kept)
    memory.check_pairs_form(args.scenario, robots, controller_params(args).get("pairs"))
    sc = scenarios.get(args.scenario, **options) if dense else probe
    return sc.perturbed(args.seed or 0), steps


def run(args: argparse.Namespace) -> int:
    from bench import files
    from bench.report import animation, sim_figures
    from bench.sim import runner, trajectories

    if args.out is not None:
        checks.check_out(args.out)
    sc, steps = scenario_and_steps(args)
    named = {k: v for k, v in ca.named_values(args).items() if k != "impl"}  # impl: create()
    given = parsers.controller_params(args.param, [args.controller], ca.named_given(args))
    checks.check_options_apply(named, [args.controller], sc, given)
    ctrl = sc.controller(args.controller, **controller_params(args))
    checks.check_step(args, sc, args.dt)
    model = robot_args.robot_model(args)
    out = args.out or defaults.SIM_OUT / f"{sc.name}-{args.controller}"
    checks.check_out(out)
    checks.check_work(
        args,
        f"--dt {args.dt:g}"
        if args.dt
        else f"--t-max {args.t_max:g}"
        if args.t_max
        else "t_max / dt",
        steps.steps,
        defaults.MAX_STEPS,
        "steps",
        "give a larger --dt or a shorter --t-max",
    )
    figures = not args.no_figures
    try:  # the robot model is checked against dt and the controller before the first step
        res = runner.run(
            sc,
            ctrl,
            dt=steps.dt,
            t_max=steps.t_max,
            progress=args.progress,
            record_trajectory=figures or args.save_trajectory or args.animate,
            robot=model,
            closed_loop=args.closed_loop,
        )
    except runner.VelocityBoundError as exc:
        print(f"tubebench: controller error: {exc}", file=sys.stderr)
        return 1
    files.write_json(out / "metrics.json", res.metrics)
    files.write_csv(out / "steps.csv", res.steps)
    if args.save_trajectory:
        trajectories.save(out / trajectories.FILE, res, sc, args.controller)
    if figures:
        sim_figures.save_figures(res, sc, out / "figures")
    if res.loop_note:
        print(f"tubebench: note: {res.loop_note}", file=sys.stderr)
    print(summary(res.metrics))
    if args.animate:
        track = trajectories.track(res, args.controller)
        anim = animation.render(sc, [track], out / "animation.mp4")
        print(f"animation: {anim.path.name}, {anim.frames} frames in {anim.render_s:.1f} s")
    print(f"wrote {out}/")
    return 0


def summary(m: dict[str, Any]) -> str:
    """A short two-column table of the main figures of a run."""

    def num(key: str, fmt: str = ".3f") -> str:
        value = m.get(key)
        return "-" if value is None or value != value else format(value, fmt)

    status = {"arrived": "all arrived", "left_tube": "the rest left the tube"}.get(
        m["status"], m["status"]
    )
    left = f"; {m['left_tube']} left the tube" if m.get("left_tube") else ""
    rows = [
        ("scenario / controller", f"{m['scenario']} / {m['controller']}"),
        ("arrived", f"{m['arrived']} of {m['robots']} ({status}{left})"),
        ("last arrival [s]", num("last_arrival_s", ".2f")),
        (
            "min pair distance [m]",
            f"{num('min_pair_distance_m', '.4f')}  (2 r_s = {2 * m['r_s_m']:g})",
        ),
        (
            "min boundary distance [m]",
            f"{num('min_boundary_distance_m', '.4f')}  (r_s = {m['r_s_m']:g})",
        ),
        (
            "violation steps",
            f"{m['violation_steps']} (deepest {num('max_penetration_m', '.4f')} m)",
        ),
        ("robot model", robot_text(m)),
        ("throughput [robots/s]", num("throughput_robots_per_s")),
        (
            "chatter [m/s^2] / reversals",
            f"{num('chatter_mps2', '.4g')} / {num('reversal_share', '.3g')} of robot-steps",
        ),
        ("progress speed ds/dt [m/s]", num("progress_speed_mps", ".4g")),
        ("controller call, median [us]", num("call_median_us", ".1f")),
        ("steps / wall time [s]", f"{m['steps']} / {num('wall_s', '.2f')}{loop_text(m)}"),
    ]
    if m.get("infeasible", 0) + m.get("failed", 0) > 0:  # METHODS.md 4.8
        share = m.get("recovery_time_share", math.nan)
        rows.insert(
            -2,
            (
                "recovery path",
                f"{m['infeasible']} infeasible and {m['failed']} failed of {m['solves']} "
                f"solves; {num('recovery_cost_factor', '.2f')} x a clean call, "
                f"{100 * share:.0f} % of the controller time",
            ),
        )
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def loop_text(m: dict[str, Any]) -> str:
    """The closed loop of a run and its start-up, e.g. " (compiled loop; start-up 1.2 s)"."""
    if "loop" not in m:
        return ""
    startup = m.get("startup_s")
    start = f"; start-up {startup:.2f} s" if isinstance(startup, float) else ""
    return f" ({m['loop']} loop{start})"


def robot_text(m: dict[str, Any]) -> str:
    """The robot and sensing model of a run's metrics, "ideal" for the ideal robot."""
    from bench.sim.robots import RobotModel

    model = RobotModel.from_settings(m)
    if model.ideal:
        return "ideal"
    shown = {
        "sensing_noise_m": "sigma {:g} m",
        "latency_s": "latency {:g} s",
        "dropout": "dropout {:g}",
        "tau_s": "tau {:g} s",
        "a_max_mps2": "a_max {:g} m/s^2",
    }
    parts = [
        text.format(getattr(model, key))
        for key, text in shown.items()
        if getattr(model, key) not in (0.0, math.inf)
    ]
    if model.sensing_noise_m > 0:
        parts[0] += f" ({model.noise_model})"
    if model.control_period_s is not None:
        parts.append(f"T_c {model.control_period_s:g} s")
    return ", ".join([model.robot_model, *parts])
