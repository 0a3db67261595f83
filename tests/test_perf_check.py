"""The performance-regression check: comparison logic, baseline file, CLI, and a proof it fails.

Comparison: :mod:`bench.perf.compare`; baseline file: :mod:`bench.perf.baseline`; printed
tables: :mod:`bench.perf.table`; plan, measurement and the whole check:
:mod:`bench.perf.check`.

The comparison is tested on synthetic baselines (no clock). The end-to-end test
times real controllers, but asserts only on a 3x injected slowdown against a
2x limit and on unchanged code staying under it: no timing target is checked.
"""

from __future__ import annotations

import copy
import io
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import controllers
from bench import cli
from bench.perf import baseline as perf_baseline
from bench.perf import calibration
from bench.perf import check as perf_check
from bench.perf import compare as perf_compare
from bench.perf import loops as perf_loops
from bench.perf import table as perf_table
from bench.perf.baseline import BaselineError
from bench.perf.check import PerfPlan, SafetyRun, TimingBench
from bench.perf.compare import compare
from bench.perf.loops import LOOP_MODES
from bench.sim import runner, scenarios

ENV = {"platform": "Linux-glibc2.36", "machine": "x86_64", "python": "3.11.9", "numpy": "2.4.6"}
FIGURES = {
    "min_pair_distance_m": 0.8123456789,
    "min_boundary_distance_m": 0.4012345678,
    "last_arrival_s": 23.45,
    "arrived": 20,
    "violation_steps": 0,
}


def synthetic(**timing: float) -> dict[str, Any]:
    """A measurement in the baseline format with the given timing metrics."""
    return {
        "version": perf_baseline.VERSION,
        "environment": {"cpu": "test"},
        "comparable": dict(ENV),
        "calibration": {"python_ns": 2e6, "numpy_ns": 3e6, "mixed_ns": 2.4e6},
        "timing": dict(timing or {"apf/centralized/dense-200/step": 0.5, "x/robot": 0.01}),
        "spread": {},
        "safety": {"paper-sine/apf": dict(FIGURES)},
    }


def scaled(m: dict[str, Any], metric: str, factor: float) -> dict[str, Any]:
    out = copy.deepcopy(m)
    out["timing"][metric] *= factor
    return out


def verdicts(cmp: perf_compare.Comparison) -> dict[str, str]:
    return {r.metric: r.verdict for r in cmp.rows}


METRIC = "apf/centralized/dense-200/step"


# -- comparison ------------------------------------------------------------------
def test_equal_passes() -> None:
    base = synthetic()
    cmp = compare(base, copy.deepcopy(base), 1.5)
    assert cmp.passed and cmp.exact
    assert set(verdicts(cmp).values()) == {"ok", "same"}
    assert len(cmp.rows) == 2 + len(FIGURES)


def test_faster_passes_and_is_reported() -> None:
    base = synthetic()
    cmp = compare(base, scaled(base, METRIC, 0.5), 1.5)
    assert cmp.passed
    assert verdicts(cmp)[METRIC] == "faster"
    assert "faster than the baseline" in perf_table.format_report(cmp)


def test_slower_within_factor_passes() -> None:
    base = synthetic()
    assert compare(base, scaled(base, METRIC, 1.49), 1.5).passed


def test_slower_fails_naming_the_metric() -> None:
    base = synthetic()
    cmp = compare(base, scaled(base, METRIC, 1.6), 1.5)
    assert not cmp.passed
    assert [r.metric for r in cmp.failures] == [METRIC]
    assert verdicts(cmp)[METRIC] == "SLOWER"
    report = perf_table.format_report(cmp)
    assert "perf-check FAILED" in report
    assert f"timing metric {METRIC} is 1.60x the baseline" in report


def test_missing_metrics_fail() -> None:
    base = synthetic()
    now = copy.deepcopy(base)
    del now["timing"][METRIC]
    del now["safety"]["paper-sine/apf"]["arrived"]
    cmp = compare(base, now, 1.5)
    assert {r.metric for r in cmp.failures} == {METRIC, "paper-sine/apf arrived"}
    assert all(r.verdict == "MISSING" for r in cmp.failures)
    assert f"timing metric {METRIC} is in the baseline but was not measured" in (
        perf_table.format_report(cmp)
    )


