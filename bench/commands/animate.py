"""``tubebench animate``: one scenario under several controllers, side by side, one clock."""

from __future__ import annotations

import argparse
import math
from typing import Any

from bench import defaults
from bench.commands import checks, parsers
from bench.commands import common_args as ca
from bench.commands.parsers import count, positive_float, positive_int
from bench.errors import UsageError

HELP = "animate saved runs of one scenario side by side (mp4, or gif without an encoder)"

DESCRIPTION = """\
Render the same start under several controllers side by side, one panel per
controller and one clock, from saved trajectories: RUNS/<scenario>-<controller>/
trajectory.npz, as `tubebench simulate --save-trajectory` writes them (RUNS
defaults to results/sim, simulate's default). Missing runs are simulated and
saved there first, unless --no-simulate is given.

Each panel shows the tube walls and finishing line, the safety discs to scale
coloured by v_m, trails of the last 2 s, links between robots within r_a + r_s,
the arrivals and violation steps so far; a robot violating a limit since the
previous frame gets a red edge. 10 frames per simulated second by default, the
whole run. H.264 MP4 through imageio-ffmpeg, or an animated GIF when no encoder
is available.
"""

EPILOG = """\
examples:
  tubebench animate --scenario paper-sine --controllers apf,apf-panel,cbf-central,cbf-distributed
  tubebench animate --scenario tello-lab --controllers apf,apf-panel --gif --out /tmp
  tubebench animate --scenario paper-sine --controllers apf --seed 3 --speed 2
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "animate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenario_options(p, sweep=False, default=None, robots="the scenario's")
    ca.add_controllers(p, "controllers to draw, one panel each")
    p.add_argument(
        "--seed",
        type=count,
        metavar="N",
        help="seeded start: 0 the preset's own (default), N > 0 every start jittered by up "
        "to 5 cm, as in `tubebench simulate`",
    )
    p.add_argument(
        "--runs",
        type=parsers.path,
        default=defaults.SIM_OUT,
        metavar="DIR",
        help=f"folder of the saved runs, DIR/<scenario>-<controller> (default {defaults.SIM_OUT})",
    )
    ca.add_out(p, None, "RUNS; the file is <scenario>-animation.mp4")
    p.add_argument(
        "--fps",
        type=positive_float,
        default=10.0,
        metavar="F",
        help="frames per simulated second (default 10)",
    )
    p.add_argument(
        "--speed",
        type=positive_float,
        default=1.0,
        metavar="X",
        help="playback speed over real time (default 1)",
    )
    p.add_argument(
        "--width", type=positive_int, default=1024, metavar="PX", help="frame width (default 1024)"
    )
    p.add_argument("--gif", action="store_true", help="write an animated GIF instead of MP4")
    p.add_argument(
        "--no-simulate", action="store_true", help="fail instead of simulating a missing run"
    )
    ca.add_progress(p, None)
    ca.add_yes(
        p, f"{defaults.MAX_FRAMES:,} frames (t_max x --fps) or {defaults.MAX_WIDTH_PX:,} px wide"
    )
    p.set_defaults(func=run)
    return p


def check_frames(args: argparse.Namespace, sc: Any) -> None:
    """UsageError before any work: a video frame rate (--fps x --speed) an encoder cannot
    play, or (unless --yes) more frames or wider ones than the stated bounds."""
    low, high = defaults.VIDEO_FPS
    video = args.fps * args.speed
    if not low <= video <= high:
        raise UsageError(
            f"--fps {args.fps:g} x --speed {args.speed:g} = {video:g} video frames per second; "
            f"need {low:g} to {high:g} (for slow motion, raise --fps with --speed)"
        )
    frames = math.floor(float(sc.t_max) * args.fps + 1e-9) + 1
    checks.check_work(
        args,
        f"--fps {args.fps:g}",
        frames,
        defaults.MAX_FRAMES,
        f"frames ({sc.t_max:g} s at most, {args.fps:g} per simulated second)",
        "give a smaller --fps",
    )
    checks.check_work(
        args,
        f"--width {args.width}",
        args.width,
        defaults.MAX_WIDTH_PX,
        "pixels wide frames",
        "give a smaller --width",
    )


def run(args: argparse.Namespace) -> int:
    from bench.report import animation
    from bench.sim import scenarios, trajectories

    checks.check_out(args.out or args.runs)
    names = list(args.controllers or defaults.CONTROLLERS)
    if len(set(names)) != len(names):
        raise UsageError(f"--controllers lists a controller twice: {','.join(names)}")
    if args.fps < 1.0 or args.width < 160:
        raise UsageError("need --fps >= 1 and --width >= 160")
    options = {
        k: v for k, v in (("robots", args.robots), ("density", args.density)) if v is not None
    }
    sc = scenarios.get(args.scenario, **options).perturbed(args.seed or 0)
    check_frames(args, sc)
    tracks = trajectories.collect(
        sc, names, args.runs, simulate_missing=not args.no_simulate, progress=args.progress
    )
    out = (args.out or args.runs) / f"{sc.name}-animation.{'gif' if args.gif else 'mp4'}"
    anim = animation.render(sc, tracks, out, fps=args.fps, speed=args.speed, width_px=args.width)
    print(
        f"wrote {anim.path} ({anim.frames} frames, {anim.size[0]}x{anim.size[1]} px, "
        f"{anim.fps_sim:g} per simulated second, rendered in {anim.render_s:.1f} s)"
    )
    return 0
