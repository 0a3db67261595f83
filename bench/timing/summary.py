"""Statistics of one timed pass in a unit (METHODS.md 5): what a ``timing.csv`` row holds.

The units, defined once here (:func:`unit_values`) for the rows, the claims' bootstrap
and every table:

- ``step``: the time one control step takes. Centralized: the call for all robots.
  Distributed: the slowest robot's call at that step (each robot on its own
  processor), in the replay and in the closed loop alike.
- ``robot``: one robot's share. Centralized: the step's call divided by the robots
  in it. Distributed: one robot's own call.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bench.tables.schema import TIMING, UNITS
from bench.timing.samples import Samples

# The measures of a timing.csv row a pass gives (budget_hit comes from the pass itself, the
# answer check's columns from bench.timing.answers).
SUMMARY_KEYS = tuple(c for c in TIMING.measures if c != "budget_hit" and not c.startswith("answer"))
# What a value of a call can be: its wall time, one part of its split, or the timed
# sections (geometry + build + solve, the work the controller times itself).
PARTS = ("total", "geometry", "build", "solve", "overhead", "sections")


def _part_ns(s: Samples, part: str) -> NDArray[np.float64]:
    if part == "total":
        return s.total_ns.astype(float)
    if not s.split:
        return np.full(s.calls, math.nan)
    if part == "sections":
        return (s.geometry_ns + s.build_ns + s.solve_ns).astype(float)
    if part == "overhead":
        return s.overhead_ns.astype(float)
    return np.asarray(getattr(s, f"{part}_ns"), dtype=float)


def unit_values(
    samples: Samples, unit: str, part: str = "total"
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The pass's values in ``unit`` [us] and the state (step) index of each.

    step: one value per state (distributed per-robot calls: the slowest call at the
    state, ``Samples.per_step``, whose split goes with it). robot: one value per
    call (calls for all robots: divided by the robots of that call). part: one of
    :data:`PARTS`; NaN where the pass has no split (``Samples.split``).
    """
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    s = samples.per_step() if unit == "step" else samples
    values = _part_ns(s, part)
    if unit == "robot" and samples.per == "step":
        values = values / np.maximum(samples.robots, 1)
    return values / 1e3, s.step


def time_statistics(values: NDArray[np.float64]) -> dict[str, float]:
    """median, mean, p5, p95, max of ``values`` [us] (numpy's linear percentiles; NaN if none)."""
    if not len(values):
        return {k: math.nan for k in ("median_us", "mean_us", "p5_us", "p95_us", "max_us")}
    return {
        "median_us": float(np.median(values)),
        "mean_us": float(np.mean(values)),
        "p5_us": float(np.percentile(values, 5)),
        "p95_us": float(np.percentile(values, 95)),
        "max_us": float(np.max(values)),
    }


def _median(values: NDArray[np.float64]) -> float:
    return float(np.median(values)) if len(values) else math.nan


def summarize_pass(samples: Samples, unit: str) -> dict[str, Any]:
    """Statistics of a pass in ``unit`` (``"step"`` or ``"robot"``), times in microseconds.

    Values as :func:`unit_values`. Percentiles are numpy's linear ones. The split
    medians (geometry, build, solve, overhead) are medians of each part, so they need
    not add up to the median total. Sensing is per state, divided by M in the robot
    unit (each robot's share). iterations_median, setups, infeasible, failed and free (the
    robots answered without a solve, cbf-distributed's free check) count the calls as made
    (one solve per centralized call, one per robot call), whatever the
    unit. ``calls`` is the number of values summarized.
    """
    total, _ = unit_values(samples, unit)
    if unit == "step":
        sense = samples.sense_ns.astype(float)
    else:
        sense = samples.sense_ns / np.maximum(samples.state_robots, 1)
    out: dict[str, Any] = {"calls": int(len(total)), **time_statistics(total)}
    for part in ("geometry", "build", "solve", "overhead"):
        values, _ = unit_values(samples, unit, part)
        out[f"{part}_median_us"] = _median(values)
    out["sense_median_us"] = _median(sense / 1e3)
    split = samples.calls and samples.split
    out["iterations_median"] = float(np.median(samples.iterations)) if split else math.nan
    out["setups"] = int(samples.setup.sum())
    out["infeasible"] = int(samples.infeasible.sum())
    out["failed"] = int(samples.failed.sum())
    out["free"] = int(samples.free.sum())
    return out
