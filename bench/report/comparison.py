"""Two results folders compared cell by cell (``tubebench compare``, METHODS.md 6.2):
:func:`compare_folders` reads them once into a :class:`Comparison`, which :func:`text`
prints as markdown and ``bench.report.compare_page`` renders as an HTML page.

Rows are matched by their row key (``bench.tables.schema``, :func:`match`). For the
matched rows the settings that differ (``bench.tables.settings.from_row``, and the
commit and host they were made on) are listed per setting with how many rows differ;
then timing rows give median A, median B, B / A with its interval and verdict
(``bench.report.changes``), safety rows the arrivals, minimum margins and their change
B - A, and violation steps.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from bench import claims
from bench.report import changes as changes_
from bench.report import claim_changes, safety_changes
from bench.report.changes import CHANGE_FACTOR, Change
from bench.report.claim_changes import ClaimChange
from bench.report.inputs import read_json, timing_data
from bench.report.inputs import read_table as read_optional
from bench.report.markdown import DASH, TextTable, fmt, md_table
from bench.tables import schema, settings
from bench.tables.schema import NA, Table
from bench.tables.table_file import read_table

EXAMPLES = 2  # value pairs shown per differing setting


def _read(path: Path, table: Table) -> tuple[pd.DataFrame | None, int]:
    if not path.exists():
        return None, 0
    found = read_table(path, table)
    return found.frame, found.version


TAGS = {"impl": "python", "pairs": "neighbours", "states_from": "apf", "repeat": 0}
"""Columns named in a row's label only where they differ from these defaults."""


def _name(row: dict[str, Any], table: Table) -> str:
    """``cbf-central [osqp, warm] M=100`` / ``cbf-central [osqp, none] pairs=all on tello-lab
    seed 3``: the first two configuration values, then any of ``TAGS`` not at its default."""
    config = [
        str(row[c])
        for c in table.config
        if c not in TAGS
        and settings.canonical(row.get(c)) is not None
        and (c, str(row[c])) not in table.fill
    ]
    config = [c for c in config if c != NA]
    text = row["controller"] + (f" [{', '.join(config[:2])}]" if config else "")
    for col, default in TAGS.items():
        value = row.get(col, default)
        if settings.canonical(value) is not None and str(value) not in (NA, str(default)):
            text += f" {col}={value}"
    if table is schema.TIMING:
        density = row.get("density")
        dens = "" if density is None or math.isnan(density) or density == 1.0 else f" d={density:g}"
        return f"{text} {row['scenario']} M={row['robots']}{dens}"
    return f"{text} on {row['scenario']} seed {row['seed']}"


def setting_differences(
    a: pd.DataFrame, b: pd.DataFrame, table: Table, versions: tuple[int, int]
) -> list[str]:
    """One line per setting that differs between matched rows of ``a`` and ``b``."""
    counts: dict[str, int] = defaultdict(int)
    examples: dict[str, list[str]] = defaultdict(list)
    unrecorded = [0, 0]
    for ra, rb in zip(a.to_dict("records"), b.to_dict("records"), strict=True):
        sa, sb = settings.from_row(ra, table), settings.from_row(rb, table)
        unrecorded[0] += sa is None
        unrecorded[1] += sb is None
        diffs = [] if sa is None or sb is None else settings.differences(sa, sb)
        diffs += [(m, ra[m], rb[m]) for m in ("commit", "host") if ra[m] != rb[m]]
        for name, va, vb in diffs:
            counts[name] += 1
            pair = f"{settings.show(va)} in A, {settings.show(vb)} in B"
            if pair not in examples[name] and len(examples[name]) < EXAMPLES:
                examples[name].append(pair)
    lines = [
        f"- {name}: {'; '.join(examples[name])} ({counts[name]} of {len(a)} rows)"
        for name in sorted(counts)
    ]
    for side, n, version in zip("AB", unrecorded, versions, strict=True):
        if n:
            lines.append(
                f"- settings not recorded in {side} for {n} rows (schema version {version}): "
                "they may differ"
            )
    return lines


def _interval(c: Change) -> str:
    if math.isnan(c.lo) or math.isnan(c.hi):
        return DASH
    return f"[{c.lo:.2f}, {c.hi:.2f}]"


def timing_table(changes: Sequence[Change]) -> TextTable:
    """The matched timing rows: medians, B / A, its interval and verdict."""
    rows = [
        [
            c.label,
            str(c.row["mode"]),
            str(c.row["unit"]),
            str(c.row["view"]),
            fmt(c.median_a),
            fmt(c.median_b),
            DASH if math.isnan(c.ratio) else f"{c.ratio:.2f}",
            _interval(c),
            c.verdict,
        ]
        for c in changes
    ]
    return TextTable("", HEADERS["timing"], rows, "llllrrrrl")


