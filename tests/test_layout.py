"""The tree of docs/ARCHITECTURE.md: the import paths users know, the top level of bench/,
the size of a module. The layers themselves are checked by lint-imports (make lint)."""

from __future__ import annotations

import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP_LEVEL_MAX = 10  # modules of bench/ besides __init__, __main__ and cli
LINES_MAX = 450


def test_the_import_paths_users_know_read_through_to_bench_sim():
    from bench import runner, scenarios
    from bench.sim import runner as sim_runner
    from bench.sim import scenarios as sim_scenarios

    assert scenarios.get is sim_scenarios.get and scenarios.names is sim_scenarios.names
    assert scenarios.Scenario is sim_scenarios.Scenario
    assert scenarios.ScenarioError is sim_scenarios.ScenarioError
    assert runner.run is sim_runner.run and runner.RunResult is sim_runner.RunResult
    assert "get" in dir(scenarios) and "run" in dir(runner)
    assert callable(importlib.import_module("bench.claims").evaluate)


def test_bench_top_level_holds_at_most_ten_modules():
    top = sorted(p.stem for p in (ROOT / "bench").glob("*.py"))
    rest = [m for m in top if m not in ("__init__", "__main__", "cli")]
    assert len(rest) <= TOP_LEVEL_MAX, rest
    assert "io" not in top  # the file writers do not shadow the standard library's io


def test_no_module_is_longer_than_the_limit():
    long = {
        str(p.relative_to(ROOT)): n
        for pkg in ("tube", "controllers", "bench")
        for p in sorted((ROOT / pkg).rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > LINES_MAX
    }
    assert not long, long
