"""Claim (a): the APF is much faster than the CBF, centralized and distributed.

Statistic, per state family, CBF form, mode and implementation: the smallest CBF/APF
factor over the robot counts measured for both, in the mode's own unit (centralized
per step, distributed per robot). Its interval is conservative: each M's percentile
interval at level 1 - 5 % / n (n robot counts), then the smallest lower and the
smallest upper bound (``bench.claims.bootstrap.smallest_interval``). Headline: the
wall time against ``MUCH_FACTOR`` (the paper's "much higher calculation speed");
second readings: the wall time against ``FASTER_FACTOR`` and the geometry + build +
solve (the sections the controller times itself) against ``MUCH_FACTOR``. Like with
like: python against python, compiled against compiled (METHODS.md 4.6); the compiled
APF against a python cbf-central form is context, outside the verdict.
Within a state family and implementation every mode and CBF form must hold
(``common.claim_verdict``). See docs/METHODS.md 9.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import pandas as pd

from bench.claims import strongest
from bench.claims.bootstrap import interval, ratio, smallest_interval
from bench.claims.common import (
    FASTER_FACTOR,
    HEADLINE,
    INSUFFICIENT,
    MUCH_FACTOR,
    SECOND,
    ClaimResult,
    Judgement,
    claim_verdict,
    fmt_g,
    reading_of,
    three_way,
    variants_text,
)
from bench.claims.judging import draws_of, judge
from bench.claims.methods import CENTRAL_PAIRS, DISTRIBUTED_PAIRS, Pair
from bench.claims.points import FloatArray, Point, TimingData
from bench.tables.schema import NA

PRIMARY_UNIT = {"centralized": "step", "distributed": "robot"}
# The parts of a call judged: its wall time, and the sections the controller times itself
# (geometry and build: Python and numpy code in the python implementation, compiled code
# in the compiled one; solve: the solver's own clock).
PARTS = {"total": "wall time", "sections": "geometry + build + solve"}
TITLE = "APF is much faster than CBF, both centralized and distributed"
PAPER = (
    "our method possesses a much higher calculation speed than the CBF method "
    "whether centralized or distributed"
)


def _pairs(data: TimingData | None = None) -> list[Pair]:
    """Every comparison of (a): the python ones first, then the compiled ones; with
    ``data``, the strongest single configuration too where it is outside the series
    (``bench.claims.strongest``)."""
    extra = strongest.extra_pairs(data.table) if data is not None else []
    pairs = (*CENTRAL_PAIRS, *extra, *DISTRIBUTED_PAIRS)
    return sorted(pairs, key=lambda p: p.apf.impl != "python")


# The readings of (a) per comparison: (part, threshold, reading); the headline is the wall
# time against MUCH_FACTOR, the paper's "much higher calculation speed".
READINGS = (
    ("total", MUCH_FACTOR, HEADLINE),
    ("total", FASTER_FACTOR, SECOND),
    ("sections", MUCH_FACTOR, SECOND),
)
WORDS = {MUCH_FACTOR: "much faster", FASTER_FACTOR: "faster"}


def smallest_factor(per_m: FloatArray) -> tuple[float, float]:
    """The interval of (a)'s statistic from the per-M factor draws (n, draws): the
    conservative form (``bootstrap.smallest_interval``); the percentile interval of the
    draws' minimum covers the truth too seldom when the factors are alike (METHODS.md 9)."""
    return smallest_interval(per_m)


def _factors(
    data: TimingData, family: str, pair: Pair, part: str
) -> tuple[list[tuple[int, Point, Point]], FloatArray | None]:
    """The points of both methods at every common M, and the per-M factor draws."""
    unit = PRIMARY_UNIT[pair.mode]
    where = {"states_from": family}
    apf, cbf = pair.apf, pair.cbf
    common = sorted(set(data.robots(apf, unit, **where)) & set(data.robots(cbf, unit, **where)))
    pts = []
    for m in common:
        a = data.point(apf, m, unit, part, **where)
        c = data.point(cbf, m, unit, part, **where)
        if a is not None and c is not None:
            pts.append((m, a, c))
    draws = draws_of([p for _, a, c in pts for p in (a, c)])
    if draws is None or not pts:
        return pts, None
    pairs = zip(draws[::2], draws[1::2], strict=True)
    return pts, np.stack([ratio(d_c, d_a) for d_a, d_c in pairs])


def _judge_pair(
    data: TimingData, family: str, pair: Pair
) -> tuple[list[Judgement], list[dict[str, Any]]]:
    mode = pair.mode
    unit = PRIMARY_UNIT[mode]
    rows: list[dict[str, Any]] = []
    out: list[Judgement] = []
    computed = {part: _factors(data, family, pair, part) for part in PARTS}
    for part, (pts, per_m) in computed.items():
        for i, (m, a, c) in enumerate(pts):
            lo, hi = interval(per_m[i]) if per_m is not None else (np.nan, np.nan)
            rows.append(
                {
                    "states_from": family,
                    "mode": mode,
                    "method": pair.label,
                    "impl": pair.impl,
                    "part": part,
                    "robots": m,
                    "apf_us": a.estimate,
                    "cbf_us": c.estimate,
                    "factor": c.estimate / a.estimate,
                    "factor_lo": lo,
                    "factor_hi": hi,
                }
            )
    for part, threshold, reading in READINGS:
        pts, per_m = computed[part]
        if not pts:
            continue
        factors = np.array([c.estimate / a.estimate for _, a, c in pts])
        ms = [m for m, _, _ in pts]
        impl = "" if pair.impl == "python" else f", {pair.impl}"
        bounds = smallest_factor(per_m) if per_m is not None else (np.nan, np.nan)
        out.append(
            judge(
                claim="a",
                scope=f"{mode} per {unit}, {PARTS[part]}{impl}",
                states_from=family,
                method=pair.label,
                statistic=(
                    f"smallest CBF/APF factor over M = {ms[0]}..{ms[-1]} ({len(ms)} values): "
                    f"{WORDS[threshold]}"
                ),
                estimate=float(factors.min()),
                draws=None,
                bounds=bounds,
                threshold=f"> {threshold:g}",
                decide=functools.partial(three_way, holds_above=threshold),
                points=[p for _, a, c in pts for p in (a, c)],
                basis=f"M = {', '.join(map(str, ms))}",
                reading=reading_of(pair, reading),
                impl=pair.impl,
            )
        )
    return out, rows


