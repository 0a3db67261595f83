"""From points to a verdict: the statistic's interval, the threshold, trimmed data.

Every judgement of claims (a)-(c) is made here (:func:`judge`), so the rules are
written once: the percentile interval of the statistic's bootstrap draws; the
three-way decision of the claim (``three_way`` or ``within`` of ``common``); a
statistic resting on a trimmed point is ``TRIMMED`` whatever its interval; one
without an interval (a point without values' spread) is ``INCONCLUSIVE``. A claim's
result from its judgements is :func:`claim_result`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from bench.claims.bootstrap import LEVEL, interval
from bench.claims.common import HEADLINE, TRIMMED, ClaimResult, Judgement, claim_verdict
from bench.claims.points import FloatArray, Point


def samples_text(points: Sequence[Point]) -> str:
    """'3 passes x 40 states per point' (or what the points rest on, when they differ)."""
    passes = sorted({p.passes for p in points})
    states = sorted({p.states for p in points})
    p_text = "/".join(map(str, passes)) + (" pass" if passes == [1] else " passes")
    s_text = "/".join(map(str, states)) + " states"
    raw = "" if all(p.raw for p in points) else "; no raw samples for some points (row figures)"
    return f"{p_text} x {s_text} per point{raw}"


def judge(
    *,
    claim: str,
    scope: str,
    states_from: str,
    method: str,
    statistic: str,
    estimate: float,
    draws: FloatArray | None,
    threshold: str,
    decide: Callable[[float, float], str],
    points: Sequence[Point],
    basis: str,
    reading: str = HEADLINE,
    impl: str = "python",
    bounds: tuple[float, float] | None = None,
) -> Judgement:
    """The judgement of one statistic (see the module docstring); ``bounds``: its
    interval when it is not the percentile interval of ``draws`` (claim (a)'s smallest
    factor)."""
    if bounds is not None:
        lo, hi = bounds
    else:
        lo, hi = interval(draws) if draws is not None else (math.nan, math.nan)
    verdict = decide(lo, hi)
    if any(p.trimmed for p in points):
        verdict = TRIMMED
    text = f"{basis}; {samples_text(points)}" if points else basis
    if math.isnan(lo) or math.isnan(hi):
        text += "; no interval"
    return Judgement(
        claim,
        scope,
        states_from,
        method,
        statistic,
        estimate,
        lo,
        hi,
        threshold,
        verdict,
        text,
        reading,
        impl,
    )


def draws_of(points: Sequence[Point]) -> list[FloatArray] | None:
    """The points' draws, or None if any has none."""
    out = [p.draws for p in points]
    return None if any(d is None for d in out) else [np.asarray(d) for d in out]


LEVEL_TEXT = f"{LEVEL:.0%}"
NO_COMPILED = "No compiled rows: judged on the python implementation only."


def claim_result(
    key: str,
    title: str,
    paper: str,
    judgements: list[Judgement],
    rows: list[dict[str, Any]],
    explanation: str,
    numbers: dict[str, Any],
    compiled_text: str | None,
) -> ClaimResult:
    """The result of a claim judged on every variant: its verdict (``claim_verdict``),
    the table of ``rows`` and ``explanation`` closed by ``compiled_text`` (what the
    compiled rows are, METHODS.md 4.6), or by :data:`NO_COMPILED` when it is None."""
    closing = compiled_text if compiled_text is not None else NO_COMPILED
    return ClaimResult(
        key,
        title,
        paper,
        claim_verdict(judgements),
        f"{explanation} {closing}",
        numbers,
        pd.DataFrame(rows),
        judgements,
    )
