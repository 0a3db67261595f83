"""``tubebench bench``: the whole benchmark, what ``make bench`` runs.

The command line only: options, help text, and their checks. The job itself (the
plans, the timing / figures / safety / report phases, ``bench.json``, the reference
copy, the budget plan) is :func:`bench.job.run.run_bench`.
"""

from __future__ import annotations

import argparse
import textwrap
from typing import Any

from bench import defaults
from bench.commands import checks, parsers
from bench.commands import common_args as ca
from bench.commands.parsers import non_negative_float
from bench.job.plan import DEFAULT, FULL, QUICK, BenchPlan, PairForm
from bench.job.run import DEFAULT_BUDGET_MIN
from controllers.defaults import RELAX_MODES

HELP = "the whole benchmark: timing + safety sweeps, figures, REPORT.md (make bench)"


def _and(items: Any) -> str:
    words = [f"{x:g}" if isinstance(x, float) else str(x) for x in items]
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} and {words[-1]}"


def _form(form: PairForm) -> str:
    limit = "/".join(str(m) for _, m in form.max_robots)
    limit = f" up to M = {limit}" if limit else ""
    passes = f" in {form.passes} pass" + ("es" if form.passes > 1 else "") if form.passes else ""
    return f"{form.pairs}{limit}{passes}"


def _seeds(n: int) -> str:
    return f"{n} seed" + ("" if n == 1 else "s")


def _order2(plan: BenchPlan) -> str:
    """'cbf-central and cbf-distributed at order=2 (acceleration robot, a_max 5 m/s^2) ...'."""
    o2, full = plan.order2, FULL.order2
    if o2 is None or full is None:
        return "no acceleration-level CBF"
    scen = _and([f"{s} (noise {n:g} m)" if n else s for s, n in o2.scenarios])
    horizon = f", the first {o2.t_max:g} s" if o2.t_max is not None else ""
    return (
        f"{_and(o2.controllers)} at order=2 (acceleration robot, a_max {o2.a_max:g} m/s^2, "
        f"python{horizon}) with relax {'/'.join(o2.relax)} on {scen}, {_seeds(o2.seeds)}, "
        "claim (d); --full adds "
        + _and(
            [
                f"{s} (noise {n:g} m)" if n else s
                for s, n in full.scenarios
                if (s, n) not in o2.scenarios
            ]
            + [f"relax {r}" for r in full.relax if r not in o2.relax]
        )
    )


def _phase(label: str, text: str) -> str:
    return textwrap.fill(
        text, width=78, initial_indent=f"  {label:<15}", subsequent_indent=" " * 17
    )


def _description() -> str:
    """What the bench runs, from its plan (``bench.job.run.DEFAULT``) and the defaults."""
    qp = _and(defaults.QP_CONTROLLERS)
    robust = (
        _and(DEFAULT.robustness_scenarios)
        if DEFAULT.robustness_scenarios
        else f"{_and(FULL.robustness_scenarios)}, with --full only (make bench-full)"
    )
    phases = [
        _phase(
            "1. timing",
            f"{defaults.SCALING_SCENARIO} family, on the recorded states of "
            + (
                f"{DEFAULT.families[0]}'s own closed loop"
                if len(DEFAULT.families) == 1
                else f"each of {_and(DEFAULT.families)}'s own closed loops"
            )
            + f": {defaults.REFERENCE_CONTROLLER} at "
            f"M = {DEFAULT.robots[0]}..{DEFAULT.robots[-1]}; {qp} up to M = "
            f"{DEFAULT.qp_min_robots} and beyond while a cell fits its time budget "
            "(cbf-central in its pair forms "
            + ", ".join(_form(f) for f in DEFAULT.central_forms)
            + f"); density {_and(DEFAULT.densities)} at M = {DEFAULT.density_robots}; the "
            f"whole series in {DEFAULT.repeats} passes (for the claims' intervals); every "
            f"installed solver at M = {_and(DEFAULT.solver_robots)}, warm and cold. Serial: "
            "one cell at a time, so timings are not distorted.",
        ),
        _phase(
            "2. figures",
            f"one {defaults.SIM_SCENARIO} run per controller: distances over time and swarm "
            "snapshots (figures/sim/<controller>/), and the runs side by side "
            f"(figures/{defaults.ANIMATION}).",
        ),
        _phase(
            "3. APF forms",
            f"apf-panel against apf on {_and(DEFAULT.scenarios)}, "
            f"{_seeds(DEFAULT.apf_form_seeds)} each; --full adds apf-panel over its back-extent "
            f"cap ({_and([f'{c:g}' for c in FULL.panel_caps])} m) x k3 "
            f"({_and([f'{k:g}' for k in FULL.panel_gains])}), "
            f"{_seeds(FULL.panel_grid_seeds)} (apf_forms.csv).",
        ),
        _phase("4. robustness", f"one disturbance at a time on {robust} (robustness.csv)."),
        _phase(
            "5. safety",
            f"{_and(DEFAULT.scenarios)} x {_and(defaults.CONTROLLERS)} (default relaxation, "
            f"{_seeds(DEFAULT.seeds)}; the relaxations {'/'.join(RELAX_MODES)} of {qp}, "
            f"{_seeds(DEFAULT.variant_seeds)}; {qp} with relax none on the stress scenarios "
            f"{_and(DEFAULT.stress_scenarios)}, {_seeds(DEFAULT.stress_seeds)}; cbf-central "
            f"with {'/'.join(DEFAULT.safety_pair_forms)} pairs, {_seeds(DEFAULT.pair_seeds)}; "
            f"{_order2(DEFAULT)}). "
            "Parallel over --jobs processes (safety is not timing), in batches of two seeds; "
            "batches that would overrun --budget-min are left out (seeds 0-1 always run; "
            "bench.json and REPORT.md say which series they trimmed; running again adds the "
            "rest).",
        ),
        _phase(
            "6. report",
            "REPORT.md with the speed and safety tables, the solver comparison, the "
            "paper's claims checked on the data, the environment; with --reference DIR "
            f"(make reference: {defaults.REFERENCE}) also a copy of REPORT.md, the CSV "
            "files and the timing figures into DIR (never with --quick).",
        ),
    ]
    return (
        "Run the whole benchmark into --out and write its report:\n\n"
        + "\n".join(phases)
        + "\n\n"
        + textwrap.fill(
            "Finished cells are saved as they complete; running the command again "
            "resumes. A folder holding results made with other settings (a --quick run, "
            "say) is refused before any work; --force backs its tables up and replaces "
            f"those results. The whole default run keeps within {DEFAULT_BUDGET_MIN:g} minutes "
            f"on 2 cores (--budget-min); --quick takes well under a minute (M = "
            f"{_and(QUICK.robots)}; {QUICK.seeds} seeds; {QUICK.t_max:g} s horizons: a "
            "smoke test, not a benchmark).",
            width=78,
        )
        + "\n"
    )


