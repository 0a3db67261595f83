"""From points to a verdict: the statistic's interval, the threshold, trimmed data.

Every judgement of claims (a)-(c) is made here (:func:`judge`), so the rules are
written once: the percentile interval of the statistic's bootstrap draws; the
three-way decision of the claim (``three_way`` or ``within`` of ``common``); a
statistic resting on a trimmed point is ``TRIMMED`` whatever its interval; one
without an interval (no raw samples and a single pass) is ``INCONCLUSIVE``. A claim's
result from its judgements is :func:`claim_result`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from bench.claims.bootstrap import LEVEL, interval
from bench.claims.common import TRIMMED, ClaimResult, Judgement, combine
from bench.claims.points import FloatArray, Point


def samples_text(points: Sequence[Point]) -> str:
    """'3 passes x 40 states per point' (or what the points rest on, when they differ)."""
    passes = sorted({p.passes for p in points})
    states = sorted({round(p.states / max(p.passes, 1)) for p in points})
    p_text = "/".join(map(str, passes)) + (" pass" if passes == [1] else " passes")
    s_text = "/".join(map(str, states)) + " states"
    raw = "" if all(p.raw for p in points) else "; no raw samples for some points (row medians)"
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
) -> Judgement:
    """The judgement of one statistic (see the module docstring)."""
    lo, hi = interval(draws) if draws is not None else (math.nan, math.nan)
    verdict = decide(lo, hi)
    if any(p.trimmed for p in points):
        verdict = TRIMMED
    text = f"{basis}; {samples_text(points)}" if points else basis
    if draws is None:
        text += "; no interval (one pass, no raw samples)"
    return Judgement(
        claim, scope, states_from, method, statistic, estimate, lo, hi, threshold, verdict, text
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
    threshold: float,
    compiled_scope: str,
    compiled_text: str,
) -> ClaimResult:
    """The result of a claim judged on every variant: the judgements' combined verdict,
    the table of ``rows`` and ``explanation`` closed by ``compiled_text`` when some
    judgement's scope ends in ``compiled_scope`` (the compiled implementation's, METHODS.md
    4.6), else by :data:`NO_COMPILED`; its numbers are the threshold."""
    compiled = any(j.scope.endswith(compiled_scope) for j in judgements)
    closing = compiled_text if compiled else NO_COMPILED
    verdict = combine([j.verdict for j in judgements])
    return ClaimResult(
        key,
        title,
        paper,
        verdict,
        f"{explanation} {closing}",
        {"threshold": threshold},
        pd.DataFrame(rows),
        judgements,
    )
