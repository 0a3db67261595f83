"""Claim (b): centralized CBF time grows rapidly with M, the APF's only a little.

The sentence is about the shape of growth, and "only a little" is relative to the
CBF's curve. Over the named range of M (every M measured for both, M_1 < ... < M_n),
the headline statistic is the ratio of growth factors

    G = [T_CBF(M_n) / T_CBF(M_1)] / [T_APF(M_n) / T_APF(M_1)],

per step: invariant to multiplying either method's times by a constant (a CBF that
costs 5x the APF at every M gives G = 1). Holds when its interval lies above
``GROWTH_RATIO``. log(G) / log(M_n / M_1) is the difference of the two log-log
exponents over the range; each method's own growth factor and exponent are reported
beside (not judged). Second reading, labelled and not deciding: the added-time ratio

    R = (T_CBF(M_n) - T_CBF(M_1)) / (T_APF(M_n) - T_APF(M_1)),

against ``ADDED_TIME_RATIO``, with its local increments between consecutive M
tabulated. Judged on each state family and cbf-central pair form against the python
APF, and the compiled cbf-central (its decomposed call) against the compiled APF; the
compiled APF against a python cbf-central form (a mixed pairing) is context
(METHODS.md 4.6). See docs/METHODS.md 9.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bench.claims import strongest
from bench.claims.bootstrap import interval, ratio
from bench.claims.common import (
    ADDED_TIME_RATIO,
    GROWTH_RATIO,
    HEADLINE,
    HOLDS,
    INSUFFICIENT,
    SECOND,
    ClaimResult,
    Judgement,
    fmt_g,
    reading_of,
    three_way,
    variants_text,
)
from bench.claims.judging import claim_result, draws_of, judge
from bench.claims.methods import CENTRAL_PAIRS, COMPILED_METHODS, Pair
from bench.claims.points import FloatArray, Point, TimingData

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


def growth_ratio(c0: FloatArray, c1: FloatArray, a0: FloatArray, a1: FloatArray) -> FloatArray:
    """(b)'s headline statistic: the CBF's growth factor over the range, C(M_n) / C(M_1),
    over the APF's, A(M_n) / A(M_1) (per draw; invariant to a constant factor on either)."""
    return (np.asarray(c1) / np.asarray(c0)) / (np.asarray(a1) / np.asarray(a0))


def exponent(growth: float, m0: int, m1: int) -> float:
    """The log-log exponent of a growth factor over M = m0..m1: log(growth) / log(m1 / m0)."""
    return math.log(growth) / math.log(m1 / m0) if growth > 0 else math.nan


def _pairing_text(pair: Pair) -> str:
    """Why a mixed pairing is context: the CBF form has no implementation of the APF's, or
    it has one, judged against that APF apart (the like pairing)."""
    apf, cbf = pair.apf, pair.cbf
    want = (cbf.controller, cbf.mode, cbf.pairs, apf.impl)
    like = [m for m in COMPILED_METHODS if (m.controller, m.mode, m.pairs, m.impl) == want]
    if like:
        return f"a mixed pairing; the {apf.impl} {cbf.label} is judged against it apart"
    return f"this form of {cbf.controller} has no {apf.impl} implementation"


def _growth_text(name: str, g: float, lo: float, hi: float, m0: int, m1: int) -> str:
    return (
        f"{name} x{fmt_g(g)} [{fmt_g(lo)}, {fmt_g(hi)}] (exponent {fmt_g(exponent(g, m0, m1), 2)})"
    )


