"""``tubebench list``: the scenarios and controllers this installation can run."""

from __future__ import annotations

import argparse
from typing import Any

from bench.commands import common_args as ca

HELP = "list the scenarios (with swarm size) and the controllers (with call modes)"

DESCRIPTION = """\
List the preset scenarios, each with its swarm size M and a one-line
description, and the registered controllers (built-in and from the
`tubebench.controllers` entry-point group) with their call modes:
centralized (all robots in one call) and/or distributed (one call per robot).
A scenario can also be a TOML file; see examples/scenario.toml.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "list",
        help=HELP,
        description=DESCRIPTION,
        formatter_class=ca.HelpFormatter,
    )
    p.set_defaults(func=run)
    return p


def _table(rows: list[tuple[str, str, str]], header: tuple[str, str, str]) -> str:
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(3)]
    lines = [f"{header[0]:<{widths[0]}}  {header[1]:>{widths[1]}}  {header[2]}"]
    lines += [f"{a:<{widths[0]}}  {b:>{widths[1]}}  {c}" for a, b, c in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import controllers
    from bench import defaults
    from bench.sim import scenarios

    rows = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        size, text = str(sc.robots), sc.description
        if name == defaults.SCALING_SCENARIO:
            size, text = "any", f"scaling family (--robots M, --density X); default {text}"
        rows.append((name, size, text))
    for name in scenarios.names3d():  # three-dimensional tubes (METHODS.md 2.10)
        sc = scenarios.get(name)
        size, text = str(sc.robots), f"3-D: {sc.description}"
        if name == "dense-3d":
            size, text = "any", f"3-D scaling family (--robots M, --density X); default {text}"
        rows.append((name, size, text))
    print(_table(rows, ("scenario", "M", "description")))
    print()
    crows = []
    for name in controllers.available():
        try:
            modes = ", ".join(controllers.get_class(name).modes)
        except controllers.ControllerError as exc:
            modes = f"(cannot be loaded: {exc})"
        crows.append((name, "", modes))
    print(_table(crows, ("controller", "", "modes")))
    return 0
