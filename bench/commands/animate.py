"""``tubebench animate``: one scenario under several controllers, side by side, one clock."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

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
  tubebench animate --scenario tello-lab --controllers apf,apf-panel --out /tmp/tello.gif
  tubebench animate --scenario paper-sine --controllers apf --seed 3 --speed 2
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "animate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenario", required=True, metavar="NAME|FILE.toml", help="the scenario")
    p.add_argument(
        "--controllers", required=True, metavar="A,B,...", help="comma-separated controller names"
    )
    p.add_argument("--robots", type=int, metavar="M", help="swarm size of the dense scenario")
    p.add_argument("--density", type=float, metavar="X", help="density of the dense scenario")
    p.add_argument("--seed", type=int, metavar="N", help="the perturbed start of this seed")
    p.add_argument(
        "--runs",
        type=Path,
        default=Path("results") / "sim",
        metavar="DIR",
        help="folder of the saved runs (default results/sim)",
    )
    p.add_argument("--out", type=Path, metavar="FILE", help="default RUNS/<scenario>-animation.mp4")
    p.add_argument(
        "--fps", type=float, default=10.0, help="frames per simulated second (default 10)"
    )
    p.add_argument(
        "--speed", type=float, default=1.0, help="playback speed over real time (default 1)"
    )
    p.add_argument("--width", type=int, default=1024, metavar="PX", help="frame width [px]")
    p.add_argument(
        "--no-simulate", action="store_true", help="fail instead of simulating a missing run"
    )
    p.add_argument("--progress", action="store_true", help="progress bars while simulating")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench import scenarios, trajectories
    from bench.report import animation

    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    if not names:
        raise UsageError("--controllers: give at least one controller name")
    if len(set(names)) != len(names):
        raise UsageError(f"--controllers lists a controller twice: {args.controllers}")
    if not (args.fps >= 1.0 and args.speed > 0 and args.width >= 160):
        raise UsageError("need --fps >= 1, --speed > 0 and --width >= 160")
    options = {
        k: v for k, v in (("robots", args.robots), ("density", args.density)) if v is not None
    }
    sc = scenarios.get(args.scenario, **options)
    if args.seed is not None:
        sc = sc.perturbed(args.seed)
    tracks = trajectories.collect(
        sc, names, args.runs, simulate_missing=not args.no_simulate, progress=args.progress
    )
    out = args.out or args.runs / f"{sc.name}-animation.mp4"
    anim = animation.render(sc, tracks, out, fps=args.fps, speed=args.speed, width_px=args.width)
    print(
        f"wrote {anim.path} ({anim.frames} frames, {anim.size[0]}x{anim.size[1]} px, "
        f"{anim.fps_sim:g} per simulated second, rendered in {anim.render_s:.1f} s)"
    )
    return 0
