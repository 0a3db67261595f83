"""Result CSV files read strictly (METHODS.md 6.1): :func:`read_table`.

Every line is checked: a row with the wrong number of fields, a value that does not
parse as its column's type, or a last row the file ends inside of (a file written
by ``bench.files`` always ends with a newline) is a *bad line*; so is a row whose row key
an earlier line holds (a duplicate, which would count twice in every mean). By default a bad line
is an error naming the file and the line; with ``lenient`` the bad lines are left
out and listed, which is what a repair (``--force``) does after ``bench.files.backup``.

Files carry their schema version in the ``schema_version`` column (a file without
it is version 1). An older file is migrated in memory by ``MIGRATIONS`` (its
settings are then unknown: NaN, ``-``) so that reports can still read it; a file
of a newer version, or one lacking columns that no migration supplies, is refused
with a message that says how to regenerate it.
"""

from __future__ import annotations

import csv
import io as _io
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bench.tables.schema import (
    NA,
    RECOVERY_COLUMNS,
    SETTINGS_COLUMN,
    VERSION,
    VERSION_COLUMN,
    SchemaError,
    Table,
    key_strings,
    normalize,
    unknown_settings,
)

REGENERATE = "regenerate it: run the command into a new --out, or again with --force"


@dataclass(frozen=True)
class BadLine:
    """A line of a results file that does not parse: its number (1 = the header) and why."""

    line: int
    reason: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.reason}"


@dataclass
class TableFile:
    """A results file as read: its rows (schema-normalized), version and bad lines."""

    path: Path
    frame: pd.DataFrame
    version: int = VERSION
    bad: list[BadLine] = field(default_factory=list)


