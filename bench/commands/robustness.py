"""``tubebench robustness``: the controllers under one disturbance at a time -> robustness.csv."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bench import defaults
from bench.commands import checks
from bench.commands import common_args as ca
from bench.commands.parsers import (
    list_of,
    noise_model,
    non_negative_float,
    positive_float,
    probability,
    relax_mode,
)

HELP = "safety under sensing noise, latency, dropouts, control period, actuator lag"

GRID = defaults.ROBUSTNESS_LEVELS


def _grid(axis: str) -> str:
    return ",".join(f"{x:g}" for x in GRID[axis])


DESCRIPTION = f"""\
Run each controller, with each relaxation form it has, on each scenario for
N seeds under one disturbance at a time (every other one at zero), and write
one row per run to DIR/robustness.csv: the safety.csv figures, with the
integration step dt in the key. Axes (levels are
comma lists; giving any axis runs only the axes given, else all with the
default grid):

  --sensing-noise   sigma [m], with --noise-model          (default {_grid("sensing-noise")})
  --latency         tau_d [s], a multiple of dt            (default {_grid("latency")})
  --dropout         p                                      (default {_grid("dropout")})
  --control-period  T_c [s] at dt = --fine-dt: the step-size study
                                                           (default {_grid("control-period")})
  --tau             first-order lag [s]                    (default {_grid("tau")})
  --a-max           double integrator, tau = 0 [m/s^2]     (default {_grid("a-max")})

