"""Does a method's figure depend on being the first one timed at its M? (METHODS.md 5)

The timing phase runs the methods at one M of a pass in a seeded random order
(``bench.json``: ``timing.order``, "pass r FAMILY M=m" -> the series keys in order). A
method, call mode and M timed in several passes, first in some of them and not first in
others, gives one paired comparison: the ratio of its median per-robot time in the
passes where it ran first to its median where it did not (geometric means over the
passes of each kind). The statistic is the geometric mean of these ratios over every
comparison, with the 95 % t interval of the mean log ratio (``bench.intervals``); its
verdict is three-way against the equivalence margin ``MARGIN``: "no first-timed effect"
when the interval lies inside (1 / MARGIN, MARGIN), "a first-timed effect" when it lies
wholly outside, else inconclusive. A cell's own state noise enters every ratio, so few
comparisons give a wide interval: inconclusive is then the honest answer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bench import defaults
from bench.claims.common import method_rows
from bench.claims.methods import ALL_METHODS, Method
from bench.intervals import t_interval

MARGIN = 1.1  # a first-timed effect below 10 % counts as none
UNIT = "robot"


@dataclass(frozen=True)
class FirstTimed:
    """The check's result: comparisons, geometric-mean ratio first / not first, its 95 %
    interval, the verdict, and the largest single ratio (method, mode, M)."""

    comparisons: int
    ratio: float
    low: float
    high: float
    verdict: str
    largest: tuple[str, int, float] | None

    def sentence(self) -> str:
        if self.comparisons == 0:
            return (
                "First-timed check: no method was timed both first and not first at one M "
                "(one pass, or no recorded order): not judged."
            )
        worst = ""
        if self.largest is not None:
            label, m, r = self.largest
            worst = f"; the largest single ratio {r:.3g} ({label}, M = {m})"
        return (
            f"First-timed check (METHODS.md 5): over {self.comparisons} comparisons of a "
            "method timed first at its M with itself timed later (per robot call, "
            f"medians), the time when first is {self.ratio:.3g} [{self.low:.3g}, "
            f"{self.high:.3g}] times the time otherwise (geometric mean, 95 % t "
            f"interval; margin {1 / MARGIN:.3g}-{MARGIN:.3g}): {self.verdict}{worst}."
        )


def series_key(method: Method) -> str:
    """The timing phase's key of the cell that times ``method`` (both APF calls share one)."""
    return method.key.replace("apf-distributed", "apf-central")


def positions(orders: dict[str, list[str]], family: str) -> dict[tuple[int, int], list[str]]:
    """(pass, M) -> the series keys in the order they ran ("pass r FAMILY M=m" entries),
    for one state family."""
    out: dict[tuple[int, int], list[str]] = {}
    for text, keys in orders.items():
        parts = text.split()
        if len(parts) != 4 or parts[0] != "pass" or parts[2] != family:
            continue
        try:
            out[(int(parts[1]), int(parts[3].removeprefix("M=")))] = list(keys)
        except ValueError:
            continue
    return out


def _verdict(low: float, high: float) -> str:
    if low > 1 / MARGIN and high < MARGIN:
        return "no first-timed effect"
    if low > MARGIN or high < 1 / MARGIN:
        return "a first-timed effect"
    return "inconclusive"


def check(
    timing: pd.DataFrame | None,
    orders: dict[str, list[str]] | None,
    family: str = defaults.REFERENCE_CONTROLLER,
) -> FirstTimed:
    """The first-timed check on ``timing`` (a ``timing.csv`` frame) with ``orders``."""
    ratios: list[float] = []
    largest: tuple[str, int, float] | None = None
    where = positions(orders or {}, family)
    for method in ALL_METHODS:
        rows = method_rows(timing, method, UNIT, states_from=family)
        if rows.empty:
            continue
        key = series_key(method)
        for m, grp in rows.groupby("robots"):
            first: list[float] = []
            later: list[float] = []
            for r in grp.itertuples():
                order = where.get((int(r.repeat), int(m)))
                if not order or key not in order or not math.isfinite(r.median_us):
                    continue
                (first if order[0] == key else later).append(float(r.median_us))
            if first and later and min(first + later) > 0:
                ratio = math.exp(np.mean(np.log(first)) - np.mean(np.log(later)))
                ratios.append(ratio)
                if largest is None or abs(math.log(ratio)) > abs(math.log(largest[2])):
                    largest = (method.label, int(m), ratio)
    if not ratios:
        return FirstTimed(0, math.nan, math.nan, math.nan, "not judged", None)
    logs = np.log(ratios)
    if len(logs) == 1:
        return FirstTimed(1, ratios[0], 0.0, math.inf, "inconclusive", largest)
    mean, lo, hi, _ = t_interval(logs)
    low, high = math.exp(lo), math.exp(hi)
    return FirstTimed(len(ratios), math.exp(mean), low, high, _verdict(low, high), largest)


def from_bench(timing: pd.DataFrame | None, bench: dict[str, Any] | None) -> FirstTimed:
    """:func:`check` with the orders a run's ``bench.json`` recorded."""
    orders = ((bench or {}).get("timing") or {}).get("order") or {}
    return check(timing, orders)