def test_new_metrics_pass() -> None:
    base = synthetic()
    now = copy.deepcopy(base)
    now["timing"]["cbf-new/centralized/dense-10/step"] = 1.0
    now["safety"]["paper-sine/cbf-new"] = dict(FIGURES)
    cmp = compare(base, now, 1.5)
    assert cmp.passed
    v = verdicts(cmp)
    assert v["cbf-new/centralized/dense-10/step"] == "new"
    assert v["paper-sine/cbf-new arrived"] == "new"


def test_safety_exact_on_the_same_environment() -> None:
    base = synthetic()
    now = copy.deepcopy(base)
    now["safety"]["paper-sine/apf"]["min_pair_distance_m"] += 5e-10
    assert compare(base, now, 1.5).passed
    now["safety"]["paper-sine/apf"]["min_pair_distance_m"] += 1e-6
    cmp = compare(base, now, 1.5)
    assert [r.metric for r in cmp.failures] == ["paper-sine/apf min_pair_distance_m"]
    assert "safety figure paper-sine/apf min_pair_distance_m changed" in cmp.failures[0].message
    assert "same environment" in cmp.failures[0].message


def test_safety_tolerances_on_another_environment() -> None:
    base = synthetic()
    now = copy.deepcopy(base)
    now["comparable"]["numpy"] = "2.3.0"
    fig = now["safety"]["paper-sine/apf"]
    fig["min_pair_distance_m"] += 0.04
    fig["min_boundary_distance_m"] -= 0.04
    fig["last_arrival_s"] += 0.4
    cmp = compare(base, now, 1.5)
    assert cmp.passed and not cmp.exact
    assert cmp.differences == {"numpy": ("2.4.6", "2.3.0")}
    assert "environment differs" in perf_table.format_report(cmp)
    for figure, delta in [
        ("min_pair_distance_m", 0.02),  # 0.06 in all
        ("last_arrival_s", 0.2),
        ("arrived", -1),
        ("violation_steps", 1),  # zero must stay zero
    ]:
        bad = copy.deepcopy(now)
        bad["safety"]["paper-sine/apf"][figure] += delta
        failed = [r.metric for r in compare(base, bad, 1.5).failures]
        assert failed == [f"paper-sine/apf {figure}"], figure


def test_violation_steps_relative_tolerance() -> None:
    base = synthetic()
    base["safety"]["paper-sine/apf"]["violation_steps"] = 40
    now = copy.deepcopy(base)
    now["comparable"]["machine"] = "arm64"
    now["safety"]["paper-sine/apf"]["violation_steps"] = 43
    assert compare(base, now, 1.5).passed
    now["safety"]["paper-sine/apf"]["violation_steps"] = 45
    assert not compare(base, now, 1.5).passed


def test_nan_figures() -> None:
    base = synthetic()
    base["safety"]["paper-sine/apf"]["last_arrival_s"] = None  # as JSON stores NaN
    now = copy.deepcopy(base)
    now["safety"]["paper-sine/apf"]["last_arrival_s"] = math.nan
    assert compare(base, now, 1.5).passed
    now["safety"]["paper-sine/apf"]["last_arrival_s"] = 20.0
    assert not compare(base, now, 1.5).passed


def test_factor_must_exceed_one() -> None:
    with pytest.raises(ValueError, match="factor"):
        compare(synthetic(), synthetic(), 1.0)


def test_report_table_columns() -> None:
    base = synthetic()
    report = perf_table.format_report(compare(base, scaled(base, METRIC, 1.1), 1.5), "b.json")
    header = next(line for line in report.splitlines() if line.startswith("metric"))
    assert header.split() == ["metric", "baseline", "now", "ratio", "verdict"]
    row = next(line for line in report.splitlines() if line.startswith(METRIC))
    assert row.split() == [METRIC, "0.5", "0.55", "1.10x", "ok"]
    assert "baseline: b.json" in report


