"""Resume keyed on every setting (bench.tables.resume, .settings, .table_file): a folder
holding results made with other settings is refused in one line naming the setting, --force
backs it up first and lists what it drops, damaged and old files say so, and timing cells
missing a row are redone. Each case runs the real command in-process on tiny cells."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from bench import cli, files
from bench.job.plan import DEFAULT, QUICK
from bench.job.run import check_folder
from bench.safety import SafetyCell
from bench.tables import schema, settings, sweep, table_file
from bench.tables.schema import SAFETY, TIMING
from bench.timing.cells import timing_cells

SAFE = ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "2"]
SAFE += ["--jobs", "1", "--no-progress"]
TIME = ["timing", "--robots", "5", "--states", "2", "--warmup", "0", "--t-max", "0.2"]
TIME += ["--no-progress"]


def run(argv: list[str], capsys: Any) -> tuple[int, str, str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.startswith("tubebench: error:")]
    assert len(lines) == 1, err
    return lines[0]


def backups(folder: Path, name: str) -> list[Path]:
    return sorted(folder.glob(f"{name}.bak-*"))


# -- settings ----------------------------------------------------------------------------


def test_safety_t_max_change_is_refused_then_forced(tmp_path, capsys):
    out = tmp_path / "run"
    assert run([*SAFE, "--t-max", "0.05", "--out", str(out)], capsys)[0] == 0
    before = (out / "safety.csv").read_bytes()
    df = table_file.read(out / "safety.csv", SAFETY)
    assert df["t_max"].tolist() == [0.05, 0.05] and (df["dt"] == 0.01).all()
    code, _, err = run([*SAFE, "--t-max", "0.1", "--out", str(out)], capsys)
    line = one_error_line(err)
    assert code == 2 and "t_max 0.05 in the file, 0.1 now" in line
    assert "--force" in line and "new --out" in line
    assert (out / "safety.csv").read_bytes() == before  # nothing touched
    code, _, err = run([*SAFE, "--t-max", "0.1", "--out", str(out), "--force"], capsys)
    assert code == 0
    copy = backups(out, "safety.csv")
    assert len(copy) == 1 and copy[0].read_bytes() == before
    assert "removed 2 row(s): apf on tello-lab seed 0-1" in err and str(copy[0]) in err
    assert table_file.read(out / "safety.csv", SAFETY)["t_max"].tolist() == [0.1, 0.1]


def test_a_controller_parameter_change_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    base = [*SAFE[:4], "cbf-central", *SAFE[5:], "--t-max", "0.05", "--out", str(out)]
    assert run([*base, "--param", "cbf_sense=1.6"], capsys)[0] == 0
    code, _, err = run(base, capsys)
    assert code == 2 and "cbf_sense 1.6 in the file, 0.6 now" in one_error_line(err)
    code, _, err = run([*base, "--param", "warm=off"], capsys)
    assert code == 2 and "warm True in the file, False now" in one_error_line(err)
    assert run([*base, "--param", "cbf_sense=1.6", "--seeds", "3"], capsys)[0] == 0  # adds seed 2


def test_an_edited_toml_scenario_is_refused(tmp_path, capsys):
    toml = tmp_path / "s.toml"
    text = Path("examples/scenario.toml").read_text()
    toml.write_text(text)
    out = tmp_path / "run"
    argv = ["safety", "--scenarios", str(toml), "--controllers", "apf", "--seeds", "1"]
    argv += ["--t-max", "0.05", "--jobs", "1", "--no-progress", "--out", str(out)]
    assert run(argv, capsys)[0] == 0
    toml.write_text(text + "\n# a comment changes nothing\n")
    assert run(argv, capsys)[1].count("0 cells run, 1 already there") == 1
    toml.write_text(text.replace("v_max = [1.2, 0.8]", "v_max = [1.2, 0.9]"))
    code, _, err = run(argv, capsys)
    assert code == 2 and "scenario_hash" in one_error_line(err)


def test_timing_horizon_and_states_changes_are_refused(tmp_path, capsys):
    out = tmp_path / "t"
    argv = [*TIME, "--controllers", "apf", "--out", str(out)]
    assert run(argv, capsys)[0] == 0
    df = table_file.read(out / "timing.csv", TIMING)
    assert (df["horizon_s"] == 0.2).all() and (df["states"] == 2).all()
    assert math.isnan(df["budget_s"].iloc[0])
    code, _, err = run([*argv, "--t-max", "0.3"], capsys)
    assert code == 2 and "horizon_s 0.2 in the file, 0.3 now" in one_error_line(err)
    code, _, err = run([*argv, "--states", "3"], capsys)
    assert code == 2 and "states 2 in the file, 3 now" in one_error_line(err)
    code, _, err = run([*argv, "--budget-s", "5"], capsys)
    assert code == 2 and "budget_s none in the file, 5 now" in one_error_line(err)
    code, out_text, _ = run([*argv, "--robots", "10"], capsys)  # another M of the series
    assert code == 0 and "1 cells run, 1 already there" in out_text


def test_states_and_budget_are_compared_cell_by_cell(tmp_path, capsys):
    # a plan may set K and the budget per M (the largest swarms: METHODS.md 5)
    out = tmp_path / "t"
    argv = [*TIME, "--controllers", "apf", "--out", str(out)]
    assert run(argv, capsys)[0] == 0
    base = [a for a in argv if a not in ("--robots", "5")]
    more = [*base, "--robots", "10", "--states", "3", "--budget-s", "5"]
    code, out_text, _ = run(more, capsys)
    assert code == 0 and "1 cells run" in out_text
    df = table_file.read(out / "timing.csv", TIMING)
    assert dict(zip(df["robots"], df["states"], strict=True)) == {5: 2, 10: 3}
    code, _, err = run([*base, "--robots", "5,10", "--states", "3"], capsys)
    assert code == 2 and "states 2 in the file, 3 now" in one_error_line(err)


def fake_timing_rows(cell: Any) -> list[dict[str, Any]]:
    """Rows for every expected (mode, unit, view) of a timing cell, without timing."""
    rows = []
    for extra in cell.expected_rows():
        row = {**cell.key(), **extra}
        for col in TIMING.measures:
            row[col] = (
                1.0 if TIMING.columns[col] == "float" else False if col == "budget_hit" else 1
            )
        rows.append({**row, "commit": "c", "host": "h", "timestamp": "t"})
    return rows


def test_a_quick_bench_folder_is_refused_by_a_default_run(tmp_path):
    quick = timing_cells(
        robots=[5],
        controllers_=["apf"],
        states=QUICK.states,
        budget_s=QUICK.budget_s,
        horizon_s=QUICK.horizon_s,
    )
    sweep.run_sweep(quick, TIMING, tmp_path / "timing.csv", worker=fake_timing_rows, progress=False)
    # the quick plan's cells with the default plan's protocol (listing the default plan's
    # cells takes seconds): what a default run finds in a --quick folder
    full = replace(QUICK, states=DEFAULT.states, budget_s=DEFAULT.budget_s)
    with pytest.raises(ValueError, match=r"apf on dense: .*states 5 in the file, 40 now"):
        check_folder(full, tmp_path, force=False)
    check_folder(QUICK, tmp_path, force=False)  # the same plan resumes


@dataclasses.dataclass
class NoisyCell(SafetyCell):
    """A cell with a field that another piece of work might add."""

    sensing_noise: float = 0.0


def fake_safety_row(cell: Any) -> list[dict[str, Any]]:
    row = {**cell.key(), **{c: 0 for c in SAFETY.measures}, "stalled": False, "timeout": False}
    return [{**row, "commit": "c", "host": "h", "timestamp": "t"}]


def test_a_field_added_to_a_cell_joins_its_settings(tmp_path):
    csv = tmp_path / "safety.csv"
    cell = NoisyCell("tello-lab", "apf", sensing_noise=0.01)
    assert cell.settings()["sensing_noise"] == 0.01
    sweep.run_sweep([cell], SAFETY, csv, worker=fake_safety_row, progress=False)
    recorded = settings.from_row(table_file.read(csv, SAFETY).iloc[0].to_dict(), SAFETY)
    assert recorded is not None and recorded["sensing_noise"] == 0.01
    with pytest.raises(ValueError, match="sensing_noise 0.01 in the file, 0.02 now"):
        sweep.run_sweep(
            [NoisyCell("tello-lab", "apf", sensing_noise=0.02)],
            SAFETY,
            csv,
            worker=fake_safety_row,
            progress=False,
        )


def test_commit_differs_warns_and_reuses(tmp_path, capsys):
    csv = tmp_path / "safety.csv"
    cell = SafetyCell("tello-lab", "apf", t_max=0.05)
    sweep.run_sweep([cell], SAFETY, csv, worker=fake_safety_row, progress=False)
    df = table_file.read(csv, SAFETY).assign(commit="0123abc")
    files.write_csv(csv, df)
    result = sweep.run_sweep([cell], SAFETY, csv, worker=fake_safety_row, progress=False)
    err = capsys.readouterr().err
    assert result.skipped == 1 and "warning:" in err and "commit 0123abc" in err


# -- rows a timing cell expects ------------------------------------------------------------


def test_a_timing_cell_missing_its_closed_loop_rows_is_redone(tmp_path, capsys):
    out = tmp_path / "t"
    argv = [*TIME, "--controllers", "apf", "--out", str(out)]
    assert run([*argv, "--no-closed-loop"], capsys)[0] == 0
    assert set(table_file.read(out / "timing.csv", TIMING)["view"]) == {"replay"}
    code, text, _ = run(argv, capsys)
    assert code == 0 and "1 cells run, 0 already there" in text
    df = table_file.read(out / "timing.csv", TIMING)
    assert sorted(df["view"].value_counts().items()) == [("closed_loop", 2), ("replay", 4)]
    assert run([*argv, "--no-closed-loop"], capsys)[1].count("0 cells run, 1 already there")


def test_qp_cells_above_the_closed_loop_limit_are_finished(tmp_path, capsys):
    out = tmp_path / "t"
    argv = [*TIME, "--controllers", "cbf-central", "--closed-loop-max-robots", "2"]
    assert run([*argv, "--out", str(out)], capsys)[0] == 0
    df = table_file.read(out / "timing.csv", TIMING)
    closed = df[df["view"] == "closed_loop"]
    assert len(closed) == 2 and (closed["calls"] == 0).all() and closed["budget_hit"].all()
    assert "0 cells run, 1 already there" in run([*argv, "--out", str(out)], capsys)[1]


# -- damaged and old files -------------------------------------------------------------------


def test_truncated_and_corrupt_files_name_the_line_and_force_repairs(tmp_path, capsys):
    out = tmp_path / "run"
    argv = [*SAFE, "--seeds", "3", "--t-max", "0.05", "--out", str(out)]
    assert run(argv, capsys)[0] == 0
    csv = out / "safety.csv"
    whole = csv.read_text()
    for cut in (1, 20):  # the last row without its newline, or cut inside a field
        csv.write_text(whole[:-cut])
        code, _, err = run(argv, capsys)
        line = one_error_line(err)
        assert code == 2 and f"{csv} line 4: the file ends inside this row (truncated)" in line
    lines = whole.splitlines(keepends=True)
    csv.write_text("".join([*lines[:2], "apf,1,2\n", *lines[2:]]))  # a row of 3 fields
    code, _, err = run(argv, capsys)
    assert code == 2 and "line 3: 3 fields, the header has" in one_error_line(err)
    damaged = csv.read_bytes()
    code, _, err = run([*argv, "--force"], capsys)
    assert code == 0 and "dropped 1 line(s) that do not parse or repeat a row key (line 3)" in err
    assert backups(out, "safety.csv")[0].read_bytes() == damaged
    assert table_file.read(csv, SAFETY)["seed"].tolist() == [0, 1, 2]


def test_a_value_of_the_wrong_type_names_its_line_and_column(tmp_path):
    csv = tmp_path / "safety.csv"
    sweep.run_sweep(
        [SafetyCell("tello-lab", "apf")], SAFETY, csv, worker=fake_safety_row, progress=False
    )
    df = table_file.read(csv, SAFETY).astype({"min_pair_margin_m": object})
    df.loc[0, "min_pair_margin_m"] = "abc"
    files.write_csv(csv, df)
    with pytest.raises(schema.SchemaError, match=r"line 2: min_pair_margin_m: 'abc' is not a"):
        table_file.read(csv, SAFETY)
    csv.write_text("")
    with pytest.raises(schema.SchemaError, match="is empty"):
        table_file.read(csv, SAFETY)


def test_old_and_newer_schema_versions(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    # five rows of a safety.csv of schema version 1 (written before settings were recorded)
    v1 = Path(__file__).parent / "data" / "safety_v1.csv"
    (out / "safety.csv").write_bytes(v1.read_bytes())
    # and before failures were counted apart from infeasible solves: refused, not migrated
    with pytest.raises(schema.SchemaError, match=r"another version of tubebench.*regenerate it"):
        table_file.read(out / "safety.csv", SAFETY)
    argv = [*SAFE, "--t-max", "0.05", "--out", str(out)]
    code, _, err = run(argv, capsys)
    line = one_error_line(err)
    assert code == 2 and "regenerate it" in line and "--force" in line
    code, _, err = run([*argv, "--force"], capsys)
    assert code == 0 and "cannot be read" in err and "moved it to" in err
    assert backups(out, "safety.csv")[0].read_bytes() == v1.read_bytes()
    csv = out / "safety.csv"
    csv.write_text(csv.read_text().replace(f",{schema.VERSION}\n", ",99\n"))
    code, _, err = run(argv, capsys)
    newer = f"schema version 99, this tubebench reads up to {schema.VERSION}"
    assert code == 2 and newer in one_error_line(err)


def test_settings_columns_round_trip(tmp_path):
    cells = [SafetyCell("tello-lab", "cbf-central", seed=s, t_max=0.05) for s in (0, 1)]
    csv = tmp_path / "safety.csv"
    sweep.run_sweep(cells, SAFETY, csv, worker=fake_safety_row, progress=False)
    rows = table_file.read(csv, SAFETY).to_dict("records")
    for cell, row in zip(cells, rows, strict=True):
        recorded = settings.from_row(row, SAFETY)
        assert recorded is not None and not settings.differences(recorded, cell.settings())
        assert recorded["backend_settings"]["eps_abs"] == 1e-6  # the solver's settings
    frame = pd.DataFrame(rows)
    assert set(frame["schema_version"]) == {schema.VERSION}


def test_outputs_of_another_plan_are_refused_or_moved_aside(tmp_path, capsys):
    from dataclasses import asdict

    (tmp_path / "figures" / "sim").mkdir(parents=True)
    (tmp_path / "apf_forms.csv").write_text("x\n")
    files.write_json(tmp_path / "bench.json", {"plan": asdict(replace(QUICK, extra={}))})
    check_folder(QUICK, tmp_path, force=False)  # the same plan: kept
    longer = replace(QUICK, sim_t_max=None)
    with pytest.raises(ValueError, match=r"figures/sim was made with another plan \(sim_t_max 1"):
        check_folder(longer, tmp_path, force=False)
    check_folder(longer, tmp_path, force=True)
    err = capsys.readouterr().err
    assert "--force: moved" in err and not (tmp_path / "apf_forms.csv").exists()
    assert len(list(tmp_path.glob("apf_forms.csv.bak-*"))) == 1
    assert len(list((tmp_path / "figures").glob("sim.bak-*"))) == 1
