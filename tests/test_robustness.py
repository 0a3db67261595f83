"""The robustness sweep (bench.robustness, bench.robustness.summary, tubebench robustness)."""

from __future__ import annotations

import math
import re

import pandas as pd
import pytest

from bench import cli, files, robustness
from bench.intervals import clopper_pearson
from bench.report.robustness import robustness_section
from bench.robustness import RobustnessCell, RobustnessPlan
from bench.robustness.summary import classify, margin_table, summarize
from bench.sim.robots import IDEAL, RobotModel
from bench.tables import schema, table_file

AXIS_OF = {
    "sensing-noise": RobotModel(sensing_noise_m=0.02),
    "sensing-noise/per-observer": RobotModel(sensing_noise_m=0.01, noise_model="per-observer"),
    "latency": RobotModel(latency_s=0.05),
    "dropout": RobotModel(dropout=0.3),
    "tau": RobotModel(robot_model="first-order", tau_s=0.1),
    "a-max": RobotModel(robot_model="double", a_max_mps2=5.0),
}


def _row(model: RobotModel, dt: float = 0.01, **measures) -> dict:
    row = {
        "scenario": "tello-lab",
        "controller": "cbf-central",
        "solver": "osqp",
        "relax": "none",
        "gamma_m": 5.0,
        "gamma_t": 5.0,
        "margin": 0.0,
        "pairs": "neighbours",
        **model.settings(dt),
        "dt": dt,
        "seed": 0,
    }
    for col in schema.ROBUSTNESS.measures:
        row[col] = 0
    row.update(arrived=6, total=6, last_arrival_s=16.0, chatter_mps2=1.0)
    row.update(min_pair_margin_m=0.05, min_boundary_margin_m=0.01, progress_speed_mps=0.5)
    row.update(stalled=False, timeout=False, commit="c", host="h", timestamp="t")
    row.update(measures)
    return row


def _frame(rows: list[dict]) -> pd.DataFrame:
    return schema.normalize(pd.DataFrame(rows), schema.ROBUSTNESS)


def test_each_row_belongs_to_the_axis_of_its_one_disturbance():
    rows = [_row(IDEAL), _row(RobotModel(control_period_s=0.05))]
    rows += [_row(IDEAL, dt=0.001), _row(RobotModel(control_period_s=0.01), dt=0.001)]
    rows += [_row(m) for m in AXIS_OF.values()]
    rows.append(_row(RobotModel(sensing_noise_m=0.01, latency_s=0.02)))
    out = classify(_frame(rows))
    assert out["axis"].tolist() == [
        "ideal",
        "control-period",
        "control-period",
        "control-period",
        *AXIS_OF,
        "combined",
    ]
    assert out["level"].tolist()[:9] == [0.0, 0.05, 0.001, 0.01, 0.02, 0.01, 0.05, 0.3, 0.1]
    assert out["level"].iloc[9] == 5.0 and math.isnan(out["level"].iloc[10])


def test_success_needs_every_arrival_and_no_violation():
    rows = [_row(AXIS_OF["latency"], seed=s) for s in range(4)]
    rows[1]["violation_steps"] = 3
    rows[2]["arrived"] = 5
    s = summarize(_frame(rows)).iloc[0]
    assert (s["axis"], s["seeds"], s["successes"], s["violation_runs"]) == ("latency", 4, 2, 1)
    assert (s["success_low"], s["success_high"]) == pytest.approx(clopper_pearson(2, 4))
    assert s["all_arrived"] == 3 and s["chatter_rate_mps2"] == pytest.approx(1.0)


