"""Phase 4 of ``tubebench bench``: the robustness set (``robustness.csv``), :func:`run_robustness`.

A small, fixed set of the robustness sweep (``bench.robustness``, METHODS.md 3.2):
``plan.robustness_scenarios`` (``FULL``: paper-sine and tello-lab; none in the default
plan, where the phase is skipped and REPORT.md says so: on the 2-core AMD EPYC the set
cost 170 s of the 8-minute target, its disturbed loops running in python),
every controller of ``bench.defaults.CONTROLLERS`` with its default relaxation, one
level per disturbance axis (``LEVELS``; the control period at the scenario's dt, not the
fine step of the step-size study) and the ideal reference, for ``plan.robustness_seeds``
seeds, on all cores, every controller in ``plan.loop_impl`` where it has it
(``bench.job.plan.in_loop_impl``). The full grid, every relaxation form and the margin search are
``tubebench robustness`` (``make bench-full``). Then ``robustness_summary.csv`` and
``figures/robustness.png``; REPORT.md's section is ``bench.report.robustness``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan, in_loop_impl

LEVELS = {
    "sensing-noise": (0.02,),  # sigma [m]: where a probe saw both CBFs cross 2 r_s
    "latency": (0.05,),  # tau_d [s]
    "dropout": (0.3,),  # p
    "control-period": (0.05,),  # T_c [s] = 5 dt: a 20 Hz controller
    "tau": (0.1,),  # first-order lag [s]
    "a-max": (5.0,),  # double integrator, tau = 0 [m/s^2]
}
SCENARIO_DT = 0.01  # the dt of both scenarios: the control-period axis runs at it


def bench_set(plan: BenchPlan) -> Any:
    """The ``bench.robustness.RobustnessPlan`` of the bench's robustness set."""
    from bench import robustness

    return robustness.RobustnessPlan(
        scenarios=plan.robustness_scenarios,
        controllers=defaults.CONTROLLERS,
        relax=(),
        levels=dict(LEVELS),
        fine_dt=SCENARIO_DT,
        seeds=plan.robustness_seeds,
        t_max=plan.t_max,
    )


def run_robustness(plan: BenchPlan, out: Path, jobs: int, progress: bool) -> dict[str, Any]:
    """Phase 4; returns what ``bench.json`` records of it."""
    from bench import robustness
    from bench.report import robustness_figure
    from bench.robustness import outputs
    from bench.tables import schema, sweep

    if not plan.robustness_scenarios:  # the default plan: make bench-full runs it
        return {"cells": 0, "cells_run": 0, "skipped": "not in this plan", "failed": []}
    rplan = bench_set(plan)
    robustness.check_plan(rplan)
    cells = in_loop_impl(robustness.robustness_cells(rplan), plan.loop_impl)
    res = sweep.run_sweep(
        cells, schema.ROBUSTNESS, out / "robustness.csv", jobs=jobs, progress=progress
    )
    written: list[Path] = []
    if (out / "robustness.csv").exists():
        summary, written = outputs.write_summaries(out)
        written += robustness_figure.write_figures(summary, out / "figures")
    return {
        "cells": res.total,
        "cells_run": res.done,
        "cells_skipped": res.skipped,
        "seeds": rplan.seeds,
        "written": [str(p) for p in written],
        "failed": [f"{f.key}: {f.error}" for f in res.failed],
    }
