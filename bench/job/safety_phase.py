"""Phase 5 of ``tubebench bench``: the safety sweep (``safety.csv``), :func:`run_safety`.

All cores: the plan's scenarios for every controller of ``bench.defaults.CONTROLLERS``
with each one's default relaxation (``plan.seeds`` seeds), plus every relaxation
(``controllers.defaults.RELAX_MODES``) of the QP controllers with ``plan.variant_seeds``
seeds, cbf-central's other pair forms (``plan.safety_pair_forms``: all pairs, the
paper's CBF) with ``plan.pair_seeds`` seeds, and the QP controllers with hard rows
(relax=none) on the stress scenarios (``bench.defaults.STRESS_SCENARIOS``, claim (d))
with ``plan.stress_seeds`` seeds, and every controller on the three-dimensional safety
scenarios of ``plan.three_d`` (its ``seeds``, cbf-central its ``central_seeds``), and the
acceleration-level CBFs of ``plan.order2`` (``bench.job.plan.Order2Set``: python closed
loops on the acceleration robot, claim (d)); every other controller in ``plan.loop_impl``
where it has it (``bench.job.plan.in_loop_impl``). The cells run in batches of two seeds (0-1, 2-3,
...), the costliest first within a batch; a batch predicted to end after the deadline
is left out (the first batch always runs), and running the command again resumes and
adds it. Nothing is left out silently: ``bench.json`` records the seeds planned per
series and the series run on fewer (``trimmed``), and the report marks every table
row and claim (d)'s closed-loop rows that rest on them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan, in_loop_impl
from controllers.defaults import RELAX_MODES

# Rough relative cost of a closed-loop run, to start the longest first (better packing).
_COST = {"apf": 1.0, "cbf-central": 4.0, "cbf-distributed": 6.0}
_COMPILED_COST = 0.25  # a compiled controller's run against its python one's (rough)
_ORDER2_COST = 3.0  # an order-2 step against an order-1 python one's (rough; METHODS.md 4.8)
_PAIRS_COST = {"all": 1.4}  # cbf-central, all pairs, against its neighbour form: 1.5 x at M = 20
_SCENARIO_COST = {
    "paper-sine": 3.0,
    "gazebo-waypoints": 1.0,
    "tello-lab": 1.5,
    "crowd": 6.0,
    "squeeze": 3.0,
    "helix-3d": 4.0,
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
            seeds=plan.stress_seeds,
            relax=["none"],
            t_max=plan.t_max,
        )
    if plan.safety_pair_forms:
        cells += safety.safety_cells(
            scenarios_=scen,
            controllers_=["cbf-central"],
            seeds=plan.pair_seeds,
            pairs=list(plan.safety_pair_forms),
            t_max=plan.t_max,
        )

    td = plan.three_d
    if td is not None and td.safety_scenarios:  # the 3-D set: cbf-central its own seeds
        for ctrl in defaults.CONTROLLERS:
            cells += safety.safety_cells(
                scenarios_=list(td.safety_scenarios),
                controllers_=[ctrl],
                seeds=td.central_seeds if ctrl == "cbf-central" else td.seeds,
                t_max=plan.t_max,
            )

    o2 = plan.order2
    if o2 is not None:  # python closed loops, named so: loop_impl leaves them (METHODS.md 4.8)
        from bench.safety.order2 import order2_cells

        cells += order2_cells(
            scenarios_=o2.scenarios,
            controllers_=o2.controllers,
            relax=o2.relax,
            a_max=o2.a_max,
            seeds=o2.seeds,
            t_max=o2.t_max if o2.t_max is not None else plan.t_max,
        )

    cells = in_loop_impl(cells, plan.loop_impl)

    def cost(c: Any) -> float:
        relax_cost = 2.0 if c.relax == "none" else 1.0  # hard QPs may stall to the horizon
        ctrl_cost = _COST.get(c.controller, 2.0) * _PAIRS_COST.get(c.pairs, 1.0)
        ctrl_cost *= _COMPILED_COST if c.impl == "compiled" else 1.0
        ctrl_cost *= _ORDER2_COST if c.params.get("order") == 2 else 1.0
        return ctrl_cost * _SCENARIO_COST.get(c.scenario, 2.0) * relax_cost

    return sorted(cells, key=cost, reverse=True)


def seed_batches(cells: list[Any], size: int = 2) -> list[list[Any]]:
    """Cells grouped by seed: seeds 0-1, 2-3, ... (each batch keeps the cost order)."""
    batches: dict[int, list[Any]] = {}
    for c in cells:
        batches.setdefault(int(c.seed) // size, []).append(c)
    return [batches[k] for k in sorted(batches)]


def _cells_to_run(batch: list[Any], csv: Path) -> int:
    """Cells of ``batch`` not yet in ``csv``."""
    from bench.tables import schema, sweep_files

    keys = set(schema.cell_key_strings([c.key() for c in batch], schema.SAFETY))
    return len(batch) - len(sweep_files.done_keys(csv, schema.SAFETY) & keys)


def series_labels(cells: list[Any]) -> list[str]:
    """The series label of each safety cell ('paper-sine apf', ``bench.safety.series_label``),
    from one frame of their keys."""
    from bench import safety
    from bench.tables import schema

    keys = schema.cell_key_frame([c.key() for c in cells], schema.SAFETY)
    return [str(safety.series_label(r)) for _, r in keys.iterrows()]


def series_costs(costs: dict[str, list[float]]) -> dict[str, dict[str, float]]:
    """What ``bench.json`` records of the runs' cost per series (seconds each run took in
    its worker; NaN for a run whose worker died): runs, total and median [s], the costliest
    series first, so the next plan can see where the phase's time goes."""
    import statistics

    out = {}
    for label, seconds in costs.items():
        known = [s for s in seconds if s == s]
        out[label] = {
            "runs": len(seconds),
            "total_s": round(sum(known), 2),
            "median_s": round(statistics.median(known), 3) if known else float("nan"),
        }
    return dict(sorted(out.items(), key=lambda kv: -kv[1]["total_s"]))


