"""``tubebench report DIR``: regenerate REPORT.md and the timing figures from DIR's files."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bench.commands import common_args as ca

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
verdict (holds / does not hold / insufficient data) and the numbers behind it.
Every input is optional: a missing one gives a short "not run" note.
"""

EPILOG = """\
examples:
  tubebench report results/latest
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
    p.add_argument("dir", type=Path, metavar="DIR", help="results folder (e.g. results/latest)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench.errors import UsageError
    from bench.report.document import write_report
    from bench.report.html_page import write_html

    if args.dir.is_file():
        raise UsageError(
            f"{args.dir} is a file, not a results folder: give the folder that holds "
            f"timing.csv and safety.csv (here {args.dir.parent})"
        )
    path = write_report(args.dir)
    print(path)
    print(write_html(args.dir))
    return 0
