"""The ``tubebench`` command line (also ``python -m bench``)."""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from bench.commands.common_args import HelpFormatter

# Subcommands in the order ``--help`` lists them; each is bench/commands/<module>.py.
COMMANDS = [
    "list",
    "validate",
    "simulate",
    "animate",
    "timing",
    "safety",
    "robustness",
    "apf_forms",
    "report",
    "compare",
    "bench",
    "perf_check",
]

DESCRIPTION = """\
tubebench: compare swarm controllers in curve virtual tubes (Quan, Gao, Bai).

The paper's APF controller, a centralized CBF-QP and a distributed CBF-QP run in
the same tube model and runner; timing and safety sweeps write tidy CSV files,
figures and a REPORT.md under results/.
"""

EPILOG = """\
examples:
  tubebench list
  tubebench validate examples/scenario.toml
  tubebench simulate --scenario paper-sine --controller apf --out results/sim
  tubebench timing --scenario dense --robots 5,10,20,50 --controllers apf,cbf-central
  tubebench bench --out results/latest      (what `make bench` runs)
  tubebench compare results/reference results/latest
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tubebench",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=HelpFormatter,
        allow_abbrev=False,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"bench.commands.{name}").add_parser(sub)
    # No abbreviated options (`--seed 2` is not `--seeds 2`): every parser, exact names.
    for command in sub.choices.values():
        command.allow_abbrev = False
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds as Ctrl-C does: sweeps stop
    their worker processes, ``perf-check --against`` removes its worktree, files written
    so far stay (docs/METHODS.md 6.1)."""


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    input_errors = _input_errors()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # each command says what an interrupt leaves behind
        print(f"tubebench: {getattr(args, 'interrupted', 'interrupted')}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except input_errors as exc:
        print(f"tubebench: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _input_errors() -> tuple[type[Exception], ...]:
    """The errors that mean bad input (printed as one line, exit 2); anything else is a bug."""
    from bench.errors import UsageError
    from bench.perf.baseline import BaselineError
    from bench.sim.scenarios import ScenarioError
    from bench.tables.schema import SchemaError
    from controllers import ControllerError
    from tube import TubeError

    return (TubeError, ControllerError, ScenarioError, SchemaError, UsageError, BaselineError)


if __name__ == "__main__":
    raise SystemExit(main())
