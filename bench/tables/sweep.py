"""Sweeps: lists of cells run serially, on local processes (joblib) or on Dask; resumable.

A *cell* is one unit of work of a result table (``bench.tables.schema.Table.cell_key``):
any object with a ``key() -> dict`` giving the table's cell-key columns. A
*worker* maps a cell to its result rows (``list[dict]`` with the table's
columns); the default worker calls ``cell.run()`` (``TimingCell``,
``SafetyCell``).

After each finished cell, :func:`run_sweep` merges its rows into the CSV and
rewrites the whole file atomically (temp file + ``os.replace``, sorted by the
row key; a row key already present is replaced, never duplicated). An
interrupt therefore loses at most the cells in flight, and running the same
sweep again skips every cell already in the file with all its rows and the same
settings (resume, :mod:`bench.tables.resume`: checked before any work; a file holding
rows made with other settings is refused unless ``force``).

A cell that raises is not dropped silently: its key, message and traceback go
to a sidecar ``<table>.errors.json`` next to the CSV (rewritten atomically;
removed once every cell has succeeded), and :class:`SweepResult` lists it so
the CLI exits non-zero.

Execution: ``jobs=1`` (default) runs in this process, in order; ``jobs > 1``
uses joblib's loky process pool; ``dask=ADDRESS`` submits the cells to a
running ``dask.distributed`` scheduler and ``dask="local"`` starts a
``LocalCluster`` with ``jobs`` worker processes of one thread each. Timing
sweeps should keep ``jobs=1``: concurrent cells share cores, caches and memory
bandwidth, and distort each other's timings. Worker processes see the
controllers registered in this one (``controllers.register`` in a script): the
classes of the cells' controllers go with each cell and are registered there;
a class the workers cannot load gives an error that says so.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from bench.environment import cores_available
from bench.errors import UsageError
from bench.tables import resume, schema
from bench.tables.records import Records, records
from bench.tables.schema import NA, Table
from bench.tables.settings import to_columns
from bench.tables.sweep_files import CellFailure, ErrorLog, TableAppender, remove_stale_temps

WRITE_EVERY_S = 2.0  # a sweep rewrites its table at most this often (and at its end) [s]


class Cell(Protocol):
    """What a sweep needs of a cell: its key in the result table."""

    def key(self) -> dict[str, Any]: ...


Worker = Callable[[Any], list[dict[str, Any]]]
# a cell's outcome: (its index, ok, rows | (message, traceback), seconds it ran)
Outcome = tuple[int, bool, Any, float]


def with_impls(names: list[str], impls: list[str] | None) -> list[tuple[str, str | None]]:
    """(controller, impl) pairs: every impl of ``impls`` the controller has (None: its own);
    the impl axis of the timing and safety sweeps' cells."""
    import controllers

    if not impls:
        return [(name, None) for name in names]
    pairs: list[tuple[str, str | None]] = []
    for name in names:
        have = controllers.get_class(name).impls
        if len(have) == 1:  # one impl, no impl parameter: its cell as before
            pairs += [(name, None)] if have[0] in impls else []
        else:
            pairs += [(name, impl) for impl in impls if impl in have]
    return pairs


def run_cell(cell: Any) -> list[dict[str, Any]]:
    """Default worker: ``cell.run()``."""
    return list(cell.run())


