"""bench.safety.apf_forms (the two APF forms' runs over seeds and apf-panel's grid) and
bench.report.apf_forms (their tables)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from bench.intervals import t_interval
from bench.report import apf_forms as report
from bench.report.markdown import fmt
from bench.safety import apf_forms
from bench.sim import runner


def row(controller, seed=0, arrived=20, violations=0, **kw):
    base = {
        "scenario": "paper-sine",
        "controller": controller,
        "impl": "compiled",
        "seed": seed,
        "back_cap": math.nan,
        "k3": math.nan,
        "robots": 20,
        "arrived": arrived,
        "status": "arrived",
        "first_arrival_s": 12.345,
        "mean_arrival_s": 20.0,
        "last_arrival_s": 31.14,
        "min_pair_margin_m": 0.165,
        "min_boundary_margin_m": -0.011 if violations else 0.1,
        "violation_steps": violations,
        "max_penetration_m": 0.011 if violations else 0.0,
        "chatter_mps2": 2.05,
        "call_median_us": 1061.6,
        "loop": "compiled",
        "dirl_fail": 0.032 if controller == "apf-panel" else math.nan,
        "dirr_fail": 0.014 if controller == "apf-panel" else math.nan,
        "distributed_call_us": 35.0 if seed == 0 else math.nan,
        "promise": arrived == 20 and violations == 0,
    }
    return {**base, **kw}


def cells(text, first):
    for line in text.splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if c[: len(first)] == first:
            return c
    raise AssertionError(f"no row {first} in\n{text}")


def test_the_forms_table_reads_over_seeds():
    steps = [10, 20, 30, 70]
    rows = [row("apf", seed=k) for k in range(4)]
    rows += [row("apf-panel", seed=k, violations=n) for k, n in enumerate(steps)]
    rows.append(row("apf-panel", seed=0, arrived=19, back_cap=1.2, violations=0))  # grid row
    text = report.table(rows)
    mean, lo, hi, n = t_interval(steps)
    panel = cells(text, ["paper-sine", "apf-panel", "compiled"])
    assert panel[3] == "4" and panel[4] == "4/4"  # the grid row is not a default-settings run
    assert lo < 0  # the t interval of these counts reaches below 0; the table clips it
    assert panel[5] == f"{fmt(mean)} [0, {fmt(hi)}]" and mean < hi
    assert panel[6] == "4/4" and panel[-1] == "0/4" and panel[-2] == "35"
    apf = cells(text, ["paper-sine", "apf", "compiled"])
    assert apf[5] == "0 [0, 0]" and apf[6] == "0/4" and apf[-1] == "4/4"
    assert report.seeds_of(rows) == 4


def test_one_seed_gives_its_count_and_no_interval():
    text = report.table([row("apf-panel", violations=231)])
    assert cells(text, ["paper-sine", "apf-panel"])[5] == "231"


def test_a_file_from_before_the_seed_columns_still_reads():
    old = {k: v for k, v in row("apf-panel", violations=5).items() if k not in ("impl", "seed")}
    old.pop("back_cap")
    assert cells(report.table([old]), ["paper-sine", "apf-panel", "python"])[5] == "5"


def test_the_grid_table_per_cap_and_gain():
    rows = [row("apf-panel", seed=0, violations=3)]  # default settings: not in the grid
    assert report.grid_table(rows) is None
    for cap, share in ((4.8, 0.05), (1.2, 0.98)):
        for k3 in (10.0, 1.0):
            for seed, n in enumerate((0, 2, 4)):
                rows.append(
                    row("apf-panel", seed=seed, back_cap=cap, k3=k3, violations=n, dirl_fail=share)
                )
    text = report.grid_table(rows)
    lines = [x for x in text.splitlines() if x.startswith("| paper-sine")]
    assert [ln.split("|")[2].strip() for ln in lines] == ["1.2", "1.2", "4.8", "4.8"]
    first = cells(text, ["paper-sine", "1.2", "1"])
    assert first[3] == "98" and first[5] == "3" and first[8] == "2/3"
    mean, lo, hi, _ = t_interval([0, 2, 4])
    assert first[6] == f"{fmt(mean)} [0, {fmt(hi)}]"


def test_mean_ci_clips_at_the_figure_s_floor_only():
    one_in_eight = [0, 0, 0, 1, 0, 0, 0, 0]
    assert report.mean_ci(one_in_eight) == "0.125 [0, 0.421]"
    mean, lo, hi, _ = t_interval([-1.0, 1.0, 2.0])
    assert report.mean_ci([-1.0, 1.0, 2.0], floor=None) == f"{fmt(mean)} [{fmt(lo)}, {fmt(hi)}]"
    assert report.mean_ci([5.0, 6.0, 7.0]) == "6 [3.52, 8.48]"  # away from 0: unchanged


def test_planned_runs_and_their_keys():
    runs = apf_forms.planned_runs(["paper-sine", "tello-lab"], 3, "compiled", (1.2, 2.4), (1.0,), 2)
    assert len(runs) == 2 * 2 * 3 + 2 * 2 * 1 * 2
    assert sum(r.time_distributed for r in runs) == 4  # seed 0 of each form and scenario
    assert len({r.key() for r in runs}) == len(runs)
    grid = [r for r in runs if r.back_cap is not None]
    assert all(r.controller == "apf-panel" and r.params()["back_cap"] in (1.2, 2.4) for r in grid)
    # a row's key is its run's: NaN cap and k3 read as a run without them
    assert (
        apf_forms.key_of(row("apf", seed=2))
        == apf_forms.FormRun("paper-sine", "apf", 2, "compiled").key()
    )
    assert apf_forms.cost_order(runs)[0].controller == "apf-panel"


def test_run_all_saves_each_run_and_resumes(tmp_path, monkeypatch):
    runs = apf_forms.planned_runs(["paper-sine"], 2, "python")
    calls = []

    def fake(run, t_max=None):
        calls.append(run.key())
        if run.controller == "apf" and run.seed == 1 and len(calls) < 5:
            raise RuntimeError("boom")
        return row(run.controller, seed=run.seed, impl=run.impl)

    monkeypatch.setattr(apf_forms, "measure", fake)
    out = tmp_path / "apf_forms.csv"
    first = apf_forms.run_all(runs, out)
    assert first["runs"] == 3 and first["kept"] == 0
    assert len(first["failed"]) == 1 and "boom" in first["failed"][0]
    assert len(pd.read_csv(out)) == 3
    second = apf_forms.run_all(runs, out)
    assert second == {"runs": 1, "kept": 3, "failed": []}
    frame = pd.read_csv(out)  # in the plan's order, whatever order the runs ended in
    assert [apf_forms.key_of(r) for r in frame.to_dict("records")] == [r.key() for r in runs]
    assert apf_forms.run_all(runs, out)["runs"] == 0 and len(calls) == 5


def test_distributed_timing_replays_recorded_states(tiny):
    sc = tiny()
    ctrl = sc.controller("apf")
    res = runner.run(sc, ctrl, t_max=0.5, record_trajectory=True)
    us = apf_forms.distributed_call_us(ctrl, res.trajectory, sc.v_max, states=5)
    assert np.isfinite(us) and us > 0
    empty = np.full((3, 3, 2), np.nan)
    assert math.isnan(apf_forms.distributed_call_us(ctrl, empty, sc.v_max))


@pytest.mark.slow
def test_a_measured_run_has_its_dir_shares_and_seed():
    got = apf_forms.measure(
        apf_forms.FormRun("paper-sine", "apf-panel", 1, "compiled", back_cap=1.2), t_max=0.5
    )
    assert got["seed"] == 1 and got["back_cap"] == 1.2 and math.isnan(got["k3"])
    assert 0.5 < got["dirl_fail"] <= 1 and 0.5 < got["dirr_fail"] <= 1  # short panels fail
    assert math.isnan(got["distributed_call_us"]) and got["loop"] == "compiled"
    apf = apf_forms.measure(apf_forms.FormRun("paper-sine", "apf", 0, "python"), t_max=0.2)
    assert math.isnan(apf["dirl_fail"]) and math.isnan(apf["k3"])


def test_run_all_moves_a_file_of_the_one_run_format_aside(tmp_path, monkeypatch):
    out = tmp_path / "apf_forms.csv"
    old = {k: v for k, v in row("apf").items() if k not in ("impl", "seed", "back_cap", "k3")}
    pd.DataFrame([old]).to_csv(out, index=False)
    monkeypatch.setattr(apf_forms, "measure", lambda run, t_max=None: row(run.controller))
    runs = apf_forms.planned_runs(["paper-sine"], 1, "compiled")
    assert apf_forms.run_all(runs, out) == {"runs": 2, "kept": 0, "failed": []}
    assert len(list(tmp_path.glob("apf_forms.csv.bak-*"))) == 1 and len(pd.read_csv(out)) == 2


def test_run_all_in_two_processes_writes_the_plans_rows(tmp_path):
    """The parallel branch (``jobs`` > 1: each run in a worker process pinned to one BLAS
    thread), on two short python runs: both rows, in the plan's order (the bench's
    end-to-end test runs its phases in one process)."""
    runs = apf_forms.planned_runs(["tello-lab"], 1, "python")
    out = tmp_path / "apf_forms.csv"
    assert apf_forms.run_all(runs, out, t_max=0.2, jobs=2) == {"runs": 2, "kept": 0, "failed": []}
    frame = pd.read_csv(out)
    assert [apf_forms.key_of(r) for r in frame.to_dict("records")] == [r.key() for r in runs]
    assert (frame["loop"] == "python").all() and set(frame["controller"]) == {"apf", "apf-panel"}
