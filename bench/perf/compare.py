"""The pure comparison of the perf check (METHODS.md 7): verdicts and tolerances.

:func:`compare` takes two measurements in the baseline format
(:func:`bench.perf.baseline.validate`) and gives one :class:`Row` per metric;
:func:`bench.perf.table.format_report` prints them. No clock, no measuring and no
file here: :mod:`bench.perf.check` measures, :mod:`bench.perf.baseline` reads and
writes the file.

Timing metrics
    A metric is *slower* when now / baseline > ``factor`` (default 1.5) and the
    check fails; below 1 / factor it is reported as *faster* (not a failure:
    rewrite the baseline to lock the gain in).

Safety metrics
    The figures of :data:`SAFETY_METRICS` must not change. When the environment's
    comparable key (platform, machine, Python, numpy, scipy, solver versions:
    ``bench.environment.comparable_key``) equals the baseline's they are compared
    exactly (:data:`EXACT_TOL` = 1e-9 absolute); otherwise with the tolerances of
    :data:`SAFETY_TOLERANCE`, because the closed loop is chaotic and bit-level
    differences between machines move the minimum distances by about 0.01 m.

Failures
    A slower timing metric, a changed safety figure, or a metric of the baseline
    that this run did not produce (*missing*) fail the check (exit 1), each with a
    message naming the metric. A metric this run produced that the baseline lacks is
    reported as *new* and does not fail: it enters the baseline at its next rewrite.
    A missing, unreadable or malformed baseline file is an error naming the file
    (:class:`bench.perf.baseline.BaselineError`, exit 2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from bench.perf.baseline import as_number

DEFAULT_FACTOR = 1.5

EXACT_TOL = 1e-9  # safety figures, same environment: absolute difference allowed


@dataclass(frozen=True)
class Tolerance:
    """Allowed |now - baseline| of a safety figure on a different environment.

    ``abs`` in the figure's ``unit``, plus ``rel`` times |baseline|; (0, 0) means exact.
    """

    abs: float = 0.0
    rel: float = 0.0
    unit: str = ""

    def allows(self, diff: float, base: float) -> bool:
        return diff <= self.abs + self.rel * abs(base) + EXACT_TOL

    def describe(self) -> str:
        if self.abs == 0 and self.rel == 0:
            return "exact"
        parts = []
        if self.abs:
            parts.append(f"{self.abs:g} {self.unit}".strip())
        if self.rel:
            parts.append(f"{self.rel:.0%} of the baseline")
        return " + ".join(parts)


# The safety figures compared, and their tolerance (in their unit) on another environment.
# Distances move by ~0.01 m between machines (chaotic closed loop): 0.05 m. The last
# arrival moves by a few steps: 0.5 s. The number of arrived robots must not change.
# Violation steps may move by a step or two when there are some (10 %), but zero must
# stay zero, whatever the machine: a violation is never noise.
SAFETY_TOLERANCE: dict[str, Tolerance] = {
    "min_pair_distance_m": Tolerance(abs=0.05, unit="m"),
    "min_boundary_distance_m": Tolerance(abs=0.05, unit="m"),
    "last_arrival_s": Tolerance(abs=0.5, unit="s"),
    "arrived": Tolerance(),
    "violation_steps": Tolerance(rel=0.10),
}
SAFETY_METRICS = tuple(SAFETY_TOLERANCE)

FAILED = ("SLOWER", "CHANGED", "MISSING")


@dataclass
class Row:
    """One line of the report table."""

    metric: str
    kind: str  # "timing" or "safety"
    baseline: float | None
    now: float | None
    ratio: str  # now / baseline for timing, "diff ..." for safety, "" if one side lacks
    verdict: str  # ok, faster, SLOWER, same, CHANGED, MISSING, new
    message: str = ""  # the failure message, naming the metric

    @property
    def failed(self) -> bool:
        return self.verdict in FAILED


@dataclass
class Comparison:
    """The result of :func:`compare`: rows in table order, and how safety was compared."""

    rows: list[Row]
    factor: float
    exact: bool  # same comparable environment: safety compared at EXACT_TOL
    differences: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def failures(self) -> list[Row]:
        return [r for r in self.rows if r.failed]

    @property
    def passed(self) -> bool:
        return not self.failures


def _is_nan(x: float | None) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def fmt_figure(x: float | None) -> str:
    """A figure as the table prints it: integers in full, else 6 significant digits."""
    if x is None:
        return "-"
    if math.isnan(x):
        return "NaN"
    if float(x).is_integer() and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.6g}"


def _in_order(base: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    """The baseline's keys, then those only ``now`` has."""
    return [*base, *(k for k in now if k not in base)]


