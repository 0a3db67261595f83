"""The change of each timing row between two results folders (``tubebench compare``,
METHODS.md 6.2): B / A of its medians, its bootstrap interval, and a verdict against a
threshold factor.

A row's median and its bootstrap draws in each folder are the claims' own
(``bench.claims.TimingData.estimate``: the two-stage draws over the recorded states
and passes from the raw samples, else log-normal draws from the row's median, p5 and
p95). The two folders are separate runs, so A's and B's draws are independent
(seeded by the side and the row key); where both replayed the same states this is
conservative. The ratio's draws are B's over A's per draw (``bootstrap.ratio``), its
interval their percentile interval (``bootstrap.interval``).

Verdicts for a factor T > 1 (:func:`verdict`, the claims' equivalence rule
``bench.claims.common.within``): *unchanged* when the interval lies inside (1/T, T);
*slower* when it lies wholly above T, *faster* when wholly below 1/T; *inconclusive*
when it straddles 1/T or T, or there is no interval (fewer than ``MIN_STATES``
states); *inconclusive (trimmed)* when either pass stopped at its time budget (its
states are not all timed); *no data* when either row timed no call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd

from bench import claims, defaults
from bench.claims import bootstrap
from bench.claims.common import within
from bench.claims.points import Estimate

CHANGE_FACTOR = defaults.COMPARE_FACTOR  # the default threshold, 25 % either way

SLOWER = "slower"
FASTER = "faster"
UNCHANGED = "unchanged"
INCONCLUSIVE = claims.INCONCLUSIVE
TRIMMED = claims.TRIMMED
NO_DATA = "no data"
CHANGED = (SLOWER, FASTER)
VERDICTS = (SLOWER, FASTER, UNCHANGED, INCONCLUSIVE, TRIMMED, NO_DATA)
COLORS = {
    SLOWER: "#c62828",
    FASTER: "#2e7d32",
    UNCHANGED: "#1f77b4",
    INCONCLUSIVE: "#9e9e9e",
    TRIMMED: "#f9a825",
    NO_DATA: "#6d4c41",
}


@dataclass(frozen=True)
class Change:
    """One timing row in both folders: medians [us], B / A with its interval, verdict.

    label: the row's name; key: its row-key text; row: A's row (key columns and
    figures); basis: what the interval rests on ("raw samples, 40 / 40 states",
    "row figures", "no interval").
    """

    label: str
    key: str
    row: dict[str, object]
    median_a: float
    median_b: float
    ratio: float
    lo: float
    hi: float
    verdict: str
    basis: str

    @property
    def changed(self) -> bool:
        return self.verdict in CHANGED


def verdict(lo: float, hi: float, factor: float) -> str:
    """The verdict of an interval [lo, hi] of B / A against ``factor`` (module docstring)."""
    inside = within(lo, hi, factor)
    if inside == claims.HOLDS:
        return UNCHANGED
    if inside == claims.FAILS:
        return SLOWER if lo > factor else FASTER
    return INCONCLUSIVE


def _source(e: Estimate) -> str:
    return "raw samples" if e.raw else "row figures"


def _basis(a: Estimate | None, b: Estimate | None) -> str:
    if a is None or b is None:
        return "no calls timed"
    if a.draws is None or b.draws is None:
        return f"no interval ({a.states} / {b.states} states)"
    source = _source(a) if a.raw == b.raw else f"{_source(a)} in A, {_source(b)} in B"
    return f"{source}, {a.states} / {b.states} states"


def change(
    label: str,
    key: str,
    rows: tuple[pd.DataFrame, pd.DataFrame],
    data: tuple[claims.TimingData, claims.TimingData],
    factor: float,
) -> Change:
    """The change of one row: ``rows`` its one-row frames of ``data``'s tables (A, B)."""
    row, row_b = rows[0].iloc[0].to_dict(), rows[1].iloc[0].to_dict()
    ma, mb = float(row["median_us"]), float(row_b["median_us"])
    unit = str(row["unit"])
    a, b = (
        d.estimate(r, unit, "total", f"{side}|{key}", f"{side}|{key}")
        if int(r["calls"].iloc[0]) > 0
        else None
        for side, r, d in zip("AB", rows, data, strict=True)
    )
    ratio = mb / ma if ma > 0 and math.isfinite(ma) and math.isfinite(mb) else math.nan
    lo = hi = math.nan
    if a is not None and b is not None and a.draws is not None and b.draws is not None:
        lo, hi = bootstrap.interval(bootstrap.ratio(b.draws, a.draws))
    if math.isnan(ratio) or a is None or b is None:
        result = NO_DATA
    elif bool(row["budget_hit"]) or bool(row_b["budget_hit"]):
        result = TRIMMED
    else:
        result = verdict(lo, hi, factor)
    return Change(label, key, row, ma, mb, ratio, lo, hi, result, _basis(a, b))


def timing_changes(
    data: tuple[claims.TimingData, claims.TimingData],
    positions: tuple[Sequence[int], Sequence[int]],
    keys: Sequence[str],
    labels: Sequence[str],
    factor: float = CHANGE_FACTOR,
) -> list[Change]:
    """The change of each matched row: ``positions`` its row in A's and B's table."""
    ta, tb = data[0].table, data[1].table
    return [
        change(label, key, (ta.iloc[i : i + 1], tb.iloc[j : j + 1]), data, factor)
        for i, j, key, label in zip(positions[0], positions[1], keys, labels, strict=True)
    ]


def counts(changes: Sequence[Change]) -> dict[str, int]:
    """How many changes have each verdict (every verdict, in :data:`VERDICTS` order)."""
    return {v: sum(c.verdict == v for c in changes) for v in VERDICTS}


def headline(changes: Sequence[Change], factor: float) -> str:
    """'2 of 40 timing rows changed beyond x1.25 (1 slower, 1 faster); 36 unchanged, ...'."""
    n = counts(changes)
    changed = n[SLOWER] + n[FASTER]
    rest = ", ".join(f"{n[v]} {v}" for v in VERDICTS[2:] if n[v])
    return (
        f"{changed} of {len(changes)} timing rows changed beyond x{factor:g} "
        f"({n[SLOWER]} slower, {n[FASTER]} faster: the {bootstrap.LEVEL:.0%} interval of "
        f"B / A wholly outside ({1 / factor:.3g}, {factor:g}))" + (f"; {rest}" if rest else "")
    )
