"""``tubebench timing``: the calculation-speed sweep (METHODS.md section 5) -> DIR/timing.csv."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bench import defaults
from bench.errors import UsageError

DEFAULT_ROBOTS = "5,10,20,50,100,200,500,1000"
DEFAULT_CONTROLLERS = ",".join(defaults.CONTROLLERS)
DEFAULT_OUT = defaults.OUT

HELP = "time controller calls vs swarm size on shared recorded states (timing.csv)"

DESCRIPTION = """\
Time every controller on the same swarm states (METHODS.md section 5). For each
(density, M) a reference closed-loop run of apf is recorded and K states
evenly spaced over it are kept (saved under DIR/states/ and shared by every
controller of that M, also when a sweep resumes). Each cell (M, controller,
solver, warm/cold) is then timed

  replay       on those K states, in recorded order: centralized calls (one
               call for all robots) and/or distributed calls (each robot's
               own call), as the controller has them (apf: both);
  closed_loop  on the controller's own run over the same horizon.

time.perf_counter_ns around each call, threads pinned to 1, warm-up states
untimed (then controller.reset(), so the timed pass starts like a run),
neighbour search timed apart (sense), each call split into geometry, build,
solve (the solver's own time) and overhead. Rows per cell x mode x unit x
view; units: step (centralized: the call; distributed: the slowest robot's
call) and robot (centralized: step / M; distributed: each robot's call).

A pass that exceeds --budget-s stops early and its rows say budget_hit; it
is never dropped. Finished cells are written to DIR/timing.csv as they
complete (atomically); running the same command again resumes, skipping
cells already there. Failed cells are listed in DIR/timing.errors.json and
make the command exit 1. DIR/environment.json records the machine.

Timings are honest only one cell at a time: the default --jobs 1 keeps it
so; parallel jobs (--jobs N, --dask) share cores, caches and memory
bandwidth and distort each other's timings. Use them for quick looks only.
"""

EPILOG = """\
examples:
  tubebench timing --scenario dense --robots 5,10,20,50 --controllers apf,cbf-central
  tubebench timing --robots 20,100 --controllers cbf-central,cbf-distributed \\
      --solver osqp,clarabel,proxqp --solver daqp --cold
  tubebench timing --robots 100 --controllers apf,cbf-distributed --density 0.5,1,2
  tubebench timing --robots 200,500,1000 --controllers cbf-central --budget-s 60
  tubebench timing --robots 5,10 --controllers apf --steps 3 --out /tmp/t
"""


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected integers like 5,10,20, got {text!r}") from exc


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected numbers like 0.5,1,2, got {text!r}") from exc


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def add_common_sweep_options(p: argparse.ArgumentParser, default_jobs: str) -> None:
    """--param, --jobs, --dask, --out, --no-progress (shared with ``tubebench safety``)."""
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="CONTROLLER:KEY=VALUE",
        help="a further parameter of one controller, e.g. apf:k2=2 or cbf-central:cbf_sense=1.6; "
        "repeatable (not part of the cell key)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help=f"cells run at once in local processes (joblib/loky), 0 = all cores "
        f"(default {default_jobs}); with --dask local, the number of workers",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS|local",
        help="run the cells on a dask.distributed scheduler at ADDRESS (e.g. one started "
        "by dask-jobqueue on SLURM), or on a LocalCluster of --jobs processes with 'local' "
        "(needs the dask extra)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder (default {DEFAULT_OUT})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "timing",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        default="dense",
        metavar="NAME|FILE.toml",
        help="scenario (default dense, the scaling family)",
    )
    p.add_argument(
        "--robots",
        type=_ints,
        metavar="M,M,...",
        help=f"swarm sizes of the dense family (default {DEFAULT_ROBOTS}; other scenarios: "
        "their own swarm)",
    )
    p.add_argument(
        "--controllers",
        type=_names,
        default=_names(DEFAULT_CONTROLLERS),
        metavar="NAME,...",
        help=f"controllers to time (default {DEFAULT_CONTROLLERS})",
    )
    p.add_argument(
        "--solver",
        action="append",
        default=[],
        metavar="NAME[,NAME]",
        help="QP solver(s) for the controllers that have one, a cell each; repeatable or "
        "comma-listed (default: each controller's own, osqp for cbf-central, daqp for "
        "cbf-distributed)",
    )
    p.add_argument(
        "--cold",
        action="store_true",
        help="also time cold starts (warm=false) next to the warm-started cells (cbf-central)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=defaults.STATES,
        metavar="K",
        help="recorded states per swarm, evenly spaced over the reference run "
        f"(default {defaults.STATES})",
    )
    p.add_argument(
        "--warmup",
        type=int,
        default=defaults.WARMUP,
        metavar="N",
        help=f"untimed warm-up states before each timed pass (default {defaults.WARMUP})",
    )
    p.add_argument(
        "--budget-s",
        type=float,
        metavar="S",
        help="wall-time budget of each timed pass of a cell [s]; a pass beyond it stops "
        "early and is marked budget_hit (default: none)",
    )
    p.add_argument(
        "--horizon-s",
        type=float,
        metavar="S",
        help="simulated time of the reference run and the closed-loop view [s] (default: 10 "
        "for dense, where a full pass takes thousands of steps; else the whole run)",
    )
    p.add_argument(
        "--density",
        action="append",
        type=_floats,
        metavar="X[,X]",
        help="robot densities of the dense family relative to paper-sine, repeatable or "
        "comma-listed (default 1)",
    )
    p.add_argument(
        "--closed-loop-max-robots",
        type=int,
        metavar="M",
        help="skip the closed-loop view of QP cells above M robots (rows marked budget_hit)",
    )
    p.add_argument("--no-closed-loop", action="store_true", help="time the replay view only")
    add_common_sweep_options(p, default_jobs="1")
    p.set_defaults(func=run)
    return p


def parse_controller_params(items: list[str], names: list[str]) -> dict[str, dict[str, Any]]:
    """``["apf:k2=2"]`` -> ``{"apf": {"k2": 2}}``; the controller must be in ``names``."""
    from bench.commands.simulate import parse_value

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        ctrl, sep, rest = item.partition(":")
        key, eq, value = rest.partition("=")
        if not sep or not eq or not key.strip():
            raise UsageError(f"--param expects CONTROLLER:KEY=VALUE, got {item!r}")
        if ctrl not in names:
            raise UsageError(f"--param {item!r}: {ctrl!r} is not among the controllers {names}")
        out.setdefault(ctrl, {})[key.strip()] = parse_value(value)
    return out


def finish(result: Any) -> int:
    """Print a sweep's summary; 1 if cells failed."""
    print(result.summary(), file=sys.stderr if result.failed else sys.stdout)
    return 0 if result.ok else 1


def run(args: argparse.Namespace) -> int:
    from bench import environment, io, schema, sweep
    from bench.timing import cells as timing_cells

    robots = args.robots
    if robots is None and args.scenario == "dense":
        robots = _ints(DEFAULT_ROBOTS)
    densities = [d for ds in args.density for d in ds] if args.density else None
    solvers = timing_cells.split_list(args.solver) or None
    out: Path = args.out
    cells = timing_cells.timing_cells(
        scenario=args.scenario,
        robots=robots,
        controllers_=args.controllers,
        solvers=solvers,
        cold=args.cold,
        states=args.steps,
        densities=densities,
        warmup=args.warmup,
        budget_s=args.budget_s,
        horizon_s=args.horizon_s,
        closed_loop=not args.no_closed_loop,
        closed_loop_max_robots=args.closed_loop_max_robots,
        states_dir=str(out / "states"),
        params=parse_controller_params(args.param, args.controllers),
    )
    io.write_json(out / "environment.json", environment.fingerprint())
    result = sweep.run_sweep(
        cells,
        schema.TIMING,
        out / "timing.csv",
        jobs=1 if args.jobs is None else args.jobs,
        dask=args.dask,
        progress=not args.no_progress,
        desc="timing",
    )
    return finish(result)
