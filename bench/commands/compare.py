"""``tubebench compare DIR_A DIR_B``: speed and safety differences between two result folders."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bench.commands import common_args as ca
from bench.commands import parsers

HELP = "speed and safety differences between two result folders, cell by cell"

DESCRIPTION = """\
Compare two results folders (of `tubebench timing`, `safety` or `bench`), cell
by cell: for timing.csv every row in both (cell, mode, unit, view) with its
median call time in A and in B and the ratio B / A; for safety.csv every run in
both (its row key: scenario, controller, impl, solver, relax, gamma_m, gamma_t,
margin, pairs, the robot and sensing model, seed) with arrivals, the minimum
pair and boundary margins and their change B - A, and violation steps.
Cells found in one folder only are counted. For each table the settings that
differ between the matched cells are listed first (dt, horizons, budgets,
controller parameters, the scenario content, and where the rows were made:
commit and host), since a difference in speed or safety means little when the
settings differ. Timings compare only on one machine: see the host line.
"""

EPILOG = """\
examples:
  tubebench compare results/reference results/latest
  tubebench compare /tmp/before /tmp/after --tables timing
"""

TABLES = ("timing", "safety")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    from bench.commands.parsers import list_of, name

    p = sub.add_parser(
        "compare",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    p.add_argument("dir_a", type=parsers.path, metavar="DIR_A", help="the first results folder")
    p.add_argument("dir_b", type=parsers.path, metavar="DIR_B", help="the second results folder")
    p.add_argument(
        "--tables",
        type=list_of(name),
        metavar="NAME[,NAME...]",
        default=list(TABLES),
        help=f"which tables to compare: {', '.join(TABLES)} (default both)",
    )
    p.set_defaults(func=run)
    return p


def _folder(path: Path) -> None:
    from bench.errors import UsageError

    if path.is_file():
        raise UsageError(f"{path} is a file, not a results folder")
    if not path.is_dir():
        raise UsageError(f"results folder {path} does not exist")


def run(args: argparse.Namespace) -> int:
    from bench.errors import UsageError
    from bench.report.comparison import compare_tables
    from bench.tables import schema

    unknown = [t for t in args.tables if t not in TABLES]
    if unknown:
        raise UsageError(f"--tables: unknown table {', '.join(unknown)}; known: timing, safety")
    for path in (args.dir_a, args.dir_b):
        _folder(path)
    found = 0
    for name_ in args.tables:
        table = schema.TABLES[name_]
        a, b = args.dir_a / f"{name_}.csv", args.dir_b / f"{name_}.csv"
        if not a.exists() and not b.exists():
            continue
        found += 1
        print(compare_tables(table, a, b))
    if not found:
        raise UsageError(
            f"neither {args.dir_a} nor {args.dir_b} holds {' or '.join(args.tables)}.csv"
        )
    return 0
