"""The timing phase's cells run into ``timing.csv``, one at a time: :class:`TimingSweep`
(``bench.job.timing_phase`` decides which cells, in which order)."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class TimingSweep:
    """Runs cells into ``timing.csv`` one at a time under one progress bar; keeps each
    finished cell's rows (for the QP scaling rule) and counts what it did. The file is
    checked against the plan and read once (:meth:`start`), not at every cell."""

    csv: Path
    bar: Any
    resumed: Any = None  # bench.tables.resume.Resume of the whole plan (start)
    appender: Any = None  # bench.tables.sweep_files.TableAppender of csv (start)
    done: int = 0
    skipped: int = 0
    failed: list[str] = field(default_factory=list)
    rows: dict[str, Any] = field(default_factory=dict)  # cell-key text -> its rows
    spent: dict[str, float] = field(default_factory=dict)  # account -> wall time [s]

    def _worker(self, cell: Any) -> list[dict[str, Any]]:
        from bench.tables import schema

        rows = list(cell.run())
        self.rows[schema.cell_key_strings([cell.key()], schema.TIMING)[0]] = rows
        return rows

    def start(self, planned: list[Any], resumed: Any = None) -> None:
        """Check ``csv`` once against every ``planned`` cell (what is done already), unless
        the caller checked it already (``resumed``: ``bench.tables.sweep.check_resume``'s)."""
        from bench.tables import schema, sweep, sweep_files

        if resumed is None:
            resumed = sweep.check_resume(planned, schema.TIMING, self.csv)
        self.resumed = resumed
        self.appender = sweep_files.TableAppender(
            self.csv, schema.TIMING, write_every_s=sweep.WRITE_EVERY_S
        )

    def close(self) -> None:
        """Write what the cells merged since the table's last write (at most
        ``bench.tables.sweep.WRITE_EVERY_S`` old: the cells share one appender)."""
        if self.appender is not None:
            self.appender.flush()

    def run(self, cells: list[Any], label: str, account: str = "") -> None:
        """Run ``cells``; their wall time adds to ``spent[account]`` (default: ``label``)."""
        from bench.tables import schema, sweep

        if not cells:
            return
        t0 = time.perf_counter()
        self.bar.total += len(cells)
        self.bar.set_postfix_str(label)
        res = sweep.run_sweep(  # the shared appender writes every 2 s and at close()
            cells,
            schema.TIMING,
            self.csv,
            jobs=1,
            progress=False,
            worker=self._worker,
            resumed=self.resumed,
            appender=self.appender,
        )
        self.failed.extend(f"{f.key}: {f.error}" for f in res.failed)
        for f in res.failed:
            self.bar.write(f"timing cell failed: {f.error}", file=sys.stderr)
        self.done += res.done
        self.skipped += res.skipped
        self.bar.update(len(cells))
        key = account or label
        self.spent[key] = self.spent.get(key, 0.0) + time.perf_counter() - t0

    def rows_of(self, cell: Any) -> Any:
        """The rows of ``cell``: from this run (as the worker returned them: the columns the
        scaling rule reads need no normalizing), else from ``timing.csv`` (a resumed run)."""
        import pandas as pd

        from bench.tables import schema, table_file

        text = schema.cell_key_strings([cell.key()], schema.TIMING)[0]
        if text in self.rows:
            return pd.DataFrame(self.rows[text])
        if not self.csv.exists():
            return None
        df = table_file.read(self.csv, schema.TIMING)
        return df[[k == text for k in schema.key_strings(df, schema.TIMING.cell_key)]]