The ideal robot at the scenario's dt is every axis's reference. Every axis
runs on three-dimensional scenarios too (helix-3d, 3-D TOML files: python
loops; the acceleration limit a ball). Metrics use the true positions; the
seed draws the start (0: the preset's), the noise and the dropouts. Also
written: robustness_summary.csv (per axis and level: success
= all arrived and no violation, k/n with its Clopper-Pearson 95 % interval;
margins with t intervals; deepest penetration; progress speed; last arrival;
stalls; chatter rate) and figures/robustness.png (one row per axis).
`tubebench report DIR` adds the section to REPORT.md.

--margins D1,D2,... (or --margin-search, the default grid): the margin
search. For each CBF configuration and point, the robust margins delta
(barriers on r_s + delta) are tried in increasing order, a round at a time,
until one keeps every seed free of violations;
margins.csv gives that delta, its cost in arrival time and the APF beside it.

Resumable like every sweep (finished runs are skipped); failed runs are in
DIR/robustness.errors.json and make the command exit 1. Cost: a run is one
closed-loop simulation, about 3 CPU-s at dt = 0.01 s on the presets (2-core
dev machine), ten times that at dt = 1 ms. The default grid is 25 points x 7
configurations x 3 scenarios x 10 seeds, about 5,000 runs: 6-8 hours on 2
cores, plus the margin search's rounds.
"""

EPILOG = """\
examples:
  tubebench robustness --scenarios tello-lab --sensing-noise 0.01,0.02 --seeds 5
  tubebench robustness --scenarios paper-sine --controllers apf,cbf-central --relax none \\
      --control-period 0.001,0.01,0.05 --fine-dt 0.001 --seeds 3
  tubebench robustness --latency 0.05,0.1 --margins 0.01,0.02,0.04 --jobs 2
  tubebench robustness --out results/full      (the full default grid)
"""

# axis -> (option, value parser, metavar); the RobotModel level of each axis
AXIS_OPTIONS = {
    "sensing-noise": ("--sensing-noise", non_negative_float, "M"),
    "latency": ("--latency", non_negative_float, "S"),
    "dropout": ("--dropout", probability, "P"),
    "control-period": ("--control-period", positive_float, "S"),
    "tau": ("--tau", non_negative_float, "S"),
    "a-max": ("--a-max", positive_float, "M_PER_S2"),
}


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "robustness",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenarios(p, defaults.ROBUSTNESS_SCENARIOS)
    ca.add_controllers(p, "controllers")
    p.add_argument(
        "--relax",
        type=list_of(relax_mode),
        action="extend",
        metavar="MODE[,MODE...]",
        help="relaxation forms of the CBF controllers (default all: none,quadratic,l1)",
    )
    ca.add_seeds(p, defaults.ROBUSTNESS_SEEDS)
    ca.add_t_max(p, "the scenario's")
    g = p.add_argument_group("disturbance axes (one at a time, the others at zero)")
    for axis, (option, parse, metavar) in AXIS_OPTIONS.items():
        g.add_argument(
            option,
            dest=axis.replace("-", "_"),
            type=list_of(parse),
            action="extend",
            metavar=f"{metavar}[,{metavar}...]",
            help=f"levels of the {axis} axis (default {_grid(axis)}, when no axis is given)",
        )
    g.add_argument(
        "--noise-model",
        type=noise_model,
        default="shared",
        metavar="|".join(defaults.NOISE_MODELS),
        help="noise model of the sensing-noise axis (default shared; per-observer leaves "
        "out cbf-central, which has one view of the swarm)",
    )
    g.add_argument(
        "--fine-dt",
        type=positive_float,
        default=defaults.ROBUSTNESS_FINE_DT,
        metavar="S",
        help="integration step of the control-period axis [s] "
        f"(default {defaults.ROBUSTNESS_FINE_DT:g})",
    )
    g.add_argument(
        "--margins",
        type=list_of(positive_float),
        action="extend",
        metavar="D[,D...]",
        help="run the margin search over these robust margins delta [m] of the CBFs",
    )
    g.add_argument(
        "--margin-search",
        action="store_true",
        help="run the margin search over the default grid "
        f"{','.join(f'{m:g}' for m in defaults.MARGIN_GRID)} [m] (what make bench-full runs)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip figures/robustness.png")
    ca.add_sweep_options(p, jobs=0)
    ca.add_yes(p, f"{defaults.MAX_RUNS:,} runs")
    p.set_defaults(func=run)
    return p


def plan_of(args: argparse.Namespace) -> Any:
    """The ``bench.robustness.RobustnessPlan`` of the options; UsageError before any run if a level
    does not fit a scenario's dt (latency) or the fine step (control period)."""
    from bench import robustness
    from bench.errors import UsageError
    from controllers.defaults import RELAX_MODES

    given = {axis: getattr(args, axis.replace("-", "_")) for axis in AXIS_OPTIONS}
    plan = robustness.RobustnessPlan(
        scenarios=tuple(args.scenarios or defaults.ROBUSTNESS_SCENARIOS),
        controllers=tuple(args.controllers or defaults.CONTROLLERS),
        relax=tuple(dict.fromkeys(args.relax or RELAX_MODES)),
        levels=robustness.plan_levels(given),
        noise_model=args.noise_model,
        fine_dt=args.fine_dt,
        seeds=args.seeds,
        t_max=args.t_max,
        margins=tuple(
            sorted(set(args.margins or (defaults.MARGIN_GRID if args.margin_search else ())))
        ),
    )
    robustness.check_plan(plan)
    if not robustness.variants(plan):
        raise UsageError("no controller configuration to run")
    return plan


def run(args: argparse.Namespace) -> int:
    from bench import robustness
    from bench.report import robustness_figure
    from bench.robustness import outputs
    from bench.sim import scenarios
    from bench.tables import schema, sweep, table_file

    checks.check_sweep(args)
    plan = plan_of(args)
    for name in plan.scenarios:
        checks.check_step(args, scenarios.get(name))
    given = {"relax": ("--relax", args.relax)} if args.relax else {}
    if plan.margins:
        given["margin"] = ("--margins" if args.margins else "--margin-search", plan.margins)
    checks.check_options_apply(given, list(plan.controllers), scenarios.get(plan.scenarios[0]))
    points = len(robustness.axis_points(plan))
    runs = points * len(robustness.variants(plan)) * len(plan.scenarios) * plan.seeds
    checks.check_work(
        args,
        f"--seeds {plan.seeds}",
        runs,
        defaults.MAX_RUNS,
        "closed-loop runs (before any margin round)",
        "give fewer --seeds, levels, scenarios or controllers",
    )
    csv = args.out / "robustness.csv"
    for note in robustness.left_out(plan):
        print(f"left out: {note} (per-observer noise needs a distributed call)", file=sys.stderr)
    code = ca.run_sweep(args, robustness.robustness_cells(plan), schema.ROBUSTNESS, "robustness")
    rounds = 0
    while code == 0 and plan.margins:
        cells = robustness.margin_cells(plan, table_file.read(csv, schema.ROBUSTNESS))
        if not cells:
            break
        rounds += 1
        found = sweep.check_resume(cells, schema.ROBUSTNESS, csv, force=args.force)
        res = sweep.run_sweep(
            cells,
            schema.ROBUSTNESS,
            csv,
            jobs=args.jobs,
            dask=args.dask,
            progress=args.progress,
            desc=f"margins, round {rounds}",
            resumed=found,
        )
        print(res.summary(), file=sys.stderr if res.failed else sys.stdout)
        code = 0 if res.ok else 1
    if not csv.exists():
        return code
    summary, written = outputs.write_summaries(args.out)
    if not args.no_figures:
        written += robustness_figure.write_figures(summary, args.out / "figures")
    for path in written:
        print(f"wrote {path}")
    return code
