"""What a sweep keeps on disk (METHODS.md 6): the table's rows, merged and rewritten
atomically (:func:`append_rows`), the cells already there (:func:`done_keys`), temp files
a killed writer left, and the sidecar ``<table>.errors.json`` of failed cells
(:class:`ErrorLog`). ``bench.tables.sweep`` runs the cells.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from bench import files
from bench.environment import utc_timestamp
from bench.tables import schema, table_file
from bench.tables.records import Records, records
from bench.tables.records import frame as frame_records
from bench.tables.schema import Table


@dataclass
class CellFailure:
    """A cell that raised: its key, the exception's message and traceback."""

    key: dict[str, Any]
    error: str
    traceback: str = ""
    timestamp: str = field(default_factory=utc_timestamp)


def done_keys(out_csv: Path, table: Table) -> set[str]:
    """Cell keys in ``out_csv`` (empty if the file does not exist), whatever their settings."""
    if not out_csv.exists():
        return set()
    df = table_file.read(out_csv, table)
    return set(schema.key_strings(df, table.cell_key)) if len(df) else set()


def errors_path_for(out_csv: Path) -> Path:
    """Sidecar file of failed cells: ``timing.csv`` -> ``timing.errors.json``."""
    return out_csv.with_name(out_csv.stem + ".errors.json")


def append_rows(out_csv: Path, table: Table, rows: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """Merge ``rows`` into ``out_csv`` and rewrite it atomically, sorted by the row key.

    A row whose row key is already in the file replaces the old row (no duplicates).
    Returns the table as written.
    """
    store = TableAppender(out_csv, table)
    store.append(rows)
    store.flush()
    return store.frame()


class TableAppender:
    """The rows of ``out_csv`` as one writer merges into it, cell after cell: the file is
    read once (at the first :meth:`append`); appended rows are merged into the table in
    memory when it is written (atomically, sorted by the row key) or asked for
    (:meth:`frame`), so a sweep of n cells reads it once instead of n times. Only for a
    file nobody else writes meanwhile (a sweep's own table). write_every_s: rewrite the
    file at most this often [s] (0: at every append), the rest at :meth:`flush`; a sweep
    of short cells (the robustness set's closed loops take about 0.2 s) would otherwise
    spend more time rewriting its table than running them, and a killed sweep loses at
    most that much of its work."""

    def __init__(self, out_csv: Path, table: Table, write_every_s: float = 0.0) -> None:
        self.out_csv, self.table = out_csv, table
        self.write_every_s = write_every_s
        self._frame: pd.DataFrame | None = None
        self._keys: list[str] = []
        self._pending: list[tuple[pd.DataFrame | Records, list[str]]] = []  # not yet merged
        self._unwritten = False
        self._written_at = -math.inf

    def _load(self) -> None:
        if self._frame is not None:
            return
        if self.out_csv.exists():
            self._frame = table_file.read(self.out_csv, self.table)
        else:
            self._frame = self.table.empty()
        self._keys = schema.key_strings(self._frame, self.table.row_key) if len(self._frame) else []

    def append(self, rows: Sequence[dict[str, Any]] | pd.DataFrame | Records) -> None:
        """Add ``rows`` (dicts, :class:`Records`, or a frame ``schema.normalize`` made; a
        row whose row key is there replaces the old one) and rewrite the file
        (``write_every_s``). The rows are merged into the table (sorted, the records framed
        together) only when it is written or asked for (:meth:`frame`): merging and
        sorting the whole table at every cell of a sweep of short cells cost more than the
        cells."""
        self._load()
        new = rows if isinstance(rows, pd.DataFrame | Records) else records(rows, self.table)
        if isinstance(new, Records) and new.n:
            self._pending.append((new, new.key_texts(self.table.row_key)))
        elif isinstance(new, pd.DataFrame) and len(new):
            self._pending.append((new, schema.key_strings(new, self.table.row_key)))
        self._unwritten = True
        if time.monotonic() - self._written_at >= self.write_every_s:
            self.flush()

    def frame(self) -> pd.DataFrame:
        """The table: the file's rows with every appended row merged, sorted by row key."""
        self._load()
        if self._pending:
            self._merge_pending()
        assert self._frame is not None
        return self._frame

    def _merge_pending(self) -> None:
        """Merge the appended frames in order (a row key given again: its last row)."""
        assert self._frame is not None
        frames = [self._frame]
        pending = (rows for rows, _ in self._pending)
        for are_records, run in itertools.groupby(pending, key=lambda r: isinstance(r, Records)):
            group = list(run)  # each run of records framed as one
            frames.extend([frame_records(group, self.table)] if are_records else group)
        keys = self._keys + [k for _, ks in self._pending for k in ks]
        self._pending = []
        last = {k: i for i, k in enumerate(keys)}
        keep = [last[k] == i for i, k in enumerate(keys)]
        merged = pd.concat([f for f in frames if len(f)], ignore_index=True)
        merged = merged[keep].reset_index(drop=True) if len(merged) else self.table.empty()
        keys = [k for k, ok in zip(keys, keep, strict=True) if ok]
        order = schema.sort_order(merged, self.table)
        self._frame = merged.iloc[order].reset_index(drop=True)
        self._keys = [keys[i] for i in order]

    def flush(self) -> None:
        """Write the rows appended since the last write (nothing if none)."""
        if self._unwritten:
            files.write_csv(self.out_csv, self.frame())
            self._unwritten = False
            self._written_at = time.monotonic()


def remove_stale_temps(out_csv: Path) -> list[Path]:
    """Delete temp files that a killed writer of ``out_csv`` left (``.timing.csv.*.tmp``).

    ``bench.files`` writes ``.<name>.<random>.tmp`` beside the target and moves it into
    place; a process killed in between leaves it behind. One sweep writes a file at a
    time, so any such file at the start of a sweep is stale.
    """
    stale = list(out_csv.parent.glob(f".{out_csv.name}.*.tmp")) if out_csv.parent.exists() else []
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


class ErrorLog:
    """The sidecar ``<table>.errors.json`` of failed cells, by cell-key text; rewritten
    atomically on every change and removed once it is empty."""

    def __init__(self, out_csv: Path) -> None:
        self.path = errors_path_for(out_csv)
        self.errors: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            try:
                items = files.read_json(self.path)
            except (OSError, ValueError):
                items = []
            self.errors = {
                str(item.get("key_text", "")): item for item in items if isinstance(item, dict)
            }

    def save(self) -> None:
        if self.errors:
            files.write_json(self.path, [self.errors[k] for k in sorted(self.errors)])
        else:
            self.path.unlink(missing_ok=True)

    def forget(self, texts: Iterable[str]) -> None:
        """Earlier failures of cells that have since succeeded (their key is in the CSV)."""
        for text in texts:
            self.errors.pop(text, None)
        if self.path.exists() or self.errors:
            self.save()

    def succeeded(self, text: str) -> None:
        if self.errors.pop(text, None) is not None:
            self.save()

    def failed(self, text: str, failure: CellFailure) -> None:
        self.errors[text] = {
            "key_text": text,
            "key": failure.key,
            "error": failure.error,
            "traceback": failure.traceback,
            "timestamp": failure.timestamp,
        }
        self.save()
