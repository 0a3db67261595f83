"""The CI performance-regression check (METHODS.md section 7): ``tubebench perf-check``.

A short fixed benchmark, normalized by a calibration workload and compared with
a committed baseline (``results/baseline/perf.json``). This module holds the plan,
the measurement and the whole check (:func:`run`, :func:`write_baseline`); the pure
comparison, its verdicts and tolerances are :mod:`bench.perf.compare`, the baseline
file :mod:`bench.perf.baseline` and the printed tables :mod:`bench.perf.table`.

Timing metrics
    Each metric times one controller call on states recorded once per run
    (``bench.timing.protocol.record_states``: the reference APF run on ``dense`` with M
    robots, K states over a short horizon; every controller sees the same states,
    warm-started QPs in recorded order). Per repeat the check measures the
    calibration workloads (:mod:`bench.perf.calibration`) just before and just after
    the metric and divides the metric's median call time by the mean of the two
    yardsticks of its kind, giving a dimensionless ratio; the figure is the median
    of these per-repeat ratios. A metric of a loop mode times the runner's whole
    step instead (:mod:`bench.perf.loops`).
    Repeats are interleaved (round r times every metric once, starting at metric
    r mod n), so a drift in machine load hits all metrics alike and is cancelled
    by the calibration taken next to each measurement. A metric fails when
    now / baseline exceeds ``factor`` (:func:`bench.perf.compare.compare`).

Safety metrics
    Seeded closed-loop runs of ``paper-sine`` with each controller; the figures of
    :data:`~bench.perf.compare.SAFETY_METRICS` must not change (exactly on the
    baseline's environment, else within :data:`~bench.perf.compare.SAFETY_TOLERANCE`).

Factor
    The default 1.5 leaves a margin of about 1.3 over the run-to-run noise of the
    normalized figures (METHODS.md 7); ``make perf-check PERF_FACTOR=...`` changes it.
    ``python -m bench.perf.check spread FILE...`` prints the spread of saved runs.

Work
    One reference run per (scenario, M) of the timing metrics for the states, then
    ``repeats`` timing rounds (``--quick``: ``QUICK_REPEATS``), then the safety runs;
    ``--quick`` measures the same metrics as the full check, only fewer rounds.

Failures
    A slower, changed or missing metric fails the check (exit 1); a metric only this
    run produced is *new* and passes. A missing, unreadable or malformed baseline
    file is an error naming the file (:class:`~bench.perf.baseline.BaselineError`,
    exit 2), raised before anything is measured.
"""

from __future__ import annotations

import datetime as _dt
import statistics
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from bench import defaults, environment
from bench.environment import REPO_ROOT
from bench.errors import UsageError
from bench.perf import calibration, local_baseline
from bench.perf.against import Measure, measure_in
from bench.perf.baseline import (
    VERSION,
    as_number,
    load_baseline,
    merge_missing,
    spread_stats,
    write_measurement,
)
from bench.perf.compare import DEFAULT_FACTOR, SAFETY_METRICS, compare
from bench.perf.loops import LOOP_MODES, step_us
from bench.perf.table import format_measurement, format_report, run_to_run_spread

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario
    from controllers import Controller

DEFAULT_BASELINE = defaults.PERF_BASELINE


