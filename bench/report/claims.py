"""``REPORT.md`` section 4: the paper's claims (``bench.claims``) with verdicts and numbers."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pandas as pd

from bench import claims
from bench.report.markdown import DASH, fmt, is_nan, md_table


def _text(v: Any) -> str:
    return str(v) if v not in ("", None) else DASH


_CLAIM_COLUMNS: dict[str, list[tuple[str, str, Callable[[Any], str]]]] = {
    "a": [
        ("mode", "mode", str),
        ("unit", "per", str),
        ("robots", "M", lambda v: str(int(v))),
        ("apf_us", "APF [µs]", fmt),
        ("cbf_us", "CBF [µs]", fmt),
        ("factor", "CBF/APF", fmt),
        ("apf_alg_us", "APF alg. [µs]", fmt),
        ("cbf_alg_us", "CBF alg. [µs]", fmt),
        ("factor_alg", "CBF/APF alg.", fmt),
    ],
    "b": [
        ("robots", "M", lambda v: str(int(v))),
        ("apf_us", "APF per step [µs]", fmt),
        ("cbf_us", "CBF per step [µs]", fmt),
    ],
    "c": [
        ("robots", "M", lambda v: str(int(v))),
        ("apf_us", "APF per robot [µs]", fmt),
        ("cbf_us", "CBF per robot [µs]", fmt),
    ],
}


def _claim_a_table(t: pd.DataFrame) -> str:
    """One row per M: centralized per step, distributed per robot, distributed per step."""
    blocks = (("centralized", "step"), ("distributed", "robot"), ("distributed", "step"))
    sub = {b: t[(t["mode"] == b[0]) & (t["unit"] == b[1])].set_index("robots") for b in blocks}
    robots = sorted(set().union(*(set(s.index) for s in sub.values())))
    rows = []
    for m in robots:
        row = [str(m)]
        for b in blocks:
            s = sub[b]
            if m not in s.index:
                row += [DASH] * (2 if b == blocks[2] else 4)
                continue
            r = s.loc[m]
            if b == blocks[2]:
                row += [fmt(r["factor"]), fmt(r["factor_alg"])]
            else:
                row += [fmt(r["apf_us"]), fmt(r["cbf_us"]), fmt(r["factor"]), fmt(r["factor_alg"])]
        rows.append(row)
    headers = [
        "M",
        "centr. APF [µs/step]",
        "centr. CBF [µs/step]",
        "CBF/APF",
        "alg.",
        "distr. APF [µs/robot]",
        "distr. CBF [µs/robot]",
        "CBF/APF",
        "alg.",
        "distr. per step CBF/APF",
        "alg.",
    ]
    return (
        md_table(headers, rows)
        + "\n\n`alg.`: the same factor on the algorithmic part (geometry + build + solve "
        "medians). Centralized per robot is per step / M, so its factors equal per step.\n"
    )


def _claim_d_table(t: pd.DataFrame) -> str:
    """One row per source: solves, infeasible share with its interval, what followed."""

    def count(r: pd.Series, col: str) -> str:
        v = r.get(col, math.nan)
        return DASH if is_nan(v) else fmt(int(v))

    def pct(x: float) -> str:
        return fmt(100.0 * x, 2)

    rows = [
        [
            str(r["source"]),
            str(r["controller"]),
            _text(r.get("relax")) if not is_nan(r.get("relax")) else DASH,
            count(r, "runs"),
            count(r, "solves"),
            count(r, "infeasible"),
            f"{pct(r['share'])} [{pct(r['share_lo'])}, {pct(r['share_hi'])}]",
            count(r, "infeasible_pair"),
            count(r, "failed"),
            count(r, "recoveries"),
            count(r, "brakes"),
            count(r, "stalled_or_timeout"),
            _text(r.get("verdict")) if not is_nan(r.get("verdict")) else DASH,
        ]
        for _, r in t.iterrows()
    ]
    headers = [
        "source",
        "controller",
        "relax",
        "cells/runs",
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
        return _claim_a_table(c.table)
    if c.key == "d":
        return _claim_d_table(c.table)
    cols = _CLAIM_COLUMNS[c.key]
    rows = []
    for _, r in c.table.iterrows():
        rows.append([f(r[col]) if not is_nan(r[col]) else DASH for col, _, f in cols])
    align = "".join("l" if f is str else "r" for _, _, f in cols)
    return md_table([h for _, h, _ in cols], rows, align=align) + "\n"


def _slope_line(c: claims.ClaimResult) -> str:
    n = c.numbers
    if c.key in ("b", "c") and "slope_apf" in n:

        def s(name: str) -> str:
            se = n.get(f"{name}_se", float("nan"))
            return f"{n[name] + 0.0:.2f}" + (f" ± {se:.2f}" if math.isfinite(se) else "")

        rng = n.get("robots", [])
        return (
            f"Slopes of log time vs log M over M = {rng[0]}..{rng[-1]}: APF {s('slope_apf')}, "
            f"CBF {s('slope_cbf')} (± one standard error).\n"
        )
    return ""


BADGE = {
    claims.HOLDS: "✅ holds",
    claims.FAILS: "❌ does not hold",
    claims.FEASIBILITY_INCONCLUSIVE: "❔ inconclusive",
    claims.FEASIBILITY_MIXED: "◐ mixed (see the table)",
    claims.INSUFFICIENT: "⚠️ insufficient data",
}


def claims_section(results: list[claims.ClaimResult]) -> str:
    out = ["## 4. The paper's claims (section V-C, Fig. TimeCompare)\n"]
    summary = [[f"({c.key})", c.title, BADGE.get(c.verdict, c.verdict)] for c in results]
    out.append(md_table(["", "claim", "verdict"], summary, align="lll") + "\n")
    for c in results:
        out.append(f"### ({c.key}) {c.title}: {c.verdict}\n")
        out.append(f'> Paper: "{c.paper}".\n')
        out.append(c.explanation + "\n")
        line = _slope_line(c)
        if line:
            out.append(line)
        table = _claim_table(c)
        if table:
            out.append(table)
    out.append(
        "Definitions and thresholds (`bench/claims.py`): the algorithmic part is geometry + "
        "build + solve (the controller's own timed sections, without interpreter overhead); "
        "the fixed-overhead floor of a method ends at the first M from which its median per "
        f"step stays at least {claims.FLOOR_FACTOR:g}x its time at the smallest common M, and "
        "slopes are fitted over the common M above the later floor (at least "
        f"{claims.MIN_POINTS} points); 'much faster' = slope difference > "
        f"{claims.MUCH_FASTER_SLOPE}; 'nearly flat' = |slope| < {claims.FLAT_SLOPE}; the "
        f"infeasibility explanation needs the {claims.FEASIBILITY_CONFIDENCE:.0%} interval of "
        f"the infeasible share of the timed solves above {claims.INFEASIBLE_SHARE:.0%}.\n"
    )
    out.append("### Feasibility of the hard CBF-QP\n")
    out.append(claims.FEASIBILITY_NOTE + "\n")
    return "\n".join(out)
