"""Phase 1 of ``tubebench bench``: the timing sweep (``timing.csv``), :func:`run_timing`.

Serial, one cell at a time (parallel cells distort each other's timings), on the
``dense`` family at density 1:

- ``apf`` at every M of ``plan.robots``, both calls;
- ``cbf-central`` and ``cbf-distributed`` at increasing M: always up to
  ``plan.qp_min_robots``, beyond that only while the next cell is predicted to fit
  its per-pass budget and the last one did not hit it (:func:`should_continue`);
- the density variation of claim (c): ``apf`` and ``cbf-distributed`` at
  ``plan.density_robots`` with ``plan.densities``;
- the solver comparison at ``plan.solver_robots``: every solver of
  :func:`bench.job.plan.plan_solvers` for both QP controllers, warm and cold
  starts, replay view only (a cell that is also a scaling cell, the default
  solver at that M, is that cell: one cell key has one set of settings).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan, plan_solvers


def replay_pass_s(rows: Any) -> float:
    """Wall time of a cell's replay passes [s]: mean x calls, per call mode."""
    total = 0.0
    for mode, unit in (("centralized", "step"), ("distributed", "robot")):
        r = rows[(rows["view"] == "replay") & (rows["mode"] == mode) & (rows["unit"] == unit)]
        for _, row in r.iterrows():
            if math.isfinite(row["mean_us"]):
                total += float(row["mean_us"]) * int(row["calls"]) * 1e-6
    return total


def should_continue(
    history: list[tuple[int, float, bool]], next_m: int, plan: BenchPlan
) -> tuple[bool, str]:
    """Whether a QP controller goes on to ``next_m`` given its (M, pass time, budget hit).

    Always up to ``plan.qp_min_robots``; beyond, not after a budget hit, and only if
    the pass time extrapolated with the last log-log slope (at least 1) fits the budget.
    """
    if next_m <= plan.qp_min_robots:
        return True, ""
    m, t, hit = history[-1]
    if hit:
        return False, f"the cell at M = {m} hit its {plan.budget_s:g} s budget"
    g = 1.0
    if len(history) >= 2:
        m0, t0, _ = history[-2]
        if t0 > 0 and t > 0 and m > m0:
            g = max(1.0, math.log(t / t0) / math.log(m / m0))
    predicted = t * (next_m / m) ** g
    if predicted > plan.budget_s:
        return False, (
            f"a pass at M = {next_m} is predicted to take {predicted:.1f} s "
            f"(> the {plan.budget_s:g} s budget; M = {m} took {t:.2f} s, slope {g:.2f})"
        )
    return True, ""


@dataclass
class TimingPhaseCells:
    """The cells of the timing phase, in the order they run."""

    apf: list[Any]
    qp: dict[str, list[Any]]  # per QP controller, by increasing M (cut by should_continue)
    density: list[Any]
    solver: list[Any]
    solver_names: list[str]

    @property
    def planned(self) -> int:
        return (
            len(self.apf) + sum(map(len, self.qp.values())) + len(self.density) + len(self.solver)
        )


def timing_phase_cells(plan: BenchPlan, out: Path) -> TimingPhaseCells:
    """Every cell the plan may time (the QP scaling may stop before the last ones)."""
    from bench.timing.cells import timing_cells

    common: dict[str, Any] = dict(
        states=plan.states,
        budget_s=plan.budget_s,
        horizon_s=plan.horizon_s,
        closed_loop_max_robots=plan.closed_loop_max_robots,
        states_dir=str(out / "states"),
    )
    solver_names = plan_solvers(plan)
    qp = {
        c: [timing_cells(robots=[m], controllers_=[c], **common)[0] for m in plan.robots]
        for c in defaults.QP_CONTROLLERS
    }
    # a solver cell that is a scaling cell (the default solver at that M) is that cell,
    # with its settings: one cell key, one set of settings (bench.resume)
    scaling = {_key_text(c): c for cells in qp.values() for c in cells}
    solver = timing_cells(
        robots=list(plan.solver_robots),
        controllers_=list(defaults.QP_CONTROLLERS),
        solvers=solver_names,
        cold=True,
        **{**common, "budget_s": plan.solver_budget_s},
        closed_loop=False,
    )
    return TimingPhaseCells(
        apf=timing_cells(robots=list(plan.robots), controllers_=["apf"], **common),
        qp=qp,
        density=timing_cells(
            robots=[plan.density_robots],
            controllers_=["apf", "cbf-distributed"],
            densities=list(plan.densities),
            **common,
        ),
        solver=[scaling.get(_key_text(c), c) for c in solver],
        solver_names=solver_names,
    )


