"""Tidy result tables: their columns, types and keys, checked when read back.

Two tables, one row per measured unit (qpbenchmark style):

- ``timing.csv``: one row per (cell, mode, unit, view). A *cell* is one
  (scenario, density, controller, impl, solver, warm, relax, gamma_m, gamma_t, tol,
  robots, states) configuration; it yields rows for each call mode it has
  (centralized, distributed), each unit (step, robot) and each view (replay on
  the shared recorded states, closed_loop on the controller's own run).
- ``safety.csv``: one row per (scenario, controller, impl, solver, relax, gamma_m,
  gamma_t, seed) closed-loop run.

``impl`` is the controller's implementation (python, or compiled where it has one); a
file written before the column existed reads as python (``Table.fill``).

Columns that do not apply to a controller (the APF has no solver) hold ``-``
for strings and NaN for numbers. Times are microseconds (``*_us``), distances
metres (``*_m``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from controllers.defaults import IMPL as DEFAULT_IMPL

NA = "-"  # string placeholder for a column that does not apply


META_COLUMNS = ("commit", "host", "timestamp")  # where and when a row was measured


@dataclass(frozen=True)
class Table:
    """A result table: its cell key, row key, the controller's key columns, and dtypes.

    cell_key: identifies one unit of work (the resume granularity); row_key: one row;
    config: the cell-key columns a controller's ``describe()`` fills (solver, relax,
    ...); columns: column -> dtype ("str", "float", "int", "bool"), in file order.
    The rest are :attr:`measures`, then the :data:`META_COLUMNS`.
    """

    name: str
    cell_key: tuple[str, ...]
    row_key: tuple[str, ...]
    config: tuple[str, ...]
    columns: dict[str, str]
    fill: tuple[tuple[str, str], ...] = ()  # (column, value) for files without that column

    @property
    def measures(self) -> tuple[str, ...]:
        """The measured columns: neither row key nor metadata, in file order."""
        return tuple(c for c in self.columns if c not in self.row_key + META_COLUMNS)

    def empty(self) -> pd.DataFrame:
        return normalize(pd.DataFrame({c: [] for c in self.columns}), self)


def _cols(spec: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in spec.split():
        name, _, dtype = item.partition(":")
        out[name] = dtype
    return out


_TIMING_CONFIG = ("impl", "solver", "warm", "relax", "gamma_m", "gamma_t", "tol")
_TIMING_CELL = ("scenario", "density", "controller", *_TIMING_CONFIG, "robots", "states")
TIMING = Table(
    name="timing",
    cell_key=_TIMING_CELL,
    row_key=(*_TIMING_CELL, "mode", "unit", "view"),
    config=_TIMING_CONFIG,
    columns=_cols(
        "scenario:str density:float controller:str impl:str mode:str unit:str view:str "
        "solver:str warm:str relax:str gamma_m:float gamma_t:float tol:float "
        "robots:int states:int calls:int "
        "median_us:float mean_us:float p5_us:float p95_us:float max_us:float "
        "geometry_median_us:float build_median_us:float solve_median_us:float "
        "overhead_median_us:float sense_median_us:float "
        "iterations_median:float setups:int infeasible:int budget_hit:bool "
        "commit:str host:str timestamp:str"
    ),
    fill=(("impl", "python"),),
)

_SAFETY_CONFIG = ("impl", "solver", "relax", "gamma_m", "gamma_t")
_SAFETY_CELL = ("scenario", "controller", *_SAFETY_CONFIG, "seed")
SAFETY = Table(
    name="safety",
    cell_key=_SAFETY_CELL,
    row_key=_SAFETY_CELL,
    config=_SAFETY_CONFIG,
    columns=_cols(
        "scenario:str controller:str impl:str solver:str relax:str gamma_m:float gamma_t:float "
        "seed:int arrived:int total:int last_arrival_s:float "
        "min_pair_margin_m:float min_boundary_margin_m:float violation_steps:int "
        "max_penetration_m:float infeasible:int recoveries:int brakes:int max_slack:float "
        "chatter_mps:float throughput_robots_per_s:float stalled:bool timeout:bool "
        "mean_speed_mps:float "
        "commit:str host:str timestamp:str"
    ),
    fill=(("impl", "python"),),
)

TABLES = {t.name: t for t in (TIMING, SAFETY)}

# warm is a string ("warm", "cold" or NA) so the APF, which has no solver, fits the same key.
MODES = ("centralized", "distributed")
UNITS = ("step", "robot")
VIEWS = ("replay", "closed_loop")


def controller_key(describe: dict[str, Any], table: Table) -> dict[str, Any]:
    """The ``table.config`` columns of a controller's ``describe()``, in their table form.

    warm: ``"warm"`` / ``"cold"``; a parameter the controller lacks (the APF has no
    solver): NA for a string column, NaN for a number; no impl: python (the only one).
    """
    out: dict[str, Any] = {}
    for col in table.config:
        value = describe.get(col)
        if col == "warm" and isinstance(value, bool | np.bool_):
            value = "warm" if value else "cold"
        elif value is None and col == "impl":
            value = DEFAULT_IMPL
        elif value is None:
            value = math.nan if table.columns[col] == "float" else NA
        out[col] = value
    return out


class SchemaError(ValueError):
    """A results file does not match its table's schema."""