# -- the baseline file ---------------------------------------------------------------
def test_baseline_round_trip(tmp_path: Path) -> None:
    base = synthetic()
    base["safety"]["paper-sine/apf"]["last_arrival_s"] = math.nan
    path = perf_baseline.write_measurement(tmp_path / "perf.json", base)
    loaded = perf_baseline.load_baseline(path)
    assert loaded["safety"]["paper-sine/apf"]["last_arrival_s"] is None
    assert compare(loaded, base, 1.5).passed


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{ not json", "is not valid JSON"),
        ("[1, 2]", "does not hold a JSON object"),
        ('{"version": 1}', "lacks 'environment'"),
    ],
)
def test_corrupt_baseline_is_a_clear_error(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "perf.json"
    path.write_text(text)
    with pytest.raises(BaselineError, match=match) as info:
        perf_baseline.load_baseline(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda b: b.update(version=99), "version 99"),
        (lambda b: b["timing"].update({METRIC: -1.0}), f"timing metric '{METRIC}'"),
        (lambda b: b["timing"].update({METRIC: "fast"}), "not a positive number"),
        (lambda b: b["safety"]["paper-sine/apf"].update(arrived="all"), "not a number"),
        (lambda b: b.update(safety=[]), "'safety' is not an object"),
    ],
)
def test_malformed_baseline_is_a_clear_error(tmp_path: Path, edit: Any, match: str) -> None:
    base = synthetic()
    edit(base)
    path = tmp_path / "perf.json"
    path.write_text(json.dumps(base))
    with pytest.raises(BaselineError, match=match) as info:
        perf_baseline.load_baseline(path)
    assert str(path) in str(info.value)


def test_missing_baseline_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "none.json"
    with pytest.raises(BaselineError, match="does not exist") as info:
        perf_baseline.load_baseline(path)
    assert str(path) in str(info.value) and "make perf-baseline" in str(info.value)


# -- CLI -------------------------------------------------------------------------
def test_cli_corrupt_baseline_exits_2_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "perf.json"
    path.write_text("{ truncated")
    assert cli.main(["perf-check", "--quick", "--baseline", str(path)]) == 2
    err = capsys.readouterr().err
    assert "tubebench: error: baseline file" in err and str(path) in err


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--factor", "1.0"], "--factor must exceed 1"), (["--repeats", "0"], "--repeats must be")],
)
def test_cli_bad_options_exit_2(
    args: list[str], match: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["perf-check", *args]) == 2
    assert match in capsys.readouterr().err


def test_cli_override_syntax(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["perf-check", "--controller-override", "apf"])
    assert info.value.code == 2
    assert "NAME=REGISTERED_NAME" in capsys.readouterr().err


def test_default_plan() -> None:
    full, quick = perf_check.default_plan(), perf_check.default_plan(quick=True)
    assert [b.name for b in full.timing] == [b.name for b in quick.timing]
    assert (full.states, full.horizon_s) == (quick.states, quick.horizon_s)
    assert quick.repeats < full.repeats
    assert perf_check.default_plan(repeats=3).repeats == 3
    names = [b.name for b in full.timing]
    assert len(set(names)) == len(names)
    assert "cbf-distributed[daqp]/distributed/dense-100/robot" in names
    with pytest.raises(ValueError, match="repeats"):
        perf_check.default_plan(repeats=0)


def test_default_plan_covers_the_compiled_paths() -> None:
    plan = perf_check.default_plan()
    compiled = {
        b.name: b
        for b in plan.timing
        if ("impl", "compiled") in b.params and b.mode not in LOOP_MODES
    }
    assert set(compiled) == {
        "apf[compiled]/centralized/dense-1000/step",
        "apf[compiled]/distributed/dense-200/robot",
        "cbf-distributed[daqp,compiled]/distributed/dense-100/robot",
    }
    assert {b.kind for b in compiled.values()} == {"numpy"}  # no interpreter in the call
    runs = [r.name for r in plan.safety]
    assert len(set(runs)) == len(runs)
    assert "paper-sine/seed-1/cbf-distributed[compiled]" in runs


