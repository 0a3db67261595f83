"""``tubebench apf-forms``: the paper's two APF forms over seeds, and apf-panel's grid ->
apf_forms.csv (METHODS.md 4.2)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bench import defaults
from bench.commands import common_args as ca
from bench.commands.parsers import count, impl_name, list_of, positive_float

_CAPS, _GAINS = len(defaults.PANEL_BACK_CAPS), len(defaults.PANEL_GAINS)
_GRID_RUNS = _CAPS * _GAINS * 3 * 8
HELP = "apf-panel against apf over seeds, and apf-panel over its back-extent cap and k3"

DESCRIPTION = f"""\
Run the paper's two APF forms, apf-panel (eq. control_highway_dis, the
controller its theorems are proved for) and apf (eq. modifiedcontroller), on
each scenario from seeds 0..N-1 (0 the preset's start), and with --grid or
--caps/--k3 apf-panel over the choices the paper leaves open: the cap on each
node's panel back extent [m] and the panel gain k3 [1/s]. One row per run in
DIR/apf_forms.csv (arrivals, violation steps and the deepest, margins,
chatter, call times, and for apf-panel the share of panel nodes where DirL /
DirR fail for that cap), written after every run: a stopped run keeps its
rows and running again adds the rest. Prints the two tables of REPORT.md
section 6 (`tubebench report DIR` adds them to REPORT.md).

The closed loop is chaotic: one run's violation count moves with the last
bits of the arithmetic (another CPU, impl, or a start moved by 1e-12 m), so
read the mean over seeds and its interval. Cost: about 1.2 s a compiled
apf-panel run of paper-sine on one core (17 s in python). The default grid is
{_GRID_RUNS} runs ({_CAPS} caps x {_GAINS} gains x 3 scenarios x 8 seeds).
"""

EPILOG = """\
examples:
  tubebench apf-forms --out results/apf-forms
  tubebench apf-forms --scenarios paper-sine --seeds 10 --grid --out results/apf-forms
  tubebench apf-forms --scenarios paper-sine --caps 1.2,2.4 --k3 1,10 --impl python
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "apf-forms",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_scenarios(p, defaults.SAFETY_SCENARIOS)
    ca.add_seeds(p, 8)
    p.add_argument(
        "--impl",
        type=impl_name,
        default="compiled",
        metavar="IMPL",
        help="implementation of both forms, python or compiled (default compiled: its "
        "closed loop is compiled too)",
    )
    ca.add_t_max(p, "the scenario's")
    g = p.add_argument_group("apf-panel's grid (the runs above are at its defaults)")
    caps = ",".join(f"{c:g}" for c in defaults.PANEL_BACK_CAPS)
    gains = ",".join(f"{k:g}" for k in defaults.PANEL_GAINS)
    g.add_argument(
        "--grid", action="store_true", help=f"the default grid: --caps {caps} --k3 {gains}"
    )
    g.add_argument(
        "--caps",
        type=list_of(positive_float),
        action="extend",
        metavar="M[,M...]",
        help="back-extent caps of the grid [m]",
    )
    g.add_argument(
        "--k3", type=list_of(positive_float), action="extend", metavar="K[,K...]", help="k3 [1/s]"
    )
    g.add_argument(
        "--grid-seeds",
        type=count,
        metavar="N",
        help="seeds of each grid point (default: --seeds)",
    )
    ca.add_out(p, defaults.OUT)
    ca.add_jobs(p, 0, "runs at once in local processes (joblib/loky)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from bench import environment
    from bench.report import apf_forms as tables
    from bench.safety import apf_forms
    from bench.sim import scenarios

    names = list(args.scenarios or defaults.SAFETY_SCENARIOS)
    for name in names:
        scenarios.get(name)  # an unknown name or a bad file: its one-line error, exit 2
    caps = list(args.caps or (defaults.PANEL_BACK_CAPS if args.grid else ()))
    gains = list(args.k3 or (defaults.PANEL_GAINS if args.grid else ()))
    if bool(caps) != bool(gains):
        gains = gains or [defaults.PANEL_GAINS[1]]
        caps = caps or [defaults.PANEL_BACK_CAPS[-1]]
    grid_seeds = args.seeds if args.grid_seeds is None else args.grid_seeds
    runs = apf_forms.planned_runs(names, args.seeds, args.impl, caps, gains, grid_seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    csv = args.out / "apf_forms.csv"
    print(f"apf-forms: {len(runs)} runs planned into {csv}", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        print(f"\rapf-forms: {done}/{total} runs", end="", file=sys.stderr, flush=True)

    jobs = args.jobs or environment.cores_available()
    result = apf_forms.run_all(runs, csv, t_max=args.t_max, jobs=jobs, progress=progress)
    print(file=sys.stderr)
    print(
        f"apf-forms: {result['runs']} runs made, {result['kept']} kept from {csv}",
        file=sys.stderr,
    )
    rows = pd.read_csv(csv).to_dict("records") if csv.exists() else []
    if rows:
        print(tables.table(rows))
        grid = tables.grid_table(rows)
        if grid is not None:
            print("\n" + grid)
        print("\n" + tables.CHAOS_NOTE)
    for line in result["failed"]:
        print(f"failed: {line}", file=sys.stderr)
    return 1 if result["failed"] else 0
