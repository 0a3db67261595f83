"""The raw samples of timing cells, one compact ``.npz`` per cell (METHODS.md 5 and 9).

A ``timing.csv`` row summarizes a pass; the claims need the calls themselves to
bootstrap intervals (``bench.claims.bootstrap``). Every timed pass of a cell (each
call mode of the replay, the closed loop) is kept in ``DIR/samples/<digest>.npz``,
where the digest is that of the cell-key text (``bench.tables.schema.cell_key_strings``), so
a row finds its file from its own key columns. :class:`SampleStore` reads a
folder's files lazily.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from bench import files
from bench.tables.schema import TIMING, cell_key_strings
from bench.timing.samples import Samples

SAMPLES_DIR = "samples"  # under a results folder


def samples_file(folder: str | Path, key_text: str) -> Path:
    """Where the samples of the cell with key text ``key_text`` live in ``folder``."""
    digest = hashlib.sha1(key_text.encode()).hexdigest()[:16]
    return Path(folder) / f"{digest}.npz"


def save_cell_samples(folder: str | Path, key: dict[str, Any], passes: list[Samples]) -> Path:
    """Write a cell's passes to its ``.npz`` in ``folder`` (atomically), with its key."""
    return write_samples(folder, cell_key_strings([key], TIMING)[0], passes, key)


def write_samples(
    folder: str | Path, key_text: str, passes: list[Samples], key: dict[str, Any] | None = None
) -> Path:
    """Write passes under a cell-key text (``key``: the key itself, kept for readers)."""
    arrays: dict[str, Any] = {"key_text": np.asarray(key_text), "passes": np.asarray(len(passes))}
    arrays["key"] = np.asarray(json.dumps(files.to_jsonable(key or {}), sort_keys=True))
    for i, samples in enumerate(passes):
        arrays.update(samples.to_arrays(f"p{i}_"))
    return files.write_npz(samples_file(folder, key_text), **arrays)


def load_cell_samples(path: str | Path) -> tuple[str, list[Samples]]:
    """The key text and the passes of one samples file."""
    with np.load(path, allow_pickle=False) as z:
        text = str(z["key_text"])
        return text, [Samples.from_arrays(z, f"p{i}_") for i in range(int(z["passes"]))]


class SampleStore:
    """The samples of a results folder's cells, looked up by cell-key text and pass.

    folder: ``DIR/samples`` (None or missing: an empty store). Files are read on
    first use and kept. :meth:`add` puts passes in directly (synthetic data) and
    :meth:`save` writes what is held.
    """

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else None
        self._cells: dict[str, dict[tuple[str, str], Samples] | None] = {}

    def add(self, key_text: str, passes: list[Samples]) -> None:
        self._cells[key_text] = {(s.mode, s.view): s for s in passes}

    def get(self, key_text: str, mode: str, view: str) -> Samples | None:
        """The pass of a cell in one call mode and view, or None if not stored."""
        if key_text not in self._cells:
            self._cells[key_text] = self._read(key_text)
        cell = self._cells[key_text]
        return None if cell is None else cell.get((mode, view))

    def _read(self, key_text: str) -> dict[tuple[str, str], Samples] | None:
        if self.folder is None:
            return None
        path = samples_file(self.folder, key_text)
        if not path.exists():
            return None
        try:
            text, passes = load_cell_samples(path)
        except (OSError, ValueError, KeyError):
            return None  # unreadable: the rows stand without their samples
        if text != key_text:
            return None
        return {(s.mode, s.view): s for s in passes}

    def save(self, folder: str | Path) -> None:
        """Write every cell held in memory to ``folder`` (synthetic data, copies)."""
        for text, cell in self._cells.items():
            if cell is not None:
                write_samples(folder, text, list(cell.values()))