# -- the plan -------------------------------------------------------------------
@dataclass(frozen=True)
class TimingBench:
    """One timing metric: a controller call mode on ``scenario`` with ``robots`` robots, or
    the closed loop's step (a mode of ``bench.perf.loops.LOOP_MODES``).

    ``unit`` is "step" (centralized: one call for all robots) or "robot" (distributed:
    one robot's call); ``kind`` chooses the calibration yardstick
    (:data:`bench.perf.calibration.KINDS`).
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
    label: str = ""  # tells apart runs of one controller (e.g. its compiled impl)

    @property
    def name(self) -> str:
        seed = "" if self.seed is None else f"/seed-{self.seed}"
        ctrl = f"{self.controller}[{self.label}]" if self.label else self.controller
        return f"{self.scenario}{seed}/{ctrl}"


@dataclass(frozen=True)
class PerfPlan:
    """What one perf check measures, and how often."""

    timing: tuple[TimingBench, ...]
    safety: tuple[SafetyRun, ...]
    states: int = 12  # K recorded states per (scenario, M)
    horizon_s: float | None = 4.0  # of the reference run the states are taken from [s]
    warmup: int = 2  # untimed calls before each replay
    repeats: int = 25  # interleaved rounds; the figure is the median over them
    calibration_repeats: int = calibration.REPEATS  # short runs of each workload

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
_COMPILED = (("impl", "compiled"),)

# The default benchmark. Centralized python calls are normalized by the mixed yardstick
# (numpy kernels + Python glue + scipy.sparse + C solver), per-robot python calls by the
# Python one (interpreter-bound: plain floats, small rows, one solver call), and the
# compiled implementation (METHODS.md 4.6; no interpreter inside the timed call) by the
# numpy one (compiled loops over cached floats, what a compiled kernel does). The
# compiled per-robot calls are timed by the in-kernel clock (METHODS.md 5.1).
PLAN = PerfPlan(
    timing=(
        TimingBench("apf", "centralized", 200, "step", "mixed"),
        TimingBench("apf", "centralized", 1000, "step", "mixed"),
        TimingBench("apf", "distributed", 200, "robot", "python"),
        TimingBench("cbf-central", "centralized", 50, "step", "mixed", _OSQP_WARM, "osqp,warm"),
        TimingBench("cbf-central", "centralized", 100, "step", "mixed", _OSQP_WARM, "osqp,warm"),
        TimingBench("cbf-distributed", "distributed", 100, "robot", "python", _DAQP, "daqp"),
        TimingBench("apf", "centralized", 1000, "step", "numpy", _COMPILED, "compiled"),
        TimingBench("apf", "distributed", 200, "robot", "numpy", _COMPILED, "compiled"),
        TimingBench(
            "cbf-distributed",
            "distributed",
            100,
            "robot",
            "numpy",
            (*_DAQP, *_COMPILED),
            "daqp,compiled",
        ),
        # the runner's step: the python loop of the python APF (its numpy measurements,
        # on a table of over 2^17 wall pieces), the compiled loop of the compiled APF
        TimingBench("apf", "loop-python", 5000, "step", "mixed"),
        TimingBench("apf", "loop-compiled", 5000, "step", "numpy", _COMPILED, "compiled"),
    ),
    safety=(
        SafetyRun("apf", seed=SAFETY_SEED),
        SafetyRun("cbf-central", seed=SAFETY_SEED, params=_OSQP_WARM),
        SafetyRun("cbf-distributed", seed=SAFETY_SEED, params=_DAQP),
        SafetyRun("apf", seed=SAFETY_SEED, params=_COMPILED, label="compiled"),
        SafetyRun(
            "cbf-distributed", seed=SAFETY_SEED, params=(*_DAQP, *_COMPILED), label="compiled"
        ),
    ),
)
QUICK_REPEATS = 11


def default_plan(quick: bool = False, repeats: int | None = None) -> PerfPlan:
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


def measure_timing(
    plan: PerfPlan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, Any]:
    """Run the timing benches of ``plan``: normalized medians, their spread, calibration."""
    from bench import environment
    from bench.sim import scenarios
    from bench.timing import protocol as timing
    from bench.timing.summary import summarize_pass

    environment.pin_threads()
    overrides = dict(overrides or {})
    recorded: dict[tuple[str, int], tuple[Scenario, list[Any]]] = {}  # states: replays only
    ctrls: dict[str, Controller] = {}
    for b in plan.timing:
        key = (b.scenario, b.robots)
        sc, states = recorded.setdefault(key, (scenarios.get(b.scenario, robots=b.robots), []))
        if b.mode not in LOOP_MODES and not states:
            log(f"recording {plan.states} states of {b.scenario} with M = {b.robots}")
            states += timing.record_states(sc, k=plan.states, horizon_s=plan.horizon_s)
        ctrls[b.name] = build_controller(sc, b.controller, dict(b.params), overrides)

    ratios: dict[str, list[float]] = {b.name: [] for b in plan.timing}
    raw_us: dict[str, list[float]] = {b.name: [] for b in plan.timing}
    cals = [calibration.measure(plan.calibration_repeats)]
    n = len(plan.timing)
    for r in range(plan.repeats):
        log(f"timing round {r + 1}/{plan.repeats}")
        for i in range(n):
            b = plan.timing[(r + i) % n]
            ctrl, (sc, states) = ctrls[b.name], recorded[(b.scenario, b.robots)]
            if b.mode in LOOP_MODES:  # the runner's whole step (bench.perf.loops)
                median_us = step_us(sc, ctrl, b.mode)
            else:  # time_replay resets the controller after its warm-up
                samples = timing.time_replay(ctrl, states, b.mode, warmup=plan.warmup)
                median_us = float(summarize_pass(samples, b.unit)["median_us"])
            cals.append(calibration.measure(plan.calibration_repeats))
            # the yardstick of this pass: the calibrations just before and just after it
            yardstick = calibration.median_of(cals[-2:]).normalizer(b.kind)
            raw_us[b.name].append(median_us)
            ratios[b.name].append(median_us * 1e3 / yardstick)
    return {
        "calibration": calibration.median_of(cals).as_dict(),
        "timing": {k: statistics.median(v) for k, v in ratios.items()},
        "raw_median_us": {k: statistics.median(v) for k, v in raw_us.items()},
        "spread": {k: spread_stats(v) for k, v in ratios.items()},
    }


def measure_safety(
    plan: PerfPlan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, dict[str, float]]:
    """Run the seeded closed loops of ``plan``; their :data:`SAFETY_METRICS`."""
    from bench.sim import runner, scenarios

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
        out[run.name] = {m: as_number(res.metrics[m]) for m in SAFETY_METRICS}
    return out


def measure(
    plan: PerfPlan, overrides: Mapping[str, str] | None = None, log: Log = _quiet
) -> dict[str, Any]:
    """One complete measurement, in the baseline's format (``bench.perf.baseline.validate``)."""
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


