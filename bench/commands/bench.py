"""``tubebench bench``: the whole benchmark, what ``make bench`` runs.

The command line only: options, help text, and their checks. The job itself (the
plans, the timing / figures / safety / report phases, ``bench.json``, the reference
copy, the budget plan) is :func:`bench.job.run.run_bench`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bench import defaults
from bench.errors import UsageError
from bench.job.run import DEFAULT_BUDGET_MIN

HELP = "the whole benchmark: timing + safety sweeps, figures, REPORT.md (make bench)"

DESCRIPTION = """\
Run the whole benchmark into --out and write its report:

  1. timing   dense family: apf at M = 5..1000; cbf-central and cbf-distributed
              up to M = 200 and beyond while a cell fits its time budget;
              density 0.5 and 2 at M = 100 (apf, cbf-distributed); every
              installed solver at M = 20 and 100, warm and cold. Serial: one
              cell at a time, so timings are not distorted.
  2. figures  one paper-sine run per controller: distances over time and
              swarm snapshots (figures/sim/<controller>/).
  3. safety   paper-sine, gazebo-waypoints, tello-lab x apf, cbf-central,
              cbf-distributed (default relaxation, 10 seeds; the other
              relaxations none/quadratic/l1 of the CBFs, 3 seeds). Parallel
              over --jobs processes (safety is not timing), in batches of two
              seeds; batches that would overrun --budget-min are left out
              (seeds 0-1 always run; running again adds the rest).
  4. report   REPORT.md with the speed and safety tables, the solver
              comparison, the paper's claims checked on the data, the
              environment; then a copy of REPORT.md, the CSV files and the
              timing figures into results/reference/ (not with --no-reference
              or --quick).

Finished cells are saved as they complete; running the command again resumes.
The whole default run keeps within 10 minutes on 2 cores (--budget-min);
--quick takes well under a minute (tiny swarms, 2 seeds, 1 s horizons: a
smoke test, not a benchmark).
"""

EPILOG = """\
examples:
  tubebench bench                          (= make bench: results/latest)
  tubebench bench --out results/today --jobs 2
  tubebench bench --quick --out /tmp/b --no-reference
  tubebench report results/latest          (rewrite the report only)
"""

DEFAULT_OUT = defaults.OUT
DEFAULT_REFERENCE = Path("results/reference")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "bench",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"results folder (default {DEFAULT_OUT})",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a tiny version (M = 5, 10, 20; 2 seeds; 1 s horizons) to check the pipeline",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=0,
        metavar="N",
        help="processes for the safety runs and figures, 0 = all cores (default); the timing "
        "sweep always runs one cell at a time",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help=f"do not copy the report, tables and timing figure into {DEFAULT_REFERENCE}/",
    )
    p.add_argument(
        "--reference",
        type=Path,
        default=DEFAULT_REFERENCE,
        metavar="DIR",
        help=f"where the reference copy goes (default {DEFAULT_REFERENCE})",
    )
    p.add_argument(
        "--budget-min",
        type=float,
        default=None,
        metavar="MIN",
        help=f"wall-time target of the whole run [min] (default {DEFAULT_BUDGET_MIN:g}; "
        "--quick: none): safety seeds beyond the first two are run while they fit",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench.job.run import run_bench

    if args.jobs < 0:
        raise UsageError(f"--jobs must be 0 (all cores) or more, got {args.jobs}")
    return run_bench(
        args.out,
        quick=args.quick,
        jobs=args.jobs,
        reference=None if args.no_reference else args.reference,
        budget_min=args.budget_min,
        progress=not args.no_progress,
    )
