"""Phase 4 of ``tubebench bench``: the safety sweep (``safety.csv``), :func:`run_safety`.

All cores: the plan's scenarios for every controller of ``bench.defaults.CONTROLLERS``
with each one's default relaxation (``plan.seeds`` seeds), plus every relaxation
(``controllers.defaults.RELAX_MODES``) of the QP controllers with ``plan.variant_seeds``
seeds, and the QP controllers with hard rows (relax=none) on the stress scenarios
(``bench.defaults.STRESS_SCENARIOS``, claim (d)) with ``plan.variant_seeds`` seeds. The
cells run in batches of two seeds (0-1, 2-3, ...), the costliest first
within a batch; a batch predicted to end after the deadline is left out (the first
batch always runs), and running the command again resumes and adds it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan
from controllers.defaults import RELAX_MODES

# Rough relative cost of a closed-loop run, to start the longest first (better packing).
_COST = {"apf": 1.0, "cbf-central": 4.0, "cbf-distributed": 6.0}
_SCENARIO_COST = {
    "paper-sine": 3.0,
    "gazebo-waypoints": 1.0,
    "tello-lab": 1.5,
    "crowd": 6.0,
    "squeeze": 3.0,
}


def safety_plan_cells(plan: BenchPlan) -> list[Any]:
    """The safety cells: defaults x seeds, the other relaxations of the CBFs, and the hard
    CBFs on the stress scenarios."""
    from bench import safety

    scen = list(plan.scenarios)
    cells = safety.safety_cells(
        scenarios_=scen,
        controllers_=list(defaults.CONTROLLERS),
        seeds=plan.seeds,
        t_max=plan.t_max,
    )
    for ctrl in defaults.QP_CONTROLLERS:
        cells += safety.safety_cells(
            scenarios_=scen,
            controllers_=[ctrl],
            seeds=plan.variant_seeds,
            relax=list(RELAX_MODES),
            t_max=plan.t_max,
        )
        cells += safety.safety_cells(
            scenarios_=list(plan.stress_scenarios),
            controllers_=[ctrl],
            seeds=plan.variant_seeds,
            relax=["none"],
            t_max=plan.t_max,
        )

    def cost(c: Any) -> float:
        relax_cost = 2.0 if c.relax == "none" else 1.0  # hard QPs may stall to the horizon
        return _COST.get(c.controller, 2.0) * _SCENARIO_COST.get(c.scenario, 2.0) * relax_cost

    return sorted(cells, key=cost, reverse=True)


def seed_batches(cells: list[Any], size: int = 2) -> list[list[Any]]:
    """Cells grouped by seed: seeds 0-1, 2-3, ... (each batch keeps the cost order)."""
    batches: dict[int, list[Any]] = {}
    for c in cells:
        batches.setdefault(int(c.seed) // size, []).append(c)
    return [batches[k] for k in sorted(batches)]


def _cells_to_run(batch: list[Any], csv: Path) -> int:
    """Cells of ``batch`` not yet in ``csv``."""
    from bench import schema, sweep

    keys = set(schema.cell_key_strings([c.key() for c in batch], schema.SAFETY))
    return len(batch) - len(sweep.done_keys(csv, schema.SAFETY) & keys)


def _seeds_done(csv: Path) -> dict[str, int]:
    """Seeds in ``csv`` per "controller relax"."""
    from bench import schema

    if not csv.exists():
        return {}
    df = schema.read(csv, schema.SAFETY)
    return {
        f"{ctrl} {relax}": int(grp["seed"].nunique())
        for (ctrl, relax), grp in df.groupby(["controller", "relax"], sort=True)
    }


def run_safety(
    plan: BenchPlan, out: Path, jobs: int, progress: bool, deadline: float | None = None
) -> dict[str, Any]:
    """Phase 3, in batches of two seeds; a batch that would end after ``deadline``
    (``time.perf_counter()`` value) is not started, except the first (seeds 0-1).

    A batch's duration is predicted from the previous one's, scaled by the number of
    cells; running the command again resumes and adds the seeds left out.
    """
    from bench import schema, sweep

    csv = out / "safety.csv"
    batches = seed_batches(safety_plan_cells(plan))
    total = len(set(schema.cell_key_strings([c.key() for b in batches for c in b], schema.SAFETY)))
    done = skipped = 0
    failed: list[str] = []
    left_out: list[str] = []
    per_cell_s: float | None = None
    for i, batch in enumerate(batches):
        seeds = sorted({int(c.seed) for c in batch})
        label = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
        if i > 0 and deadline is not None and per_cell_s is not None:
            predicted = _cells_to_run(batch, csv) * per_cell_s
            if time.perf_counter() + predicted > deadline:
                left_out.append(f"{label} ({len(batch)} runs, ~{predicted:.0f} s predicted)")
                continue
        t0 = time.perf_counter()
        res = sweep.run_sweep(
            batch, schema.SAFETY, csv, jobs=jobs, progress=progress, desc=f"safety {label}"
        )
        if res.done:
            per_cell_s = (time.perf_counter() - t0) / res.done
        done += res.done
        skipped += res.skipped
        failed += [f"{f.key}: {f.error}" for f in res.failed]
    return {
        "cells": total,
        "cells_run": done,
        "cells_skipped": skipped,
        "left_out": left_out,
        "seeds": _seeds_done(csv),
        "failed": failed,
    }
