"""Phase 1b of ``tubebench bench``: the three-dimensional timing series (``timing.csv``),
:func:`run_timing_3d` (METHODS.md 5, "Three-dimensional tubes").

The plan's ``three_d`` set as a plan of its own (``bench.job.plan.timing_plan_3d``),
timed by the timing phase's machinery (``bench.job.timing_phase.TimingPhase``): its
states, then one pass, serial, after the 2-D series, whose warm-up filled numba's cache.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from bench.job.plan import BenchPlan, timing_plan_3d
from bench.job.timing_phase import TimingPhase, series_record
from bench.job.timing_sweep import TimingSweep


def run_timing_3d(plan: BenchPlan, out: Path, progress: bool) -> dict[str, Any]:
    """The three-dimensional series (``bench.job.plan.timing_plan_3d``) into ``timing.csv``:
    its states, then its one pass; what ``bench.json`` records of it (as :func:`run_timing`,
    without the solvers). Runs after :func:`run_timing`, whose warm-up filled numba's cache."""
    from tqdm import tqdm

    plan3d = timing_plan_3d(plan)
    if plan3d is None:
        return {"cells_run": 0, "skipped": "no three-dimensional set in the plan"}
    opts = {"desc": "timing 3-D", "unit": "cell", "file": sys.stderr, "dynamic_ncols": True}
    bar = tqdm(total=0, disable=not progress, **opts)
    sweep = TimingSweep(out / "timing.csv", bar)
    phase = TimingPhase(plan3d, out, sweep)
    sweep.start(phase.plan_cells())
    costs: dict[str, float] = {}
    try:
        t0 = time.perf_counter()
        phase.record_states(False)
        phase.record_states(True)  # the compiled APF's (the warm-up filled numba's cache)
        costs["states"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        phase.run_pass(0)
        costs["pass 0"] = round(time.perf_counter() - t0, 1)
    finally:
        sweep.close()
        bar.close()
    return {"scenario": plan3d.timing_scenario, **series_record(phase, sweep, costs)}
