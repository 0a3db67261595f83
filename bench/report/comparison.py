"""Two result tables compared cell by cell (``tubebench compare``): :func:`compare_tables`.

Rows are matched by their row key (``bench.tables.schema``). For the matched rows the
settings that differ (``bench.tables.settings.from_row``, and the commit and host they
were made on) are listed per setting with how many rows differ; then timing rows
give median A, median B and B / A, safety rows the arrivals, minimum margins and
their change B - A, and violation steps. The text is markdown.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import pandas as pd

from bench.report.markdown import DASH, fmt, md_table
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


def _timing_rows(a: pd.DataFrame, b: pd.DataFrame) -> list[list[str]]:
    out = []
    for ra, rb in zip(a.to_dict("records"), b.to_dict("records"), strict=True):
        ma, mb = float(ra["median_us"]), float(rb["median_us"])
        ratio = mb / ma if ma > 0 and math.isfinite(ma) and math.isfinite(mb) else math.nan
        out.append(
            [
                _name(ra, schema.TIMING),
                ra["mode"],
                ra["unit"],
                ra["view"],
                fmt(ma),
                fmt(mb),
                DASH if math.isnan(ratio) else f"{ratio:.2f}",
            ]
        )
    return out


def _safety_rows(a: pd.DataFrame, b: pd.DataFrame) -> list[list[str]]:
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
    return out


HEADERS = {
    "timing": ["cell", "mode", "unit", "view", "A median [us]", "B median [us]", "B / A"],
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


def compare_tables(table: Table, path_a: Path, path_b: Path) -> str:
    """The comparison of one table of two folders, as markdown text."""
    a, va = _read(path_a, table)
    b, vb = _read(path_b, table)
    head = f"## {table.name}.csv: A = {path_a}, B = {path_b}\n"
    if a is None or b is None:
        missing = path_a if a is None else path_b
        return head + f"\nOnly one folder has it ({missing} does not exist).\n"
    ka = schema.key_strings(a, table.row_key) if len(a) else []
    kb = schema.key_strings(b, table.row_key) if len(b) else []
    both = sorted(set(ka) & set(kb))
    ia = pd.Series(range(len(ka)), index=ka)
    ib = pd.Series(range(len(kb)), index=kb)
    ma = a.iloc[[int(ia[k]) for k in both]].reset_index(drop=True)
    mb = b.iloc[[int(ib[k]) for k in both]].reset_index(drop=True)
    unit = "rows" if table is schema.TIMING else "runs"
    parts = [
        head,
        f"{len(both)} {unit} in both, {len(set(ka) - set(kb))} only in A, "
        f"{len(set(kb) - set(ka))} only in B.\n",
    ]
    diffs = setting_differences(ma, mb, table, (va, vb))
    parts.append(
        "Settings that differ between the matched rows:\n" + "\n".join(diffs) + "\n"
        if diffs
        else "The matched rows were made with the same settings.\n"
    )
    if both:
        rows = _timing_rows(ma, mb) if table is schema.TIMING else _safety_rows(ma, mb)
        if table is schema.TIMING:
            ratios = [float(r[-1]) for r in rows if r[-1] != DASH]
            if ratios:
                s = pd.Series(ratios)
                parts.append(
                    f"B / A over {len(ratios)} rows: median {s.median():.2f}, "
                    f"min {s.min():.2f}, max {s.max():.2f}.\n"
                )
        parts.append(
            md_table(HEADERS[table.name], rows, "l" * (4 if table is schema.TIMING else 1)) + "\n"
        )
    return "\n".join(parts)