def _judge_form(
    data: TimingData, family: str, pair: Pair
) -> tuple[list[Judgement], list[dict[str, Any]], dict[str, Any]]:
    apf, cbf = pair.apf, pair.cbf
    where = {"states_from": family}
    common = sorted(set(data.robots(apf, UNIT, **where)) & set(data.robots(cbf, UNIT, **where)))
    pts = []
    for m in common:
        a, c = data.point(apf, m, UNIT, **where), data.point(cbf, m, UNIT, **where)
        if a is not None and c is not None:
            pts.append((m, a, c))
    if len(pts) < 2:
        return [], [], {}
    (m0, a0, c0), (m1, a1, c1) = pts[0], pts[-1]
    points = [p for _, a, c in pts for p in (a, c)]
    d = draws_of([a0, a1, c0, c1])
    g_apf, g_cbf = a1.estimate / a0.estimate, c1.estimate / c0.estimate
    nan2 = (math.nan, math.nan)
    apf_iv = interval(d[1] / d[0]) if d is not None else nan2
    cbf_iv = interval(d[3] / d[2]) if d is not None else nan2
    est = g_cbf / g_apf
    growth = (
        f"growth factors {_growth_text('CBF', g_cbf, *cbf_iv, m0, m1)}, "
        f"{_growth_text('APF', g_apf, *apf_iv, m0, m1)} (APF's own growth: reported, not "
        f"judged); exponent difference {fmt_g(exponent(est, m0, m1), 2)}"
    )
    added = (
        f"CBF adds {fmt_g((c1.estimate - c0.estimate) / (m1 - m0))} µs, APF "
        f"{fmt_g((a1.estimate - a0.estimate) / (m1 - m0))} µs per added robot"
    )
    if not pair.like:  # a mixed pairing: context
        added = f"the {apf.impl} APF against the {cbf.impl} CBF ({_pairing_text(pair)}); {added}"
    ms = f"M = {', '.join(str(m) for m, _, _ in pts)}"
    scope = "centralized per step" + (f", {pair.impl}" if pair.impl != "python" else "")
    common_kw: dict[str, Any] = {
        "claim": "b",
        "scope": scope,
        "states_from": family,
        "method": pair.label,
        "points": points,
        "impl": pair.impl,
    }
    est_added = float(
        ratio(np.array([c1.estimate - c0.estimate]), np.array([a1.estimate - a0.estimate]))[0]
    )
    out = [
        judge(
            **common_kw,
            statistic=f"growth factor CBF / APF over M = {m0}..{m1}",
            estimate=est,
            draws=None if d is None else growth_ratio(d[2], d[3], d[0], d[1]),
            threshold=f"> {GROWTH_RATIO:g}",
            decide=lambda lo, hi: three_way(lo, hi, GROWTH_RATIO),
            basis=f"{growth}; {ms}",
            reading=reading_of(pair, HEADLINE),
        ),
        judge(
            **common_kw,
            statistic=f"added time CBF / APF over M = {m0}..{m1}",
            estimate=est_added,
            draws=None if d is None else ratio(d[3] - d[2], d[1] - d[0]),
            threshold=f"> {ADDED_TIME_RATIO:g}",
            decide=lambda lo, hi: three_way(lo, hi, ADDED_TIME_RATIO),
            basis=f"{added}; {ms}",
            reading=reading_of(pair, SECOND),
        ),
    ]
    beside = {
        "states_from": family,
        "method": pair.label,
        "impl": pair.impl,
        "from_robots": m0,
        "robots": m1,
        "apf_growth": g_apf,
        "apf_growth_lo": apf_iv[0],
        "apf_growth_hi": apf_iv[1],
        "apf_exponent": exponent(g_apf, m0, m1),
        "cbf_growth": g_cbf,
        "cbf_growth_lo": cbf_iv[0],
        "cbf_growth_hi": cbf_iv[1],
        "cbf_exponent": exponent(g_cbf, m0, m1),
    }
    return out, _local_rows(family, pair, pts), beside


def claim_central_growth(data: TimingData) -> ClaimResult:
    """(b) on every state family and every pair form of cbf-central, against the python
    and the compiled APF (module docstring)."""
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    growth: list[dict[str, Any]] = []
    pairs = (*CENTRAL_PAIRS, *strongest.extra_pairs(data.table))
    for family in data.families():
        for pair in pairs:
            js, r, g = _judge_form(data, family, pair)
            rows += r
            judgements += js
            if g:
                growth.append(g)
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
    held = list(
        dict.fromkeys(j.method for j in judgements if j.verdict == HOLDS and j.reading == HEADLINE)
    )
    explanation = (
        "Headline reading: the ratio of the growth factors over the range of M both were "
        "measured at, [T_CBF(M_n) / T_CBF(M_1)] / [T_APF(M_n) / T_APF(M_1)], per step: a CBF "
        "that costs a constant factor more gives 1, whatever the factor; 'rapidly ... just a "
        f"little' is read as more than {GROWTH_RATIO:g}. The APF's own growth factor and "
        "exponent are in the basis column and the table, not judged. Second reading (shown, "
        "not deciding): the time the CBF adds per added robot over the time the APF adds, "
        f"above {ADDED_TIME_RATIO:g}. Within a state family and implementation every CBF form "
        f"must hold (the strongest CBF decides). Verdicts: {variants_text(judgements) or 'none'}"
        f". Headline holds for: {'; '.join(held) if held else 'none'}. The second table "
        "gives the local increments between consecutive M."
    )
    context = any(not j.reading.startswith(("headline", "second")) for j in judgements)
    return claim_result(
        "b",
        TITLE,
        PAPER,
        judgements,
        rows,
        explanation,
        {"threshold": GROWTH_RATIO, "added_threshold": ADDED_TIME_RATIO, "growth": growth},
        "The compiled APF against a python cbf-central form is context, outside the verdict "
        "(METHODS.md 4.6)."
        if context
        else None,
    )
