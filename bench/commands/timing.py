"""``tubebench timing``: the calculation-speed sweep (METHODS.md section 5) -> DIR/timing.csv."""

from __future__ import annotations

import argparse
import math
from typing import Any

import controllers as controllers_
from bench import defaults
from bench.commands import checks
from bench.commands import common_args as ca
from bench.commands.parsers import (
    controller_params,
    count,
    names,
    non_negative_float,
    positive_int,
)
from bench.errors import UsageError

ROBOTS = ",".join(map(str, defaults.TIMING_ROBOTS))
REFERENCE = defaults.REFERENCE_CONTROLLER
JOBS = 1  # one cell at a time: parallel cells distort each other's timings

HELP = "time controller calls vs swarm size on shared recorded states (timing.csv)"

DESCRIPTION = f"""\
Time every controller on the same swarm states (METHODS.md section 5). For each
(density, M) a reference closed-loop run of {REFERENCE} is recorded and K states
evenly spaced over it are kept (saved under DIR/states/ and shared by every
controller of that M, also when a sweep resumes). Each cell (M, controller,
solver, warm/cold) is then timed

  replay       on those K states, in recorded order: centralized calls (one
               call for all robots) and/or distributed calls (each robot's
               own call), as the controller has them (apf: both);
  closed_loop  on the controller's own run over the same horizon (QP cells
               up to --closed-loop-max-robots, default {defaults.CLOSED_LOOP_MAX_ROBOTS}, as
               the bench: above it the rows say budget_hit).

K may not exceed the reference run's steps (its horizon over dt).

time.perf_counter_ns around each call (compiled distributed calls, --impl
compiled: a clock read inside the compiled loop over a state's robots), threads
pinned to 1, warm-up states
untimed (then controller.reset(), so the timed pass starts like a run),
neighbour search timed apart (sense), each call split into geometry, build,
solve (the solver's own time) and overhead. Rows per cell x mode x unit x
view; units: step (centralized: the call; distributed: the slowest robot's
call) and robot (centralized: step / M; distributed: each robot's call).

A pass that exceeds --budget-s stops early and its rows say budget_hit; it
is never dropped. Finished cells are written to DIR/timing.csv as they
complete (atomically); running the same command again resumes, skipping
cells already there with all their rows. Every row records its cell's
settings (K, warm-up, horizon, budget, dt, every controller and solver
parameter, the content of a TOML scenario); a folder holding rows made with
other settings is refused before any work (--force: back the file up, then
replace them). Failed cells are listed in DIR/timing.errors.json and
make the command exit 1. DIR/environment.json records the machine; the raw
calls of every pass are kept in DIR/samples/ (the report's claims bootstrap
their intervals from them).

Timings are honest only one cell at a time: the default --jobs {JOBS} keeps it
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
  tubebench timing --robots 5,10 --controllers apf --states 3 --out /tmp/t
  tubebench timing --robots 50 --controllers apf,cbf-central --param cbf-central.tol=1e-8
  tubebench timing --robots 1000,10000 --controllers apf,cbf-distributed --impl python,compiled
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "timing",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenario_options(
        p,
        sweep=True,
        default=defaults.SCALING_SCENARIO,
        robots=f"{ROBOTS}; other scenarios: their own swarm",
    )
    ca.add_controllers(p, "controllers to time")
    states = p.add_argument(
        "--states",
        type=positive_int,
        default=defaults.STATES,
        metavar="K",
        help="recorded states per swarm, evenly spaced over the reference run "
        f"(default {defaults.STATES})",
    )
    ca.add_alias(p, "--steps", states)
    p.add_argument(
        "--warmup",
        type=count,
        default=defaults.WARMUP,
        metavar="N",
        help=f"untimed warm-up states before each timed pass (default {defaults.WARMUP})",
    )
    p.add_argument(
        "--budget-s",
        type=non_negative_float,
        metavar="S",
        help="wall-time budget of each timed pass of a cell [s]; a pass beyond it stops "
        "early and is marked budget_hit (default: none)",
    )
    t_max = ca.add_t_max(
        p,
        f"the scenario's; for {defaults.SCALING_SCENARIO}, a shorter one that covers its "
        "crowded phase",
    )
    ca.add_alias(p, "--horizon-s", t_max)
    p.add_argument(
        "--closed-loop-max-robots",
        type=count,
        default=defaults.CLOSED_LOOP_MAX_ROBOTS,
        metavar="M",
        help="skip the closed-loop view of QP cells above M robots (rows marked budget_hit; "
        f"default {defaults.CLOSED_LOOP_MAX_ROBOTS}, as the bench: beyond it one pass costs a "
        "QP solve per step of a whole run; a larger M times more)",
    )
    p.add_argument("--no-closed-loop", action="store_true", help="time the replay view only")
    p.add_argument(
        "--robot-sample",
        type=count,
        default=defaults.ROBOT_SAMPLE,
        metavar="N",
        help="distributed calls: time N robots of each state of a larger swarm, the same "
        f"seeded draw for every controller (default {defaults.ROBOT_SAMPLE}; 0: every robot)",
    )
    p.add_argument(
        "--states-from",
        type=names,
        action="extend",
        metavar="NAME[,NAME...]",
        help=f"state families: whose closed loop gives the recorded states (default {REFERENCE}; "
        f"the bench times {','.join(defaults.STATE_FAMILIES)}); the closed-loop view is timed "
        "with the first only",
    )
    ca.add_controller_options(p, sweep=True, options=("impl", "solver"))
    p.add_argument(
        "--cold",
        action="store_true",
        help="also time cold starts (warm=off) next to the warm-started cells (cbf-central)",
    )
    ca.add_sweep_options(p, jobs=JOBS)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench.sim import memory
    from bench.tables import schema
    from bench.timing import cells as timing_cells

    checks.check_sweep(args)
    robots = args.robots
    if robots is None and args.scenario == defaults.SCALING_SCENARIO:
        robots = list(defaults.TIMING_ROBOTS)
    memory.check(args.scenario, robots, args.density)
    controllers = args.controllers or list(defaults.CONTROLLERS)
    probe = timing_cells.build_scenario(
        args.scenario, min(robots) if robots else None, args.density[0] if args.density else None
    )
    checks.check_step(args, probe)
    check_states(args, probe)
    params = controller_params(args.param, controllers, ca.named_given(args))
    options = ca.named_values(args) | ({"warm": ("--cold", False)} if args.cold else {})
    checks.check_options_apply(options, controllers, probe, params)
    forms = [params.get("cbf-central", {}).get("pairs")]
    memory.check_pairs_form(args.scenario, robots, forms, args.density, "--param pairs=all")
    families = args.states_from or [REFERENCE]
    known = controllers_.available()
    for family in families:
        if family not in known:
            raise UsageError(
                f"--states-from: unknown controller {family!r}; known: {', '.join(known)}"
            )
    cells = [
        cell
        for i, family in enumerate(families)
        for cell in _cells(args, robots, controllers, family, closed_loop=i == 0)
    ]
    return ca.run_sweep(args, cells, schema.TIMING, "timing")


def check_states(args: argparse.Namespace, probe: Any) -> None:
    """UsageError before any work if --states asks for more states than the reference
    run's steps can give (its horizon over dt): the rows would record K states while
    fewer were timed."""
    from bench.timing.cells import default_horizon_s

    horizon = args.t_max if args.t_max is not None else default_horizon_s(args.scenario)
    t_max = float(probe.t_max) if horizon is None else min(float(probe.t_max), float(horizon))
    steps = math.ceil(t_max / float(probe.dt) - 1e-9)
    if args.states > steps:
        raise UsageError(
            f"--states {args.states}: the reference run of {t_max:g} s at dt {probe.dt:g} s "
            f"has {steps} steps, so at most {steps} states; give --states {steps} or fewer, "
            "or a longer --t-max"
        )


def _cells(
    args: argparse.Namespace, robots: Any, controllers: list[str], family: str, closed_loop: bool
) -> list[Any]:
    from bench.timing import cells as timing_cells

    return timing_cells.timing_cells(
        states_from=family,
        samples_dir=str(args.out / "samples"),
        scenario=args.scenario,
        robots=robots,
        controllers_=controllers,
        solvers=args.solver,
        cold=args.cold,
        states=args.states,
        densities=args.density,
        warmup=args.warmup,
        budget_s=args.budget_s,
        horizon_s=args.t_max,
        closed_loop=closed_loop and not args.no_closed_loop,
        closed_loop_max_robots=args.closed_loop_max_robots,
        states_dir=str(args.out / "states"),
        params=controller_params(args.param, controllers, ca.named_given(args)),
        impls=args.impl,
        robot_sample=args.robot_sample or None,
    )