def normalize(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Columns in schema order with schema dtypes; missing strings become ``-``."""
    fill = {c: v for c, v in table.fill if c not in df.columns}
    if fill:
        df = df.assign(**fill)
    missing = [c for c in table.columns if c not in df.columns]
    if missing:
        raise SchemaError(f"{table.name} table lacks columns: {', '.join(missing)}")
    extra = [c for c in df.columns if c not in table.columns]
    if extra:
        raise SchemaError(f"{table.name} table has unknown columns: {', '.join(extra)}")
    out = pd.DataFrame(index=df.index)
    for col, dtype in table.columns.items():
        s = df[col]
        try:
            if dtype == "str":
                out[col] = s.astype(object).where(s.notna(), NA).astype(str)
            elif dtype == "float":
                out[col] = pd.to_numeric(s, errors="raise").astype(float)
            elif dtype == "int":
                out[col] = pd.to_numeric(s, errors="raise").astype(np.int64)
            elif dtype == "bool":
                out[col] = s.map(_to_bool).astype(bool)
        except (ValueError, TypeError) as exc:
            raise SchemaError(f"{table.name} column {col!r} is not {dtype}: {exc}") from exc
    return out.reset_index(drop=True)


def _to_bool(value: object) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    text = str(value).strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ValueError(f"not a boolean: {value!r}")


def sort(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Rows sorted by the row key (files are written sorted)."""
    return df.sort_values(list(table.row_key), kind="stable").reset_index(drop=True)


def key_strings(df: pd.DataFrame, columns: tuple[str, ...]) -> list[str]:
    """Stable text form of each row's key (floats by repr, so 5.0 and 5 match)."""
    parts = []
    for col in columns:
        s = df[col]
        if pd.api.types.is_float_dtype(s):
            parts.append(s.map(lambda x: "nan" if pd.isna(x) else repr(float(x))))
        else:
            parts.append(s.astype(str))
    if not parts:
        return []
    joined = parts[0]
    for p in parts[1:]:
        joined = joined + "|" + p
    return list(joined)


def _cast_value(value: Any, dtype: str) -> Any:
    if dtype == "str":
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return NA
        return str(value)
    if dtype == "float":
        return float("nan") if value is None else float(value)
    if dtype == "int":
        return int(value)
    if dtype == "bool":
        return bool(value)
    raise ValueError(f"unknown dtype {dtype!r}")


def cell_key_frame(keys: Sequence[dict[str, Any]], table: Table) -> pd.DataFrame:
    """Cell keys (``cell.key()`` dicts) as a DataFrame with the table's cell-key dtypes."""
    data: dict[str, list[Any]] = {}
    for col in table.cell_key:
        dtype = table.columns[col]
        try:
            data[col] = [_cast_value(k[col], dtype) for k in keys]
        except KeyError as exc:
            raise SchemaError(f"{table.name} cell key lacks column {col!r}") from exc
    df = pd.DataFrame(data, columns=list(table.cell_key))
    for col in table.cell_key:
        if table.columns[col] == "float":
            df[col] = df[col].astype(float)
    return df


def cell_key_strings(keys: Sequence[dict[str, Any]], table: Table) -> list[str]:
    """Stable text of each cell key, comparable with :func:`key_strings` of the CSV's rows."""
    if not keys:
        return []
    return key_strings(cell_key_frame(keys, table), table.cell_key)


def read(path: str | Path, table: Table) -> pd.DataFrame:
    """Read and schema-check a results CSV; a clear error names the file and column."""
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise SchemaError(f"cannot read {table.name} table {path}: {exc}") from exc
    for col, dtype in table.columns.items():
        if dtype != "str" and col in df.columns:
            # pandas 3's to_numeric rejects the string "nan"; missing values go in as NaN
            df[col] = df[col].replace({"": np.nan, "nan": np.nan, "NaN": np.nan})
    try:
        return normalize(df, table)
    except SchemaError as exc:
        raise SchemaError(f"{path}: {exc}") from exc
