"""The seeded safety sweep (bench.safety): intervals over seeds, cells, rows, the CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import safety
from bench.intervals import t_interval
from bench.tables import schema, table_file
from bench.tables.schema import NA, SAFETY

ROOT = Path(__file__).resolve().parent.parent


def _rows(values: dict[str, list[float]]) -> pd.DataFrame:
    """A safety table: per (controller -> per-seed min_pair_margin_m), other measures fixed."""
    rows = []
    for ctrl, margins in values.items():
        for seed, margin in enumerate(margins):
            row = {c: 0 for c in SAFETY.columns}
            row.update(
                scenario="paper-sine",
                controller=ctrl,
                solver=NA if ctrl == "apf" else "osqp",
                relax=NA if ctrl == "apf" else "none",
                gamma_m=math.nan if ctrl == "apf" else 5.0,
                gamma_t=math.nan if ctrl == "apf" else 5.0,
                seed=seed,
                min_pair_margin_m=margin,
                stalled=seed == 0,
                timeout=False,
                last_arrival_s=math.nan if seed == 1 else 10.0,
                commit="c",
                host="h",
                timestamp="t",
            )
            rows.append(row)
    return schema.normalize(pd.DataFrame(rows), SAFETY)


def test_summarize_safety_groups_over_seeds_with_nan_keys():
    df = _rows({"apf": [0.1, 0.3, 0.2, 0.5], "cbf-central": [0.0, 0.0]})
    out = safety.summarize_safety(df)
    assert list(out["controller"]) == ["apf", "cbf-central"]
    apf = out.iloc[0]
    assert apf["seeds"] == 4 and apf["solver"] == NA and math.isnan(apf["gamma_m"])
    mean, lo, hi, _ = t_interval([0.1, 0.3, 0.2, 0.5])
    assert apf["min_pair_margin_m_mean"] == pytest.approx(mean)
    assert apf["min_pair_margin_m_ci_low"] == pytest.approx(lo)
    assert apf["min_pair_margin_m_ci_high"] == pytest.approx(hi)
    assert apf["stalled_mean"] == pytest.approx(0.25)  # a fraction of runs
    assert apf["last_arrival_s_mean"] == pytest.approx(10.0)  # the NaN run left out
    cbf = out.iloc[1]
    assert cbf["min_pair_margin_m_ci_low"] == cbf["min_pair_margin_m_ci_high"] == 0.0
    for m in safety.MEASURES:
        assert f"{m}_mean" in out.columns
    assert safety.summarize_safety(SAFETY.empty()).empty


def test_seed_zero_is_the_preset_and_others_are_perturbed():
    from bench.sim import scenarios

    preset = scenarios.get("tello-lab")
    np.testing.assert_array_equal(safety.seed_scenario("tello-lab", 0).positions, preset.positions)
    moved = safety.seed_scenario("tello-lab", 3).positions
    shift = np.hypot(*(moved - preset.positions).T)
    assert (shift > 0).any() and (shift <= 0.05 + 1e-12).all()
    np.testing.assert_array_equal(moved, safety.seed_scenario("tello-lab", 3).positions)


def test_safety_cells_and_one_row():
    cells = safety.safety_cells(scenarios_=["tello-lab"], controllers_=["apf"], seeds=3)
    assert [c.seed for c in cells] == [0, 1, 2]
    key = cells[1].key()
    assert key["solver"] == NA and key["seed"] == 1 and math.isnan(key["gamma_m"])
    rows = safety.run_safety_cell(cells[1])
    df = schema.normalize(pd.DataFrame(rows), SAFETY)
    assert len(df) == 1 and df["total"].iloc[0] == 6
    row = df.iloc[0]
    assert row["arrived"] == 6 and not row["timeout"] and not row["stalled"]
    assert row["min_pair_margin_m"] > -0.05 and row["min_boundary_margin_m"] > -0.05


def test_safety_cli_tiny(tmp_path):
    out = tmp_path / "run"
    args = "--scenarios tello-lab --controllers apf --seeds 2 --t-max 4 --jobs 1 --no-progress"
    proc = subprocess.run(
        [sys.executable, "-m", "bench", "safety", *args.split(), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    df = table_file.read(out / "safety.csv", SAFETY)
    assert df["seed"].tolist() == [0, 1] and (df["controller"] == "apf").all()
    assert (out / "environment.json").exists()


# -- cbf-central's pair forms -------------------------------------------------------------

DATA = Path(__file__).parent / "data"
OWN_FORM = {"apf": NA, "cbf-central": "neighbours", "cbf-distributed": NA}


@pytest.mark.parametrize("table", [SAFETY, schema.ROBUSTNESS], ids=lambda t: t.name)
@pytest.mark.parametrize("name", ["safety_v5.csv", "safety_v6.csv"])
def test_an_older_file_gets_the_pair_form_it_ran(name, table):
    """Files of schema versions 5 (the reference run) and 6 (made by that code): pairs is
    cbf-central's neighbour form and '-' for the others."""
    df = table_file.read(DATA / name, table)
    assert dict(zip(df["controller"], df["pairs"], strict=True)) == OWN_FORM


