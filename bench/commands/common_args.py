"""Options shared by the ``tubebench`` subcommands, each defined once.

The scenario, controller, parameter, output and sweep options that several commands
take are defined here (name, parser from :mod:`bench.commands.parsers`, metavar,
help), so they parse the same way in every command and no command imports another
command's helpers. Lists are comma-separated and repeatable (``--robots 5,10
--robots 20``). A renamed option keeps its old name as a hidden alias
(:func:`add_alias`) that warns on stderr. Only the standard library and the defaults
modules are imported here, so that ``tubebench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bench.commands.parsers import (
    BOOLEAN_WORDS,
    PARAM_SYNTAX,
    count,
    impl_name,
    list_of,
    name,
    names,
    pair_form,
    param,
    path,
    positive_float,
    positive_int,
    relax_mode,
    warn,
)
from bench.defaults import CONTROLLERS, OUT, SCALING_SCENARIO
from controllers.defaults import CBF, IMPLS, PAIR_FORMS, RELAX_MODES

# an ArgumentParser or an argument group: what has add_argument
Options = argparse._ActionsContainer

EACH = "a cell per value, comma-listed or repeatable"


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written; option help wrapped without breaking names at hyphens."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def _add_value(
    p: Options, option: str, parse: Callable[[str], Any], metavar: str, text: str, sweep: bool
) -> None:
    """An option of one value, or with sweep of a list of them (a cell per value)."""
    if sweep:
        p.add_argument(
            option,
            type=list_of(parse),
            action="extend",
            metavar=f"{metavar}[,{metavar}...]",
            help=f"{text}; {EACH}",
        )
    else:
        p.add_argument(option, type=parse, metavar=metavar, help=text)


# -- deprecated spellings ----------------------------------------------------------


class _DeprecatedAlias(argparse.Action):
    """An old option name: warns on stderr, then acts exactly as ``target``."""

    def __init__(
        self, option_strings: list[str], dest: str, target: argparse.Action, **kw: Any
    ) -> None:
        super().__init__(option_strings, dest, **kw)
        self.target = target

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        new = self.target.option_strings[0]
        warn(f"{option_string} is deprecated and goes in the next release; use {new}")
        self.target(parser, namespace, values, new)


def add_alias(p: Options, old: str, target: argparse.Action) -> None:
    """Accept ``old`` as a deprecated spelling of the option ``target``.

    --help lists only ``target``, whose help says "formerly OLD".
    """
    target.help = f"{target.help}; formerly {old} (deprecated)"
    typed: dict[str, Any] = {} if target.type is None else {"type": target.type}
    p.add_argument(
        old,
        action=_DeprecatedAlias,
        target=target,
        dest=target.dest,
        nargs=target.nargs,
        metavar=target.metavar,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
        **typed,
    )


# -- scenario ----------------------------------------------------------------------


def add_scenario_options(p: Options, *, sweep: bool, default: str | None, robots: str) -> None:
    """--scenario NAME|FILE.toml, --robots, --density (with sweep: lists, a cell per value).

    default: the scenario when none is given (None: --scenario is required); robots:
    the default swarm size, as --help shows it.
    """
    p.add_argument(
        "--scenario",
        type=name,
        required=default is None,
        default=default,
        metavar="NAME|FILE.toml",
        help="a preset (see `tubebench list`) or a scenario TOML file"
        + (f" (default {default})" if default else ""),
    )
    family = f"of the {SCALING_SCENARIO} family"
    _add_value(p, "--robots", positive_int, "M", f"swarm size {family} (default {robots})", sweep)
    _add_value(
        p,
        "--density",
        positive_float,
        "X",
        f"robot density {family}, relative to paper-sine (default 1)",
        sweep,
    )


def add_scenarios(p: Options, default: Sequence[str]) -> None:
    """--scenarios NAME[,NAME...] of the closed-loop sweeps."""
    p.add_argument(
        "--scenarios",
        type=names,
        action="extend",
        metavar="NAME[,NAME...]",
        help=f"presets or scenario TOML files (default {','.join(default)}); comma-listed or "
        "repeatable",
    )


def add_seeds(p: Options, default: int) -> None:
    """--seeds N: seeds 0..N-1 of each cell (0 the preset's start)."""
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=default,
        metavar="N",
        help=f"seeds 0..N-1 per cell (default {default})",
    )


