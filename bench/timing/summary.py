"""Statistics of one timed pass in a unit (METHODS.md 5): what a ``timing.csv`` row holds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bench.metrics import median_us
from bench.schema import TIMING, UNITS
from bench.timing.samples import Samples

# The measures of a timing.csv row a pass gives (budget_hit comes from the pass itself).
SUMMARY_KEYS = tuple(c for c in TIMING.measures if c != "budget_hit")


def summarize_pass(samples: Samples, unit: str) -> dict[str, Any]:
    """Statistics of a pass in ``unit`` (``"step"`` or ``"robot"``), times in microseconds.

    step: per-step values (centralized: the call; distributed per-robot calls: the
    slowest robot's call at each step). robot: per-robot values (calls for all
    robots: each divided by its M; per-robot calls: each call). Percentiles are
    numpy's linear ones. The split medians (geometry, build, solve, overhead) are
    medians of each part, so they need not add up to the median total. Sensing is
    per state, divided by M in the robot unit (each robot's share). iterations_median,
    setups, infeasible and failed count the calls as made (one solve per centralized call, one
    per robot call), whatever the unit. ``calls`` is the number of values summarized.
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
    if unit == "step":
        s = samples.per_step()
        scale = np.ones(s.calls)
        sense = samples.sense_ns.astype(float)
    else:
        s = samples
        if samples.per == "step":
            scale = 1.0 / np.maximum(samples.robots, 1)
        else:
            scale = np.ones(samples.calls)
        sense = samples.sense_ns / np.maximum(samples.state_robots, 1)
    total = s.total_ns * scale
    out: dict[str, Any] = {"calls": int(len(total))}
    if len(total):
        out.update(
            median_us=float(np.median(total)) / 1e3,
            mean_us=float(np.mean(total)) / 1e3,
            p5_us=float(np.percentile(total, 5)) / 1e3,
            p95_us=float(np.percentile(total, 95)) / 1e3,
            max_us=float(np.max(total)) / 1e3,
        )
    else:
        out.update(median_us=math.nan, mean_us=math.nan, p5_us=math.nan, p95_us=math.nan)
        out["max_us"] = math.nan
    out["geometry_median_us"] = median_us(s.geometry_ns * scale)
    out["build_median_us"] = median_us(s.build_ns * scale)
    out["solve_median_us"] = median_us(s.solve_ns * scale)
    out["overhead_median_us"] = median_us(s.overhead_ns * scale)
    out["sense_median_us"] = median_us(sense)
    out["iterations_median"] = float(np.median(samples.iterations)) if samples.calls else math.nan
    out["setups"] = int(samples.setup.sum())
    out["infeasible"] = int(samples.infeasible.sum())
    out["failed"] = int(samples.failed.sum())
    return out
