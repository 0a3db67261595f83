"""A finished cell's rows as plain columns, normalized like ``schema.normalize`` without a
frame per cell (METHODS.md 6).

A sweep checks every finished cell's rows against the schema and merges them into its
table. Framing each cell's few rows (``pd.DataFrame``, then a string array per column)
took 3-6 ms a cell, longer than the robustness set's shortest cells; here the rows become
the same columns in plain lists and arrays, and :func:`frame` frames many cells at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bench.tables import schema
from bench.tables.schema import Table


@dataclass(frozen=True)
class Records:
    """Rows normalized to the table's columns (schema order; a string column a list of
    str, the others arrays), and the number of rows."""

    columns: dict[str, Any]
    n: int

    def key_texts(self, key: Sequence[str]) -> list[str]:
        """``schema.key_strings`` of these rows over the columns ``key``."""
        return schema.key_texts(
            [(c, _values(self.columns[c]), _floats(self.columns[c])) for c in key]
        )


def records(rows: Sequence[dict[str, Any]], table: Table) -> Records:
    """``schema.normalize(pd.DataFrame(rows), table)`` as :class:`Records`: a key a row
    lacks is NaN (as in the frame), a column every row lacks is filled
    (``schema.filled``); SchemaError as ``normalize``."""
    names = list(dict.fromkeys(k for row in rows for k in row))
    fill = {c: v for c, v in schema.filled(table).items() if c not in names}
    schema.check_columns([*names, *fill], table)
    out: dict[str, Any] = {}
    for col, dtype in table.columns.items():
        values = (
            [fill[col]] * len(rows) if col in fill else [row.get(col, math.nan) for row in rows]
        )
        where = f"{table.name} column {col!r}"
        out[col] = schema.normal_column(values, lambda v=values: pd.Series(v), dtype, where)
    return Records(out, len(rows))


def frame(chunks: Sequence[Records], table: Table) -> pd.DataFrame:
    """The rows of ``chunks``, in order, as one normalized frame."""
    out: dict[str, Any] = {}
    for col, dtype in table.columns.items():
        parts = [c.columns[col] for c in chunks]
        if dtype == "str":
            out[col] = [v for p in parts for v in _values(p)]
        else:
            out[col] = np.concatenate([np.asarray(p) for p in parts])
    return schema.framed(out, table)


def _values(column: Any) -> list[Any]:
    return column if isinstance(column, list) else np.asarray(column).tolist()


def _floats(column: Any) -> bool:
    return isinstance(column, np.ndarray) and column.dtype.kind == "f"
