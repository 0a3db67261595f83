"""Resume (METHODS.md 6.1): what a results file already holds, checked
against the planned cells before any work, :func:`prepare`.

A planned cell is *done* when the file holds its cell key with every row the cell
makes (``cell.expected_rows()``, if it has that method), made with the same
settings (``cell.settings()``; ``bench.tables.settings``). The check is per *series*: the
rows of one cell key but for the table's axes (robots and density of a timing
series, the seed of a safety cell) must share every other setting, since reports
compare and average along a series; the table's ``per_cell`` settings (a timing
cell's states and budget, which a plan sets per M) are compared cell by cell
instead. When the file holds rows of a planned series or cell made with other
settings, :func:`prepare` refuses with one line naming the setting
and offering ``--force`` or a new ``--out``; results are never mixed.

With ``force``, nothing is lost either: the file is first copied to
``<name>.bak-<time>`` (``bench.files.backup``), then the rows made with other
settings are dropped (and listed), or for a damaged file the lines that do not
parse, or for a file of an older schema the whole file, which the backup keeps.
Rows made at another commit are reused, with a warning.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from bench import files
from bench.environment import git_commit
from bench.errors import UsageError
from bench.files import backup
from bench.tables import schema, settings
from bench.tables.schema import NA, VERSION, SchemaError, Table
from bench.tables.table_file import REGENERATE, TableFile, read_table

OFFER = "run into a new --out, or add --force to back the file up and replace those rows"


def planned_settings(cell: Any) -> dict[str, Any]:
    """``cell.settings()``, or for a cell without that method its key."""
    get: Callable[[], dict[str, Any]] | None = getattr(cell, "settings", None)
    return dict(get()) if get is not None else dict(cell.key())


def _series_text(frame: pd.DataFrame, table: Table) -> list[str]:
    return schema.key_strings(frame, table.series_key)


def _label(key: dict[str, Any], table: Table) -> str:
    """A series as messages name it: ``cbf-central on tello-lab (solver=osqp, ...)``;
    a column at the value ``table.fill`` gives older files is left out."""
    fill = dict(table.fill)
    rest = [
        f"{c}={key[c]}"
        for c in table.series_key
        if c not in ("scenario", "controller")
        and settings.canonical(key.get(c)) is not None
        and settings.canonical(key[c]) != settings.canonical(fill.get(c))
    ]
    where = f"{key.get('controller', '?')} on {key.get('scenario', '?')}"
    return where + (f" ({', '.join(rest)})" if rest else "")


@dataclass
class Resume:
    """What :func:`prepare` found: the cell-key texts already done, and the lines it
    printed (backups, dropped rows, commit warnings)."""

    done: set[str] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)


def _expected(cell: Any, text: str, extra: tuple[str, ...]) -> set[tuple[str, ...]]:
    get = getattr(cell, "expected_rows", None)
    if get is None:
        return set()
    return {(text, *(str(row[c]) for c in extra)) for row in get()}


def _along(table: Table) -> tuple[str, ...]:
    """What a series need not share: its axes and the per-cell settings."""
    return (*table.axes, *table.per_cell)


def _per_cell(
    recorded: dict[str, Any], want: dict[str, Any], table: Table
) -> list[tuple[str, Any, Any]]:
    """The per-cell settings (``table.per_cell``) in which a stored cell differs."""
    other = tuple(k for k in set(recorded) | set(want) if k not in table.per_cell)
    return settings.differences(recorded, want, other)


def _planned_series(
    cells: Sequence[Any], keys: Sequence[dict[str, Any]], table: Table
) -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """Series text -> (a key, the settings) of the planned cells; the plan must agree."""
    texts = _series_text(schema.cell_key_frame(keys, table), table)
    out: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {}
    for cell, key, text in zip(cells, keys, texts, strict=True):
        mine = planned_settings(cell)
        if text not in out:
            out[text] = (key, mine)
            continue
        diffs = settings.differences(out[text][1], mine, _along(table))
        if diffs:
            raise ValueError(
                f"the cells of one sweep disagree within the series {_label(key, table)}: "
                f"{settings.describe_differences(diffs, 'in one', 'in another')}; a setting "
                "that cells of one table vary must be a cell-key column (bench.tables.schema)"
            )
    return out


def _conflicts(
    stored: pd.DataFrame,
    planned: dict[str, tuple[dict[str, Any], dict[str, Any]]],
    table: Table,
    cells: dict[str, dict[str, Any]],
) -> tuple[list[bool], list[str]]:
    """Per stored row: made with other settings than its planned series (or, for the
    per-cell settings, than its planned cell in ``cells``: cell-key text -> settings)?
    And one line per conflicting series saying how."""
    series = _series_text(stored, table)
    texts = schema.key_strings(stored, table.cell_key) if table.per_cell else series
    bad = [False] * len(stored)
    lines: dict[str, str] = {}
    seen: dict[tuple[str, str, str], list[tuple[str, Any, Any]] | None] = {}
    rows = stored.to_dict("records")
    for i, (text, cell, row) in enumerate(zip(series, texts, rows, strict=True)):
        if text not in planned:
            continue
        recorded = settings.from_row(row, table)
        own = cell if table.per_cell and cell in cells else ""
        marker = (text, own, repr(settings.canonical(recorded)))
        if marker not in seen:
            want = planned[text][1]
            if recorded is None:
                seen[marker] = [("settings", "not recorded", "recorded")]
            else:
                found = settings.differences(recorded, want, _along(table))
                if own:
                    found += _per_cell(recorded, cells[own], table)
                seen[marker] = found or None
        diffs = seen[marker]
        if diffs:
            bad[i] = True
            if text not in lines:
                what = settings.describe_differences(diffs, "in the file", "now")
                lines[text] = f"{_label(planned[text][0], table)}: {what}"
    return bad, list(lines.values())


def _rows_label(rows: pd.DataFrame, table: Table) -> str:
    """``"4 row(s): apf on tello-lab seed 0-3"`` for the rows a repair drops."""
    groups = []
    for _, part in rows.groupby(list(table.series_key), dropna=False, sort=True):
        spans = []
        for axis in table.axes:
            values = sorted({v for v in part[axis] if settings.canonical(v) is not None})
            if values:
                span = f"{values[0]}-{values[-1]}" if len(values) > 1 else f"{values[0]}"
                spans.append(f"{axis} {span}")
        groups.append(" ".join([_label(part.iloc[0].to_dict(), table), *spans]))
    shown = "; ".join(groups[:3]) + (f"; and {len(groups) - 3} more" if len(groups) > 3 else "")
    return f"{len(rows)} row(s): {shown}"


def _read(out_csv: Path, table: Table, force: bool, notes: list[str]) -> TableFile | None:
    """The file as read (None: none, or moved aside by --force)."""
    try:
        return read_table(out_csv, table)
    except SchemaError:
        if not force:
            raise
    copy = backup(out_csv)
    try:
        found = read_table(out_csv, table, lenient=True)
    except SchemaError as exc:
        out_csv.unlink()
        notes.append(f"--force: {out_csv} cannot be read ({exc}); moved it to {copy}")
        return None
    lines = ", ".join(str(b.line) for b in found.bad[:10])
    more = f" and {len(found.bad) - 10} more" if len(found.bad) > 10 else ""
    files.write_csv(out_csv, schema.sort(found.frame, table))
    notes.append(
        f"--force: backed up {out_csv} to {copy}; dropped {len(found.bad)} line(s) that do "
        f"not parse or repeat a row key (line {lines}{more})"
    )
    found.bad = []
    return found


def prepare(
    cells: Sequence[Any],
    keys: Sequence[dict[str, Any]],
    texts: Sequence[str],
    table: Table,
    out_csv: Path,
    force: bool = False,
) -> Resume:
    """Check ``out_csv`` against the planned cells (their keys and key texts) before any
    work; the cells already done. UsageError naming the setting if the file holds rows
    of a planned series made with other settings (unless ``force``), SchemaError if it
    is damaged (unless ``force``)."""
    res = Resume()
    planned = _planned_series(cells, keys, table)
    if not out_csv.exists():
        return res
    found = _read(out_csv, table, force, res.notes)
    if found is None:
        return res
    stored = found.frame
    if found.version < VERSION:
        if not force:
            raise UsageError(
                f"{out_csv} was written by an older tubebench (schema version {found.version}; "
                f"this one writes {VERSION}), whose cells are keyed and recorded differently, so "
                f"it cannot be resumed; {REGENERATE} (the file is backed up first)"
            )
        copy = backup(out_csv)
        out_csv.unlink()
        res.notes.append(
            f"--force: {out_csv} has schema version {found.version}; moved its "
            f"{len(stored)} row(s) to {copy}"
        )
        return res
    own = (
        {t: planned_settings(c) for c, t in zip(cells, texts, strict=True)}
        if table.per_cell
        else {}
    )
    bad, lines = _conflicts(stored, planned, table, own)
    if lines:
        more = f" (and {len(lines) - 1} more series)" if len(lines) > 1 else ""
        if not force:
            raise UsageError(
                f"{out_csv} holds rows made with other settings: {lines[0]}{more}; {OFFER}"
            )
        copy = backup(out_csv)
        drop = pd.Series(bad, index=stored.index)
        res.notes.append(
            f"--force: backed up {out_csv} to {copy}; removed {_rows_label(stored[drop], table)} "
            f"made with other settings ({lines[0]}{more})"
        )
        stored = stored[~drop].reset_index(drop=True)
        files.write_csv(out_csv, schema.sort(stored, table))
    res.done = _done(cells, texts, stored, table)
    res.notes += _commit_warning(out_csv, stored, res.done, table)
    return res


def _done(
    cells: Sequence[Any], texts: Sequence[str], stored: pd.DataFrame, table: Table
) -> set[str]:
    """Cell-key texts of the planned cells whose every expected row is stored."""
    extra = tuple(c for c in table.row_key if c not in table.cell_key)
    stored_texts = schema.key_strings(stored, table.cell_key) if len(stored) else []
    have = set(stored_texts)
    rows = (
        {
            (t, *(str(v) for v in vals))
            for t, *vals in zip(stored_texts, *(stored[c] for c in extra), strict=True)
        }
        if extra and len(stored)
        else set()
    )
    done = set()
    for cell, text in zip(cells, texts, strict=True):
        if text in have and _expected(cell, text, extra) <= rows:
            done.add(text)
    return done


def _commit_warning(out_csv: Path, stored: pd.DataFrame, done: set[str], table: Table) -> list[str]:
    """A warning when rows that are reused were made at another commit."""
    if not done or stored.empty:
        return []
    now = git_commit()
    if now in ("", NA, "unknown"):
        return []
    reused = stored[[t in done for t in schema.key_strings(stored, table.cell_key)]]
    other = reused[~reused["commit"].isin([now, NA, "", "unknown"])]
    if other.empty:
        return []
    commits = ", ".join(sorted(set(other["commit"]))[:3])
    return [
        f"warning: {out_csv}: {len(other)} reused row(s) were made at commit {commits}, "
        f"this is {now}; their results may differ from what this commit would measure"
    ]