def _v1_to_v2(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Version 1 recorded no settings: they are added as not recorded (NaN, ``-``)."""
    fill = {c: str(v) for c, v in unknown_settings(table).items() if c not in df.columns}
    return df.assign(**fill).assign(**{VERSION_COLUMN: "1"})


def _add_filled_columns(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Columns added later with a value that holds for every older row (``Table.fill``:
    ``impl`` is ``python`` in a file written before the compiled path existed, the robot
    model the ideal one before the robot models)."""
    fill = {c: str(v) for c, v in table.fill if c not in df.columns}
    return df.assign(**fill)


def _v3_to_v4(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Up to version 3, solver failures counted as infeasible and chatter per step: refused."""
    version = df[VERSION_COLUMN].iloc[0] if len(df) else "3"
    raise SchemaError(
        f"{table.name} table of schema version {version} was written before solver failures "
        "were counted apart from infeasible solves (and chatter became a rate), so its "
        f"counts cannot be read as today's; {REGENERATE}"
    )


def _pairs_column(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Up to version 6 a safety or robustness run kept cbf-central's pair form only in its
    settings JSON (``neighbours`` unless a parameter chose another; before version 6 there
    was no other): it becomes the key column ``pairs``, ``-`` for a controller without
    one. A timing file has the column already."""
    if "pairs" not in table.columns or "pairs" in df.columns:
        return df
    texts = df[SETTINGS_COLUMN] if SETTINGS_COLUMN in df.columns else [NA] * len(df)
    pairs = [
        _recorded_pairs(text) or ("neighbours" if ctrl == "cbf-central" else NA)
        for text, ctrl in zip(texts, df["controller"], strict=True)
    ]
    return df.assign(pairs=pairs)


def _recorded_pairs(text: str) -> str | None:
    """The ``pairs`` entry of a row's settings JSON (None: none, or no JSON)."""
    try:
        value = json.loads(text).get("pairs")
    except (ValueError, AttributeError):
        return None
    return value if isinstance(value, str) else None


def _decompose_column(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Up to version 7 a timing row kept cbf-central's ``decompose`` only in its settings
    JSON: a python row that says true becomes ``on`` (a folder could hold one form only,
    both sharing one key), every other ``-``; the answer check columns: not checked; the
    free check off (``-``), no robot free. A safety or robustness file has no new columns."""
    if "decompose" not in table.columns or "decompose" in df.columns:
        return _add_filled_columns(df, table)
    texts = df[SETTINGS_COLUMN] if SETTINGS_COLUMN in df.columns else [NA] * len(df)
    impls = df["impl"] if "impl" in df.columns else ["python"] * len(df)
    values = [
        "on" if impl == "python" and _recorded(text, "decompose") is True else NA
        for text, impl in zip(texts, impls, strict=True)
    ]
    return _add_filled_columns(df.assign(decompose=values), table)


def _recorded(text: str, name: str) -> object:
    """The ``name`` entry of a row's settings JSON (None: none, or no JSON)."""
    try:
        return json.loads(text).get(name)
    except (ValueError, AttributeError):
        return None


def _recovery_columns(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Up to version 8 no run measured its recovery path's cost: not measured (NaN)."""
    new = [c for c in RECOVERY_COLUMNS if c in table.columns and c not in df.columns]
    return df.assign(**dict.fromkeys(new, "nan"))


def _order_column(df: pd.DataFrame, table: Table) -> pd.DataFrame:
    """Up to version 9 a safety or robustness row kept the CBF's order only in its settings
    JSON (2 for the acceleration-level CBFs, else 1): it becomes the column ``cbf_order``."""
    if "cbf_order" not in table.columns or "cbf_order" in df.columns:
        return df
    texts = df[SETTINGS_COLUMN] if SETTINGS_COLUMN in df.columns else [NA] * len(df)
    return df.assign(cbf_order=["2" if _recorded(t, "order") == 2 else "1" for t in texts])


# version N -> the function that turns a frame of version N (strings) into version N + 1
MIGRATIONS: dict[int, Callable[[pd.DataFrame, Table], pd.DataFrame]] = {
    1: _v1_to_v2,
    2: _add_filled_columns,
    3: _v3_to_v4,
    4: _add_filled_columns,  # the robot-model and margin columns (METHODS.md 3.1)
    5: _add_filled_columns,  # timing: pairs, states_from, repeat (one pass, the APF's states)
    6: _pairs_column,  # safety, robustness: pairs
    7: _decompose_column,  # timing: decompose, the answer check, free_check ("-"), free (0)
    8: _recovery_columns,  # safety, robustness: the recovery path's cost (not measured)
    9: _order_column,  # safety, robustness: the CBF's order, from the settings JSON
}


def _value_error(value: str, dtype: str) -> str | None:
    """Why ``value`` is not a ``dtype`` value of a results file (None: it is)."""
    text = value.strip()
    if dtype == "str":
        return None
    if dtype == "float":
        if text.lower() in ("", "nan"):
            return None
        try:
            float(text)
        except ValueError:
            return f"{value!r} is not a number"
        return None
    if dtype == "int":
        try:
            int(text)
        except ValueError:
            return f"{value!r} is not an integer"
        return None
    if text.lower() in ("true", "false", "1", "0"):
        return None
    return f"{value!r} is not true or false"


def _records(
    path: Path, text: str, table: Table
) -> tuple[list[str], list[tuple[int, list[str]]], list[BadLine]]:
    """Header, good records (with their line numbers) and bad lines of the CSV ``text``."""
    reader = csv.reader(_io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise SchemaError(f"{path} is empty; {REGENERATE}") from None
    except csv.Error as exc:
        raise SchemaError(f"{path} line 1: not a CSV header ({exc}); {REGENERATE}") from None
    unknown = [c for c in header if c not in table.columns]
    if unknown:
        raise SchemaError(
            f"{path}: {table.name} table has unknown columns {', '.join(unknown)} (written by "
            f"another version of tubebench?); {REGENERATE}"
        )
    dtypes = [table.columns[c] for c in header]
    good: list[tuple[int, list[str]]] = []
    bad: list[BadLine] = []
    truncated = not text.endswith("\n")
    while True:
        try:
            record = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            bad.append(BadLine(reader.line_num, f"not a CSV row ({exc})"))
            continue
        line = reader.line_num
        if not record:
            continue
        if len(record) != len(header):
            bad.append(BadLine(line, f"{len(record)} fields, the header has {len(header)}"))
            continue
        reason = next(
            (
                f"{col}: {err}"
                for col, dtype, value in zip(header, dtypes, record, strict=True)
                if (err := _value_error(value, dtype)) is not None
            ),
            None,
        )
        if reason is not None:
            bad.append(BadLine(line, reason))
            continue
        good.append((line, record))
    if truncated:  # the file ends inside its last row: never accept a cut-off field
        if good and good[-1][0] == reader.line_num:
            good.pop()
        bad = [b for b in bad if b.line != reader.line_num]
        bad.append(BadLine(reader.line_num, "the file ends inside this row (truncated)"))
    return header, good, bad


def _duplicates(frame: pd.DataFrame, lines: list[int], table: Table) -> list[BadLine]:
    """The rows whose row key an earlier line of the file holds already: a row is one
    measured unit, so a second row of the same key (a line appended twice) would count
    twice in every mean and interval; each is a bad line naming the first."""
    if not len(frame):
        return []
    first: dict[str, int] = {}
    bad = []
    for text, line in zip(key_strings(frame, table.row_key), lines, strict=True):
        if text in first:
            bad.append(BadLine(line, f"the same row key as line {first[text]} (a duplicate row)"))
        else:
            first[text] = line
    return bad


def _version(df: pd.DataFrame, path: Path) -> int:
    if VERSION_COLUMN not in df.columns:
        return 1
    versions = sorted({int(v) for v in df[VERSION_COLUMN]})
    if len(versions) > 1:
        raise SchemaError(
            f"{path} mixes rows of schema versions {', '.join(map(str, versions))}; {REGENERATE}"
        )
    return versions[0] if versions else VERSION


def read_table(path: Path, table: Table, *, lenient: bool = False) -> TableFile:
    """Read the results file ``path`` of ``table``, strictly.

    lenient: leave out bad lines (listed in ``TableFile.bad``) instead of raising.
    Raises SchemaError naming the file (and line) for a damaged, newer or
    unmigratable file.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SchemaError(f"cannot read {table.name} table {path}: {exc}") from exc
    header, good, bad = _records(path, text, table)
    if bad and not lenient:
        raise SchemaError(
            f"{path} {bad[0]}: the file is truncated or corrupt ({len(bad)} bad line(s)); "
            "rerun the command with --force to back it up and drop the rows that do not parse"
        )
    lines = [line for line, _ in good]
    df = pd.DataFrame([record for _, record in good], columns=header, dtype=object)
    version = _version(df, path)
    if version > VERSION:
        raise SchemaError(
            f"{path} has schema version {version}, this tubebench reads up to {VERSION}: "
            f"update tubebench, or {REGENERATE}"
        )
    for v in range(version, VERSION):
        try:
            df = MIGRATIONS[v](df, table)
        except SchemaError as exc:
            raise SchemaError(f"{path}: {exc}") from None
    for col, dtype in table.columns.items():
        if dtype != "str" and col in df.columns:
            df[col] = df[col].replace({"": np.nan, "nan": np.nan, "NaN": np.nan})
    missing = [c for c in table.columns if c not in df.columns]
    if missing:
        raise SchemaError(
            f"{path}: {table.name} table lacks columns {', '.join(missing)} (schema version "
            f"{version}, written by another version of tubebench); {REGENERATE}"
        )
    try:
        frame = normalize(df, table)
    except SchemaError as exc:
        raise SchemaError(f"{path}: {exc}") from exc
    twice = _duplicates(frame, lines, table)
    if twice and not lenient:
        more = f" ({len(twice)} duplicate row(s))" if len(twice) > 1 else ""
        raise SchemaError(
            f"{path} {twice[0]}{more}; rerun the command with --force to back the file up "
            "and keep the first row of each key"
        )
    if twice:
        drop = {b.line for b in twice}
        frame = frame[[line not in drop for line in lines]].reset_index(drop=True)
        bad = sorted([*bad, *twice], key=lambda b: b.line)
    return TableFile(path=path, frame=frame, version=version, bad=bad)


def read(path: str | Path, table: Table) -> pd.DataFrame:
    """Read and schema-check a results CSV; a clear error names the file, line and column.

    Strict (:func:`read_table`): a truncated or corrupt row is an error
    naming its line; a file of an older schema version is migrated (its settings
    unknown) or refused with a message that says how to regenerate it.
    """
    return read_table(Path(path), table).frame