def add_t_max(p: Options, default: str) -> argparse.Action:
    """--t-max S: the simulated horizon of each closed-loop run [s]."""
    return p.add_argument(
        "--t-max",
        type=positive_float,
        metavar="S",
        help=f"simulated horizon of each closed-loop run [s] (default {default})",
    )


# -- controllers and their parameters --------------------------------------------------


def add_controllers(p: Options, what: str) -> None:
    """--controllers NAME[,NAME...] of the sweeps (default ``bench.defaults.CONTROLLERS``)."""
    p.add_argument(
        "--controllers",
        type=names,
        action="extend",
        metavar="NAME[,NAME...]",
        help=f"{what} (default {','.join(CONTROLLERS)}); comma-listed or repeatable",
    )


# Named controller options: parameter -> (option, value parser, metavar, help).
CONTROLLER_OPTIONS: dict[str, tuple[str, Callable[[str], Any], str, str]] = {
    "impl": (
        "--impl",
        impl_name,
        "IMPL",
        f"implementation: {', '.join(IMPLS)} (compiled: apf, apf-panel and cbf-distributed, numba; "
        "the others run python only, and compiled is an error for them; default python)",
    ),
    "solver": (
        "--solver",
        name,
        "NAME",
        "QP solver of the controllers that have one (osqp, daqp, clarabel, proxqp, ...; "
        "default each controller's own)",
    ),
    "relax": (
        "--relax",
        relax_mode,
        "MODE",
        f"CBF relaxation: {', '.join(RELAX_MODES)} (default each controller's own)",
    ),
    "gamma_m": (
        "--gamma-m",
        positive_float,
        "G",
        f"class-K gain of the pair barriers [1/s] (default {CBF['gamma_m']:g})",
    ),
    "gamma_t": (
        "--gamma-t",
        positive_float,
        "G",
        f"class-K gain of the tube barrier [1/s] (default {CBF['gamma_t']:g})",
    ),
    "pairs": (
        "--pairs",
        pair_form,
        "FORM",
        f"cbf-central's pair form: {', '.join(PAIR_FORMS)} (default neighbours; an error with "
        "a controller that has none)",
    ),
    "cbf_sense": (
        "--cbf-sense",
        positive_float,
        "R",
        "neighbour radius of the CBF rows [m] (default r_a + r_s)",
    ),
}

PARAM_HELP = (
    "any further controller parameter, e.g. k2=2, warm=off or cbf-central.gamma_m=2 "
    "(CONTROLLER. may be left out when the command runs one controller); booleans are "
    f"{BOOLEAN_WORDS}; repeatable"
)


def add_controller_options(
    p: argparse.ArgumentParser, *, sweep: bool, options: Sequence[str] = tuple(CONTROLLER_OPTIONS)
) -> None:
    """The named controller options in ``options``, and --param, as one help group.

    With sweep, a named option takes a list (a cell per value) and applies to the
    controllers that have that parameter.
    """
    g = p.add_argument_group(
        "controller parameters",
        "Passed only when given; the controllers check them before any run starts. In a "
        "sweep an option applies to the controllers that have the parameter, and one that "
        "none of them has is an error.",
    )
    for key in options:
        _add_value(g, *CONTROLLER_OPTIONS[key], sweep)
    g.add_argument(
        "--param",
        type=param,
        action="append",
        default=[],
        metavar=PARAM_SYNTAX,
        help=PARAM_HELP + ("; recorded with each cell's settings" if sweep else ""),
    )


def named_given(args: argparse.Namespace) -> dict[str, str]:
    """The named controller options given on the command line: parameter -> option."""
    return {
        key: spec[0]
        for key, spec in CONTROLLER_OPTIONS.items()
        if getattr(args, key, None) is not None
    }


def named_values(args: argparse.Namespace) -> dict[str, tuple[str, Any]]:
    """The named controller options given: parameter -> (option, value(s) given), for
    ``bench.commands.checks.check_options_apply``."""
    return {key: (option, getattr(args, key)) for key, option in named_given(args).items()}


