"""``tubebench safety``: the seeded safety-margin sweep -> DIR/safety.csv."""

from __future__ import annotations

import argparse
import math
from typing import Any

from bench import defaults
from bench.commands import checks, robot_args
from bench.commands import common_args as ca
from bench.commands.parsers import controller_params

HELP = "closed-loop safety margins over seeded starts (safety.csv)"

DESCRIPTION = """\
Run each controller in the closed loop on each scenario for N seeds and
write one row per run to DIR/safety.csv: arrived / total, last arrival [s],
min pair distance - 2 r_s and min boundary distance - r_s [m] (margins,
positive = safe), violation steps and deepest penetration, QP solves,
infeasible solves (certified; with a pair barrier already negative) and
failed ones (solver limits), recoveries, brakes, max slack, chatter rate
[m/s^2] and direction reversals, throughput, stalled, timeout, mean speed,
progress speed along the tube, path length, and the robot and sensing model
of the run. --pairs chooses cbf-central's pair form (neighbours, the
default; all, every pair, the paper's CBF; certified, all pairs written
sparsely): a key column of the table, so the forms sit side by side.

Seeds: 0 is the preset's own start; n > 0 jitters every start uniformly
within 5 cm (numpy default_rng(n)), redrawn where Assumptions 2-3 would
break. The closed loop is chaotic, so one run's minimum distance is one
sample; REPORT.md gives the mean and a 95 % t interval over the seeds.

Finished runs are written as they complete (atomically); running the same
command again resumes; a folder holding runs made with other settings (t_max,
dt, a controller parameter, an edited TOML scenario) is refused before any
work, or with --force backed up and replaced. Failed runs are listed in
DIR/safety.errors.json and
make the command exit 1. Runs are independent of timing, so they use all
cores by default.
"""

EPILOG = """\
examples:
  tubebench safety
  tubebench safety --scenarios paper-sine --controllers cbf-central,cbf-distributed \\
      --relax none,quadratic,l1 --seeds 20
  tubebench safety --controllers cbf-central --gamma-m 1,5,20 --jobs 2
  tubebench safety --controllers cbf-central --pairs neighbours,all --seeds 3
  tubebench safety --controllers apf,cbf-central --param apf.k2=2 --param cbf-central.warm=off
  tubebench safety --dask local --jobs 2
  tubebench safety --scenarios tello-lab --sensing-noise 0.02 --latency 0.05 --seeds 20
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "safety",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenarios(p, defaults.SAFETY_SCENARIOS)
    ca.add_controllers(p, "controllers")
    ca.add_seeds(p, defaults.SAFETY_SEEDS)
    ca.add_t_max(p, "the scenario's")
    ca.add_controller_options(
        p, sweep=True, options=("impl", "solver", "relax", "gamma_m", "gamma_t", "pairs")
    )
    robot_args.add_robot_options(p)
    ca.add_sweep_options(p, jobs=0)
    ca.add_yes(p, f"{defaults.MAX_RUNS:,} runs")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from bench import safety
    from bench.sim import memory, scenarios
    from bench.tables import schema

    checks.check_sweep(args)
    names = args.scenarios or list(defaults.SAFETY_SCENARIOS)
    for name in dict.fromkeys(names):
        checks.check_step(args, scenarios.get(name))
    controllers = args.controllers or list(defaults.CONTROLLERS)
    params = controller_params(args.param, controllers, ca.named_given(args))
    checks.check_options_apply(ca.named_values(args), controllers, scenarios.get(names[0]), params)
    forms = [*(args.pairs or []), params.get("cbf-central", {}).get("pairs")]
    for name in dict.fromkeys(names):
        memory.check_pairs_form(name, None, forms)
    model = robot_args.robot_model(args)
    safety.check_robot_model(model, names, controllers)
    variants = math.prod(len(getattr(args, key)) for key in ca.named_given(args))
    runs = len(dict.fromkeys(names)) * len(controllers) * variants * args.seeds
    checks.check_work(
        args,
        f"--seeds {args.seeds}",
        runs,
        defaults.MAX_RUNS,
        "closed-loop runs",
        "give fewer --seeds, scenarios or controllers",
    )
    cells = safety.safety_cells(
        scenarios_=names,
        controllers_=controllers,
        seeds=args.seeds,
        impls=args.impl,
        solvers=args.solver,
        relax=args.relax,
        gamma_m=args.gamma_m,
        gamma_t=args.gamma_t,
        pairs=args.pairs,
        t_max=args.t_max,
        params=params,
        robot=model,
    )
    return ca.run_sweep(args, cells, schema.SAFETY, "safety")