@dataclass
class SweepResult:
    """What a sweep did: cells in total, skipped (already in the CSV), run, and failed."""

    out_csv: Path
    total: int
    skipped: int
    done: int
    failed: list[CellFailure]
    errors_path: Path
    # seconds each cell run here took in its worker, by the index of the cell in ``cells``
    # (its run alone: not the sending, nor the wait for a free worker)
    cell_s: dict[int, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failed

    def summary(self) -> str:
        text = (
            f"{self.out_csv}: {self.done} cells run, {self.skipped} already there, "
            f"{len(self.failed)} failed (of {self.total})"
        )
        if self.failed:
            text += f"; failures in {self.errors_path}:"
            for f in self.failed:
                text += f"\n  {_key_text(f.key)}: {f.error}"
        return text


# -- keys ----------------------------------------------------------------------


def _key_text(key: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in key.items() if v not in (NA, None))


# -- execution ---------------------------------------------------------------------


def _plugins(cells: list[Any]) -> dict[str, type]:
    """The classes of the cells' controllers (``cell.controller``), to register in workers."""
    import controllers

    names = {str(c.controller) for c in cells if isinstance(getattr(c, "controller", None), str)}
    out: dict[str, type] = {}
    for name in sorted(names):
        with contextlib.suppress(controllers.ControllerError):  # the cell reports it
            out[name] = controllers.get_class(name)
    return out


_ORPHAN_GUARD = False  # set in a loky worker once it dies with the sweep's process


def _die_with_parent() -> None:
    """In a local worker process (joblib/loky): be killed when the process that started
    it dies, also by SIGKILL, which no handler sees (Linux ``PR_SET_PDEATHSIG``; a no-op
    elsewhere). Loky keeps its workers for reuse, so otherwise they would outlive a
    killed sweep."""
    global _ORPHAN_GUARD
    if _ORPHAN_GUARD or not sys.platform.startswith("linux"):
        return
    _ORPHAN_GUARD = True
    import ctypes
    import os
    import signal

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    if os.getppid() == 1:  # the sweep died before the guard was set
        os._exit(1)


def _guarded(
    worker: Worker,
    index: int,
    cell: Any,
    plugins: dict[str, type] | None = None,
    local: bool = False,
) -> Outcome:
    """Run ``worker(cell)`` and return (index, ok, rows | (message, traceback), seconds
    it ran); first register ``plugins`` (name -> controller class) in this process.
    local: this is a loky worker of the sweep's own process (:func:`_die_with_parent`)."""
    if local:
        _die_with_parent()
    t0 = time.perf_counter()
    try:
        if plugins:
            import controllers

            for name, cls in plugins.items():
                controllers.register(name, cls)
        t0 = time.perf_counter()  # the run alone
        return index, True, list(worker(cell)), time.perf_counter() - t0
    except Exception as exc:  # a failed cell is reported, never lost; interrupts propagate
        failure = (f"{type(exc).__name__}: {exc}", traceback.format_exc())
        return index, False, failure, time.perf_counter() - t0


def _serial(worker: Worker, todo: list[tuple[int, Any]]) -> Iterator[Outcome]:
    for index, cell in todo:
        yield _guarded(worker, index, cell)


def _not_sent(exc: BaseException, plugins: dict[str, type]) -> UsageError:
    """The error when cells could not be sent to (or loaded by) the worker processes."""
    own = [n for n, cls in plugins.items() if not cls.__module__.startswith("controllers.")]
    advice = (
        f"; the controllers {', '.join(own)} are registered in this process and the workers "
        "load their classes from their modules: define them in an importable module (or "
        "register them through the tubebench.controllers entry point), or run with --jobs 1"
        if own
        else "; run with --jobs 1 to see the error in this process"
    )
    return UsageError(
        f"the cells could not be run in worker processes ({type(exc).__name__}: {exc}){advice}"
    )


def _joblib(worker: Worker, todo: list[tuple[int, Any]], jobs: int) -> Iterator[Outcome]:
    from joblib import Parallel, delayed

    plugins = _plugins([cell for _, cell in todo])
    parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
    try:  # a task that cannot be sent fails at dispatch, which starts in the call
        yield from parallel(
            delayed(_guarded)(worker, index, cell, plugins, True) for index, cell in todo
        )
    except (ImportError, AttributeError, TypeError, EOFError, OSError) as exc:
        raise _not_sent(exc, plugins) from exc
    except Exception as exc:
        if type(exc).__module__.startswith(("joblib", "loky", "pickle", "_pickle")):
            raise _not_sent(exc, plugins) from exc
        raise
    except BaseException:  # Ctrl-C, SIGTERM (bench.cli.Terminated): no worker outlives us
        _kill_workers()
        raise


def _kill_workers() -> None:
    """Stop loky's worker processes now (they are kept for reuse, and a SIGTERM sent to
    this process alone does not reach them)."""
    from joblib.externals.loky import get_reusable_executor

    with contextlib.suppress(Exception):
        get_reusable_executor().shutdown(wait=True, kill_workers=True)


def _dask(
    worker: Worker, todo: list[tuple[int, Any]], address: str, jobs: int
) -> Iterator[Outcome]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ValueError(
            "--dask needs the dask extra: pip install 'tubebench[dask]' (dask, distributed)"
        ) from exc

    cluster = None
    if address == "local":
        cluster = LocalCluster(
            n_workers=max(1, jobs),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,  # logging.ERROR
        )
        client = Client(cluster)
    else:
        client = Client(address)
    plugins = _plugins([cell for _, cell in todo])
    try:
        futures = {
            client.submit(_guarded, worker, index, cell, plugins, pure=False): index
            for index, cell in todo
        }
        for future in as_completed(list(futures)):
            try:
                yield future.result()
            except Exception as exc:  # the worker process died (KilledWorker, ...)
                yield futures[future], False, (f"{type(exc).__name__}: {exc}", ""), math.nan
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _results(
    worker: Worker, todo: list[tuple[int, Any]], jobs: int, dask: str | None
) -> Iterator[Outcome]:
    """(index, ok, rows | (message, traceback), seconds) of each cell as it finishes."""
    if dask:
        return _dask(worker, todo, dask, jobs)
    if jobs > 1 and len(todo) > 1:
        return _joblib(worker, todo, jobs)
    return _serial(worker, todo)


def _first_of_each(texts: list[str]) -> list[int]:
    """Indices of the first cell of each key (a duplicate runs once)."""
    seen: set[str] = set()
    first = []
    for i, text in enumerate(texts):
        if text not in seen:
            seen.add(text)
            first.append(i)
    return first


def check_resume(
    cells: Sequence[Any], table: Table, out_csv: str | Path, *, force: bool = False
) -> resume.Resume:
    """:func:`bench.tables.resume.prepare` for ``cells`` (duplicates once), its notes printed on
    stderr: what ``out_csv`` already holds, refused or repaired before any work."""
    out_csv = Path(out_csv)
    keys = [c.key() for c in cells]
    texts = schema.cell_key_strings(keys, table)
    unique = _first_of_each(texts)
    found = resume.prepare(
        [cells[i] for i in unique],
        [keys[i] for i in unique],
        [texts[i] for i in unique],
        table,
        out_csv,
        force=force,
    )
    for note in found.notes:
        print(f"tubebench: {note}", file=sys.stderr)
    return found


def run_sweep(
    cells: Iterable[Any],
    table: Table,
    out_csv: str | Path,
    *,
    jobs: int = 1,
    dask: str | None = None,
    progress: bool = True,
    worker: Worker | None = None,
    desc: str | None = None,
    force: bool = False,
    resumed: resume.Resume | None = None,
    appender: TableAppender | None = None,
) -> SweepResult:
    """Run the cells not yet in ``out_csv``, merging each one's rows into it as it finishes.

    cells: objects with ``key()`` (the table's cell-key columns) and optionally
    ``settings()`` and ``expected_rows()`` (:mod:`bench.tables.resume`); duplicates run once.
    jobs: worker processes (1: in this process, in order; > 1: joblib loky;
        with ``dask="local"``: LocalCluster workers). ``jobs <= 0`` means all cores.
    dask: a scheduler address, or ``"local"`` for a LocalCluster.
    worker: cell -> rows; default ``cell.run()``. It must be picklable for jobs > 1
        or dask (a module-level function). The sweep writes the cell's settings
        columns (``bench.tables.settings.to_columns``) into its rows.
    force: replace rows made with other settings, and repair a damaged file, after
        backing it up (:func:`bench.tables.resume.prepare`); without it such a file is an error
        before any work. resumed: the result of :func:`check_resume` for these cells, if
        the caller checked already. appender: the writer of ``out_csv`` (a caller that
        runs several sweeps into one file keeps one, so the file is read once; None: one
        for this sweep).
    Returns a :class:`SweepResult`; failed cells are also in ``<table>.errors.json``.
    """
    from tqdm import tqdm

    out_csv = Path(out_csv)
    remove_stale_temps(out_csv)
    worker = worker or run_cell
    if jobs <= 0:
        jobs = cores_available()
    cells = list(cells)
    keys = [c.key() for c in cells]
    texts = schema.cell_key_strings(keys, table)
    unique = _first_of_each(texts)
    done = (resumed or check_resume(cells, table, out_csv, force=force)).done
    todo = [(i, cells[i]) for i in unique if texts[i] not in done]
    skipped = len(unique) - len(todo)
    errors = ErrorLog(out_csv)
    errors.forget(done & set(texts))
    store = appender or TableAppender(out_csv, table, write_every_s=WRITE_EVERY_S)

    failures: list[CellFailure] = []
    cell_s: dict[int, float] = {}
    finished = 0
    results = _results(worker, todo, jobs, dask)
    bar = tqdm(
        total=len(unique),
        initial=skipped,
        desc=desc or table.name,
        unit="cell",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    try:
        for index, ok, payload, seconds in results:
            cell_s[index] = seconds
            if ok:
                stamp = to_columns(resume.planned_settings(cells[index]), table)
                payload = [{**row, **stamp} for row in payload]
                ok, payload = _merge(store, payload, keys[index], texts[index])
            if ok:
                finished += 1
                errors.succeeded(texts[index])
            else:
                failure = CellFailure(key=keys[index], error=payload[0], traceback=payload[1])
                failures.append(failure)
                errors.failed(texts[index], failure)
                bar.write(
                    f"cell failed: {_key_text(failure.key)}: {failure.error}", file=sys.stderr
                )
            bar.update(1)
    finally:
        if appender is None:  # a given appender is its owner's to flush
            store.flush()
        bar.close()
        close = getattr(results, "close", None)
        if close is not None:
            close()
    return SweepResult(
        out_csv=out_csv,
        total=len(unique),
        skipped=skipped,
        done=finished,
        failed=failures,
        errors_path=errors.path,
        cell_s=cell_s,
    )


def _merge(
    store: TableAppender, rows: list[dict[str, Any]], key: dict[str, Any], text: str
) -> tuple[bool, Any]:
    """Check a finished cell's rows and merge them into the table; (ok, rows or error)."""
    try:
        store.append(_check_rows(rows, key, text, store.table))
    except (schema.SchemaError, ValueError) as exc:
        return False, (f"{type(exc).__name__}: {exc}", traceback.format_exc())
    return True, rows


def _check_rows(
    rows: list[dict[str, Any]], key: dict[str, Any], text: str, table: Table
) -> Records:
    """The rows of a cell normalized to the table's columns (``bench.tables.records``);
    every row must carry the cell's key, or resume would redo it forever."""
    if not rows:
        raise ValueError("the worker returned no rows for the cell")
    df = records(rows, table)
    bad = [k for k in df.key_texts(table.cell_key) if k != text]
    if bad:
        raise ValueError(f"the worker returned rows of another cell: {bad[0]} (cell: {text})")
    return df