def test_an_older_file_keeps_a_pair_form_given_as_a_parameter(tmp_path):
    text = (DATA / "safety_v6.csv").read_text()
    recorded = '""pairs"":""neighbours""'  # cbf-central's settings JSON, CSV-quoted
    assert text.count(recorded) == 1
    csv = tmp_path / "safety.csv"
    csv.write_text(text.replace(recorded, '""pairs"":""all""'))
    df = table_file.read(csv, SAFETY)
    assert df.loc[df["controller"] == "cbf-central", "pairs"].tolist() == ["all"]


def test_safety_cli_pair_forms(tmp_path, capsys):
    from bench import cli

    out = tmp_path / "run"
    base = ["safety", "--scenarios", "tello-lab", "--seeds", "1", "--t-max", "0.1"]
    base += ["--jobs", "1", "--no-progress", "--out", str(out)]
    code = cli.main([*base, "--controllers", "cbf-central", "--pairs", "neighbours,all"])
    assert code == 0, capsys.readouterr().err
    df = table_file.read(out / "safety.csv", SAFETY)
    assert sorted(df["pairs"]) == ["all", "neighbours"]
    assert safety.summarize_safety(df)["pairs"].tolist() == ["all", "neighbours"]
    capsys.readouterr()
    assert cli.main([*base, "--pairs", "all"]) == 2  # apf, cbf-distributed: no pair form
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(err) == 1 and "controller apf has no pair form" in err[0]
    both = ["--controllers", "cbf-central", "--pairs", "all", "--param", "pairs=all"]
    assert cli.main([*base, *both]) == 2
    assert "--pairs both set pairs" in capsys.readouterr().err


def test_report_compares_the_pair_forms_on_the_seeds_both_ran(synthetic_safety):
    from bench.report.safety import safety_section

    df = synthetic_safety(seeds=3)
    central = df[df["controller"] == "cbf-central"]
    other = central[central["seed"] < 2].assign(pairs="all")  # seed 2 not run in this form
    other.loc[other["seed"] == 1, ["min_pair_margin_m", "arrived"]] = (-0.02, 19)
    text = safety_section(pd.concat([df, other], ignore_index=True))
    table = text.split("### cbf-central: its pair forms against neighbours")[1].split("###")[0]
    row = next(line for line in table.splitlines() if line.startswith("| paper-sine"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # seeds 0-1 (of 3 and 2); arrived 40 / 39 of 40; worst pair margin 0.05 / -0.02, max Δ
    # 0.08 (seed 1)
    assert cells[1:5] == ["none, all", "2 (3 / 2)", "40 / 39 of 40", "20.5"]
    assert cells[5:7] == ["0.05 / -0.02", "0.08"]
    assert "none, all pairs" in text.split("### Arrival and margins")[1]


@pytest.mark.parametrize("table", [SAFETY, schema.ROBUSTNESS], ids=lambda t: t.name)
def test_an_older_file_gets_the_order_and_no_recovery_cost(table, tmp_path):
    """A file of schema version 6 has neither the recovery path's cost (not measured: NaN)
    nor the order column, which its settings JSON gives (1 here; 2 where it says so)."""
    df = table_file.read(DATA / "safety_v6.csv", table)
    assert (df["cbf_order"] == 1).all()
    assert df["recovery_time_share"].isna().all() and df["recovery_cost_factor"].isna().all()
    text = (DATA / "safety_v6.csv").read_text()
    recorded = '""pairs"":""neighbours""'  # cbf-central's settings JSON, CSV-quoted
    csv = tmp_path / "safety.csv"
    csv.write_text(text.replace(recorded, f'{recorded},""order"":2'))
    df = table_file.read(csv, table)
    assert df.loc[df["controller"] == "cbf-central", "cbf_order"].tolist() == [2]
    assert (df.loc[df["controller"] != "cbf-central", "cbf_order"] == 1).all()


def test_a_run_names_its_cbf_s_order():
    """An order-2 cell's row says order 2, an order-1 CBF's and the APF's 1."""
    from bench.safety import SafetyCell
    from bench.safety.order2 import order2_cells

    cells = order2_cells(
        scenarios_=[("tello-lab", 0.0)], controllers_=["cbf-central"], relax=["none"], a_max=5.0,
        seeds=1, t_max=0.05,
    )  # fmt: skip
    cells += [SafetyCell("tello-lab", name, t_max=0.05) for name in ("apf", "cbf-central")]
    rows = [row for c in cells for row in c.run()]
    assert [(r["controller"], r["cbf_order"]) for r in rows] == [
        ("cbf-central", 2),
        ("apf", 1),
        ("cbf-central", 1),
    ]


def test_an_order2_sweep_resumes_on_its_own_rows(tmp_path):
    """The rows an order-2 sweep wrote are its own on the next run: the settings JSON keeps
    the parameter ``order`` beside the ``cbf_order`` column (a column named ``order`` took
    it out of the JSON, and every resumed order-2 cell read as made with other settings)."""
    from bench.safety.order2 import order2_cells
    from bench.tables import sweep

    cells = order2_cells(
        scenarios_=[("tello-lab", 0.0)], controllers_=["cbf-distributed"], relax=["none"],
        a_max=5.0, seeds=1, t_max=0.05,
    )  # fmt: skip
    csv = tmp_path / "safety.csv"
    first = sweep.run_sweep(cells, SAFETY, csv, progress=False)
    again = sweep.run_sweep(cells, SAFETY, csv, progress=False)
    assert (first.done, again.done, again.skipped) == (1, 0, 1)
    assert table_file.read(csv, SAFETY)["cbf_order"].tolist() == [2]
