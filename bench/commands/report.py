"""``tubebench report DIR``: regenerate REPORT.md and the timing figures from DIR's files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bench.commands import common_args as ca
from bench.commands import parsers

HELP = "write DIR/REPORT.md and DIR/figures/timing*.png from the results in DIR"

DESCRIPTION = """\
Regenerate the report of a results folder from the files in it:

  timing.csv        -> calculation-speed tables (median and p95, per step and
                       per robot), solver comparison, figures/timing.png and
                       figures/timing_breakdown.png
  safety.csv        -> safety tables (mean and 95 % interval over seeds)
  environment.json  -> CPU, cores, OS, Python, packages, threads, commit, date
  figures/sim/*/    -> per-controller distance and snapshot figures (embedded)

and the paper's claims (section V-C) computed from the data, each with a
verdict (holds / does not hold / inconclusive / inconclusive (trimmed)
/ mixed / insufficient data) and the numbers behind it.
Every input is optional: a missing one gives a short "not run" note. One that
exists but cannot be read (a corrupt or truncated CSV, a duplicate row) is an
error naming the file and line, exit 2, unless --allow-partial (then a warning
and a report without it).

A folder committed to git (results/reference) keeps its REPORT.md and figures:
the report goes to DIR-report/ beside it unless --in-place, or --out, says
where.
"""

EPILOG = """\
examples:
  tubebench report results/latest
  tubebench report results/reference                (writes results/reference-report/)
  tubebench report results/reference --out /tmp/ref
  tubebench timing --robots 5,10,20 --out /tmp/t && tubebench report /tmp/t
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "report",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    p.add_argument(
        "dir", type=parsers.path, metavar="DIR", help="results folder (e.g. results/latest)"
    )
    ca.add_out(p, None, "DIR, or DIR-report beside a folder committed to git")
    p.add_argument(
        "--in-place",
        action="store_true",
        help="write into DIR even when its files are committed to git (what regenerating "
        "results/reference's report needs)",
    )
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="write the report when an input cannot be read (a warning; its sections say "
        "so); without it that is an error",
    )
    p.set_defaults(func=run)
    return p


def report_dir(args: argparse.Namespace) -> Path:
    """Where the report goes: --out, else DIR, but DIR-report beside a folder whose
    files are committed to git unless --in-place; a note on stderr says so."""
    from bench.environment import committed_files
    from bench.errors import UsageError

    if args.out is not None:
        if args.in_place:
            raise UsageError("--out and --in-place: give one (--in-place writes into DIR)")
        return Path(args.out)
    written = [f for f in committed_files(args.dir) if f == "REPORT.md" or f.startswith("figures/")]
    if args.in_place or not written:  # nothing the report rewrites is committed
        return args.dir
    other = args.dir.parent / f"{args.dir.resolve().name}-report"
    print(
        f"tubebench: {args.dir} is committed to git: writing the report to {other} "
        "(add --in-place to overwrite the committed one)",
        file=sys.stderr,
    )
    return other


def run(args: argparse.Namespace) -> int:
    from bench.commands.checks import check_out
    from bench.commands.parsers import warn
    from bench.errors import UsageError
    from bench.report.document import write_report
    from bench.report.html_page import write_html
    from bench.report.inputs import load as load_inputs
    from bench.report.inputs import unreadable

    if args.dir.is_file():
        raise UsageError(
            f"{args.dir} is a file, not a results folder: give the folder that holds "
            f"timing.csv and safety.csv (here {args.dir.parent})"
        )
    if not args.dir.is_dir():
        raise UsageError(f"results folder {args.dir} does not exist")
    out = report_dir(args)
    check_out(out, "--out" if args.out is not None else "DIR")
    problems = unreadable(args.dir)
    if problems and not args.allow_partial:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise UsageError(f"{problems[0]}{more}; add --allow-partial to report without it")
    for problem in problems:
        warn(f"{problem}; the report leaves it out (--allow-partial)")
    inputs = load_inputs(args.dir)  # read and judged once, for both renderings
    print(write_report(args.dir, out, inputs))
    print(write_html(args.dir, inputs, out))
    return 0
