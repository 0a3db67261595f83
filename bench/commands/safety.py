"""``tubebench safety``: the seeded safety-margin sweep -> DIR/safety.csv."""

from __future__ import annotations

import argparse
from typing import Any

from bench import defaults
from bench.commands.timing import _floats, _names, add_common_sweep_options
from bench.errors import UsageError

DEFAULT_SCENARIOS = "paper-sine,gazebo-waypoints,tello-lab"
DEFAULT_CONTROLLERS = ",".join(defaults.CONTROLLERS)

HELP = "closed-loop safety margins over seeded starts (safety.csv)"

DESCRIPTION = """\
Run each controller in the closed loop on each scenario for N seeds and
write one row per run to DIR/safety.csv: arrived / total, last arrival [s],
min pair distance - 2 r_s and min boundary distance - r_s [m] (margins,
positive = safe), violation steps and deepest penetration, infeasible
solves, recoveries, brakes, max slack, chatter, throughput, stalled,
timeout, mean speed.

Seeds: 0 is the preset's own start; n > 0 jitters every start uniformly
within 5 cm (numpy default_rng(n)), redrawn where Assumptions 2-3 would
break. The closed loop is chaotic, so one run's minimum distance is one
sample; REPORT.md gives the mean and a 95 % t interval over the seeds.

Finished runs are written as they complete (atomically); running the same
command again resumes. Failed runs are listed in DIR/safety.errors.json and
make the command exit 1. Runs are independent of timing, so they use all
cores by default.
"""

EPILOG = """\
examples:
  tubebench safety
  tubebench safety --scenarios paper-sine --controllers cbf-central,cbf-distributed \\
      --relax none,quadratic,l1 --seeds 20
  tubebench safety --controllers cbf-central --gamma-m 1,5,20 --jobs 2
  tubebench safety --dask local --jobs 2
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "safety",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenarios",
        type=_names,
        default=_names(DEFAULT_SCENARIOS),
        metavar="NAME,...",
        help=f"scenarios (default {DEFAULT_SCENARIOS})",
    )
    p.add_argument(
        "--controllers",
        type=_names,
        default=_names(DEFAULT_CONTROLLERS),
        metavar="NAME,...",
        help=f"controllers (default {DEFAULT_CONTROLLERS})",
    )
    p.add_argument(
        "--seeds", type=int, default=10, metavar="N", help="seeds 0..N-1 per cell (default 10)"
    )
    p.add_argument(
        "--relax",
        type=_names,
        metavar="MODE,...",
        help="CBF relaxations to compare: none, quadratic, l1 (default: each controller's own)",
    )
    p.add_argument(
        "--solver",
        action="append",
        default=[],
        metavar="NAME[,NAME]",
        help="QP solver(s) for the controllers that have one; repeatable or comma-listed",
    )
    p.add_argument("--gamma-m", type=_floats, metavar="G,...", help="pair-barrier gains [1/s]")
    p.add_argument("--gamma-t", type=_floats, metavar="G,...", help="tube-barrier gains [1/s]")
    p.add_argument("--t-max", type=float, metavar="S", help="horizon [s] (default the scenario's)")
    add_common_sweep_options(p, default_jobs="all cores")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench import environment, io, safety, schema, sweep
    from bench.commands.timing import finish, parse_controller_params
    from bench.timing.cells import split_list

    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    cells = safety.safety_cells(
        scenarios_=args.scenarios,
        controllers_=args.controllers,
        seeds=args.seeds,
        solvers=split_list(args.solver) or None,
        relax=args.relax,
        gamma_m=args.gamma_m,
        gamma_t=args.gamma_t,
        t_max=args.t_max,
        params=parse_controller_params(args.param, args.controllers),
    )
    io.write_json(args.out / "environment.json", environment.fingerprint())
    result = sweep.run_sweep(
        cells,
        schema.SAFETY,
        args.out / "safety.csv",
        jobs=0 if args.jobs is None else args.jobs,
        dask=args.dask,
        progress=not args.no_progress,
        desc="safety",
    )
    return finish(result)
