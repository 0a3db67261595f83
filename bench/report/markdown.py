"""Markdown and number formatting for ``REPORT.md`` (pure helpers, no data access).

Numbers are rounded to three significant digits (integers print in full); a dash
(``DASH``) marks a value that does not apply.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

DASH = "–"


def fmt(x: Any, sig: int = 3) -> str:
    """A number to ``sig`` significant digits (``22,800``, ``130``, ``1.5``, ``2e-6``).

    Integers are printed in full; a dash marks NaN or None.
    """
    if x is None:
        return DASH
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return f"{int(x):,}"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return DASH
    if v == 0:
        return "0"
    rounded = float(f"{v:.{sig}g}")
    if abs(rounded) >= 10 ** (sig - 1):
        return f"{rounded:,.0f}"
    text = f"{v:.{sig}g}"
    if "e" in text:
        mant, exp = text.split("e")
        return f"{mant}e{int(exp)}"
    return text


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]], align: str = "") -> str:
    """A GitHub markdown table with padded, aligned columns.

    align: one letter per column, ``l`` or ``r`` (default: first column left, rest right).
    """
    n = len(headers)
    align = (align or ("l" + "r" * (n - 1))).ljust(n, "r")
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(3, *(len(r[i]) for r in cells)) for i in range(n)]

    def line(r: Sequence[str]) -> str:
        out = []
        for i, c in enumerate(r):
            out.append(c.ljust(widths[i]) if align[i] == "l" else c.rjust(widths[i]))
        return "| " + " | ".join(out) + " |"

    rule = []
    for i in range(n):
        rule.append(":" + "-" * (widths[i] - 1) if align[i] == "l" else "-" * (widths[i] - 1) + ":")
    return "\n".join([line(cells[0]), "| " + " | ".join(rule) + " |", *map(line, cells[1:])])


def not_run(what: str, command: str) -> str:
    """The note for a section whose input file is missing."""
    return f"_Not run: no `{what}` in this folder (`{command}` writes it)._\n"


def fmt_floor(x: Any, floor: float | None, sig: int = 3) -> str:
    """:func:`fmt`, but a magnitude below ``floor`` prints as 0 (it is within tolerance)."""
    if floor is not None and isinstance(x, float | np.floating) and abs(float(x)) < floor:
        return "0"
    return fmt(x, sig)


def is_nan(v: Any) -> bool:
    """True for a float NaN (not for None or a string)."""
    return isinstance(v, float) and math.isnan(v)


@dataclass(frozen=True)
class TextTable:
    """A table of formatted cells: what REPORT.md prints with :func:`md_table` and the
    HTML page shows as a sortable table (``bench.report.html_page``)."""

    title: str
    headers: list[str]
    rows: list[list[str]]
    align: str  # one "l" or "r" per column