def test_margin_table_finds_the_smallest_clean_margin_and_its_cost():
    rows = []
    for delta, bad, last in ((0.0, 2, 16.0), (0.01, 1, 16.5), (0.02, 0, 17.5), (0.04, 0, 19.0)):
        for seed in range(3):
            rows.append(
                _row(
                    AXIS_OF["latency"],
                    seed=seed,
                    margin=delta,
                    violation_steps=5 if seed < bad else 0,
                    last_arrival_s=last,
                )
            )
    apf = _row(AXIS_OF["latency"], controller="apf", solver="-", relax="-", margin=math.nan)
    rows.append({**apf, "gamma_m": math.nan, "gamma_t": math.nan, "last_arrival_s": 21.0})
    table = margin_table(summarize(_frame(rows)))
    assert len(table) == 1
    r = table.iloc[0]
    assert r["delta_star"] == 0.02 and r["cost_s"] == pytest.approx(1.5)
    assert r["violation_runs_at_0"] == 2 and r["apf_last_arrival_s"] == 21.0
    assert r["apf_successes"] == 1


def _done(cells: list[RobustnessCell], violating: set[float]) -> pd.DataFrame:
    rows = [{**_row(IDEAL), **c.key()} for c in cells]
    for row, c in zip(rows, cells, strict=True):
        row["violation_steps"] = 4 if (c.margin or 0.0) in violating else 0
    return _frame(rows)


def test_margin_search_rounds_try_margins_in_order_and_stop_at_a_clean_one():
    plan = RobustnessPlan(
        scenarios=("tello-lab",),
        controllers=("apf", "cbf-central"),
        relax=("none",),
        levels={"latency": (0.05,)},
        seeds=2,
        margins=(0.01, 0.02, 0.04),
    )
    axis_cells = robustness.robustness_cells(plan)
    assert {(c.controller, c.robot.latency_s) for c in axis_cells} == {
        ("apf", 0.0),
        ("apf", 0.05),
        ("cbf-central", 0.0),
        ("cbf-central", 0.05),
    }
    done = _done(axis_cells, violating={0.0})
    first = robustness.margin_cells(plan, done)
    assert {c.margin for c in first} == {0.01} and len(first) == 4  # two points x two seeds
    done = pd.concat([done, _done(first, violating={0.01})])
    second = robustness.margin_cells(plan, done)
    assert {c.margin for c in second} == {0.02}
    done = pd.concat([done, _done(second, violating=set())])
    assert robustness.margin_cells(plan, done) == []
    clean = _done(axis_cells, violating=set())
    assert robustness.margin_cells(plan, clean) == []  # margin 0 already free of violations


def test_margins_a_scenario_refuses_end_the_search():
    plan = RobustnessPlan(
        scenarios=("tello-lab",),
        controllers=("cbf-central",),
        relax=("none",),
        levels={"latency": (0.05,)},
        seeds=1,
        margins=(0.01, 0.15),  # 2 (r_s + 0.15) = 0.7 m > the 0.6 m neighbour radius
    )
    cells = robustness.robustness_cells(plan)
    done = _done(cells, violating={0.0})
    done = pd.concat([done, _done(robustness.margin_cells(plan, done), violating={0.01})])
    assert robustness.margin_cells(plan, done) == []


