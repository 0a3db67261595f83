"""The ``simulate`` and ``list`` commands, run as the real ``python -m bench`` process."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import cli, files
from bench.commands import simulate
from bench.commands.parsers import controller_params, param
from bench.sim import metrics

ROOT = Path(__file__).resolve().parents[1]


def tubebench(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_param_values_are_parsed():
    items = ["k2=2", "gamma_m=0.5", "warm=false", "solver=osqp"]
    assert controller_params([param(i) for i in items], ["apf"])["apf"] == {
        "k2": 2,
        "gamma_m": 0.5,
        "warm": False,
        "solver": "osqp",
    }
    with pytest.raises(argparse.ArgumentTypeError, match="KEY=VALUE"):
        param("k2")


def test_named_options_are_passed_only_when_given():
    parser = simulate.add_parser(argparse.ArgumentParser().add_subparsers())
    args = parser.parse_args(["--scenario", "x", "--controller", "y", "--param", "gamma_m=1"])
    assert simulate.controller_params(args) == {"gamma_m": 1}
    args = parser.parse_args(
        [
            "--scenario",
            "x",
            "--controller",
            "y",
            "--gamma-m",
            "2",
            "--relax",
            "l1",
            "--cbf-sense",
            "1.5",
            "--solver",
            "daqp",
            "--gamma-t",
            "3",
        ]
    )
    assert simulate.controller_params(args) == {
        "gamma_m": 2.0,
        "relax": "l1",
        "cbf_sense": 1.5,
        "solver": "daqp",
        "gamma_t": 3.0,
    }


@pytest.mark.slow
def test_simulate_writes_metrics_steps_figures_and_trajectory(tmp_path):
    out = tmp_path / "run"
    proc = tubebench(
        "simulate",
        "--scenario",
        "tello-lab",
        "--controller",
        "apf",
        "--t-max",
        "3",
        "--out",
        str(out),
        "--save-trajectory",
        "--seed",
        "1",
    )
    assert proc.returncode == 0, proc.stderr
    assert "min pair distance [m]" in proc.stdout and f"wrote {out}/" in proc.stdout
    m = json.loads((out / "metrics.json").read_text())
    steps = pd.read_csv(out / "steps.csv")
    assert list(steps.columns) == list(metrics.STEP_COLUMNS)
    assert len(steps) == m["steps"] + 1 == 301 and m["timeout"]  # 0.5 m/s: none arrive in 3 s
    assert m["scenario"] == "tello-lab" and m["controller"] == "apf" and m["seed"] == 1
    assert m["robots"] == 6 and m["arrived"] == 0 and m["t_max_s"] == 3.0
    assert m["min_pair_distance_m"] == pytest.approx(steps["min_pair_distance_m"].min(), abs=0)
    assert m["min_boundary_distance_m"] == steps["min_boundary_distance_m"].min()
    assert m["violation_steps"] == 0
    for key in ("call_median_us", "sense_median_us", "chatter_mps2", "path_length_m"):
        assert m[key] > 0
    with np.load(out / "trajectory.npz") as z:
        assert z["positions"].shape == (301, 6, 2) and z["times_s"][-1] == pytest.approx(3.0)
    for name in ("distances.png", "snapshots.png"):
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_reports_input_errors(tmp_path, capsys):
    # in-process (bench.cli.main is what ``python -m bench`` runs): errors exit 2, write nothing
    code = cli.main(
        ["simulate", "--scenario", "nope", "--controller", "apf", "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "tubebench: error: unknown scenario 'nope'; known: paper-sine" in err
    args = ["simulate", "--scenario", "tello-lab", "--controller", "apf", "--robots", "5"]
    assert cli.main([*args, "--out", str(tmp_path)]) == 2
    assert "has no parameter robots" in capsys.readouterr().err
    assert cli.main(["simulate", "--scenario", "tello-lab", "--controller", "nope"]) == 2
    assert "unknown controller 'nope'; available: apf" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("argv", "states"),
    [
        (["--scenario", "examples/scenario.toml"], 4001),  # the file's t_max 40 s, dt 0.01 s
        (["--scenario", "examples/scenario.toml", "--t-max", "2", "--dt", "0.02"], 101),
        (["--scenario", "examples/scenario.toml", "--no-figures"], 0),
        (["--scenario", "dense", "--robots", "50"], 12001),  # the family's 120 s
        (["--scenario", "dense", "--robots", "50", "--t-max", "20"], 2001),
    ],
)
def test_the_memory_estimate_counts_the_runs_own_steps(argv, states, monkeypatch, tmp_path):
    """simulate resolves dt and t_max once (``scenario_checks.run_steps``): the memory check
    counts the steps of the scenario's own dt and t_max, with --dt and --t-max over them."""
    from bench.sim import memory, runner

    seen: list[int] = []
    runs: list[tuple[float, float]] = []

    def check(scenario, robots, densities=None, recorded_states=0, what=""):
        seen.append(recorded_states)

    class RunStoppedError(Exception):
        pass

    def stop(sc, ctrl, **kw):
        runs.append((kw["dt"], kw["t_max"]))
        raise RunStoppedError  # the run itself is not needed

    monkeypatch.setattr(memory, "check", check)
    monkeypatch.setattr(runner, "run", stop)
    parser = simulate.add_parser(argparse.ArgumentParser().add_subparsers())
    args = parser.parse_args([*argv, "--controller", "apf", "--out", str(tmp_path / "s")])
    with pytest.raises(RunStoppedError):
        simulate.run(args)
    assert seen == [states]
    dt, t_max = runs[0]  # the runner is given the same resolved dt and t_max
    assert states in (0, round(t_max / dt) + 1)


def test_list_shows_scenarios_and_controllers(capsys):
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    paper = next(line for line in lines if line.startswith("paper-sine"))
    assert " 20 " in paper
    assert any(line.startswith("dense") for line in lines)
    apf = next(line for line in lines if line.startswith("apf"))
    assert "centralized" in apf and "distributed" in apf


def test_help_lists_simulate_and_list():
    proc = tubebench("--help")
    assert proc.returncode == 0 and "simulate" in proc.stdout and "list" in proc.stdout
    proc = tubebench("simulate", "--help")
    assert "--save-trajectory" in proc.stdout and "metrics.json" in proc.stdout


def test_io_writes_atomically(tmp_path):
    target = tmp_path / "deep" / "m.json"
    files.write_json(target, {"a": np.float64(1.5), "b": float("nan"), "c": np.arange(2)})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": None, "c": [0, 1]}
    files.write_csv(target.with_suffix(".csv"), pd.DataFrame({"x_m": [0.1, 1 / 3]}))
    assert pd.read_csv(target.with_suffix(".csv"))["x_m"].tolist() == [0.1, 1 / 3]  # round trip
    files.write_json(target, {"a": 2})  # replaced whole, no temporary files left behind
    assert files.read_json(target) == {"a": 2}
    assert sorted(p.name for p in target.parent.iterdir()) == ["m.csv", "m.json"]
