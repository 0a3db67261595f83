"""The perf check's baseline file (METHODS.md 7): its format, reading it, writing one,
adding the entries of a later measurement (:func:`merge_missing`).

A baseline is one measurement (:func:`bench.perf.check.measure`) written as JSON,
by default ``results/baseline/perf.json`` (``make perf-baseline``). Reading checks
its structure (:func:`validate`); a missing, unreadable or malformed file is a
:class:`BaselineError` naming the file (exit 2), raised before anything is measured.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping
from pathlib import Path
from typing import Any

VERSION = 1
# where the baseline comes from (bench.perf.local_baseline): auto, the file, its commit here
MODES = ("auto", "file", "commit")
REQUIRED = ("version", "environment", "comparable", "calibration", "timing", "safety")


class BaselineError(ValueError):
    """The baseline file is missing, unreadable or malformed; the message names the file."""


def as_number(value: Any) -> float:
    """A stored figure as a float: null (an undefined figure) is NaN."""
    return math.nan if value is None else float(value)


def spread_stats(values: list[float]) -> dict[str, float]:
    """min, median, max, max/min and count of per-repeat figures (the baseline's "spread")."""
    lo, hi = min(values), max(values)
    return {
        "min": lo,
        "median": statistics.median(values),
        "max": hi,
        "max_over_min": hi / lo if lo > 0 else math.inf,
        "repeats": len(values),
    }


def validate(data: Any, source: str) -> dict[str, Any]:
    """Check the structure of a baseline; :class:`BaselineError` naming ``source`` if bad.

    The format: {"version": 1, "environment": fingerprint, "comparable":
    comparable key, "calibration": {python_ns, numpy_ns, mixed_ns}, "timing":
    {metric: normalized median (> 0)}, "spread": {metric: {min, median, max,
    max_over_min, repeats}}, "safety": {run: {figure: number or null}}}; "plan",
    "raw_median_us", "created" and "overrides" are informative.
    """
    if not isinstance(data, dict):
        raise BaselineError(f"baseline file {source} does not hold a JSON object")
    lacking = [k for k in REQUIRED if k not in data]
    if lacking:
        raise BaselineError(f"baseline file {source} lacks {', '.join(map(repr, lacking))}")
    if data["version"] != VERSION:
        raise BaselineError(
            f"baseline file {source} has version {data['version']!r}, this check reads "
            f"version {VERSION}; rewrite it with `make perf-baseline`"
        )
    for key in ("environment", "comparable", "calibration", "timing", "safety"):
        if not isinstance(data[key], dict):
            raise BaselineError(f"baseline file {source}: {key!r} is not an object")
    for metric, value in data["timing"].items():
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise BaselineError(
                f"baseline file {source}: timing metric {metric!r} is {value!r}, "
                "not a positive number"
            )
    for run, figures in data["safety"].items():
        if not isinstance(figures, dict):
            raise BaselineError(f"baseline file {source}: safety run {run!r} is not an object")
        for figure, value in figures.items():
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                raise BaselineError(
                    f"baseline file {source}: safety figure {run} {figure} is {value!r}, "
                    "not a number"
                )
    return data


def load_baseline(path: str | Path) -> dict[str, Any]:
    """Read and validate a baseline file; errors name the file and what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BaselineError(
            f"baseline file {path} does not exist; record one with `make perf-baseline` "
            f"(tubebench perf-check --write-baseline {path})"
        ) from None
    except OSError as exc:
        raise BaselineError(f"baseline file {path} cannot be read: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BaselineError(
            f"baseline file {path} is not valid JSON (line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg}); rewrite it with `make perf-baseline`"
        ) from None
    return validate(data, str(path))


def merge_missing(base: dict[str, Any], added: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with the metrics and runs of the measurement ``added`` (of a plan of
    only what ``base`` lacks, ``bench.perf.check.missing_plan``), each normalized by
    its own calibration; ``added_entries`` records when and at which commit each came."""
    out = {**base}
    for key in ("timing", "raw_median_us", "spread", "safety"):
        out[key] = {**base.get(key, {}), **added.get(key, {})}
    plan = dict(base.get("plan", {}))
    for key in ("timing", "safety"):
        plan[key] = {**plan.get(key, {}), **added["plan"][key]}
    out["plan"] = plan
    note = {"created": added["created"], "commit": added["environment"].get("commit")}
    names = [*added["plan"]["timing"], *added["plan"]["safety"]]
    out["added_entries"] = {**base.get("added_entries", {}), **dict.fromkeys(names, note)}
    return out


def write_measurement(path: str | Path, measurement: Mapping[str, Any]) -> Path:
    """Write a measurement (a baseline) atomically; NaN becomes null."""
    from bench import files

    return files.write_json(path, measurement)
