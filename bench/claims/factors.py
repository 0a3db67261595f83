"""Claim (a): the APF is faster than the CBF, centralized and distributed (CBF/APF factors).

Statistic, per state family, CBF form and mode: the smallest CBF/APF factor over the
robot counts measured for both, in the mode's own unit (centralized per step,
distributed per robot), on the call's wall time and on its timed sections. Holds
when its interval lies above ``FASTER_FACTOR`` (= 1). See docs/METHODS.md 9.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from bench.claims.bootstrap import interval, ratio
from bench.claims.common import (
    APF_CENTRAL,
    APF_DISTRIBUTED,
    CBF_CENTRAL_FORMS,
    CBF_DISTRIBUTED,
    FASTER_FACTOR,
    INSUFFICIENT,
    ClaimResult,
    Judgement,
    Method,
    combine,
    fmt_g,
    three_way,
)
from bench.claims.judging import draws_of, judge
from bench.claims.points import TimingData

PRIMARY_UNIT = {"centralized": "step", "distributed": "robot"}
# The parts of a call judged: its wall time, and the sections the controller times itself
# (geometry and build are Python/numpy code, solve the solver's own clock).
PARTS = {"total": "wall time", "sections": "timed sections"}
TITLE = "APF is faster than CBF, both centralized and distributed"
PAPER = (
    "our method possesses a much higher calculation speed than the CBF method "
    "whether centralized or distributed"
)


def _pairs() -> list[tuple[str, Method, Method]]:
    out = [("centralized", APF_CENTRAL, cbf) for cbf in CBF_CENTRAL_FORMS]
    return [*out, ("distributed", APF_DISTRIBUTED, CBF_DISTRIBUTED)]


def _judge_pair(
    data: TimingData, family: str, mode: str, apf: Method, cbf: Method, part: str
) -> tuple[Judgement | None, list[dict[str, Any]]]:
    unit = PRIMARY_UNIT[mode]
    where = {"states_from": family}
    common = sorted(set(data.robots(apf, unit, **where)) & set(data.robots(cbf, unit, **where)))
    rows: list[dict[str, Any]] = []
    pts = []
    for m in common:
        a = data.point(apf, m, unit, part, **where)
        c = data.point(cbf, m, unit, part, **where)
        if a is None or c is None:
            continue
        pts.append((m, a, c))
    if not pts:
        return None, rows
    factors = np.array([c.estimate / a.estimate for _, a, c in pts])
    draws = draws_of([p for _, a, c in pts for p in (a, c)])
    per_m = None
    if draws is not None:
        per_m = np.stack(
            [ratio(d_c, d_a) for d_a, d_c in zip(draws[::2], draws[1::2], strict=True)]
        )
    for i, (m, a, c) in enumerate(pts):
        lo, hi = interval(per_m[i]) if per_m is not None else (np.nan, np.nan)
        rows.append(
            {
                "states_from": family,
                "mode": mode,
                "method": cbf.label,
                "part": part,
                "robots": m,
                "apf_us": a.estimate,
                "cbf_us": c.estimate,
                "factor": float(factors[i]),
                "factor_lo": lo,
                "factor_hi": hi,
            }
        )
    ms = [m for m, _, _ in pts]
    j = judge(
        claim="a",
        scope=f"{mode} per {unit}, {PARTS[part]}",
        states_from=family,
        method=cbf.label,
        statistic=f"smallest CBF/APF factor over M = {ms[0]}..{ms[-1]} ({len(ms)} values)",
        estimate=float(factors.min()),
        draws=None if per_m is None else per_m.min(axis=0),
        threshold=f"> {FASTER_FACTOR:g}",
        decide=lambda lo, hi: three_way(lo, hi, FASTER_FACTOR),
        points=[p for _, a, c in pts for p in (a, c)],
        basis=f"M = {', '.join(map(str, ms))}",
    )
    return j, rows


def claim_apf_faster(data: TimingData) -> ClaimResult:
    """(a) APF is faster than CBF, centralized and distributed, at every common M.

    One judgement per state family x CBF form (centralized: neighbours, all pairs,
    R*-sparse; distributed) x part (wall time; timed sections). The distributed
    per-step figure (the slowest of M robot calls) is not judged: a maximum over M
    calls collects scheduler preemptions on a shared machine.
    """
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    for family in data.families():
        for mode, apf, cbf in _pairs():
            for part in PARTS:
                j, r = _judge_pair(data, family, mode, apf, cbf, part)
                rows += r
                if j is not None:
                    judgements.append(j)
    table = pd.DataFrame(rows)
    if not judgements:
        return ClaimResult(
            "a",
            TITLE,
            PAPER,
            INSUFFICIENT,
            "No robot count was measured for both an APF and a CBF method in the same mode.",
        )
    verdict = combine([j.verdict for j in judgements])
    worst = min(judgements, key=lambda j: j.estimate)
    explanation = (
        f"Smallest factor over all judgements: {fmt_g(worst.estimate)} ({worst.method}, "
        f"{worst.scope}, states of {worst.states_from}). The timed sections are the work the "
        "controller times itself (tube geometry, rows or APF terms, the solver's own clock); "
        "two of the three are Python and numpy code, so this is not a comparison free of "
        "interpreter overhead: it only leaves out argument checks and glue around the call."
    )
    missing = [
        f"{mode} ({cbf.label})"
        for mode, _, cbf in _pairs()
        if not any(j.method == cbf.label and j.scope.startswith(mode) for j in judgements)
    ]
    if missing:
        explanation += f" Not measured: {', '.join(missing)}."
    numbers = {"threshold": FASTER_FACTOR, "units": dict(PRIMARY_UNIT)}
    return ClaimResult("a", TITLE, PAPER, verdict, explanation, numbers, table, judgements)