def _key_text(cell: Any) -> str:
    from bench import schema

    return schema.cell_key_strings([cell.key()], schema.TIMING)[0]


@dataclass
class TimingSweep:
    """Runs groups of cells into ``timing.csv`` under one progress bar; counts what it did."""

    csv: Path
    bar: Any
    done: int = 0
    skipped: int = 0
    failed: list[str] = field(default_factory=list)

    def run(self, cells: list[Any], label: str) -> None:
        from bench import schema, sweep

        self.bar.set_postfix_str(label)
        res = sweep.run_sweep(cells, schema.TIMING, self.csv, jobs=1, progress=False)
        self.failed.extend(f"{f.key}: {f.error}" for f in res.failed)
        for f in res.failed:
            self.bar.write(f"timing cell failed: {f.error}", file=sys.stderr)
        self.done += res.done
        self.skipped += res.skipped
        self.bar.update(len(cells))

    def unplan(self, cells: int) -> None:
        """``cells`` planned cells will not run (the QP scaling stopped)."""
        self.bar.total -= cells
        self.bar.refresh()

    def rows_of(self, cell: Any) -> Any:
        """The rows of ``cell`` in ``timing.csv`` (None before the file exists)."""
        from bench import schema

        if not self.csv.exists():
            return None
        df = schema.read(self.csv, schema.TIMING)
        text = schema.cell_key_strings([cell.key()], schema.TIMING)[0]
        return df[[k == text for k in schema.key_strings(df, schema.TIMING.cell_key)]]


def scale_qp(
    controller: str, cells: list[Any], plan: BenchPlan, phase: TimingSweep
) -> dict[str, Any]:
    """Time ``controller`` at increasing M while :func:`should_continue`; where it stopped."""
    history: list[tuple[int, float, bool]] = []
    reason = ""
    for i, cell in enumerate(cells):
        m = int(cell.key()["robots"])
        if history:
            ok, reason = should_continue(history, m, plan)
            if not ok:
                phase.unplan(len(cells) - i)
                break
        phase.run([cell], f"{controller} M={m}")
        rows = phase.rows_of(cell)
        if rows is None or rows.empty:
            reason = f"the cell at M = {m} failed"
            phase.unplan(len(cells) - i - 1)
            break
        hit = bool(rows[rows["view"] == "replay"]["budget_hit"].any())
        history.append((m, replay_pass_s(rows), hit))
    return {
        "max_robots": history[-1][0] if history else None,
        "reason": reason or "every planned M was timed",
        "passes_s": {str(m): round(t, 3) for m, t, _ in history},
    }


def run_timing(plan: BenchPlan, out: Path, progress: bool) -> dict[str, Any]:
    """Phase 1; returns what ``bench.json`` records of it."""
    from tqdm import tqdm

    cells = timing_phase_cells(plan, out)
    bar = tqdm(
        total=cells.planned,
        desc="timing",
        unit="cell",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    phase = TimingSweep(out / "timing.csv", bar)
    try:
        for cell in cells.apf:
            phase.run([cell], f"apf M={cell.robots}")
        stops = {ctrl: scale_qp(ctrl, qp, plan, phase) for ctrl, qp in cells.qp.items()}
        phase.run(cells.density, "density")
        phase.run(cells.solver, "solvers")
    finally:
        bar.close()
    return {
        "cells_run": phase.done,
        "cells_skipped": phase.skipped,
        "failed": phase.failed,
        "qp_scaling": stops,
        "solvers": cells.solver_names,
    }
