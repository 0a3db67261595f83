"""The robot and sensing options of ``simulate`` and ``safety`` (bench.commands.common_args)."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from bench import cli
from bench.tables import schema, table_file


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--sensing-noise", "-0.01"], "--sensing-noise"),
        (["--dropout", "1.5"], "--dropout"),
        (["--dropout", "-0.2"], "--dropout"),
        (["--control-period", "0"], "--control-period"),
        (["--latency", "-1"], "--latency"),
        (["--tau", "-0.1"], "--tau"),
        (["--a-max", "0"], "--a-max"),
        (["--a-max", "-3"], "--a-max"),
        (["--noise-model", "each"], "--noise-model"),
        (["--robot-model", "triple"], "--robot-model"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "safety"])
def test_bad_values_are_one_line_errors_naming_the_option(command, args, option, capsys):
    base = ["--scenario", "tello-lab", "--controller", "apf"] if command == "simulate" else []
    with pytest.raises(SystemExit) as exc:
        cli.main([command, *base, *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and option in err[-1] and "Traceback" not in "".join(err)


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--control-period", "0.015"], "--control-period"),
        (["--latency", "0.025"], "--latency"),
        (["--tau", "0.1"], "--tau"),  # single has no lag
        (["--robot-model", "first-order", "--a-max", "3"], "--a-max"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "safety"])
def test_inconsistent_values_fail_before_any_run(command, args, option, capsys, tmp_path):
    if command == "simulate":
        base = ["--scenario", "tello-lab", "--controller", "apf"]
    else:
        base = ["--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "1"]
    code = cli.main([command, *base, *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and option in err[0] and err[0].startswith("tubebench:")
    assert not (tmp_path / "out").exists()


def test_per_observer_noise_is_refused_for_cbf_central(capsys, tmp_path):
    code = cli.main(
        ["simulate", "--scenario", "tello-lab", "--controller", "cbf-central"]
        + ["--sensing-noise", "0.01", "--noise-model", "per-observer", "--out", str(tmp_path)]
    )
    assert code == 2 and "per-observer needs a distributed call" in capsys.readouterr().err


def test_simulate_and_safety_record_the_model(tmp_path, capsys):
    model = ["--sensing-noise", "0.01", "--latency", "0.02", "--dropout", "0.1"]
    model += ["--control-period", "0.02", "--robot-model", "double", "--tau", "0.05"]
    model += ["--a-max", "4", "--seed", "0"]
    out = tmp_path / "sim"
    code = cli.main(
        ["simulate", "--scenario", "tello-lab", "--controller", "apf", "--t-max", "0.5"]
        + [*model, "--no-figures", "--out", str(out)]
    )
    assert code == 0 and "double, sigma 0.01 m (shared)" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert (m["sensing_noise_m"], m["latency_s"], m["dropout"]) == (0.01, 0.02, 0.1)
    assert (m["control_period_s"], m["robot_model"], m["tau_s"], m["a_max_mps2"]) == (
        0.02,
        "double",
        0.05,
        4.0,
    )
    code = cli.main(
        ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "1"]
        + ["--t-max", "0.5", "--sensing-noise", "0.01", "--jobs", "1", "--no-progress"]
        + ["--out", str(tmp_path / "s")]
    )
    df = table_file.read(tmp_path / "s" / "safety.csv", schema.SAFETY)
    assert code == 0 and df["sensing_noise_m"].tolist() == [0.01]
    assert df["control_period_s"].isna().all() and df["robot_model"].tolist() == ["single"]


def test_a_file_from_before_the_robot_models_reads_as_the_ideal_robot(tmp_path):
    assert (
        cli.main(
            ["safety", "--scenarios", "tello-lab", "--controllers", "apf,cbf-central"]
            + ["--seeds", "1", "--t-max", "0.2", "--jobs", "1", "--no-progress"]
            + ["--out", str(tmp_path)]
        )
        == 0
    )
    csv = tmp_path / "safety.csv"
    old = pd.read_csv(csv, dtype=str, keep_default_na=False)
    old = old.drop(columns=[*schema.ROBOT_COLUMNS, "margin"]).assign(schema_version="4")
    old.to_csv(csv, index=False)
    df = table_file.read(csv, schema.SAFETY)
    assert (df["robot_model"] == "single").all() and (df["sensing_noise_m"] == 0).all()
    assert df["control_period_s"].isna().all() and df["margin"].isna().all()
    assert (df["a_max_mps2"] == math.inf).all()