def test_robustness_command_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["robustness", "--scenarios", "tello-lab", "--controllers", "apf,cbf-central"]
    args += ["--relax", "none", "--latency", "0.05", "--control-period", "0.02"]
    args += ["--fine-dt", "0.01", "--seeds", "1", "--t-max", "1", "--jobs", "1"]
    args += ["--no-progress", "--out", str(out)]
    assert cli.main(args) == 0
    df = table_file.read(out / "robustness.csv", schema.ROBUSTNESS)
    assert len(df) == 6 and set(df["latency_s"]) == {0.0, 0.05}
    summary = pd.read_csv(out / "robustness_summary.csv")
    assert set(summary["axis"]) == {"ideal", "latency", "control-period"}
    assert (out / "figures" / "robustness.png").stat().st_size > 10_000
    text = robustness_section(out)
    assert "Where each configuration first fails" in text and "latency tau_d [s]" in text
    capsys.readouterr()
    assert cli.main(args) == 0
    assert "0 cells run, 6 already there" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "option"),
    [
        (["--dropout", "1.5"], "--dropout"),
        (["--sensing-noise", "-0.1"], "--sensing-noise"),
        (["--a-max", "0"], "--a-max"),
        (["--margins", "-0.01"], "--margins"),
    ],
)
def test_robustness_rejects_bad_levels(extra, option, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["robustness", *extra])
    assert exc.value.code == 2 and option in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "option"),
    [(["--latency", "0.015"], "--latency"), (["--control-period", "0.0015"], "--control-period")],
)
def test_robustness_checks_multiples_of_dt_before_any_run(extra, option, tmp_path, capsys):
    code = cli.main(
        ["robustness", "--scenarios", "tello-lab", *extra, "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and option in err[-1] and not (tmp_path / "o").exists()


def test_per_observer_noise_leaves_cbf_central_out():
    plan = RobustnessPlan(
        scenarios=("tello-lab",),
        controllers=("apf", "cbf-central"),
        relax=("none",),
        levels={"sensing-noise": (0.01,)},
        noise_model="per-observer",
        seeds=1,
    )
    noisy = [c for c in robustness.robustness_cells(plan) if c.robot.sensing_noise_m > 0]
    assert {c.controller for c in noisy} == {"apf"}
    assert robustness.left_out(plan) == ["cbf-central at sensing noise 0.01 m"]


# -- three-dimensional scenarios (METHODS.md 2.10, 3.1) ---------------------------------------
def test_robustness_command_runs_a_3d_scenario(tmp_path, capsys):
    """`tubebench robustness --scenarios helix-3d`: rows for every model, the summary, the
    figure and REPORT.md's section with its 3-D note."""
    out = tmp_path / "r3"
    args = ["robustness", "--scenarios", "helix-3d", "--controllers", "apf"]
    args += ["--sensing-noise", "0.01", "--dropout", "0.2", "--a-max", "5", "--tau", "0.1"]
    args += ["--seeds", "1", "--t-max", "0.3", "--jobs", "1", "--no-progress", "--out", str(out)]
    assert cli.main(args) == 0
    df = table_file.read(out / "robustness.csv", schema.ROBUSTNESS)
    assert len(df) == 5 and set(df["scenario"]) == {"helix-3d"}
    assert set(df["robot_model"]) == {"single", "double", "first-order"}
    assert (df["path_length_m"] > 0).all()
    summary = pd.read_csv(out / "robustness_summary.csv")
    assert set(summary["axis"]) == {"ideal", "sensing-noise", "dropout", "a-max", "tau"}
    assert (out / "figures" / "robustness.png").stat().st_size > 10_000
    text = robustness_section(out)
    assert "| helix-3d | apf" in text and "`helix-3d` is three-dimensional" in text


def test_report_and_figure_take_2d_and_3d_scenarios_together(tmp_path):
    from bench.report import robustness_figure
    from bench.report.robustness import three_d_scenarios

    rows = []
    for scen in ("tello-lab", "helix-3d"):
        for model in (IDEAL, AXIS_OF["latency"], AXIS_OF["a-max"]):
            rows.append({**_row(model), "scenario": scen, "controller": "apf", "relax": "-"})
    df = _frame(rows)
    assert three_d_scenarios(["tello-lab", "helix-3d", "no-such-scenario"]) == ["helix-3d"]
    summary = summarize(df)
    written = robustness_figure.write_figures(summary, tmp_path)
    names = sorted(p.name for p in written)
    assert names == ["robustness-helix-3d.png", "robustness-tello-lab.png", "robustness.png"]
    fig = robustness_figure.robustness_figure(summary)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "apf, helix-3d (3-D)" in labels and "apf, tello-lab" in labels
    files.write_csv(tmp_path / "robustness.csv", schema.sort(df, schema.ROBUSTNESS))
    text = robustness_section(tmp_path)
    assert re.search(r"\| helix-3d +\| apf", text) and re.search(r"\| tello-lab +\| apf", text)
    assert "`helix-3d` is three-dimensional" in text and "`tello-lab`" not in text