DESCRIPTION = _description()

EPILOG = f"""\
examples:
  tubebench bench                          (= make bench: results/latest)
  tubebench bench --reference {defaults.REFERENCE}   (= make reference)
  tubebench bench --out results/today --jobs 2
  tubebench bench --quick --out /tmp/b
  tubebench report results/latest          (rewrite the report only)
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "bench",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    ca.add_out(p, defaults.OUT)
    size = p.add_mutually_exclusive_group()
    size.add_argument(
        "--quick",
        action="store_true",
        help="a tiny version to check the pipeline (see above)",
    )
    ca.add_jobs(
        p,
        0,
        "processes for the safety runs and figures; the timing sweep always runs one cell "
        "at a time",
    )
    size.add_argument(
        "--full",
        action="store_true",
        help=f"the default plan and its heavy parts ({FULL.repeats} passes of the scaling "
        "series; cbf-central's own states and its naive all-pairs form up to M = 1000; the "
        "robustness set on paper-sine too, every controller, and on helix-3d (apf and "
        "cbf-distributed); cbf-central on helix-3d; the "
        "python free check); no time budget; "
        "resumes a default run in the same --out, so the report shows both (make "
        "bench-full)",
    )
    p.add_argument(
        "--reference",
        type=parsers.path,
        default=None,
        metavar="DIR",
        help="also copy the report, tables and timing figures into DIR, overwriting it "
        f"(make reference: {defaults.REFERENCE}; default: no copy); the default plan only, "
        "an error with --quick or --full",
    )
    p.add_argument(
        "--no-reference",
        action=_NoReference,
        nargs=0,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
    )
    p.add_argument(
        "--budget-min",
        type=non_negative_float,
        default=None,
        metavar="MIN",
        help=f"wall-time target of the whole run [min] (default {DEFAULT_BUDGET_MIN:g}; "
        "--quick: none): safety seeds beyond the first two are run while they fit",
    )
    ca.add_force(p)
    ca.add_progress(p, None)
    ca.add_interrupted(p, ca.SWEEP_INTERRUPTED)
    p.set_defaults(func=run)
    return p


class _NoReference(argparse.Action):
    """The former --no-reference: no copy is now the default; warns and does nothing."""

    def __call__(self, parser: Any, namespace: Any, values: Any, option: Any = None) -> None:
        ca.warn(
            "--no-reference is deprecated and goes in the next release: no copy is made "
            "unless --reference DIR is given"
        )


def run(args: argparse.Namespace) -> int:
    from bench.errors import UsageError
    from bench.job.run import run_bench

    checks.check_out(args.out)
    if args.reference is not None and (args.quick or args.full):
        flag = "--quick" if args.quick else "--full"
        raise UsageError(
            f"--reference {args.reference} with {flag}: the reference copy is made of the "
            f"default plan only, so {flag} would never write it; leave one out"
        )
    if args.reference is not None:
        checks.check_out(args.reference, "--reference")
    return run_bench(
        args.out,
        quick=args.quick,
        jobs=args.jobs,
        reference=args.reference,
        budget_min=args.budget_min,
        progress=args.progress,
        force=args.force,
        full=args.full,
    )
