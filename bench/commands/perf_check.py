"""``tubebench perf-check``: the performance-regression check of CI (METHODS.md section 7)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.commands import checks
from bench.commands import common_args as ca
from bench.commands.parsers import integer, name, positive_float
from bench.defaults import PERF_BASELINE
from bench.perf.baseline import MODES
from bench.perf.compare import DEFAULT_FACTOR

HELP = "compare a short fixed benchmark with the committed baseline (CI)"

DESCRIPTION = """\
Time a short fixed benchmark (apf centralized on dense M = 200 and 1000, apf
distributed per robot at M = 200, cbf-central with warm OSQP at M = 50 and 100,
cbf-distributed with DAQP per robot at M = 100; compiled: apf centralized at
1000, apf distributed at 200, cbf-distributed at 100) on recorded states, divide each
median call time by a calibration workload timed next to it in the same process
(a fixed pure-Python loop and a fixed numpy workload), and compare these
machine-independent ratios with the baseline. Seeded paper-sine runs of each
controller check that safety figures did not change: exactly (1e-9) on the
baseline's environment, with tolerances elsewhere (distances 0.05 m, last
arrival 0.5 s, arrived exact, violation steps 10 %, zero stays zero).

The committed baseline holds for the kind of machine that made it (CPU model,
core count, Python and the numeric packages): the calibration divides out a
uniformly faster or slower machine, not another CPU's profile. On another kind
of machine (--baseline-mode auto, the default) the check measures the commit
that last wrote the baseline file here first, by its own code in a temporary git
worktree, and compares with those figures; they are cached per commit and
machine (~/.cache/tubebench/perf, or $TUBEBENCH_PERF_CACHE), so the next check
on that kind of machine measures only the working tree. The report's first
line says which baseline it used.

With --against REV the baseline is not a file but revision REV, measured here
in the same job: REV is checked out into a temporary git worktree and both
trees are measured by their own code in fresh processes, in interleaved rounds
(REV, tree, tree, REV, ...; 2 rounds each with --quick, else 4), as asv
compares commits. This is what pull requests use (against their base): the
committed baseline holds only for the machine it was made on.

Exit status: 0 pass; 1 a timing metric is slower than FACTOR x the baseline, a
safety figure changed or a baseline metric was not measured (metrics the
baseline lacks are reported as "new" and pass); 2 a missing or corrupt
baseline file, an unknown revision or bad arguments.
"""

EPILOG = """\
examples:
  tubebench perf-check --quick                    (what `make perf-check` and CI run)
  tubebench perf-check --write-baseline results/baseline/perf.json   (`make perf-baseline`)
  tubebench perf-check --write-baseline results/baseline/perf.json --add-missing
                                                  (only the metrics the file lacks)
  tubebench perf-check --quick --controller-override apf=my-apf
  tubebench perf-check --quick --against origin/main      (what CI runs on a pull request)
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
        help="interleaved repeats of every timing metric (default 25, --quick 11; with "
        "--against, per side, split over its rounds)",
    )
    p.add_argument(
        "--baseline-mode",
        choices=MODES,
        default="auto",
        help="auto: the baseline file on the machine kind that made it, else its commit "
        "measured here (cached); file: always the file; commit: always measure its commit "
        "(default auto)",
    )
    p.add_argument(
        "--against",
        metavar="REV",
        type=name,
        default=None,
        help="compare with git revision REV measured now on this machine (a temporary "
        "worktree, interleaved rounds) instead of --baseline",
    )
    p.add_argument(
        "--write-baseline",
        type=Path,
        metavar="FILE",
        default=None,
        help="measure and write a new baseline to FILE instead of comparing",
    )
    p.add_argument(
        "--add-missing",
        action="store_true",
        help="with --write-baseline FILE: measure only the metrics and safety runs FILE "
        "lacks and add them to it, keeping the entries already there",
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
    ca.add_interrupted(p, "interrupted; nothing was compared")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bench.errors import UsageError
    from bench.perf import check as perf_check

    plan = perf_check.default_plan(quick=args.quick, repeats=args.repeats)
    overrides = dict(args.controller_override)
    for option in ("write_baseline", "save"):
        if getattr(args, option) is not None:
            checks.check_out(getattr(args, option), f"--{option.replace('_', '-')}", folder=False)
    if not args.factor > 1.0:
        raise UsageError(f"--factor must exceed 1, got {args.factor}")

    def log(msg: str) -> None:
        print(f"perf-check: {msg}", file=sys.stderr, flush=True)

    if args.against is not None:
        if args.write_baseline:
            raise UsageError("--against and --write-baseline: give one")
        if args.baseline_mode != "auto":
            raise UsageError("--baseline-mode applies to the baseline file, not to --against")
        from bench.perf.against import run_against

        return run_against(
            args.against,
            repeats=plan.repeats,
            quick=args.quick,
            factor=args.factor,
            overrides=overrides,
            save=args.save,
            log=log,
        )
    if args.baseline_mode != "auto" and args.write_baseline:
        raise UsageError("--baseline-mode applies when comparing, not to --write-baseline")
    if args.add_missing and not args.write_baseline:
        raise UsageError("--add-missing needs --write-baseline FILE")
    if args.write_baseline:
        perf_check.write_baseline(
            plan, args.write_baseline, overrides, add_missing=args.add_missing, log=log
        )
        return 0
    return perf_check.run(
        plan,
        args.baseline,
        args.factor,
        overrides,
        save=args.save,
        log=log,
        baseline_mode=args.baseline_mode,
    )