def compare(
    baseline: Mapping[str, Any], current: Mapping[str, Any], factor: float = DEFAULT_FACTOR
) -> Comparison:
    """Compare a measurement with a baseline (both in the baseline format).

    Pure: no I/O, no clock. Timing: now / baseline > ``factor`` is SLOWER (fails),
    < 1 / ``factor`` is faster (passes). Safety: exact (:data:`EXACT_TOL`) when the
    two ``comparable`` keys are equal, else :data:`SAFETY_TOLERANCE`; NaN equals NaN.
    A metric in the baseline but not in ``current`` is MISSING (fails); one only in
    ``current`` is new (passes).
    """
    if not factor > 1.0:
        raise ValueError(f"the slowdown factor must exceed 1, got {factor}")
    differences = environment_differences(baseline, current)
    exact = not differences
    base_t, now_t = baseline.get("timing", {}), current.get("timing", {})
    rows = [timing_row(m, base_t.get(m), now_t.get(m), factor) for m in _in_order(base_t, now_t)]
    base_s, now_s = baseline.get("safety", {}), current.get("safety", {})
    for run in _in_order(base_s, now_s):
        b_fig, n_fig = base_s.get(run, {}), now_s.get(run, {})
        rows += [safety_row(run, f, b_fig, n_fig, exact) for f in _in_order(b_fig, n_fig)]
    return Comparison(rows, factor, exact, differences, _notes(baseline, current))


def environment_differences(
    baseline: Mapping[str, Any], current: Mapping[str, Any]
) -> dict[str, tuple[Any, Any]]:
    """The fields of the two ``comparable`` keys that differ: {field: (baseline, now)}
    (``environment.key_differences``: a solver the baseline lacked does not count)."""
    from bench import environment  # here: it loads the solver registry, not for --help

    return environment.key_differences(
        dict(baseline.get("comparable", {})), dict(current.get("comparable", {}))
    )


def timing_row(metric: str, b: float | None, n: float | None, factor: float) -> Row:
    """The verdict on one timing metric (normalized medians; None: not measured)."""
    if n is None:
        message = f"timing metric {metric} is in the baseline but was not measured"
        return Row(metric, "timing", b, None, "", "MISSING", message)
    if b is None:
        return Row(metric, "timing", None, n, "", "new")
    ratio = n / b
    if ratio > factor:
        message = (
            f"timing metric {metric} is {ratio:.2f}x the baseline "
            f"(slower than the allowed {factor:g}x)"
        )
        return Row(metric, "timing", b, n, f"{ratio:.2f}x", "SLOWER", message)
    verdict = "faster" if ratio < 1.0 / factor else "ok"
    return Row(metric, "timing", b, n, f"{ratio:.2f}x", verdict)


def safety_row(
    run: str, figure: str, b_fig: Mapping[str, Any], n_fig: Mapping[str, Any], exact: bool
) -> Row:
    """The verdict on one safety figure of ``run`` (``exact``: same environment)."""
    label = f"{run} {figure}"
    if figure not in n_fig:
        message = f"safety figure {label} is in the baseline but was not measured"
        return Row(label, "safety", as_number(b_fig[figure]), None, "", "MISSING", message)
    if figure not in b_fig:
        return Row(label, "safety", None, as_number(n_fig[figure]), "", "new")
    b, n = as_number(b_fig[figure]), as_number(n_fig[figure])
    tol = SAFETY_TOLERANCE.get(figure, Tolerance())
    if _is_nan(b) or _is_nan(n):
        same = _is_nan(b) and _is_nan(n)
        diff_text = "" if same else "NaN"
        allowed = "both NaN"
    else:
        diff = abs(n - b)
        same = diff <= EXACT_TOL if exact else tol.allows(diff, b)
        diff_text = f"diff {n - b:+.2g}"
        allowed = (
            f"{EXACT_TOL:g} (same environment)"
            if exact
            else f"{tol.describe()} (other environment)"
        )
    if same:
        return Row(label, "safety", b, n, diff_text, "same")
    message = (
        f"safety figure {label} changed: baseline {fmt_figure(b)}, now "
        f"{fmt_figure(n)} (allowed: {allowed})"
    )
    return Row(label, "safety", b, n, diff_text, "CHANGED", message)


def _notes(baseline: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """What the reader should know: a changed plan, the calibration, overridden controllers."""
    notes = []
    if baseline.get("plan") and current.get("plan"):
        bp, cp = baseline["plan"], current["plan"]
        changed = [k for k in ("states", "horizon_s", "warmup") if bp.get(k) != cp.get(k)]
        if changed:
            notes.append(
                "the plan differs from the baseline's in "
                + ", ".join(f"{k} ({bp.get(k)} -> {cp.get(k)})" for k in changed)
                + ": timings are not comparable; rewrite the baseline"
            )
    bc, cc = baseline.get("calibration") or {}, current.get("calibration") or {}
    speeds = [
        f"{k} {cc[f'{k}_ns'] / 1e6:.3g} ms ({cc[f'{k}_ns'] / bc[f'{k}_ns']:.2f}x the baseline's)"
        for k in ("python", "numpy")
        if bc.get(f"{k}_ns") and cc.get(f"{k}_ns")
    ]
    if speeds:
        notes.append("calibration workloads took " + ", ".join(speeds) + "; divided out")
    if current.get("overrides"):
        notes.append(
            "controllers overridden: "
            + ", ".join(f"{k} -> {v}" for k, v in current["overrides"].items())
        )
    return notes
