"""``REPORT.md`` section 4: the paper's claims (``bench.claims``), judged per variant.

Per claim: the paper's words, one row per judgement (state family, CBF form, mode or
axis: the statistic, its value and bootstrap interval, the threshold, the verdict,
what it rests on), a paragraph, and the figures behind it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pandas as pd

from bench import claims
from bench.report.markdown import DASH, fmt, is_nan, md_table


def _text(v: Any) -> str:
    return str(v) if v not in ("", None) else DASH


def _bound(x: float) -> str:
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    return fmt(x)


def interval_text(lo: float, hi: float) -> str:
    """'[9.6, 10.2]', or a dash without an interval."""
    if math.isnan(lo) or math.isnan(hi):
        return DASH
    return f"[{_bound(lo)}, {_bound(hi)}]"


BADGE = {
    claims.HOLDS: "✅ holds",
    claims.FAILS: "❌ does not hold",
    claims.INCONCLUSIVE: "❔ inconclusive",
    claims.TRIMMED: "❔ inconclusive (trimmed)",
    claims.MIXED: "◐ mixed (see the table)",
    claims.INSUFFICIENT: "⚠️ insufficient data",
}


def judgement_table(judgements: list[claims.Judgement]) -> str:
    """One row per judgement: the statistic, its reading (headline, second reading,
    context), value, interval, threshold and verdict (METHODS.md 9)."""
    headers = [
        "states from",
        "method",
        "what",
        "statistic",
        "reading",
        "value",
        f"{claims.LEVEL:.0%} interval",
        "threshold",
        "verdict",
        "rests on",
    ]
    rows = [
        [
            j.states_from,
            j.method,
            j.scope,
            j.statistic,
            j.reading,
            _bound(j.estimate),
            interval_text(j.lo, j.hi),
            j.threshold,
            BADGE.get(j.verdict, j.verdict),
            j.basis,
        ]
        for j in judgements
    ]
    return md_table(headers, rows, align="lllllrrlll") + "\n"


def _growth_table(growth: list[dict[str, Any]]) -> str:
    """(b): each method's own growth factor over the range and its log-log exponent
    (reported beside the verdict, not judged)."""
    if not growth:
        return ""
    rows = [
        [
            str(g["states_from"]),
            str(g["method"]),
            f"{int(g['from_robots'])}..{int(g['robots'])}",
            f"{fmt(g['cbf_growth'])} {interval_text(g['cbf_growth_lo'], g['cbf_growth_hi'])}",
            fmt(g["cbf_exponent"]),
            f"{fmt(g['apf_growth'])} {interval_text(g['apf_growth_lo'], g['apf_growth_hi'])}",
            fmt(g["apf_exponent"]),
        ]
        for g in growth
    ]
    headers = [
        "states from",
        "method",
        "M",
        "CBF growth factor",
        "CBF exponent",
        "APF growth factor (not judged)",
        "APF exponent",
    ]
    lead = "Each method's own growth over the range (per step), beside the verdict:\n\n"
    return lead + md_table(headers, rows, align="lllrrrr") + "\n"


def _factor_cell(r: pd.Series) -> str:
    return f"{fmt(r['factor'])} {interval_text(r['factor_lo'], r['factor_hi'])}"


def _claim_a_tables(t: pd.DataFrame) -> str:
    """Per state family: the CBF/APF factor at each M (wall time), every CBF method."""
    out = []
    t = t[t["part"] == "total"]
    for family, grp in t.groupby("states_from", sort=False):
        methods = list(dict.fromkeys(grp["method"]))
        impls = dict(zip(grp["method"], grp["impl"], strict=True))
        robots = sorted(grp["robots"].unique())
        rows = []
        for m in robots:
            row = [str(int(m))]
            for name in methods:
                hit = grp[(grp["method"] == name) & (grp["robots"] == m)]
                row.append(_factor_cell(hit.iloc[0]) if len(hit) else DASH)
            rows.append(row)
        lead = f"CBF/APF factor of the wall time, states of `{family}` (centralized per step, "
        out.append(lead + "distributed per robot):\n")
        # a pairing of two implementations is context, outside the verdict
        names = [m if impls[m] in ("python", "compiled") else f"{m} (context)" for m in methods]
        out.append(md_table(["M", *names], rows) + "\n")
    return "\n".join(out)


_COLUMNS: dict[str, list[tuple[str, str, Callable[[Any], str]]]] = {
    "b": [
        ("states_from", "states from", str),
        ("method", "method", str),
        ("from_robots", "from M", lambda v: str(int(v))),
        ("robots", "to M", lambda v: str(int(v))),
        ("apf_added_us", "APF adds [µs/robot]", fmt),
        ("cbf_added_us", "CBF adds [µs/robot]", fmt),
        ("ratio", "CBF/APF", _bound),
    ],
    "c": [
        ("states_from", "states from", str),
        ("method", "method", str),
        ("axis", "along", str),
        ("robots", "M", lambda v: str(int(v))),
        ("density", "density", fmt),
        ("neighbours", "neighbours per robot", fmt),
        ("us", "per robot [µs]", fmt),
    ],
}


def _impl_column(
    cols: list[tuple[str, str, Callable[[Any], str]]], t: pd.DataFrame
) -> list[tuple[str, str, Callable[[Any], str]]]:
    """(b), (c): ``cols`` with an impl column after the method's where ``t`` holds more
    than one implementation (python, compiled; (b): "compiled APF" against python CBF)."""
    if "impl" not in t or t["impl"].nunique() < 2:
        return cols
    at = [col for col, _, _ in cols].index("method") + 1
    return [*cols[:at], ("impl", "impl", str), *cols[at:]]


def _claim_d_table(t: pd.DataFrame) -> str:
    """One row per source: solves, infeasible share with its interval, what followed."""

    def count(r: pd.Series, col: str) -> str:
        v = r.get(col, math.nan)
        return DASH if is_nan(v) else fmt(int(v))

    def pct(x: float) -> str:
        return fmt(100.0 * x, 2)

    def config(r: pd.Series) -> str:
        relax = _text(r.get("relax")) if not is_nan(r.get("relax")) else DASH
        pairs = r.get("pairs")
        shown = isinstance(pairs, str) and pairs not in (DASH, "-", "neighbours")
        return f"{relax}, {pairs} pairs" if shown else relax

    def runs(r: pd.Series) -> str:
        planned = r.get("planned_runs", math.nan)
        if is_nan(planned) or int(planned) <= int(r["runs"]):
            return count(r, "runs")
        return f"{fmt(int(r['runs']))} of {fmt(int(planned))}"

    def verdict(r: pd.Series) -> str:
        v = r.get("verdict")
        return v if isinstance(v, str) and v else DASH

    rows = [
        [
            str(r["source"]),
            str(r["controller"]),
            config(r),
            runs(r),
            count(r, "solves"),
            count(r, "infeasible"),
            f"{pct(r['share'])} [{pct(r['share_lo'])}, {pct(r['share_hi'])}]",
            count(r, "infeasible_pair"),
            count(r, "failed"),
            count(r, "recoveries"),
            count(r, "brakes"),
            count(r, "stalled_or_timeout"),
            verdict(r),
        ]
        for _, r in t.iterrows()
    ]
    headers = [
        "source",
        "controller",
        "relax",
        "cells/runs (of planned)",
        "solves",
        "infeasible",
        f"share [%] ({claims.FEASIBILITY_CONFIDENCE:.0%} interval)",
        "with h_ij < 0",
        "failed",
        "recoveries",
        "brakes",
        "stalled/timeout",
        "verdict",
    ]
    return md_table(headers, rows, align="lll" + "r" * 9 + "l") + "\n"


def _claim_table(c: claims.ClaimResult) -> str:
    if c.table is None or c.table.empty:
        return ""
    if c.key == "a":
        return _claim_a_tables(c.table)
    if c.key == "d":
        return _claim_d_table(c.table)
    cols = _impl_column(_COLUMNS[c.key], c.table)
    rows = []
    for _, r in c.table.iterrows():
        row = [f(r[col]) if not is_nan(r[col]) else DASH for col, _, f in cols]
        if c.key == "b":
            row.append(interval_text(r["ratio_lo"], r["ratio_hi"]))
        rows.append(row)
    headers = [h for _, h, _ in cols] + ([f"{claims.LEVEL:.0%} interval"] if c.key == "b" else [])
    align = "".join("l" if f is str else "r" for _, _, f in cols) + "r"
    lead = {
        "b": "Local increments between consecutive M (per step; the second reading):\n\n",
        "c": "The per-robot medians behind (c):\n\n",
    }.get(c.key, "")
    out = lead + md_table(headers, rows, align=align) + "\n"
    if c.key == "b":
        out = _growth_table(c.numbers.get("growth", [])) + "\n" + out
    return out


def thresholds_text(passes: int, order2: bool = False) -> str:
    """The statistics and thresholds of section 4; order2: claim (d) has an order-2 source."""
    return (
        "Statistics, readings, thresholds and intervals (`bench/claims/`, docs/METHODS.md 9; "
        "the thresholds are fixed before the data). Each judgement has a reading: the "
        "*headline* decides the claim, a *second reading* is shown beside it, *context* (a "
        "pairing of two implementations) never counts. (a) headline: the smallest CBF/APF "
        f"factor of the wall time over the common M, 'much faster', above "
        f"{claims.MUCH_FACTOR:g}; second: 'faster', above {claims.FASTER_FACTOR:g}, and the "
        "timed sections. (b) headline: the CBF's growth factor over the range over the "
        f"APF's, above {claims.GROWTH_RATIO:g} (a constant factor gives 1); second: the time "
        f"the CBF adds per added robot over the APF's, above {claims.ADDED_TIME_RATIO:g}. (c) "
        "headline: the change factor of the per-robot time over the range of M or of density "
        f"inside ({1 / claims.FLAT_FACTOR:g}, {claims.FLAT_FACTOR:g}); second: inside "
        f"(1/{claims.LENIENT_FLAT_FACTOR:g}, {claims.LENIENT_FLAT_FACTOR:g}). (d): the "
        f"{claims.FEASIBILITY_CONFIDENCE:.0%} interval of the infeasible share of the timed "
        + (
            "hard solves (velocity-level) and of the acceleration-level (order 2) closed "
            "loops' hard first solves"
            if order2
            else "hard solves"
        )
        + f" above {claims.INFEASIBLE_SHARE:.0%} (relaxed solves apart). Within a "
        "state family and implementation a claim needs every headline judgement; across "
        "them the verdicts agree or the claim is mixed. Intervals of (a)-(c): "
        f"{claims.LEVEL:.0%} percentile bootstrap, {claims.DRAWS} draws, resampling the "
        f"recorded states and, crossed with them, the passes ({passes} in this run: a pass "
        "slow for every state widens the interval); "
        "(a)'s smallest factor takes each M's interval at level 1 - 5 %/n and the smallest "
        "bounds; without raw samples, a log-normal interval from each row's median, p5-p95 "
        "spread and states. A verdict is 'inconclusive' when its interval straddles the "
        "threshold and 'inconclusive (trimmed)' when a point it rests on stopped at a time "
        "budget or its series was cut short.\n"
    )


def claims_section(results: list[claims.ClaimResult], passes: int = 1) -> str:
    out = ["## 4. The paper's claims (section V-C, Fig. TimeCompare)\n"]
    summary = [[f"({c.key})", c.title, BADGE.get(c.verdict, c.verdict)] for c in results]
    out.append(md_table(["", "claim", "verdict"], summary, align="lll") + "\n")
    order2 = any(c.key == "d" and "order2_solves" in c.numbers for c in results)
    out.append(thresholds_text(passes, order2))
    for c in results:
        out.append(f"### ({c.key}) {c.title}: {c.verdict}\n")
        out.append(f'> Paper: "{c.paper}".\n')
        if c.judgements:
            out.append(judgement_table(c.judgements))
        out.append(c.explanation + "\n")
        table = _claim_table(c)
        if table:
            out.append(table)
    out.append("### Feasibility of the hard CBF-QP\n")
    out.append(claims.FEASIBILITY_NOTE + "\n")
    return "\n".join(out)