def safety_series(a: pd.DataFrame, b: pd.DataFrame) -> TextTable:
    """The matched safety runs per series, paired by seed (``bench.report.safety_changes``)."""
    labels = [_name(r, schema.SAFETY) for r in a.to_dict("records")]
    return safety_changes.series_table(a, b, labels)


def safety_table(a: pd.DataFrame, b: pd.DataFrame) -> TextTable:
    """The matched safety runs: arrivals, margins and their change, violation steps."""
    out = []
    for ra, rb in zip(a.to_dict("records"), b.to_dict("records"), strict=True):
        row = [
            _name(ra, schema.SAFETY),
            f"{ra['arrived']}/{ra['total']}",
            f"{rb['arrived']}/{rb['total']}",
        ]
        for m in ("min_pair_margin_m", "min_boundary_margin_m"):
            va, vb = float(ra[m]), float(rb[m])
            row += [fmt(va), fmt(vb), fmt(vb - va)]
        row += [fmt(int(ra["violation_steps"])), fmt(int(rb["violation_steps"]))]
        out.append(row)
    return TextTable("", HEADERS["safety"], out, "l" + "r" * 10)


HEADERS = {
    "timing": [
        "cell",
        "mode",
        "unit",
        "view",
        "A median [us]",
        "B median [us]",
        "B / A",
        f"{claims.LEVEL:.0%} interval",
        "change",
    ],
    "safety": [
        "run",
        "arrived A",
        "arrived B",
        "pair margin A [m]",
        "B",
        "B - A",
        "wall margin A [m]",
        "B",
        "B - A",
        "violation steps A",
        "B",
    ],
}


