"""``tubebench compare DIR_A DIR_B``: speed and safety differences between two result folders."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bench import defaults
from bench.commands import common_args as ca
from bench.commands import parsers

HELP = "speed and safety differences between two result folders, cell by cell"

DESCRIPTION = """\
Compare two results folders (of `tubebench timing`, `safety` or `bench`), cell
by cell: for timing.csv every row in both (cell, mode, unit, view) with its
median call time in A and in B, the ratio B / A with its 95 % bootstrap interval
(the recorded states resampled, from the raw samples under samples/ or else the
row's p5 and p95), and a verdict against --threshold T: slower (the interval
above T), faster (below 1/T), unchanged (inside (1/T, T)), inconclusive (it
straddles one, or a pass stopped at its budget); for safety.csv every run in
both (its row key: scenario, controller, impl, solver, relax, gamma_m, gamma_t,
margin, pairs, the robot and sensing model, seed) with arrivals, the minimum
pair and boundary margins and their change B - A, and violation steps.
Cells found in one folder only are counted. For each table the settings that
differ between the matched cells are listed first (dt, horizons, budgets,
controller parameters, the scenario content, and where the rows were made:
commit and host), since a difference in speed or safety means little when the
settings differ. Timings compare only on one machine: see the host line.
Last, the paper's claims judged in each folder as its REPORT.md judges them:
each claim's verdict in A and in B, and the claim rows whose verdict changed.

Beside the text tables it writes one self-contained HTML page (it works offline;
open it in any browser): the rows that changed beyond the threshold, a forest
plot of every row's B / A with its interval, the claims side by side, both
folders' timing curves overlaid, the timing and safety differences as sortable
tables, the settings that differ and the two environments side by side. It
goes to --html PATH, by default compare-A-vs-B.html beside DIR_B (A and B the
folders' names); --no-html leaves it out. Each folder must hold at least one of
the tables compared (an error otherwise, exit 2).
"""

EPILOG = """\
examples:
  tubebench compare results/reference results/latest
  tubebench compare /tmp/before /tmp/after --tables timing
                                  (also writes /tmp/compare-before-vs-after.html)
  tubebench compare results/reference results/latest --html /tmp/page.html --threshold 1.5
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
    p.add_argument(
        "--threshold",
        type=parsers.above_one,
        metavar="T",
        default=defaults.COMPARE_FACTOR,
        help="a timing row changed when the 95 %% interval of its B / A lies wholly above T "
        f"or below 1/T (default {defaults.COMPARE_FACTOR:g})",
    )
    html = p.add_mutually_exclusive_group()
    html.add_argument(
        "--html",
        type=parsers.path,
        metavar="PATH",
        default=None,
        help="where the HTML page goes (default "
        + defaults.COMPARE_PAGE.format(a="A", b="B")
        + " beside DIR_B, A and B the folders' names)",
    )
    html.add_argument("--no-html", action="store_true", help="print the text tables only")
    p.set_defaults(func=run)
    return p


def page_path(args: argparse.Namespace) -> Path | None:
    """Where the HTML page goes: --html, else beside DIR_B; None with --no-html."""
    if args.no_html:
        return None
    if args.html is not None:
        return Path(args.html)
    a, b = args.dir_a.resolve(), args.dir_b.resolve()
    return b.parent / defaults.COMPARE_PAGE.format(a=a.name, b=b.name)


def _folder(path: Path) -> None:
    from bench.errors import UsageError

    if path.is_file():
        raise UsageError(f"{path} is a file, not a results folder")
    if not path.is_dir():
        raise UsageError(f"results folder {path} does not exist")


def run(args: argparse.Namespace) -> int:
    from bench.commands.checks import check_out
    from bench.errors import UsageError
    from bench.report.compare_page import write_page
    from bench.report.comparison import compare_folders, text

    unknown = [t for t in args.tables if t not in TABLES]
    if unknown:
        raise UsageError(f"--tables: unknown table {', '.join(unknown)}; known: timing, safety")
    for path in (args.dir_a, args.dir_b):
        _folder(path)
    wanted = " or ".join(f"{t}.csv" for t in args.tables)
    holds = [
        [t for t in args.tables if (d / f"{t}.csv").exists()] for d in (args.dir_a, args.dir_b)
    ]
    if not holds[0] and not holds[1]:
        raise UsageError(f"neither {args.dir_a} nor {args.dir_b} holds {wanted}")
    for folder, found in zip((args.dir_a, args.dir_b), holds, strict=True):
        if not found:
            raise UsageError(f"{folder} holds no {wanted}: not a results folder to compare")
    page = page_path(args)
    if page is not None and args.html is not None:
        check_out(page, "--html", folder=False)
    elif page is not None:
        try:
            check_out(page, "the HTML page", folder=False)
        except UsageError as exc:
            raise UsageError(
                f"{exc} (--html PATH puts it elsewhere, --no-html leaves it out)"
            ) from None
    comparison = compare_folders(args.dir_a, args.dir_b, args.tables, args.threshold)
    for part in text(comparison):
        print(part)
    if page is not None:
        print(write_page(page, comparison))
    return 0
