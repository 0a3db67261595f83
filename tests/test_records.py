"""``bench.tables.records`` against ``schema.normalize`` (METHODS.md 6): the reference run's
rows of each table, cell by cell as a sweep hands them over, framed together, equal the
frame ``normalize`` makes of them, with the same key texts; rows that lack a key or a
column, values that are not plain scalars, and bad rows behave as in ``normalize``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.tables import records, schema, table_file

REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"


def _cells(table: schema.Table) -> list[list[dict]]:
    df = table_file.read(REFERENCE / f"{table.name}.csv", table)
    rows = df.astype(object).where(df.notna(), None).to_dict("records")
    for row in rows:  # as a worker returns them: plain floats, NaN for "none"
        for col, value in row.items():
            if value is None and table.columns[col] == "float":
                row[col] = math.nan
    by_cell: dict[str, list[dict]] = {}
    for row, text in zip(rows, schema.key_strings(df, table.cell_key), strict=True):
        by_cell.setdefault(text, []).append(row)
    return list(by_cell.values())


@pytest.mark.parametrize("table", [schema.TIMING, schema.SAFETY, schema.ROBUSTNESS])
def test_records_frame_is_normalize_s(table: schema.Table) -> None:
    cells = _cells(table)
    assert len(cells) > 20
    chunks = [records.records(rows, table) for rows in cells]
    got = records.frame(chunks, table)
    want = schema.normalize(pd.DataFrame([r for rows in cells for r in rows]), table)
    pd.testing.assert_frame_equal(got, want)
    texts = [t for c in chunks for t in c.key_texts(table.row_key)]
    assert texts == schema.key_strings(want, table.row_key)
    assert [c.key_texts(table.cell_key)[0] for c in chunks] == list(
        dict.fromkeys(schema.key_strings(want, table.cell_key))
    )


def test_missing_keys_columns_and_odd_values_as_normalize() -> None:
    table = schema.SAFETY
    rows = [dict(c[0]) for c in _cells(table)[:2]]
    rows[0].pop("min_pair_margin_m")  # a key one row lacks: NaN
    for row in rows:
        row.pop("scenario_hash")  # a settings column every row lacks: filled
        row["seed"] = np.int32(row["seed"])  # not a plain scalar: pandas converts
    got = records.frame([records.records(rows, table)], table)
    pd.testing.assert_frame_equal(got, schema.normalize(pd.DataFrame(rows), table))
    assert math.isnan(got["min_pair_margin_m"][0])
    assert not math.isnan(got["min_pair_margin_m"][1])


def test_bad_rows_are_schema_errors() -> None:
    table = schema.SAFETY
    row = dict(_cells(table)[0][0])
    with pytest.raises(schema.SchemaError, match="unknown columns: surprise"):
        records.records([{**row, "surprise": 1}], table)
    with pytest.raises(schema.SchemaError, match="lacks columns: seed"):
        records.records([{k: v for k, v in row.items() if k != "seed"}], table)
    with pytest.raises(schema.SchemaError, match="column 'seed' is not int"):
        records.records([{**row, "seed": "three"}], table)
