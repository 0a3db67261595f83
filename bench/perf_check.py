"""The CI performance-regression check (SPEC section 7): ``tubebench perf-check``.

A short fixed benchmark, normalized by a calibration workload and compared with
a committed baseline (``results/baseline/perf.json``).

Timing metrics
    Each metric times one controller call on states recorded once per run
    (``bench.timing.record_states``: the reference APF run on ``dense`` with M
    robots, K states over a short horizon; every controller sees the same states,
    warm-started QPs in recorded order). Per repeat the check measures the
    calibration workloads (:mod:`bench.calibration`) just before and just after
    the metric and divides the metric's median call time by the mean of the two
    yardsticks of its kind, giving a dimensionless ratio; the figure is the median
    of these per-repeat ratios.
    Repeats are interleaved (round r times every metric once, starting at metric
    r mod n), so a drift in machine load hits all metrics alike and is cancelled
    by the calibration taken next to each measurement.

    A metric is *slower* when now / baseline > ``factor`` (default 1.5) and the
    check fails; below 1 / factor it is reported as *faster* (not a failure:
    rewrite the baseline to lock the gain in).

Safety metrics
    Seeded closed-loop runs of ``paper-sine`` with each controller; the figures of
    :data:`SAFETY_METRICS` must not change. When the environment's comparable key
    (platform, machine, Python, numpy, scipy, solver versions:
    ``bench.environment.comparable_key``) equals the baseline's they are compared
    exactly (:data:`EXACT_TOL` = 1e-9 absolute); otherwise with the tolerances of
    :data:`SAFETY_TOLERANCE`, because the closed loop is chaotic and bit-level
    differences between machines move the minimum distances by about 0.01 m.

Factor
    On the 2-core development machine, 17 runs of ``--quick`` (7 quiet, 5 with one
    and 5 with two CPU-bound processes competing) gave per-metric max/min of the
    normalized figures of 1.06-1.18 and now/baseline ratios of 0.94-1.14, while the
    raw microsecond medians varied by 1.44-1.60x. The default factor 1.5 leaves a
    margin of ~1.3 over that noise; CI uses it (``make perf-check PERF_FACTOR=...``
    changes it). :func:`run_to_run_spread` prints such a table for saved runs.

Runtime
    ``--quick`` takes about 20 s on that machine (30 s with both cores contended):
    four reference runs for the states, 11 timing rounds, three paper-sine runs.

Failures
    A slower timing metric, a changed safety figure, or a metric of the baseline
    that this run did not produce (*missing*) fail the check (exit 1), each with a
    message naming the metric. A metric this run produced that the baseline lacks is
    reported as *new* and does not fail: it enters the baseline at its next rewrite.
    A missing, unreadable or malformed baseline file is an error naming the file
    (:class:`BaselineError`, exit 2).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import statistics
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from bench import calibration
from bench.errors import UsageError

if TYPE_CHECKING:
    from bench.scenarios import Scenario
    from controllers import Controller

VERSION = 1
DEFAULT_BASELINE = Path("results/baseline/perf.json")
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


# -- the plan -------------------------------------------------------------------
@dataclass(frozen=True)
class TimingBench:
    """One timing metric: a controller call mode on ``scenario`` with ``robots`` robots.

    ``unit`` is "step" (centralized: one call for all robots) or "robot" (distributed:
    one robot's call); ``kind`` chooses the calibration yardstick
    (:data:`bench.calibration.KINDS`).
    """

    controller: str
    mode: str
    robots: int
    unit: str
    kind: str
    params: tuple[tuple[str, Any], ...] = ()
    label: str = ""
    scenario: str = "dense"

    @property
    def name(self) -> str:
        ctrl = f"{self.controller}[{self.label}]" if self.label else self.controller
        return f"{ctrl}/{self.mode}/{self.scenario}-{self.robots}/{self.unit}"


@dataclass(frozen=True)
class SafetyRun:
    """One seeded closed-loop run whose safety figures must not change."""

    controller: str
    scenario: str = "paper-sine"
    seed: int | None = None  # None: the scenario's own start; else ``Scenario.perturbed(seed)``
    params: tuple[tuple[str, Any], ...] = ()
    t_max: float | None = None  # None: the scenario's

    @property
    def name(self) -> str:
        seed = "" if self.seed is None else f"/seed-{self.seed}"
        return f"{self.scenario}{seed}/{self.controller}"


@dataclass(frozen=True)
class Plan:
    """What one perf check measures, and how often."""

    timing: tuple[TimingBench, ...]
    safety: tuple[SafetyRun, ...]
    states: int = 12  # K recorded states per (scenario, M)
    horizon_s: float | None = 4.0  # of the reference run the states are taken from [s]
    warmup: int = 2  # untimed calls before each replay
    repeats: int = 25  # interleaved rounds; the figure is the median over them
    calibration_repeats: int = 15  # short runs of each workload per calibration

    def describe(self) -> dict[str, Any]:
        return {
            "states": self.states,
            "horizon_s": self.horizon_s,
            "warmup": self.warmup,
            "repeats": self.repeats,
            "calibration_repeats": self.calibration_repeats,
            "timing": {b.name: _bench_dict(b) for b in self.timing},
            "safety": {r.name: _run_dict(r) for r in self.safety},
        }


def _bench_dict(b: TimingBench) -> dict[str, Any]:
    return {
        "controller": b.controller,
        "mode": b.mode,
        "scenario": b.scenario,
        "robots": b.robots,
        "unit": b.unit,
        "calibration": b.kind,
        "params": dict(b.params),
    }


def _run_dict(r: SafetyRun) -> dict[str, Any]:
    return {
        "controller": r.controller,
        "scenario": r.scenario,
        "seed": r.seed,
        "params": dict(r.params),
        "t_max": r.t_max,
    }


_OSQP_WARM = (("solver", "osqp"), ("warm", True))
SAFETY_SEED = 1  # paper-sine with its start jittered by Scenario.perturbed(1)
_DAQP = (("solver", "daqp"),)

# The default benchmark. Centralized calls are normalized by the mixed yardstick
# (numpy kernels + Python glue + scipy.sparse + C solver), per-robot calls by the
# Python one (interpreter-bound: plain floats, small rows, one solver call).
PLAN = Plan(
    timing=(
        TimingBench("apf", "centralized", 200, "step", "mixed"),
        TimingBench("apf", "centralized", 1000, "step", "mixed"),
        TimingBench("apf", "distributed", 200, "robot", "python"),
        TimingBench("cbf-central", "centralized", 50, "step", "mixed", _OSQP_WARM, "osqp,warm"),
        TimingBench("cbf-central", "centralized", 100, "step", "mixed", _OSQP_WARM, "osqp,warm"),
        TimingBench("cbf-distributed", "distributed", 100, "robot", "python", _DAQP, "daqp"),
    ),
    safety=(
        SafetyRun("apf", seed=SAFETY_SEED),
        SafetyRun("cbf-central", seed=SAFETY_SEED, params=_OSQP_WARM),
        SafetyRun("cbf-distributed", seed=SAFETY_SEED, params=_DAQP),
    ),
)
QUICK_REPEATS = 11


def default_plan(quick: bool = False, repeats: int | None = None) -> Plan:
    """The benchmark of ``tubebench perf-check``; ``quick`` only takes fewer repeats.

    Quick and full runs measure the same metrics on the same states, so either
    compares with the committed baseline (recorded with the full repeats).
    """
    plan = replace(PLAN, repeats=QUICK_REPEATS) if quick else PLAN
    if repeats is not None:
        if repeats < 1:
            raise UsageError(f"--repeats must be at least 1, got {repeats}")
        plan = replace(plan, repeats=repeats)
    return plan


# -- measuring ------------------------------------------------------------------
Log = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


def build_controller(
    sc: Scenario, name: str, params: Mapping[str, Any], overrides: Mapping[str, str]
) -> Controller:
    """``sc.controller(name, **params)``, or the controller registered as ``overrides[name]``.

    An override is built with the same scenario parameters as the controller it
    stands in for (``sc.params[name]``), so a wrapper sees exactly the inputs the
    original would.
    """
    target = overrides.get(name, name)
    if target == name:
        return sc.controller(name, **params)
    import controllers

    merged = {**sc.params.get(name, {}), **params}
    return controllers.create(target, tube=sc.tube, r_s=sc.r_s, r_a=sc.r_a, **merged)


def _spread(values: list[float]) -> dict[str, float]:
    lo, hi = min(values), max(values)
    return {
        "min": lo,
        "median": statistics.median(values),
        "max": hi,
        "max_over_min": hi / lo if lo > 0 else math.inf,
        "repeats": len(values),
    }


def measure_timing(
    plan: Plan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, Any]:
    """Run the timing benches of ``plan``: normalized medians, their spread, calibration."""
    from bench import environment, scenarios, timing

    environment.pin_threads()
    overrides = dict(overrides or {})
    recorded: dict[tuple[str, int], tuple[Scenario, list[Any]]] = {}
    ctrls: dict[str, Controller] = {}
    for b in plan.timing:
        key = (b.scenario, b.robots)
        if key not in recorded:
            log(f"recording {plan.states} states of {b.scenario} with M = {b.robots}")
            sc = scenarios.get(b.scenario, robots=b.robots)
            recorded[key] = (sc, timing.record_states(sc, k=plan.states, horizon_s=plan.horizon_s))
        ctrls[b.name] = build_controller(recorded[key][0], b.controller, dict(b.params), overrides)

    ratios: dict[str, list[float]] = {b.name: [] for b in plan.timing}
    raw_us: dict[str, list[float]] = {b.name: [] for b in plan.timing}
    cals = [calibration.measure(plan.calibration_repeats)]
    n = len(plan.timing)
    for r in range(plan.repeats):
        log(f"timing round {r + 1}/{plan.repeats}")
        for i in range(n):
            b = plan.timing[(r + i) % n]
            ctrl = ctrls[b.name]  # time_replay resets it after its warm-up
            samples = timing.time_replay(
                ctrl, recorded[(b.scenario, b.robots)][1], b.mode, warmup=plan.warmup
            )
            median_us = float(timing.summarize(samples, b.unit)["median_us"])
            cals.append(calibration.measure(plan.calibration_repeats))
            # the yardstick of this pass: the calibrations just before and just after it
            yardstick = calibration.median_of(cals[-2:]).normalizer(b.kind)
            raw_us[b.name].append(median_us)
            ratios[b.name].append(median_us * 1e3 / yardstick)
    return {
        "calibration": calibration.median_of(cals).as_dict(),
        "timing": {k: statistics.median(v) for k, v in ratios.items()},
        "raw_median_us": {k: statistics.median(v) for k, v in raw_us.items()},
        "spread": {k: _spread(v) for k, v in ratios.items()},
    }


def measure_safety(
    plan: Plan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, dict[str, float]]:
    """Run the seeded closed loops of ``plan``; their :data:`SAFETY_METRICS`."""
    from bench import runner, scenarios

    overrides = dict(overrides or {})
    out: dict[str, dict[str, float]] = {}
    for run in plan.safety:
        log(f"closed loop {run.name}")
        sc = scenarios.get(run.scenario)
        if run.seed is not None:
            sc = sc.perturbed(run.seed)
        ctrl = build_controller(sc, run.controller, dict(run.params), overrides)
        res = runner.run(sc, ctrl, t_max=run.t_max)
        missing = [m for m in SAFETY_METRICS if m not in res.metrics]
        if missing:
            raise KeyError(f"runner metrics of {run.name} lack {', '.join(missing)}")
        out[run.name] = {m: _number(res.metrics[m]) for m in SAFETY_METRICS}
    return out


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def measure(
    plan: Plan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, Any]:
    """One complete measurement, in the baseline's format (see :func:`validate`)."""
    from bench import environment

    fp = environment.fingerprint()
    timing_part = measure_timing(plan, overrides, log)
    safety_part = measure_safety(plan, overrides, log)
    return {
        "version": VERSION,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "environment": fp,
        "comparable": environment.comparable_key(fp),
        "plan": plan.describe(),
        "overrides": dict(overrides or {}),
        **timing_part,
        "safety": safety_part,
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


# -- the whole check -------------------------------------------------------------
def run(
    plan: Plan,
    baseline: str | Path = DEFAULT_BASELINE,
    factor: float = DEFAULT_FACTOR,
    overrides: Mapping[str, str] | None = None,
    *,
    save: str | Path | None = None,
    out: IO[str] | None = None,
    log: Log | None = None,
) -> int:
    """Measure ``plan``, compare with the baseline file, print the report; the exit code.

    0 when every metric passes, 1 on a slower, changed or missing metric. The baseline
    is read before measuring, so a bad file fails at once (:class:`BaselineError`).
    """
    out = out or sys.stdout
    if not factor > 1.0:
        raise UsageError(f"--factor must exceed 1, got {factor}")
    base = load_baseline(baseline)
    current = measure(plan, overrides, log or _quiet)
    if save is not None:
        write_measurement(save, current)
    cmp = compare(base, current, factor)
    out.write(format_report(cmp, str(baseline)))
    return 0 if cmp.passed else 1


def write_baseline(
    plan: Plan,
    path: str | Path,
    overrides: Mapping[str, str] | None = None,
    *,
    out: IO[str] | None = None,
    log: Log | None = None,
) -> dict[str, Any]:
    """Measure ``plan`` and write it as the baseline ``path``; prints what it wrote."""
    out = out or sys.stdout
    current = measure(plan, overrides, log or _quiet)
    write_measurement(path, current)
    out.write(format_measurement(current))
    out.write(f"wrote baseline {path}\n")
    return current


# -- run-to-run spread (choosing the factor) ---------------------------------------
def run_to_run_spread(measurements: list[Mapping[str, Any]]) -> str:
    """Table of each timing metric over several measurements: min, median, max, max/min.

    What the CI factor is chosen from: ``--factor`` must exceed the worst max/min of
    repeated runs of the unchanged code on the CI machine, with a margin.
    ``python -m bench.perf_check spread FILE...`` prints it for files written with
    ``--save`` (or ``--write-baseline``).
    """
    metrics: list[str] = []
    for m in measurements:
        metrics += [k for k in m["timing"] if k not in metrics]
    lines = [f"runs: {len(measurements)}", "metric  min  median  max  max/min"]
    worst = 0.0
    for metric in metrics:
        values = [float(m["timing"][metric]) for m in measurements if metric in m["timing"]]
        s = _spread(values)
        worst = max(worst, s["max_over_min"])
        lines.append(
            f"{metric}  {s['min']:.4g}  {s['median']:.4g}  {s['max']:.4g}  {s['max_over_min']:.3f}"
        )
    lines.append(f"worst max/min: {worst:.3f}")
    return _align(lines) + "\n"


def _main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] != "spread":
        print("usage: python -m bench.perf_check spread FILE FILE...", file=sys.stderr)
        return 2
    sys.stdout.write(run_to_run_spread([load_baseline(p) for p in argv[1:]]))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
