"""``tubebench perf-check``: the performance-regression check of CI (METHODS.md section 7)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.commands import common_args as ca
from bench.commands.parsers import integer, name, positive_float
from bench.defaults import PERF_BASELINE
from bench.perf.compare import DEFAULT_FACTOR

HELP = "compare a short fixed benchmark with the committed baseline (CI)"

DESCRIPTION = """\
Time a short fixed benchmark (apf centralized on dense M = 200 and 1000, apf
distributed per robot at M = 200, cbf-central with warm OSQP at M = 50 and 100,
cbf-distributed with DAQP per robot at M = 100) on recorded states, divide each
median call time by a calibration workload timed next to it in the same process
(a fixed pure-Python loop and a fixed numpy workload), and compare these
machine-independent ratios with the baseline. Seeded paper-sine runs of each
controller check that safety figures did not change: exactly (1e-9) on the
baseline's environment, with tolerances elsewhere (distances 0.05 m, last
arrival 0.5 s, arrived exact, violation steps 10 %, zero stays zero).

Exit status: 0 pass; 1 a timing metric is slower than FACTOR x the baseline, a
safety figure changed or a baseline metric was not measured (metrics the
baseline lacks are reported as "new" and pass); 2 a missing or corrupt
baseline file or bad arguments.
"""

EPILOG = """\
examples:
  tubebench perf-check --quick                    (what `make perf-check` and CI run)
  tubebench perf-check --write-baseline results/baseline/perf.json   (`make perf-baseline`)
  tubebench perf-check --quick --controller-override apf=my-apf
"""


def _override(text: str) -> tuple[str, str]:
    """``NAME=REGISTERED_NAME`` -> the pair of names."""
    used, sep, target = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=REGISTERED_NAME, got {text!r}")
    return name(used), name(target)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "perf-check",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    p.add_argument(
        "--baseline",
        type=Path,
        metavar="FILE",
        default=PERF_BASELINE,
        help=f"baseline to compare with (default {PERF_BASELINE})",
    )
    p.add_argument(
        "--factor",
        metavar="X",
        type=positive_float,
        default=DEFAULT_FACTOR,
        help="fail when a timing metric is more than X times the baseline's "
        f"(default {DEFAULT_FACTOR})",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer repeats (same metrics and states); what CI runs, ~20 s",
    )
    p.add_argument(
        "--repeats",
        metavar="N",
        type=integer,
        default=None,
        help="interleaved repeats of every timing metric (default 25, --quick 11)",
    )
    p.add_argument(
        "--write-baseline",
        type=Path,
        metavar="FILE",
        default=None,
        help="measure and write a new baseline to FILE instead of comparing",
    )
    p.add_argument(
        "--save",
        type=Path,
        metavar="FILE",
        default=None,
        help="also write this run's measurement (baseline format) to FILE",
    )
    p.add_argument(
        "--controller-override",
        metavar="NAME=REGISTERED_NAME",
        type=_override,
        action="append",
        default=[],
        help="measure the controller registered as REGISTERED_NAME wherever the "
        "benchmark uses NAME (metric names keep NAME); repeatable",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bench.perf import check as perf_check

    plan = perf_check.default_plan(quick=args.quick, repeats=args.repeats)
    overrides = dict(args.controller_override)

    def log(msg: str) -> None:
        print(f"perf-check: {msg}", file=sys.stderr, flush=True)

    if args.write_baseline:
        perf_check.write_baseline(plan, args.write_baseline, overrides, log=log)
        return 0
    return perf_check.run(plan, args.baseline, args.factor, overrides, save=args.save, log=log)
