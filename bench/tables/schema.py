"""Tidy result tables: their columns, types and keys, checked when read back.

Two tables, one row per measured unit (qpbenchmark style):

- ``timing.csv``: one row per (cell, mode, unit, view). A *cell* is one
  (scenario, density, controller, impl, solver, warm, relax, gamma_m, gamma_t, tol,
  pairs, free_check, robots, states_from, repeat) configuration; it yields rows for each call
  mode it has (centralized, distributed), each unit (step, robot) and each view
  (replay on the shared recorded states, closed_loop on the controller's own run).
  ``states_from`` names the controller whose closed loop gave the recorded states
  (the state family), ``repeat`` the pass of a sweep repeated to measure run-to-run
  drift (0 for a single pass).
- ``safety.csv``: one row per (scenario, controller, impl, solver, relax, gamma_m,
  gamma_t, margin, pairs, robot and sensing model, seed) closed-loop run;
- ``robustness.csv``: the same with the integration step dt in the key (METHODS.md 3.2).

``impl`` is the controller's implementation (python, or compiled where it has one); a
file written before the column existed reads as python (``Table.fill``).

Columns that do not apply to a controller (the APF has no solver) hold ``-``
for strings and NaN for numbers. Times are microseconds (``*_us``), distances
metres (``*_m``).

Every row also records the *settings* of its cell (METHODS.md 6.1):
the table's :attr:`Table.settings` columns (dt, horizons, budgets, the scenario's
content hash) and, in the ``settings`` column, every other setting as JSON
(``bench.tables.settings``); resume compares them. ``schema_version`` is
:data:`VERSION`; older files are migrated when read (:data:`MIGRATIONS`, by
``bench.tables.table_file``) or refused with a message that says how to regenerate them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bench.tables.dtypes import pandas_column, plain_column
from controllers.defaults import IMPL as DEFAULT_IMPL

NA = "-"  # string placeholder for a column that does not apply


META_COLUMNS = ("commit", "host", "timestamp")  # where and when a row was measured
SETTINGS_COLUMN = "settings"  # the cell's settings not in a column of their own, as JSON
VERSION_COLUMN = "schema_version"
# 1: no settings recorded (timing cells keyed on states); 2: settings columns, states a setting;
# 3: the impl column; 4: solver outcomes split (infeasible / failed), motion metrics
# (chatter_mps2, reversal_share, progress_speed_mps, path_length_m); 5: the robot and
# sensing model and the CBF margin (METHODS.md 3.1).
# 6: timing cells keyed on cbf-central's pairs form, the state family (states_from) and
# the pass (repeat); an older file is one pass on the APF's states (pairs "-": the
# neighbour form, the only one there was).
# 7: safety and robustness cells keyed on cbf-central's pairs form too (an older file's
# cbf-central rows: the form in their settings, else neighbours; other controllers "-").
# 8: timing cells keyed also on ``decompose`` ("on": cbf-central's python decomposed call,
# METHODS.md 4.3; "-" otherwise, the compiled call's decomposition implied by its impl) and
# on cbf-distributed's free check (``free_check``: "on", else "-"), the robots answered
# without a solve counted (``free``), and the answer check of a centralized QP cell
# (answers_* columns, METHODS.md 4.5); an older file's rows: "-", 0, not checked.
# 9: safety and robustness rows measure the solver's recovery path's cost
# (``RECOVERY_COLUMNS``, METHODS.md 4.8); an older file's rows: not measured (NaN).
# 10: safety and robustness rows name the CBF's order (``cbf_order``: 1, or 2 for the
# acceleration-level CBFs, METHODS.md 4.8; not ``order``, the controller parameter the
# settings JSON keeps); an older file's rows: the ``order`` of their settings JSON, else 1.
VERSION = 10
RECOVERY_COLUMNS = ("recovery_time_share", "recovery_cost_factor")


@dataclass(frozen=True)
class Table:
    """A result table: its cell key, row key, the controller's key columns, and dtypes.

    cell_key: identifies one unit of work (the resume granularity); row_key: one row;
    config: the cell-key columns a controller's ``describe()`` fills (solver, relax,
    ...); columns: column -> dtype ("str", "float", "int", "bool"), in file order.
    settings: the columns holding a setting of the cell besides its key (the rest of
    its settings go to the ``settings`` column as JSON); axes: the cell-key columns a
    sweep varies along one series (robots, seeds). Resume requires the rows of one
    *series* (same cell key but for the axes) to share every other setting but the
    ``per_cell`` ones: settings a plan sets per cell along a series by a stated rule
    (the largest swarms' states and budget, METHODS.md 5), which each stored cell
    must share with its own planned cell instead.
    The rest are :attr:`measures`, then the :data:`META_COLUMNS`.
    """

    name: str
    cell_key: tuple[str, ...]
    row_key: tuple[str, ...]
    config: tuple[str, ...]
    columns: dict[str, str]
    settings: tuple[str, ...] = ()
    axes: tuple[str, ...] = ()
    per_cell: tuple[str, ...] = ()
    fill: tuple[tuple[str, Any], ...] = ()  # (column, value) for files without that column

    @property
    def measures(self) -> tuple[str, ...]:
        """The measured columns: neither row key, settings nor metadata, in file order."""
        other = (*self.row_key, *self.settings, *META_COLUMNS, SETTINGS_COLUMN, VERSION_COLUMN)
        return tuple(c for c in self.columns if c not in other)

    @property
    def series_key(self) -> tuple[str, ...]:
        """The cell-key columns that name a series: all but the :attr:`axes`."""
        return tuple(c for c in self.cell_key if c not in self.axes)

    def empty(self) -> pd.DataFrame:
        return normalize(pd.DataFrame({c: [] for c in self.columns}), self)


def _cols(spec: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in spec.split():
        name, _, dtype = item.partition(":")
        out[name] = dtype
    return out


# The settings columns of each table (METHODS.md 6); schema_version closes every row.
_SETTINGS_END = f"{SETTINGS_COLUMN}:str {VERSION_COLUMN}:int"
_TIMING_SETTINGS = _cols(
    f"dt:float horizon_s:float budget_s:float scenario_hash:str {_SETTINGS_END}"
)
_SAFETY_SETTINGS = _cols(f"dt:float t_max:float scenario_hash:str {_SETTINGS_END}")

_TIMING_CONFIG = (
    "impl",
    "solver",
    "warm",
    "relax",
    "gamma_m",
    "gamma_t",
    "tol",
    "pairs",
    "free_check",
)
_TIMING_CELL = (
    "scenario",
    "density",
    "controller",
    *_TIMING_CONFIG,
    "robots",
    "states_from",
    "repeat",
    "decompose",
)
TIMING = Table(
    name="timing",
    cell_key=_TIMING_CELL,
    row_key=(*_TIMING_CELL, "mode", "unit", "view"),
    config=_TIMING_CONFIG,
    settings=("states", *list(_TIMING_SETTINGS)[:-2]),
    axes=("density", "robots"),
    per_cell=("states", "budget_s", "states_impl", "robot_sample"),
    columns=_cols(
        "scenario:str density:float controller:str impl:str mode:str unit:str view:str "
        "solver:str warm:str relax:str gamma_m:float gamma_t:float tol:float pairs:str "
        "free_check:str robots:int states:int states_from:str repeat:int decompose:str calls:int "
        "median_us:float mean_us:float p5_us:float p95_us:float max_us:float "
        "geometry_median_us:float build_median_us:float solve_median_us:float "
        "overhead_median_us:float sense_median_us:float "
        "iterations_median:float setups:int infeasible:int failed:int free:int budget_hit:bool "
        "answers_checked:int answer_row_violation:float answer_objective_gap:float "
        "answer_velocity_gap:float answers_ok:bool "
        "commit:str host:str timestamp:str"
    )
    | _TIMING_SETTINGS,
    fill=(
        ("impl", "python"),
        ("pairs", NA),
        ("states_from", "apf"),
        ("repeat", 0),
        ("decompose", NA),
        ("answers_checked", 0),
        ("answer_row_violation", math.nan),
        ("answer_objective_gap", math.nan),
        ("answer_velocity_gap", math.nan),
        ("answers_ok", False),
        ("free_check", NA),
        ("free", 0),
    ),
)

_SAFETY_CONFIG = ("impl", "solver", "relax", "gamma_m", "gamma_t", "margin", "pairs")
# The robot and sensing model of a run (bench.sim.robots.RobotModel.settings, METHODS.md 3.1).
_ROBOT_SPEC = (
    "sensing_noise_m:float noise_model:str latency_s:float dropout:float "
    "control_period_s:float robot_model:str tau_s:float a_max_mps2:float"
)
ROBOT_COLUMNS = tuple(_cols(_ROBOT_SPEC))
# Files written before the robot models and the CBF margin were made with the ideal
# robot (its control period, the scenario's dt, not recorded: NaN); their margin is not
# recorded either (NaN).
_ROBOT_FILL = (
    ("sensing_noise_m", 0.0),
    ("noise_model", "shared"),
    ("latency_s", 0.0),
    ("dropout", 0.0),
    ("control_period_s", math.nan),
    ("robot_model", "single"),
    ("tau_s", 0.0),
    ("a_max_mps2", math.inf),
    ("margin", math.nan),
)
_SAFETY_CELL = ("scenario", "controller", *_SAFETY_CONFIG, *ROBOT_COLUMNS, "seed")
SAFETY = Table(
    name="safety",
    cell_key=_SAFETY_CELL,
    row_key=_SAFETY_CELL,
    config=_SAFETY_CONFIG,
    settings=tuple(_SAFETY_SETTINGS)[:-2],
    axes=("seed",),
    columns=_cols(
        "scenario:str controller:str impl:str solver:str relax:str gamma_m:float gamma_t:float "
        f"margin:float pairs:str {_ROBOT_SPEC} "
        "seed:int cbf_order:int arrived:int total:int last_arrival_s:float "
        "min_pair_margin_m:float min_boundary_margin_m:float violation_steps:int "
        "max_penetration_m:float solves:int infeasible:int infeasible_pair:int failed:int "
        "recoveries:int brakes:int max_slack:float recovery_time_share:float "
        "recovery_cost_factor:float chatter_mps2:float reversal_share:float "
        "throughput_robots_per_s:float stalled:bool timeout:bool mean_speed_mps:float "
        "progress_speed_mps:float path_length_m:float "
        "commit:str host:str timestamp:str"
    )
    | _SAFETY_SETTINGS,
    fill=(("impl", "python"), *_ROBOT_FILL),
)


def _robustness_columns() -> dict[str, str]:
    """safety.csv's columns with the integration step ``dt`` [s] moved into the key,
    before the seed."""
    out: dict[str, str] = {}
    for col, dtype in SAFETY.columns.items():
        if col == "dt":
            continue
        if col == "seed":
            out["dt"] = "float"
        out[col] = dtype
    return out


# robustness.csv (METHODS.md 3.2): safety.csv's runs, one disturbance axis at a time,
# keyed also on dt (the control-period axis runs at a fine step).
_ROBUSTNESS_CELL = (*_SAFETY_CELL[:-1], "dt", "seed")
ROBUSTNESS = Table(
    name="robustness",
    cell_key=_ROBUSTNESS_CELL,
    row_key=_ROBUSTNESS_CELL,
    config=_SAFETY_CONFIG,
    settings=tuple(c for c in SAFETY.settings if c != "dt"),
    axes=("seed",),
    columns=_robustness_columns(),
    fill=SAFETY.fill,
)

TABLES = {t.name: t for t in (TIMING, SAFETY, ROBUSTNESS)}

# warm is a string ("warm", "cold" or NA) so the APF, which has no solver, fits the same key.
MODES = ("centralized", "distributed")
UNITS = ("step", "robot")
VIEWS = ("replay", "closed_loop")


def controller_key(describe: dict[str, Any], table: Table) -> dict[str, Any]:
    """The ``table.config`` columns of a controller's ``describe()``, in their table form.

    warm: ``"warm"`` / ``"cold"``; a parameter the controller lacks (the APF has no
    solver): NA for a string column, NaN for a number; no impl: python (the only one);
    and where the table's key has it, ``decompose`` (:func:`decompose_key`).
    """
    out: dict[str, Any] = {}
    for col in table.config:
        value = describe.get(col)
        if col == "warm" and isinstance(value, bool | np.bool_):
            value = "warm" if value else "cold"
        elif col == "free_check":  # cbf-distributed's, listed only when on
            value = "on" if value is True else NA
        elif value is None and col == "impl":
            value = DEFAULT_IMPL
        elif value is None:
            value = math.nan if table.columns[col] == "float" else NA
        out[col] = value
    if "decompose" in table.cell_key:  # not a parameter's value: decompose_key
        out["decompose"] = decompose_key(describe)
    return out


class SchemaError(ValueError):
    """A results file does not match its table's schema."""


def unknown_settings(table: Table) -> dict[str, Any]:
    """The settings columns that a frame may lack, with their "not recorded" value: NaN,
    ``-``, and the current :data:`VERSION` (a frame built in code, not read from a file)."""
    out: dict[str, Any] = {VERSION_COLUMN: VERSION}
    for col in (*table.settings, SETTINGS_COLUMN):
        dtype = table.columns[col]
        if dtype in ("str", "float"):
            out[col] = NA if dtype == "str" else math.nan
    return out


def normalize(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Columns in schema order with schema dtypes; missing strings become ``-``.

    Settings columns that ``df`` lacks are filled with :func:`unknown_settings`, and the
    columns of ``table.fill`` with their value (files written before the column existed).
    """
    fill = {c: v for c, v in filled(table).items() if c not in df.columns}
    if fill:
        df = df.assign(**fill)
    check_columns(list(df.columns), table)
    out = {  # built apart and framed once (inserting is slow)
        col: normal_column(
            df[col].tolist(), lambda c=col: df[c], dtype, f"{table.name} column {col!r}"
        )
        for col, dtype in table.columns.items()
    }
    return framed(out, table)


def filled(table: Table) -> dict[str, Any]:
    """The value of each column a frame may lack (:func:`normalize`)."""
    return {**unknown_settings(table), **dict(table.fill)}


def check_columns(columns: Sequence[str], table: Table) -> None:
    """SchemaError unless ``columns`` are the table's (in any order)."""
    missing = [c for c in table.columns if c not in columns]
    if missing:
        raise SchemaError(f"{table.name} table lacks columns: {', '.join(missing)}")
    extra = [c for c in columns if c not in table.columns]
    if extra:
        raise SchemaError(f"{table.name} table has unknown columns: {', '.join(extra)}")


def normal_column(values: list[Any], series: Any, dtype: str, where: str) -> Any:
    """One column's ``values`` in ``dtype`` (a list of str, or an array); pandas converts
    what is not plain scalars, from ``series()``; SchemaError names ``where``."""
    try:
        return plain_column(values, dtype, NA)
    except (ValueError, TypeError, OverflowError):  # not plain scalars: pandas converts
        try:
            return pandas_column(series(), dtype, NA).to_numpy()
        except (ValueError, TypeError) as exc:
            raise SchemaError(f"{where} is not {dtype}: {exc}") from exc


def framed(columns: dict[str, Any], table: Table) -> pd.DataFrame:
    """The frame of normalized columns (:func:`normal_column`), in their order."""
    return pd.DataFrame(
        {
            c: pd.array(v, dtype="str") if table.columns[c] == "str" else v
            for c, v in columns.items()
        }
    )


def sort(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Rows sorted by the row key (files are written sorted)."""
    return df.iloc[sort_order(df, table)].reset_index(drop=True)


def sort_order(df: pd.DataFrame, table: Table) -> list[int]:
    """Positions of ``df``'s rows in the order :func:`sort` gives (stable)."""
    flat = df.reset_index(drop=True)
    return [int(i) for i in flat.sort_values(list(table.row_key), kind="stable").index]


# Key columns added after cells were stored under the key text without them (samples files
# are named by it, ``bench.timing.store``): they enter the text only off their fill value
# (NA), as ``|name=value``, so that a cell without them keeps its text.
OPTIONAL_KEY = ("free_check", "decompose")


def key_strings(df: pd.DataFrame, columns: tuple[str, ...]) -> list[str]:
    """Stable text form of each row's key (floats by repr, so 5.0 and 5 match;
    :data:`OPTIONAL_KEY` columns only where not NA). Built from plain lists: a sweep
    calls it on every cell's few rows, where pandas' per-column string work is slow."""
    return key_texts([(c, df[c].tolist(), pd.api.types.is_float_dtype(df[c])) for c in columns])


def key_texts(columns: Sequence[tuple[str, list[Any], bool]]) -> list[str]:
    """:func:`key_strings` of (name, values, whether floats) per key column."""
    parts: list[list[str]] = []
    for col, values, floats in columns:
        if col in OPTIONAL_KEY and parts:  # joined below with "|": on the previous part
            parts[-1] = [
                p if str(v) == NA else f"{p}|{col}={v}"
                for p, v in zip(parts[-1], values, strict=True)
            ]
            continue
        if floats:
            parts.append(["nan" if pd.isna(x) else repr(float(x)) for x in values])
        else:
            parts.append([str(v) for v in values])
    if not parts:
        return []
    return ["|".join(row) for row in zip(*parts, strict=True)]


def decompose_key(describe: dict[str, Any]) -> str:
    """The ``decompose`` key value of a controller's ``describe()``: "on" for a python call
    that decomposes its QP (cbf-central, METHODS.md 4.3), else "-" (the compiled call is
    always decomposed: its impl says so)."""
    python = describe.get("impl") in (None, DEFAULT_IMPL)
    return "on" if python and describe.get("decompose") is True else NA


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
