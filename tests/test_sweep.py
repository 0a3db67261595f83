"""Sweeps (bench.tables.sweep): resume after an interrupt or a kill, atomic writes, failures,
and the joblib and Dask execution paths, with cheap deterministic test cells."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from bench import files
from bench.sim.robots import IDEAL
from bench.tables import schema, sweep, sweep_files, table_file
from bench.tables.schema import NA, SAFETY

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


@dataclass
class DemoCell:
    """A safety-table cell whose row is a function of its seed."""

    seed: int
    controller: str = "demo"
    fail: bool = False
    interrupt: bool = False
    sleep_s: float = 0.0

    def key(self) -> dict[str, Any]:
        return {
            "scenario": "demo",
            "controller": self.controller,
            "impl": "python",
            "solver": NA,
            "relax": NA,
            "gamma_m": float("nan"),
            "gamma_t": 5.0,
            "margin": 0.0,
            "pairs": NA,
            **IDEAL.settings(0.01),
            "seed": self.seed,
        }


def demo_worker(cell: DemoCell) -> list[dict[str, Any]]:
    if cell.sleep_s:
        time.sleep(cell.sleep_s)
    if cell.interrupt:
        raise KeyboardInterrupt
    if cell.fail:
        raise ValueError(f"cell {cell.seed} is broken on purpose")
    row: dict[str, Any] = dict(cell.key())
    for col in (*SAFETY.measures, *schema.META_COLUMNS):
        dtype = SAFETY.columns[col]
        if dtype == "float":
            row[col] = 0.1 * cell.seed + 1 / 3
        elif dtype == "int":
            row[col] = cell.seed * 7
        elif dtype == "bool":
            row[col] = cell.seed % 2 == 0
        else:
            row[col] = f"x{cell.seed}"
    return [row]


def _cells(n: int = 6, **kw: Any) -> list[DemoCell]:
    # out of order on purpose: the file is sorted by the row key, not by finishing order
    return [DemoCell(seed=s, **kw) for s in [3, 0, 5, 1, 4, 2][:n]]


def _reference(tmp_path: Path) -> pd.DataFrame:
    out = tmp_path / "ref" / "safety.csv"
    result = sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    assert result.ok and result.done == 6 and result.skipped == 0
    return table_file.read(out, SAFETY)


def _no_temps(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_uninterrupted_sweep_sorted_typed_and_no_temp_files(tmp_path):
    df = _reference(tmp_path)
    assert df["seed"].tolist() == [0, 1, 2, 3, 4, 5]
    assert df["stalled"].tolist() == [True, False, True, False, True, False]
    assert (df["solver"] == NA).all()
    _no_temps(tmp_path / "ref")
    assert not (tmp_path / "ref" / "safety.errors.json").exists()


def test_resume_after_keyboard_interrupt_matches_uninterrupted_run(tmp_path):
    ref = _reference(tmp_path)
    out = tmp_path / "run" / "safety.csv"
    cells = _cells()
    cells[3].interrupt = True  # the 4th cell to run
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(cells, SAFETY, out, worker=demo_worker, progress=False)
    partial = table_file.read(out, SAFETY)
    assert sorted(partial["seed"]) == [0, 3, 5]
    _no_temps(out.parent)
    result = sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    assert result.skipped == 3 and result.done == 3
    pd.testing.assert_frame_equal(table_file.read(out, SAFETY), ref)
    again = sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    assert again.skipped == 6 and again.done == 0
    pd.testing.assert_frame_equal(table_file.read(out, SAFETY), ref)


KILL_SCRIPT = """
import sys
from bench.tables import sweep
from bench.tables.schema import SAFETY
from test_sweep import DemoCell, demo_worker, _cells
sweep.WRITE_EVERY_S = 0.0  # a write after every cell, so that the kill falls between two
sweep.run_sweep(_cells(sleep_s=0.3), SAFETY, sys.argv[1], worker=demo_worker, progress=False)
"""


def test_resume_after_the_process_is_killed(tmp_path):
    ref = _reference(tmp_path)
    out = tmp_path / "killed" / "safety.csv"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), str(ROOT)])}
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(out)], env=env, cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and len(table_file.read(out, SAFETY)) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        proc.kill()
    finally:
        proc.wait(30)
    partial = table_file.read(out, SAFETY)  # a whole file, whatever the moment of the kill
    assert 2 <= len(partial) < 6
    result = sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    assert result.skipped == len(partial) and result.done == 6 - len(partial)
    pd.testing.assert_frame_equal(table_file.read(out, SAFETY), ref)
    _no_temps(out.parent)


def test_stale_temp_files_are_removed(tmp_path):
    out = tmp_path / "safety.csv"
    stale = tmp_path / ".safety.csv.abc123.tmp"
    other = tmp_path / ".timing.csv.abc123.tmp"  # another table's writer: left alone
    stale.write_text("half a file")
    other.write_text("x")
    sweep.run_sweep(_cells(2), SAFETY, out, worker=demo_worker, progress=False)
    assert not stale.exists() and other.exists()


def test_failed_cell_is_recorded_and_reported_then_cleared(tmp_path):
    out = tmp_path / "safety.csv"
    cells = _cells()
    cells[2].fail = True  # seed 5
    result = sweep.run_sweep(cells, SAFETY, out, worker=demo_worker, progress=False)
    assert not result.ok and result.done == 5
    assert [f.key["seed"] for f in result.failed] == [5]
    assert "broken on purpose" in result.failed[0].error
    assert "ValueError" in result.summary() and "seed=5" in result.summary()
    errors = files.read_json(result.errors_path)
    assert len(errors) == 1 and errors[0]["key"]["seed"] == 5
    assert "Traceback" in errors[0]["traceback"]
    assert 5 not in table_file.read(out, SAFETY)["seed"].tolist()
    fixed = sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    assert fixed.ok and fixed.done == 1 and fixed.skipped == 5
    assert not result.errors_path.exists()


def test_rows_of_another_cell_are_a_failure(tmp_path):
    def wrong(cell: DemoCell) -> list[dict[str, Any]]:
        return demo_worker(DemoCell(seed=cell.seed + 100))

    result = sweep.run_sweep(_cells(1), SAFETY, tmp_path / "s.csv", worker=wrong, progress=False)
    assert not result.ok and "another cell" in result.failed[0].error
    assert not (tmp_path / "s.csv").exists()


def test_duplicate_cells_run_once_and_rows_are_replaced_not_duplicated(tmp_path):
    out = tmp_path / "safety.csv"
    result = sweep.run_sweep(_cells(2) + _cells(2), SAFETY, out, worker=demo_worker, progress=False)
    assert result.total == 2 and result.done == 2
    row = demo_worker(DemoCell(seed=3))[0]
    row["arrived"] = 999
    merged = sweep_files.append_rows(out, SAFETY, [row])
    assert len(merged) == 2
    assert table_file.read(out, SAFETY).set_index("seed").loc[3, "arrived"] == 999


def test_key_strings_match_the_csv_for_floats_and_missing_values(tmp_path):
    cells = _cells(3)
    out = tmp_path / "safety.csv"
    sweep.run_sweep(cells, SAFETY, out, worker=demo_worker, progress=False)
    assert sweep_files.done_keys(out, SAFETY) == set(
        schema.cell_key_strings([c.key() for c in cells], SAFETY)
    )


def test_joblib_two_jobs_gives_the_serial_table(tmp_path):
    ref = _reference(tmp_path)
    out = tmp_path / "jobs" / "safety.csv"
    result = sweep.run_sweep(_cells(), SAFETY, out, jobs=2, worker=demo_worker, progress=False)
    assert result.ok and result.done == 6
    pd.testing.assert_frame_equal(table_file.read(out, SAFETY), ref)
    _no_temps(out.parent)


@pytest.mark.dask
def test_dask_local_cluster_gives_the_serial_table(tmp_path):
    pytest.importorskip("distributed")
    ref = _reference(tmp_path)
    out = tmp_path / "dask" / "safety.csv"
    cells = _cells()
    cells[1].fail = True  # seed 0 fails on the worker and is reported
    t0 = time.monotonic()
    result = sweep.run_sweep(
        cells, SAFETY, out, jobs=2, dask="local", worker=demo_worker, progress=False
    )
    assert time.monotonic() - t0 < 30
    assert result.done == 5 and [f.key["seed"] for f in result.failed] == [0]
    assert sorted(table_file.read(out, SAFETY)["seed"]) == [1, 2, 3, 4, 5]
    sweep.run_sweep(_cells(), SAFETY, out, worker=demo_worker, progress=False)
    pd.testing.assert_frame_equal(table_file.read(out, SAFETY), ref)


def test_normalize_of_plain_rows_is_pandas_conversion_column_by_column():
    """schema.normalize converts plain scalars by list (a sweep's few rows per cell); every
    column must come out as pandas' own conversion gives it (values and dtypes): None,
    NaN, numpy scalars, bools, whole floats in int columns, strings in a CSV's frame."""
    import math

    import numpy as np

    from bench.tables.dtypes import pandas_column

    rows = []
    for i in range(5):
        row: dict[str, Any] = {}
        for col, dtype in SAFETY.columns.items():
            if dtype == "str":
                row[col] = [None, math.nan, "paper-sine", 3.5, True][i]
            elif dtype == "float":
                row[col] = [None, np.float64(2.5), 7, 1.5, math.inf][i]
            elif dtype == "int":
                row[col] = [np.int32(3), 4.0, 5, 2**40, np.int64(0)][i]
            else:
                row[col] = [True, np.bool_(False), "true", "0", 1][i]
        rows.append(row)
    raw = pd.DataFrame(rows)
    want = pd.DataFrame(
        {c: pandas_column(raw[c], d, NA).to_numpy() for c, d in SAFETY.columns.items()}
    )
    for c, d in SAFETY.columns.items():
        if d == "str":
            want[c] = want[c].astype("str")
    got = schema.normalize(raw, SAFETY)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert got["scenario"].tolist() == [NA, NA, "paper-sine", "3.5", "True"]
    csv = schema.normalize(raw.astype(str).replace({"None": ""}), SAFETY)  # a CSV's strings
    assert csv["seed"].tolist() == got["seed"].tolist()
    with pytest.raises(schema.SchemaError, match="column 'seed' is not int"):
        schema.normalize(raw.assign(seed=[None, 1, 2, 3, 4]), SAFETY)