def distributed_factors(table: pd.DataFrame) -> dict[str, dict[str, dict[int, float]]]:
    """The distributed factor, CBF / APF per robot call (wall time): family -> impl ->
    M -> factor. The compiled one compares the algorithms (METHODS.md 4.6), the python
    one the same algorithms as interpreted code."""
    out: dict[str, dict[str, dict[int, float]]] = {}
    if table.empty:
        return out
    rows = table[(table["mode"] == "distributed") & (table["part"] == "total")]
    for (family, impl), grp in rows.groupby(["states_from", "impl"], sort=False):
        out.setdefault(str(family), {})[str(impl)] = {
            int(m): float(f) for m, f in zip(grp["robots"], grp["factor"], strict=True)
        }
    return out


def _range_text(factors: dict[int, float]) -> str:
    values = list(factors.values())
    lo, hi = min(values), max(values)
    span = fmt_g(lo) if fmt_g(lo) == fmt_g(hi) else f"{fmt_g(lo)}-{fmt_g(hi)}"
    return f"{span} (M = {min(factors)}..{max(factors)})"


def factor_text(factors: dict[str, dict[str, dict[int, float]]]) -> str:
    """'Distributed factor ...: compiled 6.1-7.0 (M = ...), python 3.4-4.6 (...)'."""
    parts = []
    for family, by_impl in factors.items():
        impls = [i for i in ("compiled", "python") if i in by_impl]
        text = ", ".join(f"{i} {_range_text(by_impl[i])}" for i in impls)
        parts.append(f"states of {family}: {text}")
    if not parts:
        return ""
    lead = "Distributed factor, CBF / APF per robot call (wall time)"
    if any("compiled" in f for f in factors.values()):
        lead += " -- the compiled one compares the algorithms, the python one beside it"
    return f"{lead}: {'; '.join(parts)}."


def claim_apf_faster(data: TimingData) -> ClaimResult:
    """(a) APF is much faster than CBF, centralized and distributed, at every common M.

    One judgement per state family x comparison (centralized: each CBF form against
    the APF, python and compiled APF; distributed: python, and both compiled) x part
    (wall time; geometry + build + solve). The distributed per-step figure (the
    slowest of M robot calls) is not judged: a maximum over M calls collects
    scheduler preemptions on a shared machine.
    """
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    pairs = _pairs(data)
    for family in data.families():
        for pair in pairs:
            js, r = _judge_pair(data, family, pair)
            rows += r
            judgements += js
    table = pd.DataFrame(rows)
    if not judgements:
        return ClaimResult(
            "a",
            TITLE,
            PAPER,
            INSUFFICIENT,
            "No robot count was measured for both an APF and a CBF method in the same mode.",
        )
    verdict = claim_verdict(judgements)
    headline = [j for j in judgements if j.reading == HEADLINE] or judgements
    worst = min(headline, key=lambda j: j.estimate)
    factors = distributed_factors(table)
    explanation = (
        f"Headline reading: the paper's 'much higher calculation speed', read as a CBF/APF "
        f"factor of the wall time above {MUCH_FACTOR:g} at every common M (the interval of "
        f"the smallest factor: each M's at level 1 - 5 %/n, the smallest bounds); 'faster' "
        f"(above {FASTER_FACTOR:g}) and the timed sections are second readings, and a "
        "pairing of two implementations (the compiled APF against the python cbf-central) "
        "is context: neither counts. Within a state family and implementation the claim "
        "needs every mode and CBF form to hold (the strongest CBF decides). Verdicts: "
        f"{variants_text(judgements)}. Smallest headline factor: {fmt_g(worst.estimate)} "
        f"({worst.method}, {worst.scope}, states of {worst.states_from}). Geometry + build + "
        "solve are the sections the controller times itself (tube geometry, rows or APF terms, the "
        "solver's own clock). In the python implementation geometry and build are Python "
        "and numpy code, so its figure is not free of interpreter overhead (it only leaves "
        "out argument checks and glue around the call); in the compiled one (apf and "
        "cbf-distributed, METHODS.md 4.6) all three are compiled code and the C solver, "
        "the comparison of the algorithms."
    )
    text = factor_text(factors)
    if text:
        explanation += f" {text}"
    measured = {(j.method, j.scope.split(" per ")[0]) for j in judgements}
    missing = [  # the free check is a further configuration (older folders lack it)
        f"{p.mode} ({p.label})"
        for p in pairs
        if p.impl == "python" and (p.label, p.mode) not in measured and p.cbf.free_check == NA
    ]
    if missing:
        explanation += f" Not measured: {', '.join(missing)}."
    if not any(p.impl != "python" and (p.label, p.mode) in measured for p in pairs):
        explanation += " No compiled rows: judged on the python implementation only."
    numbers = {
        "threshold": MUCH_FACTOR,
        "faster_threshold": FASTER_FACTOR,
        "units": dict(PRIMARY_UNIT),
        "distributed_factor": factors,
    }
    return ClaimResult("a", TITLE, PAPER, verdict, explanation, numbers, table, judgements)
