"""A table column's values in its schema dtype (str, float, int, bool), for
``bench.tables.schema.normalize``: :func:`plain_column` converts a column of plain Python /
numpy scalars from a list, :func:`pandas_column` any column with pandas (the reference:
the two agree value for value and dtype for dtype, tested on every committed table and on
worker rows). A sweep normalizes every cell's few rows, where pandas' per-column work
cost about 1 ms a column.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

_PLAIN = (int, float, np.integer, np.floating)  # bool is an int


def plain_column(values: list[Any], dtype: str, missing: str) -> Any:
    """``values`` in ``dtype`` as :func:`pandas_column` gives them (``missing``: the text of
    a missing string); TypeError where a value is not a plain scalar (then pandas
    converts the column), ValueError where it cannot be converted."""
    if dtype == "str":
        return [missing if value is None or value != value else str(value) for value in values]
    if dtype == "bool":
        return np.array([to_bool(v) for v in values], dtype=bool)
    if not all(v is None or isinstance(v, _PLAIN) for v in values):
        raise TypeError("not plain numbers")
    if dtype == "float":
        return np.array(values, dtype=float)
    if any(v is None or v != v for v in values):
        raise TypeError("a missing integer")  # pandas says so
    return np.array([int(v) if isinstance(v, float | np.floating) else v for v in values],
                    dtype=np.int64)  # fmt: skip


def pandas_column(s: pd.Series, dtype: str, missing: str) -> pd.Series:
    """The column ``s`` in ``dtype`` by pandas (missing strings become ``missing``)."""
    if dtype == "str":
        return s.astype(object).where(s.notna(), missing).astype(str)
    if dtype == "float":
        return pd.to_numeric(s, errors="raise").astype(float)
    if dtype == "int":
        return pd.to_numeric(s, errors="raise").astype(np.int64)
    if dtype == "bool":
        return s.map(to_bool).astype(bool)
    raise ValueError(f"unknown dtype {dtype!r}")


def to_bool(value: object) -> bool:
    """A boolean cell: a bool, or the text true / 1 / false / 0 (any case)."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    text = str(value).strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ValueError(f"not a boolean: {value!r}")