# -- the whole check -------------------------------------------------------------
def run(
    plan: PerfPlan,
    baseline: str | Path = DEFAULT_BASELINE,
    factor: float = DEFAULT_FACTOR,
    overrides: Mapping[str, str] | None = None,
    *,
    save: str | Path | None = None,
    out: IO[str] | None = None,
    log: Log | None = None,
    baseline_mode: str = "auto",
    root: Path = REPO_ROOT,
    measure_commit: Measure = measure_in,
) -> int:
    """Measure ``plan``, compare with the baseline, print the report; the exit code.

    0 when every metric passes, 1 on a slower, changed or missing metric. The baseline
    is read before measuring, so a bad file fails at once (:class:`BaselineError`).
    On another kind of machine than the baseline's (``baseline_mode`` "auto"), the commit
    that wrote the file is measured here first (:mod:`bench.perf.local_baseline`;
    ``measure_commit`` measures it, ``root`` is its repository).
    """
    out = out or sys.stdout
    log = log or _quiet
    if not factor > 1.0:
        raise UsageError(f"--factor must exceed 1, got {factor}")
    path = Path(baseline)
    load_baseline(path)  # a bad file fails at once, whichever file is compared with
    fingerprint = environment.fingerprint()
    if baseline_mode == "auto":  # this machine kind's own file, where there is one
        path = local_baseline.machine_file(path, fingerprint)
    file_base = load_baseline(path)
    chosen = local_baseline.resolve(
        path,
        file_base,
        plan.repeats,
        fingerprint,
        mode=baseline_mode,
        root=root,
        measure=measure_commit,
        log=log,
    )
    log(f"baseline: {chosen.source}")
    current = measure(plan, overrides, log)
    if save is not None:
        write_measurement(save, current)
    cmp = compare(chosen.baseline, current, factor)
    out.write(format_report(cmp, chosen.source))
    return 0 if cmp.passed else 1


def missing_plan(plan: PerfPlan, base: Mapping[str, Any]) -> PerfPlan:
    """``plan`` reduced to the timing metrics and safety runs the baseline ``base`` lacks."""
    timing = tuple(b for b in plan.timing if b.name not in base["timing"])
    safety = tuple(r for r in plan.safety if r.name not in base["safety"])
    return replace(plan, timing=timing, safety=safety)


def write_baseline(
    plan: PerfPlan,
    path: str | Path,
    overrides: Mapping[str, str] | None = None,
    *,
    add_missing: bool = False,
    out: IO[str] | None = None,
    log: Log | None = None,
) -> dict[str, Any]:
    """Measure ``plan`` and write it as the baseline ``path``; prints what it wrote.

    add_missing: measure only what the baseline ``path`` lacks of ``plan`` and add it to
    the file; the entries already there (and the calibration and environment they were
    recorded with) stay as they are.
    """
    out = out or sys.stdout
    base = load_baseline(path) if add_missing else None
    todo = missing_plan(plan, base) if base is not None else plan
    if base is not None and not todo.timing and not todo.safety:
        out.write(f"baseline {path} already has every metric of the plan\n")
        return base
    current = measure(todo, overrides, log or _quiet)
    written = merge_missing(base, current) if base is not None else current
    write_measurement(path, written)
    out.write(format_measurement(current))
    if base is None:
        out.write(f"wrote baseline {path}\n")
    else:
        names = [b.name for b in todo.timing] + [r.name for r in todo.safety]
        out.write(f"added {len(names)} entries to baseline {path}: {', '.join(names)}\n")
    return written


# -- python -m bench.perf.check spread FILE... (choosing the factor) ---------------
def _main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] != "spread":
        print("usage: python -m bench.perf.check spread FILE FILE...", file=sys.stderr)
        return 2
    sys.stdout.write(run_to_run_spread([load_baseline(p) for p in argv[1:]]))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
