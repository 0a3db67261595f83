"""The paper's claims judged on two results folders, side by side (``tubebench compare``,
METHODS.md 6.2): :func:`claim_changes`.

Each folder's claims are judged as its report judges them (``bench.claims.evaluate``
on the folder's own tables, raw samples and ``bench.json``). Per claim: its verdict in
A and in B. Per row of its forest plot (``bench.report.html_forest.claim_rows``: a
judgement of (a)-(c), a source of (d)), matched by the row's label (method, mode, state
family, implementation, reading and threshold): the statistic with its interval and
verdict in each folder. A row *changed* when its verdict differs between the folders,
or it is in one folder only. No interval of the difference is formed: each verdict
already rests on its own interval (METHODS.md 9).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from bench import claims
from bench.report.html_forest import claim_rows
from bench.report.markdown import DASH, TextTable

ONLY_A = "only in A"
ONLY_B = "only in B"


@dataclass(frozen=True)
class RowChange:
    """One forest row of a claim in both folders (None: not in that folder): its label
    and each side's {estimate, lo, hi, verdict}."""

    claim: str
    label: str
    a: dict[str, Any] | None
    b: dict[str, Any] | None

    @property
    def change(self) -> str:
        """'' (same verdict), 'A verdict -> B verdict', or in which folder only."""
        if self.a is None:
            return ONLY_B
        if self.b is None:
            return ONLY_A
        va, vb = self.a["verdict"], self.b["verdict"]
        return "" if va == vb else f"{va} -> {vb}"

    @property
    def changed(self) -> bool:
        return bool(self.change)


@dataclass(frozen=True)
class ClaimChange:
    """One claim in both folders: its verdict in each (None: not judged there) and the
    change of each of its forest rows."""

    key: str
    title: str
    verdict_a: str | None
    verdict_b: str | None
    rows: list[RowChange]

    @property
    def changed(self) -> bool:
        return self.verdict_a != self.verdict_b

    @property
    def rows_changed(self) -> int:
        return sum(r.changed for r in self.rows)


def _rows(c: claims.ClaimResult | None) -> dict[str, dict[str, Any]]:
    return {} if c is None else {r["label"]: r for r in claim_rows(c)}


def claim_changes(
    results_a: Sequence[claims.ClaimResult], results_b: Sequence[claims.ClaimResult]
) -> list[ClaimChange]:
    """Each claim judged in either folder, in A's order (then B's): verdicts and rows."""
    by_a = {c.key: c for c in results_a}
    by_b = {c.key: c for c in results_b}
    out = []
    for key in dict.fromkeys([*by_a, *by_b]):
        ca, cb = by_a.get(key), by_b.get(key)
        ra, rb = _rows(ca), _rows(cb)
        rows = [
            RowChange(key, label, ra.get(label), rb.get(label))
            for label in dict.fromkeys([*ra, *rb])
        ]
        judged = ca if ca is not None else cb
        assert judged is not None
        out.append(
            ClaimChange(
                key,
                judged.title,
                ca.verdict if ca is not None else None,
                cb.verdict if cb is not None else None,
                rows,
            )
        )
    return out


def value_text(r: dict[str, Any] | None) -> str:
    """'2.31 [2.1, 2.5]' (the interval when it has one), or a dash."""
    if r is None or not math.isfinite(r["estimate"]):
        return DASH
    lo, hi = r["lo"], r["hi"]
    interval = f" [{lo:.3g}, {hi:.3g}]" if math.isfinite(lo) and math.isfinite(hi) else ""
    return f"{r['estimate']:.3g}{interval}"


def _verdict(v: str | None) -> str:
    return DASH if v is None else v


def verdict_table(changes: Sequence[ClaimChange]) -> TextTable:
    """One row per claim: its verdict in A and in B, how many of its rows changed."""
    rows = [
        [
            f"({c.key}) {c.title}",
            _verdict(c.verdict_a),
            _verdict(c.verdict_b),
            "changed" if c.changed else "",
            f"{c.rows_changed} of {len(c.rows)}",
        ]
        for c in changes
    ]
    return TextTable("", ["claim", "A", "B", "verdict", "rows changed"], rows, "llllr")


def row_table(changes: Sequence[ClaimChange], only_changed: bool = False) -> TextTable:
    """One row per forest row of every claim (``only_changed``: those that changed):
    value and interval, verdict in A and in B, the change."""
    rows = [
        [
            f"({r.claim}) {r.label}",
            value_text(r.a),
            _verdict(r.a["verdict"] if r.a else None),
            value_text(r.b),
            _verdict(r.b["verdict"] if r.b else None),
            r.change,
        ]
        for c in changes
        for r in c.rows
        if r.changed or not only_changed
    ]
    headers = ["row", "A value [interval]", "A verdict", "B value [interval]", "B verdict"]
    return TextTable("", [*headers, "change"], rows, "lrlrll")


def headline(changes: Sequence[ClaimChange]) -> str:
    """'1 of 4 claims changed its verdict ((a) holds -> inconclusive); 3 of 52 rows changed'."""
    moved = [c for c in changes if c.changed]
    which = ", ".join(
        f"({c.key}) {_verdict(c.verdict_a)} -> {_verdict(c.verdict_b)}" for c in moved
    )
    rows = sum(len(c.rows) for c in changes)
    rows_changed = sum(c.rows_changed for c in changes)
    return (
        f"{len(moved)} of {len(changes)} claims changed verdict"
        + (f" ({which})" if which else "")
        + f"; {rows_changed} of {rows} claim rows changed verdict"
    )
