"""The pure comparison of the perf check (METHODS.md 7): verdicts, tolerances, baseline file.

:func:`compare` takes two measurements in the baseline format (:func:`validate`)
and gives one :class:`Row` per metric; :func:`format_report` prints the table.
No clock and no measuring here: :mod:`bench.perf.check` measures.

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
    (:class:`BaselineError`, exit 2).
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

VERSION = 1
DEFAULT_FACTOR = 1.5

EXACT_TOL = 1e-9  # safety figures, same environment: absolute difference allowed


@dataclass(frozen=True)
class Tolerance:
    """Allowed |now - baseline| of a safety figure on a different environment.

    ``abs`` in the figure's unit, plus ``rel`` times |baseline|; (0, 0) means exact.
    """

    abs: float = 0.0
    rel: float = 0.0

    def allows(self, diff: float, base: float) -> bool:
        return diff <= self.abs + self.rel * abs(base) + EXACT_TOL

    def describe(self, unit: str) -> str:
        if self.abs == 0 and self.rel == 0:
            return "exact"
        parts = []
        if self.abs:
            parts.append(f"{self.abs:g} {unit}".strip())
        if self.rel:
            parts.append(f"{self.rel:.0%} of the baseline")
        return " + ".join(parts)


# The safety figures compared, their units, and their tolerance on another environment.
# Distances move by ~0.01 m between machines (chaotic closed loop): 0.05 m. The last
# arrival moves by a few steps: 0.5 s. The number of arrived robots must not change.
# Violation steps may move by a step or two when there are some (10 %), but zero must
# stay zero, whatever the machine: a violation is never noise.
SAFETY_TOLERANCE: dict[str, Tolerance] = {
    "min_pair_distance_m": Tolerance(abs=0.05),
    "min_boundary_distance_m": Tolerance(abs=0.05),
    "last_arrival_s": Tolerance(abs=0.5),
    "arrived": Tolerance(),
    "violation_steps": Tolerance(rel=0.10),
}
SAFETY_UNITS = {
    "min_pair_distance_m": "m",
    "min_boundary_distance_m": "m",
    "last_arrival_s": "s",
    "arrived": "",
    "violation_steps": "",
}
SAFETY_METRICS = tuple(SAFETY_TOLERANCE)


class BaselineError(ValueError):
    """The baseline file is missing, unreadable or malformed; the message names the file."""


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


# -- the baseline file ----------------------------------------------------------
REQUIRED = ("version", "environment", "comparable", "calibration", "timing", "safety")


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


def write_measurement(path: str | Path, measurement: Mapping[str, Any]) -> Path:
    """Write a measurement (a baseline) atomically; NaN becomes null."""
    from bench import io

    return io.write_json(path, measurement)


# -- comparing (pure) ----------------------------------------------------------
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
        return self.verdict in ("SLOWER", "CHANGED", "MISSING")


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


def compare(
    baseline: Mapping[str, Any], current: Mapping[str, Any], factor: float = DEFAULT_FACTOR
) -> Comparison:
    """Compare a measurement with a baseline (both in the :func:`validate` format).

    Pure: no I/O, no clock. Timing: now / baseline > ``factor`` is SLOWER (fails),
    < 1 / ``factor`` is faster (passes). Safety: exact (:data:`EXACT_TOL`) when the
    two ``comparable`` keys are equal, else :data:`SAFETY_TOLERANCE`; NaN equals NaN.
    A metric in the baseline but not in ``current`` is MISSING (fails); one only in
    ``current`` is new (passes).
    """
    if not factor > 1.0:
        raise ValueError(f"the slowdown factor must exceed 1, got {factor}")
    base_key = dict(baseline.get("comparable", {}))
    now_key = dict(current.get("comparable", {}))
    differences = {
        k: (base_key.get(k), now_key.get(k))
        for k in sorted(set(base_key) | set(now_key))
        if base_key.get(k) != now_key.get(k)
    }
    exact = not differences
    rows: list[Row] = []

    base_t: Mapping[str, float] = baseline.get("timing", {})
    now_t: Mapping[str, float] = current.get("timing", {})
    for metric in [*base_t, *(m for m in now_t if m not in base_t)]:
        b, n = base_t.get(metric), now_t.get(metric)
        if n is None:
            rows.append(
                Row(
                    metric,
                    "timing",
                    b,
                    None,
                    "",
                    "MISSING",
                    f"timing metric {metric} is in the baseline but was not measured",
                )
            )
            continue
        if b is None:
            rows.append(Row(metric, "timing", None, n, "", "new"))
            continue
        ratio = n / b
        if ratio > factor:
            rows.append(
                Row(
                    metric,
                    "timing",
                    b,
                    n,
                    f"{ratio:.2f}x",
                    "SLOWER",
                    f"timing metric {metric} is {ratio:.2f}x the baseline "
                    f"(slower than the allowed {factor:g}x)",
                )
            )
        else:
            verdict = "faster" if ratio < 1.0 / factor else "ok"
            rows.append(Row(metric, "timing", b, n, f"{ratio:.2f}x", verdict))

    base_s: Mapping[str, Mapping[str, Any]] = baseline.get("safety", {})
    now_s: Mapping[str, Mapping[str, Any]] = current.get("safety", {})
    for run in [*base_s, *(r for r in now_s if r not in base_s)]:
        b_fig, n_fig = base_s.get(run, {}), now_s.get(run, {})
        for figure in [*b_fig, *(f for f in n_fig if f not in b_fig)]:
            label = f"{run} {figure}"
            if figure not in n_fig:
                rows.append(
                    Row(
                        label,
                        "safety",
                        _nan(b_fig[figure]),
                        None,
                        "",
                        "MISSING",
                        f"safety figure {label} is in the baseline but was not measured",
                    )
                )
                continue
            if figure not in b_fig:
                rows.append(Row(label, "safety", None, _nan(n_fig[figure]), "", "new"))
                continue
            b, n = _nan(b_fig[figure]), _nan(n_fig[figure])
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
                    else f"{tol.describe(SAFETY_UNITS.get(figure, ''))} (other environment)"
                )
            if same:
                rows.append(Row(label, "safety", b, n, diff_text, "same"))
            else:
                rows.append(
                    Row(
                        label,
                        "safety",
                        b,
                        n,
                        diff_text,
                        "CHANGED",
                        f"safety figure {label} changed: baseline {_fmt(b)}, now "
                        f"{_fmt(n)} (allowed: {allowed})",
                    )
                )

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
    return Comparison(rows, factor, exact, differences, notes)


def _nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if math.isnan(x):
        return "NaN"
    if float(x).is_integer() and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.6g}"


def format_report(cmp: Comparison, baseline_source: str = "") -> str:
    """The printed table (metric, baseline, now, ratio, verdict) and its verdict lines."""
    head = ("metric", "baseline", "now", "ratio", "verdict")
    body = [(r.metric, _fmt(r.baseline), _fmt(r.now), r.ratio, r.verdict) for r in cmp.rows]
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)
    ]

    def line(cells: tuple[str, ...]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:4], widths[1:4], strict=True)]
        return "  ".join([first, *rest, cells[4].ljust(widths[4])]).rstrip()

    out = []
    if baseline_source:
        out.append(f"baseline: {baseline_source}")
    out.append(
        "timing: normalized median call time (call / calibration workload); "
        f"fails above {cmp.factor:g}x the baseline"
    )
    if cmp.exact:
        out.append(f"safety: same environment as the baseline, compared exactly ({EXACT_TOL:g})")
    else:
        diffs = ", ".join(f"{k} {b!r} -> {n!r}" for k, (b, n) in cmp.differences.items())
        tols = ", ".join(f"{k} {t.describe(SAFETY_UNITS[k])}" for k, t in SAFETY_TOLERANCE.items())
        out.append(f"safety: environment differs from the baseline's ({diffs}); tolerances: {tols}")
    out.extend(f"note: {n}" for n in cmp.notes)
    out.append("")
    out.append(line(head))
    out.append(line(tuple("-" * w for w in widths)))
    out.extend(line(b) for b in body)
    out.append("")
    fails = cmp.failures
    if fails:
        out.append(f"perf-check FAILED: {len(fails)} problem(s)")
        out.extend(f"  {r.message}" for r in fails)
    else:
        n_t = sum(r.kind == "timing" for r in cmp.rows)
        n_s = sum(r.kind == "safety" for r in cmp.rows)
        out.append(
            f"perf-check passed: {n_t} timing metrics within {cmp.factor:g}x, "
            f"{n_s} safety figures unchanged"
        )
        faster = [r.metric for r in cmp.rows if r.verdict == "faster"]
        if faster:
            out.append(
                f"  faster than the baseline: {', '.join(faster)}; after an intended "
                "speed-up, rewrite it (`make perf-baseline`)"
            )
    return "\n".join(out) + "\n"


def format_measurement(m: Mapping[str, Any]) -> str:
    """A table of one measurement (for --write-baseline): figure and its spread."""
    lines = ["metric  normalized  median_us  min  max  max/min"]
    for metric, value in m["timing"].items():
        s = m["spread"][metric]
        lines.append(
            f"{metric}  {value:.4g}  {m['raw_median_us'][metric]:.4g}  "
            f"{s['min']:.4g}  {s['max']:.4g}  {s['max_over_min']:.3f}"
        )
    for run, figures in m["safety"].items():
        for figure, value in figures.items():
            lines.append(f"{run} {figure}  {_fmt(_nan(value))}")
    cal = m["calibration"]
    if cal:
        lines.append(
            f"calibration: python {cal['python_ns'] / 1e6:.3f} ms, "
            f"numpy {cal['numpy_ns'] / 1e6:.3f} ms"
        )
    return _align(lines) + "\n"


def _align(lines: list[str]) -> str:
    rows = [ln.split("  ") for ln in lines]
    ncol = max(len(r) for r in rows if len(r) > 1)
    widths = [max(len(r[i]) for r in rows if len(r) > 1 and i < len(r)) for i in range(ncol)]
    out = []
    for r in rows:
        if len(r) == 1:
            out.append(r[0])
        else:
            out.append(
                "  ".join(
                    [
                        r[0].ljust(widths[0]),
                        *(c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=False)),
                    ]
                )
            )
    return "\n".join(out)


# -- run-to-run spread (choosing the factor) ---------------------------------------
def run_to_run_spread(measurements: list[Mapping[str, Any]]) -> str:
    """Table of each timing metric over several measurements: min, median, max, max/min.

    What the CI factor is chosen from: ``--factor`` must exceed the worst max/min of
    repeated runs of the unchanged code on the CI machine, with a margin.
    ``python -m bench.perf.check spread FILE...`` prints it for files written with
    ``--save`` (or ``--write-baseline``).
    """
    metrics: list[str] = []
    for m in measurements:
        metrics += [k for k in m["timing"] if k not in metrics]
    lines = [f"runs: {len(measurements)}", "metric  min  median  max  max/min"]
    worst = 0.0
    for metric in metrics:
        values = [float(m["timing"][metric]) for m in measurements if metric in m["timing"]]
        s = spread_stats(values)
        worst = max(worst, s["max_over_min"])
        lines.append(
            f"{metric}  {s['min']:.4g}  {s['median']:.4g}  {s['max']:.4g}  {s['max_over_min']:.3f}"
        )
    lines.append(f"worst max/min: {worst:.3f}")
    return _align(lines) + "\n"
