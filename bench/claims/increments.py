"""Claim (b): centralized CBF time grows rapidly with M, the APF's only a little.

What the sentence says, measured directly: the time each method adds per added
robot. Over the named range of M (every M measured for both, M_1 < ... < M_n), the
statistic is

    R = (T_CBF(M_n) - T_CBF(M_1)) / (T_APF(M_n) - T_APF(M_1)),

the CBF's added time over the APF's added time, per step (dimensionless: the same
robots are added to both). It is the sum of the local increments between
consecutive M (tabulated, each with its own ratio), so it needs no model of how time
grows (no line forced through superlinear growth, no log-log slope). Holds when its
interval lies above ``ADDED_TIME_RATIO``; an APF that adds no time at all gives an
infinite ratio. Judged on each state family and cbf-central pair form against the
python APF and, where it was timed, the compiled APF (METHODS.md 4.6; cbf-central is
python only, so that judgement compares the compiled APF with the python CBF), each
its own judgement with the same statistic, interval and threshold. See
docs/METHODS.md 9.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.claims.bootstrap import interval, ratio
from bench.claims.common import (
    ADDED_TIME_RATIO,
    CENTRAL_PAIRS,
    INSUFFICIENT,
    ClaimResult,
    Judgement,
    Pair,
    fmt_g,
    three_way,
)
from bench.claims.judging import claim_result, draws_of, judge
from bench.claims.points import Point, TimingData

TITLE = "Centralized CBF time grows rapidly with M, centralized APF time only a little"
PAPER = (
    "for the centralized version, the calculation time of the CBF method will increase "
    "rapidly when the number of robots increases, while the calculation time of our "
    "method only increases just a little"
)
UNIT = "step"


def _local_rows(
    family: str, pair: Pair, pts: list[tuple[int, Point, Point]]
) -> list[dict[str, Any]]:
    """The local increments between consecutive M: each method's added time per added
    robot [us/robot] and their ratio with its interval."""
    rows = []
    for (m0, a0, c0), (m1, a1, c1) in zip(pts, pts[1:], strict=False):
        dm = m1 - m0
        lo = hi = np.nan
        draws = draws_of([a0, a1, c0, c1])
        if draws is not None:
            lo, hi = interval(ratio(draws[3] - draws[2], draws[1] - draws[0]))
        da, dc = (a1.estimate - a0.estimate) / dm, (c1.estimate - c0.estimate) / dm
        rows.append(
            {
                "states_from": family,
                "method": pair.label,
                "impl": pair.impl,
                "from_robots": m0,
                "robots": m1,
                "apf_added_us": da,
                "cbf_added_us": dc,
                "ratio": float(ratio(np.array([dc]), np.array([da]))[0]),
                "ratio_lo": lo,
                "ratio_hi": hi,
            }
        )
    return rows


def _judge_form(
    data: TimingData, family: str, pair: Pair
) -> tuple[Judgement | None, list[dict[str, Any]]]:
    apf, cbf = pair.apf, pair.cbf
    where = {"states_from": family}
    common = sorted(set(data.robots(apf, UNIT, **where)) & set(data.robots(cbf, UNIT, **where)))
    pts = []
    for m in common:
        a, c = data.point(apf, m, UNIT, **where), data.point(cbf, m, UNIT, **where)
        if a is not None and c is not None:
            pts.append((m, a, c))
    if len(pts) < 2:
        return None, []
    (m0, a0, c0), (m1, a1, c1) = pts[0], pts[-1]
    est = float(
        ratio(np.array([c1.estimate - c0.estimate]), np.array([a1.estimate - a0.estimate]))[0]
    )
    d = draws_of([a0, a1, c0, c1])
    draws = None if d is None else ratio(d[3] - d[2], d[1] - d[0])
    added = (
        f"CBF adds {fmt_g((c1.estimate - c0.estimate) / (m1 - m0))} µs, APF "
        f"{fmt_g((a1.estimate - a0.estimate) / (m1 - m0))} µs per added robot"
    )
    if apf.impl != cbf.impl:  # cbf-central has no compiled impl
        only = f"{cbf.controller} is {cbf.impl} only"
        added = f"the {apf.impl} APF against the {cbf.impl} CBF ({only}); {added}"
    j = judge(
        claim="b",
        scope="centralized per step" + (f", {pair.impl}" if pair.impl != "python" else ""),
        states_from=family,
        method=pair.label,
        statistic=f"added time CBF / APF over M = {m0}..{m1}",
        estimate=est,
        draws=draws,
        threshold=f"> {ADDED_TIME_RATIO:g}",
        decide=lambda lo, hi: three_way(lo, hi, ADDED_TIME_RATIO),
        points=[p for _, a, c in pts for p in (a, c)],
        basis=f"{added}; M = {', '.join(str(m) for m, _, _ in pts)}",
    )
    return j, _local_rows(family, pair, pts)


def claim_central_growth(data: TimingData) -> ClaimResult:
    """(b) on every state family and every pair form of cbf-central, against the python
    and the compiled APF (module docstring)."""
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    for family in data.families():
        for pair in CENTRAL_PAIRS:
            j, r = _judge_form(data, family, pair)
            rows += r
            if j is not None:
                judgements.append(j)
    if not judgements:
        return ClaimResult(
            "b",
            TITLE,
            PAPER,
            INSUFFICIENT,
            "No two robot counts were measured for both centralized APF and a centralized CBF "
            "(per step, replay view): an added time needs two.",
        )
    # in the judgements' order: the python APF's comparisons, then the compiled APF's
    held = list(dict.fromkeys(j.method for j in judgements if j.verdict == "holds"))
    explanation = (
        f"The ratio of the time the CBF adds to the time the APF adds, per step, over the "
        f"range of M both were measured at; 'rapidly ... just a little' is read as more than "
        f"{ADDED_TIME_RATIO:g}x. Holds for: {'; '.join(held) if held else 'none'}. The table "
        "gives the local increments between consecutive M."
    )
    return claim_result(
        "b",
        TITLE,
        PAPER,
        judgements,
        rows,
        explanation,
        ADDED_TIME_RATIO,
        "compiled APF",
        "Judged against the python APF and against the compiled APF (METHODS.md 4.6); "
        "cbf-central has no compiled implementation, so the compiled judgements set the "
        "compiled APF against the python CBF.",
    )