def test_loop_metrics_time_the_runner_s_step(monkeypatch: pytest.MonkeyPatch) -> None:
    plan = perf_check.default_plan()
    loops = {b.name: b for b in plan.timing if b.mode in LOOP_MODES}
    assert {n: b.kind for n, b in loops.items()} == {
        "apf/loop-python/dense-5000/step": "mixed",
        "apf[compiled]/loop-compiled/dense-5000/step": "numpy",
    }
    sc = scenarios.get("dense", robots=30)
    ctrl = sc.controller("apf", impl="compiled")  # both loops can run it
    seen: list[runner.RunResult] = []
    real = runner.run

    def spy(*args: Any, **kwargs: Any) -> runner.RunResult:
        seen.append(real(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(runner, "run", spy)
    for mode, loop in LOOP_MODES.items():
        us = perf_loops.step_us(sc, ctrl, mode)
        res = seen[-1]
        assert res.metrics["loop"] == loop and res.metrics["steps"] == perf_loops.LOOP_STEPS
        assert us == pytest.approx(res.metrics["wall_s"] * 1e6 / perf_loops.LOOP_STEPS)
    # in a measurement: no states are recorded for a loop metric alone
    tiny = PerfPlan(
        timing=(TimingBench("apf", "loop-compiled", 30, "step", "numpy", (("impl", "compiled"),)),),
        safety=(),
        repeats=2,
    )
    lines: list[str] = []
    got = perf_check.measure_timing(tiny, log=lines.append)
    assert got["timing"]["apf/loop-compiled/dense-30/step"] > 0
    assert not any(line.startswith("recording") for line in lines)


def test_add_missing_keeps_the_baseline_and_adds_the_new_entries() -> None:
    plan = perf_check.default_plan()
    base = synthetic(**{b.name: 1.0 for b in plan.timing if "compiled" not in b.name})
    base["plan"] = {"timing": {}, "safety": {}}
    base["safety"] = {r.name: dict(FIGURES) for r in plan.safety if "compiled" not in r.name}
    todo = perf_check.missing_plan(plan, base)
    assert all("compiled" in b.name for b in todo.timing) and len(todo.timing) == 4
    assert [r.label for r in todo.safety] == ["compiled", "compiled"]
    added = synthetic(**{b.name: 0.002 for b in todo.timing})
    added["safety"] = {r.name: dict(FIGURES, arrived=19) for r in todo.safety}
    added.update(created="2026-01-01T00:00:00+00:00", plan=todo.describe())
    added["environment"] = {"commit": "abc"}
    added["calibration"] = {"python_ns": 1.0, "numpy_ns": 1.0, "mixed_ns": 1.0}
    merged = perf_baseline.merge_missing(base, added)
    assert merged["calibration"] == base["calibration"]  # the old entries' own
    assert {k: v for k, v in merged["timing"].items() if k in base["timing"]} == base["timing"]
    assert merged["timing"]["apf[compiled]/distributed/dense-200/robot"] == 0.002
    assert merged["safety"]["paper-sine/seed-1/apf[compiled]"]["arrived"] == 19
    assert set(merged["added_entries"]) == set(todo.describe()["timing"]) | {
        r.name for r in todo.safety
    }
    assert not perf_check.missing_plan(plan, merged).timing
    perf_baseline.validate(merged, "merged")


def test_cli_add_missing_needs_write_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["perf-check", "--quick", "--add-missing"]) == 2
    assert "--add-missing needs --write-baseline" in capsys.readouterr().err


def test_run_to_run_spread() -> None:
    runs = [synthetic(), scaled(synthetic(), METRIC, 1.2), scaled(synthetic(), METRIC, 0.9)]
    table = perf_table.run_to_run_spread(runs)
    row = next(line for line in table.splitlines() if line.startswith(METRIC))
    assert row.split() == [METRIC, "0.45", "0.5", "0.6", "1.333"]
    assert "worst max/min: 1.333" in table


# -- calibration -------------------------------------------------------------------
def test_calibration_normalizers() -> None:
    cal = calibration.measure(repeats=1)
    assert cal.python_ns > 0 and cal.numpy_ns > 0
    assert cal.normalizer("mixed") == pytest.approx(math.sqrt(cal.python_ns * cal.numpy_ns))
    assert cal.normalizer("python") == cal.python_ns
    with pytest.raises(ValueError, match="unknown calibration kind"):
        cal.normalizer("gpu")
    # fixed work: the yardstick's own result, pinned, so that a changed workload (which
    # would shift every normalized figure against the baselines) fails here
    assert calibration.python_workload() == pytest.approx(527.5726260534389, rel=1e-9)
    assert calibration.python_workload(50) == pytest.approx(2.105351231525905, rel=1e-9)
    assert calibration.NumpyWorkload()() == pytest.approx(3175.2274065218976, rel=1e-9)
    med = calibration.median_of([cal, calibration.Calibration(1.0, 1.0), cal])
    assert med == cal


# -- the check can fail -------------------------------------------------------------
SLOWDOWN_EXTRA = 2.0  # busy-wait twice the call's own duration: the call takes 3x


def _busy_wait(ns: int) -> None:
    end = time.perf_counter_ns() + ns
    while time.perf_counter_ns() < end:
        pass


def slowed(base_name: str) -> type[controllers.Controller]:
    """A subclass of controller ``base_name`` whose calls take 3x as long, results unchanged.

    Each public call runs once, as in the original (a warm-started solve is never
    repeated), then busy-waits twice its own duration.
    """
    base = controllers.get_class(base_name)

    class Slowed(base):  # type: ignore[valid-type,misc]
        name = f"slow-{base_name}"

        def velocities(self, *args: Any, **kwargs: Any) -> np.ndarray:
            t0 = time.perf_counter_ns()
            out = super().velocities(*args, **kwargs)
            _busy_wait(int(SLOWDOWN_EXTRA * (time.perf_counter_ns() - t0)))
            return out

        def velocity_one(self, *args: Any, **kwargs: Any) -> np.ndarray:
            t0 = time.perf_counter_ns()
            out = super().velocity_one(*args, **kwargs)
            _busy_wait(int(SLOWDOWN_EXTRA * (time.perf_counter_ns() - t0)))
            return out

    return Slowed


TINY = PerfPlan(
    timing=(
        TimingBench("apf", "centralized", 40, "step", "mixed"),
        TimingBench("apf", "distributed", 40, "robot", "python"),
        TimingBench("cbf-distributed", "distributed", 20, "robot", "python"),
    ),
    safety=(SafetyRun("apf", seed=1, t_max=2.0),),
    states=4,
    horizon_s=1.0,
    warmup=1,
    repeats=5,
)


@pytest.mark.slow
def test_check_fails_on_an_injected_slowdown(tmp_path: Path) -> None:
    baseline = tmp_path / "perf.json"
    perf_check.write_baseline(TINY, baseline, out=io.StringIO())

    # the unchanged code passes against its own baseline
    out = io.StringIO()
    assert perf_check.run(TINY, baseline, factor=2.0, out=out) == 0, out.getvalue()
    assert "perf-check passed" in out.getvalue()

    controllers.register("slow-apf", slowed("apf"))
    try:
        out = io.StringIO()
        code = perf_check.run(TINY, baseline, factor=2.0, overrides={"apf": "slow-apf"}, out=out)
    finally:
        controllers.unregister("slow-apf")
    report = out.getvalue()
    assert code == 1, report
    failed = {line.split()[2] for line in report.splitlines() if line.startswith("  timing metric")}
    assert failed == {"apf/centralized/dense-40/step", "apf/distributed/dense-40/robot"}, report
    assert "note: controllers overridden: apf -> slow-apf" in report
    # the wrapper changed no result: the safety figures are the same, exactly
    safety = [line for line in report.splitlines() if line.startswith("paper-sine/")]
    assert len(safety) == len(perf_compare.SAFETY_METRICS)
    assert all(line.split()[-1] == "same" for line in safety), report