def seeds_record(csv: Path, cells: list[Any]) -> dict[str, Any]:
    """What ``bench.json`` records of the seeds of ``cells``: ``planned`` (series text ->
    seeds, ``bench.safety.planned_seeds``), ``seeds`` (per series label, the seeds in
    ``csv``) and ``trimmed`` ('paper-sine apf: 2 of 10 seeds run', per series with fewer
    seeds in ``csv`` than planned, none at all included)."""
    from bench import safety
    from bench.tables import schema, table_file

    planned = safety.planned_seeds(cells)
    keys = schema.cell_key_frame([c.key() for c in cells], schema.SAFETY)
    labels = dict(zip(safety.series_texts(keys), series_labels(cells), strict=True))
    df = table_file.read(csv, schema.SAFETY) if csv.exists() else schema.SAFETY.empty()
    have = df.assign(_series=safety.series_texts(df)).groupby("_series")["seed"].nunique()
    run = {t: int(have.get(t, 0)) for t in planned}
    trimmed = [
        f"{labels[t]}: {run[t]} of {k} seeds run" for t, k in sorted(planned.items()) if run[t] < k
    ]
    return {
        "planned": dict(sorted(planned.items())),
        "seeds": {labels[t]: run[t] for t in sorted(planned)},
        "trimmed": trimmed,
    }


def run_safety(
    plan: BenchPlan,
    out: Path,
    jobs: int,
    progress: bool,
    deadline: float | None = None,
    *,
    clock: Callable[[], float] = time.perf_counter,
    worker: Any = None,
) -> dict[str, Any]:
    """Phase 5, in batches of two seeds; a batch that would end after ``deadline`` (a
    ``clock()`` value) is not started, except the first (seeds 0-1).

    A batch's duration is predicted from the previous one's, scaled by the number of
    cells; running the command again resumes and adds the seeds left out. Returns what
    ``bench.json`` records: cells run, skipped, failed, the batches left out, each
    batch's wall time [s] (``batches_s``), each series' run costs in this invocation
    (``series_s``, :func:`series_costs`) and :func:`seeds_record`. worker: the sweep's
    (``bench.tables.sweep.run_sweep``; None: each cell's run).
    """
    from bench.tables import schema, sweep

    csv = out / "safety.csv"
    cells = safety_plan_cells(plan)
    batches = seed_batches(cells)
    total = len(set(schema.cell_key_strings([c.key() for c in cells], schema.SAFETY)))
    done = skipped = 0
    failed: list[str] = []
    left_out: list[str] = []
    batches_s: dict[str, float] = {}
    per_cell_s: float | None = None
    costs: dict[str, list[float]] = {}
    for i, batch in enumerate(batches):
        seeds = sorted({int(c.seed) for c in batch})
        label = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
        if i > 0 and deadline is not None and per_cell_s is not None:
            predicted = _cells_to_run(batch, csv) * per_cell_s
            if clock() + predicted > deadline:
                left_out.append(f"{label} ({len(batch)} runs, ~{predicted:.0f} s predicted)")
                continue
        t0 = clock()
        res = sweep.run_sweep(
            batch,
            schema.SAFETY,
            csv,
            jobs=jobs,
            progress=progress,
            desc=f"safety {label}",
            worker=worker,
        )
        elapsed = clock() - t0
        batches_s[label] = round(elapsed, 1)
        labels = series_labels(batch) if res.cell_s else []
        for index, seconds in res.cell_s.items():
            costs.setdefault(labels[index], []).append(seconds)
        if res.done:
            per_cell_s = elapsed / res.done
        done += res.done
        skipped += res.skipped
        failed += [f"{f.key}: {f.error}" for f in res.failed]
    return {
        "cells": total,
        "cells_run": done,
        "cells_skipped": skipped,
        "left_out": left_out,
        "batches_s": batches_s,
        "series_s": series_costs(costs),
        **seeds_record(csv, cells),
        "failed": failed,
    }