@dataclass
class Matched:
    """One table of two folders (None: the folder has no such file), its rows matched
    by row key: ``keys`` the row-key texts in both (sorted), ``positions`` each one's
    row in A's and in B's frame."""

    table: Table
    paths: tuple[Path, Path]
    frames: tuple[pd.DataFrame | None, pd.DataFrame | None]
    versions: tuple[int, int]
    keys: list[str]
    positions: tuple[list[int], list[int]]
    only: tuple[int, int]  # rows in A only, in B only

    @property
    def both(self) -> bool:
        return self.frames[0] is not None and self.frames[1] is not None

    def rows(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The matched rows of A and of B, in the order of ``keys``."""
        a, b = self.frames
        assert a is not None and b is not None
        return (
            a.iloc[self.positions[0]].reset_index(drop=True),
            b.iloc[self.positions[1]].reset_index(drop=True),
        )

    def differences(self) -> list[str]:
        """The settings that differ between the matched rows (:func:`setting_differences`)."""
        return setting_differences(*self.rows(), self.table, self.versions) if self.both else []


def match(table: Table, path_a: Path, path_b: Path) -> Matched:
    """Read ``table`` from both paths (a SchemaError names a file that cannot be read)
    and match its rows."""
    a, va = _read(path_a, table)
    b, vb = _read(path_b, table)
    if a is None or b is None:
        return Matched(table, (path_a, path_b), (a, b), (va, vb), [], ([], []), (0, 0))
    ka = schema.key_strings(a, table.row_key) if len(a) else []
    kb = schema.key_strings(b, table.row_key) if len(b) else []
    both = sorted(set(ka) & set(kb))
    ia = {k: i for i, k in enumerate(ka)}
    ib = {k: i for i, k in enumerate(kb)}
    positions = ([ia[k] for k in both], [ib[k] for k in both])
    only = (len(set(ka) - set(kb)), len(set(kb) - set(ka)))
    return Matched(table, (path_a, path_b), (a, b), (va, vb), both, positions, only)


@dataclass
class Comparison:
    """Two results folders compared (module docstring): the tables found in either,
    matched; the timing rows' changes against ``factor``; each folder's timing data
    (``bench.claims.TimingData``, for the curves) and environment.json (None if absent)."""

    dirs: tuple[Path, Path]
    factor: float
    tables: list[Matched]
    changes: list[Change]
    data: tuple[claims.TimingData, claims.TimingData]
    envs: tuple[dict[str, Any] | None, dict[str, Any] | None]
    verdicts: list[ClaimChange]  # the claims judged in each folder

    def matched(self, name: str) -> Matched | None:
        return next((m for m in self.tables if m.table.name == name), None)


def compare_folders(
    dir_a: Path, dir_b: Path, names: Sequence[str], factor: float = CHANGE_FACTOR
) -> Comparison:
    """Compare the tables ``names`` (``timing``, ``safety``) of two folders; a table found
    in neither is left out."""
    tables = []
    for name in names:
        table = schema.TABLES[name]
        path_a, path_b = dir_a / f"{name}.csv", dir_b / f"{name}.csv"
        if path_a.exists() or path_b.exists():
            tables.append(match(table, path_a, path_b))
    timing = next((m for m in tables if m.table is schema.TIMING), None)
    frames = timing.frames if timing is not None else (None, None)
    benches = (read_json(dir_a / "bench.json")[0], read_json(dir_b / "bench.json")[0])
    data = (
        timing_data(dir_a, frames[0], benches[0]),
        timing_data(dir_b, frames[1], benches[1]),
    )
    found: list[Change] = []
    if timing is not None and timing.both:
        labels = [_name(r, schema.TIMING) for r in timing.rows()[0].to_dict("records")]
        found = changes_.timing_changes(data, timing.positions, timing.keys, labels, factor)
    envs = (read_json(dir_a / "environment.json")[0], read_json(dir_b / "environment.json")[0])
    judged = claim_changes.claim_changes(
        judge(dir_a, frames[0], benches[0]), judge(dir_b, frames[1], benches[1])
    )
    return Comparison((dir_a, dir_b), factor, tables, found, data, envs, judged)


def judge(
    run_dir: Path, timing: pd.DataFrame | None, bench: dict[str, Any] | None
) -> list[claims.ClaimResult]:
    """The claims judged on the whole folder, as its report judges them
    (``bench.report.inputs.load``): its timing table (``timing``, read here when the
    comparison left it out), raw samples, safety and robustness tables, ``bench.json``.
    A table that cannot be read counts as absent."""
    if timing is None:
        timing, _ = read_optional(run_dir / "timing.csv", schema.TIMING)
    safety, _ = read_optional(run_dir / "safety.csv", schema.SAFETY)
    robust, _ = read_optional(run_dir / "robustness.csv", schema.ROBUSTNESS)
    planned = ((bench or {}).get("safety") or {}).get("planned")
    data = timing_data(run_dir, timing, bench)
    return claims.evaluate(data, safety, safety_planned=planned, robustness=robust)


def table_text(m: Matched, changes: Sequence[Change], factor: float) -> str:
    """The comparison of one table, as markdown text."""
    head = f"## {m.table.name}.csv: A = {m.paths[0]}, B = {m.paths[1]}\n"
    if not m.both:
        missing = m.paths[0] if m.frames[0] is None else m.paths[1]
        return head + f"\nOnly one folder has it ({missing} does not exist).\n"
    unit = "rows" if m.table is schema.TIMING else "runs"
    parts = [
        head,
        f"{len(m.keys)} {unit} in both, {m.only[0]} only in A, {m.only[1]} only in B.\n",
    ]
    diffs = m.differences()
    parts.append(
        "Settings that differ between the matched rows:\n" + "\n".join(diffs) + "\n"
        if diffs
        else "The matched rows were made with the same settings.\n"
    )
    if not m.keys:
        return "\n".join(parts)
    if m.table is schema.TIMING:
        ratios = pd.Series([c.ratio for c in changes]).dropna()
        if len(ratios):
            parts.append(
                f"B / A over {len(ratios)} rows: median {ratios.median():.2f}, "
                f"min {ratios.min():.2f}, max {ratios.max():.2f}.\n"
            )
        parts.append(changes_.headline(changes, factor) + ".\n")
        table = timing_table(changes)
    else:
        series = safety_series(*m.rows())
        parts.append(
            "Per series (the runs but their seed), paired by seed: the mean per-seed "
            "change of each margin with its 95 % t interval.\n"
        )
        parts.append(md_table(series.headers, series.rows, series.align) + "\n")
        table = safety_table(*m.rows())
    parts.append(md_table(table.headers, table.rows, table.align) + "\n")
    return "\n".join(parts)


def claims_text(changes: Sequence[ClaimChange]) -> str:
    """The claims' verdicts in A and B, and the claim rows whose verdict changed."""
    parts = [
        "## claims: each folder's verdicts (as its REPORT.md judges them)\n",
        claim_changes.headline(changes) + ".\n",
    ]
    verdicts = claim_changes.verdict_table(changes)
    parts.append(md_table(verdicts.headers, verdicts.rows, verdicts.align) + "\n")
    moved = claim_changes.row_table(changes, only_changed=True)
    if moved.rows:
        parts.append("Claim rows whose verdict changed:\n")
        parts.append(md_table(moved.headers, moved.rows, moved.align) + "\n")
    return "\n".join(parts)


def text(c: Comparison) -> list[str]:
    """The markdown text of each table of ``c``, then the claims'."""
    tables = [
        table_text(m, c.changes if m.table is schema.TIMING else [], c.factor) for m in c.tables
    ]
    return [*tables, claims_text(c.verdicts)] if c.verdicts else tables
