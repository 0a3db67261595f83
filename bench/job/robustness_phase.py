"""Phase 4 of ``tubebench bench``: the robustness set (``robustness.csv``), :func:`run_robustness`.

A fixed set of the robustness sweep (``bench.robustness``, METHODS.md 3.2):
``plan.robustness_scenarios`` (the default plan: gazebo-waypoints, the paper's cheapest
closed loop, 8 robots), the controllers ``plan.robustness_controllers`` (the default plan:
the two with a compiled closed loop, apf and cbf-distributed; cbf-central's loops run
in Python, ``FULL`` adds it) with their default relaxation, four levels per disturbance
axis (``LEVELS``; the control period at the scenario's dt, not the fine step of the
step-size study) and the ideal reference, for ``plan.robustness_seeds`` seeds (10), on
all cores, every controller in ``plan.loop_impl`` where it has it
(``bench.job.plan.in_loop_impl``). The three-dimensional set's
``ThreeD.robustness_scenarios`` (``FULL``: helix-3d; the default plan none) run the same
levels and seeds for ``ThreeD.robustness_controllers`` (apf and cbf-distributed: python
loops calling their compiled 3-D controllers, METHODS.md 2.10), into the same table. The
full grid, every relaxation form and the margin search are ``tubebench robustness``
(``make bench-full``). Then ``robustness_summary.csv`` and ``figures/robustness.png``;
REPORT.md's section is ``bench.report.robustness``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench.job.plan import BenchPlan, in_loop_impl

LEVELS = {  # four levels per axis, each a multiple of the scenarios' dt where it must be
    "sensing-noise": (0.005, 0.01, 0.02, 0.05),  # sigma [m]
    "latency": (0.02, 0.05, 0.1, 0.2),  # tau_d [s]
    "dropout": (0.1, 0.2, 0.3, 0.5),  # p
    "control-period": (0.02, 0.03, 0.05, 0.1),  # T_c [s] = 2, 3, 5 and 10 dt
    "tau": (0.05, 0.1, 0.2, 0.5),  # first-order lag [s]
    "a-max": (20.0, 10.0, 5.0, 2.0),  # double integrator, tau = 0 [m/s^2]
}
SCENARIO_DT = 0.01  # the dt of both scenarios: the control-period axis runs at it


def bench_set(plan: BenchPlan) -> Any:
    """The ``bench.robustness.RobustnessPlan`` of the bench's robustness set."""
    return _set(plan, plan.robustness_scenarios, plan.robustness_controllers)


def bench_set_3d(plan: BenchPlan) -> Any | None:
    """The ``RobustnessPlan`` of the three-dimensional set's robustness scenarios (the
    levels and seeds of :func:`bench_set`); None where the plan has none."""
    td = plan.three_d
    if td is None or not td.robustness_scenarios:
        return None
    return _set(plan, td.robustness_scenarios, td.robustness_controllers)


def _set(plan: BenchPlan, scenarios: tuple[str, ...], controllers: tuple[str, ...]) -> Any:
    from bench import robustness

    return robustness.RobustnessPlan(
        scenarios=scenarios,
        controllers=controllers,
        relax=(),
        levels=dict(LEVELS),
        fine_dt=SCENARIO_DT,
        seeds=plan.robustness_seeds,
        t_max=plan.t_max,
    )


def bench_cells(plan: BenchPlan) -> list[Any]:
    """Every cell of the phase, in the plan's loop impl: the 3-D set's, then the 2-D set's
    (none without ``robustness_scenarios``); UsageError before any run if a level does not
    fit a scenario's dt."""
    from bench import robustness

    cells: list[Any] = []  # the 3-D set first: its runs are the costliest (python loops)
    sets = [bench_set_3d(plan), bench_set(plan) if plan.robustness_scenarios else None]
    for rplan in sets:
        if rplan is not None:
            robustness.check_plan(rplan)
            cells += in_loop_impl(robustness.robustness_cells(rplan), plan.loop_impl)
    return cells


def run_robustness(plan: BenchPlan, out: Path, jobs: int, progress: bool) -> dict[str, Any]:
    """Phase 4; returns what ``bench.json`` records of it."""
    from bench.report import robustness_figure
    from bench.robustness import outputs
    from bench.tables import schema, sweep

    cells = bench_cells(plan)
    if not cells:  # a plan without a robustness set
        return {"cells": 0, "cells_run": 0, "skipped": "not in this plan", "failed": []}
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
        "seeds": plan.robustness_seeds,
        "written": [str(p) for p in written],
        "failed": [f"{f.key}: {f.error}" for f in res.failed],
    }