# -- output and running ---------------------------------------------------------------


def add_out(p: Options, default: Path | None, shown: str | None = None) -> None:
    """--out DIR; shown: the default as --help states it (when it is not a fixed path)."""
    p.add_argument(
        "--out",
        type=path,
        default=default,
        metavar="DIR",
        help=f"output folder (default {shown or default})",
    )


def add_jobs(p: Options, default: int, what: str) -> None:
    """--jobs N: worker processes, 0 = all cores."""
    p.add_argument(
        "--jobs",
        type=count,
        default=default,
        metavar="N",
        help=f"{what} (default {'0: all cores' if default == 0 else f'{default}; 0 = all cores'})",
    )


def add_progress(p: Options, default: bool | None) -> None:
    """--progress / --no-progress; default None: on when stderr is a terminal."""
    shown = "on when stderr is a terminal" if default is None else "on" if default else "off"
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty() if default is None else default,
        help=f"progress bars on stderr (default {shown})",
    )


def add_force(p: Options) -> None:
    """--force: replace results made with other settings, after a backup."""
    p.add_argument(
        "--force",
        action="store_true",
        help="when --out holds results made with other settings, or a damaged table, back "
        "the file up (<name>.bak-<time>), drop those rows (listed) and go on; without it "
        "such a folder is an error before any work",
    )


def add_allow_large_dt(p: Options) -> None:
    """--allow-large-dt: run although v_m dt exceeds r_s (``scenario_checks.step_problem``)."""
    p.add_argument(
        "--allow-large-dt",
        action="store_true",
        help="run although the fastest robot moves more than r_s per step (then a warning); "
        "without it such a step is an error",
    )


def add_yes(p: Options, what: str) -> None:
    """--yes: run work beyond the command's stated bound (``checks.check_work``)."""
    p.add_argument(
        "--yes",
        action="store_true",
        help=f"run although the work exceeds {what}; without it such a run is refused "
        "before it starts, with the estimate",
    )


def add_interrupted(p: argparse.ArgumentParser, message: str) -> None:
    """What ``tubebench`` prints when the command is interrupted (Ctrl-C)."""
    p.set_defaults(interrupted=message)


SWEEP_INTERRUPTED = "interrupted; finished cells are saved, run the same command to resume"


def add_sweep_options(p: argparse.ArgumentParser, *, jobs: int) -> None:
    """--jobs, --dask, --out, --force, --progress of the sweeps."""
    g = p.add_argument_group("running the sweep")
    add_jobs(
        g,
        jobs,
        "cells run at once in local processes (joblib/loky); with --dask local, the "
        "number of workers",
    )
    g.add_argument(
        "--dask",
        type=name,
        metavar="ADDRESS|local",
        help="run the cells on a dask.distributed scheduler at ADDRESS (e.g. one started "
        "by dask-jobqueue on SLURM), or on a LocalCluster of --jobs processes with 'local' "
        "(needs the dask extra)",
    )
    add_out(g, OUT)
    add_force(g)
    add_allow_large_dt(g)
    add_progress(g, None)
    add_interrupted(p, SWEEP_INTERRUPTED)


def run_sweep(args: argparse.Namespace, cells: list[Any], table: Any, name_: str) -> int:
    """Run ``cells`` into ``--out``/<name_>.csv with the sweep options; 1 if cells failed.

    First checks the folder against the cells (``bench.tables.sweep.check_resume``, refusing
    results made with other settings unless --force), then writes ``environment.json``
    next to the table, runs, and prints the sweep's summary.
    """
    from bench import environment, files
    from bench.tables import sweep

    csv = args.out / f"{name_}.csv"
    found = sweep.check_resume(cells, table, csv, force=args.force)
    files.write_json(args.out / "environment.json", environment.fingerprint())
    result = sweep.run_sweep(
        cells,
        table,
        csv,
        jobs=args.jobs,
        dask=args.dask,
        progress=args.progress,
        desc=name_,
        resumed=found,
    )
    print(result.summary(), file=sys.stderr if result.failed else sys.stdout)
    return 0 if result.ok else 1
