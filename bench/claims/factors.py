"""Claim (a): the APF is faster than the CBF, centralized and distributed (CBF/APF factors).

Statistic, per state family, CBF form, mode and implementation: the smallest CBF/APF
factor over the robot counts measured for both, in the mode's own unit (centralized
per step, distributed per robot), on the call's wall time and on its geometry + build
+ solve (the sections the controller times itself). Holds when its interval lies
above ``FASTER_FACTOR`` (= 1). Judged on the python rows and, where they were
measured, the compiled ones (METHODS.md 4.6): distributed, both compiled (the
algorithmic comparison); centralized, the compiled APF against cbf-central (python
only: its cost is the sparse QP solve). See docs/METHODS.md 9.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from bench.claims.bootstrap import interval, ratio
from bench.claims.common import (
    CENTRAL_PAIRS,
    DISTRIBUTED_PAIRS,
    FASTER_FACTOR,
    INSUFFICIENT,
    ClaimResult,
    Judgement,
    Pair,
    combine,
    fmt_g,
    three_way,
)
from bench.claims.judging import draws_of, judge
from bench.claims.points import TimingData

PRIMARY_UNIT = {"centralized": "step", "distributed": "robot"}
# The parts of a call judged: its wall time, and the sections the controller times itself
# (geometry and build: Python and numpy code in the python implementation, compiled code
# in the compiled one; solve: the solver's own clock).
PARTS = {"total": "wall time", "sections": "geometry + build + solve"}
TITLE = "APF is faster than CBF, both centralized and distributed"
PAPER = (
    "our method possesses a much higher calculation speed than the CBF method "
    "whether centralized or distributed"
)


def _pairs() -> list[Pair]:
    """Every comparison of (a): the python ones first, then the compiled ones."""
    pairs = (*CENTRAL_PAIRS, *DISTRIBUTED_PAIRS)
    return sorted(pairs, key=lambda p: p.apf.impl != "python")


def _judge_pair(
    data: TimingData, family: str, pair: Pair, part: str
) -> tuple[Judgement | None, list[dict[str, Any]]]:
    mode, apf, cbf = pair.mode, pair.apf, pair.cbf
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
                "method": pair.label,
                "impl": pair.impl,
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
    impl = "" if pair.impl == "python" else f", {pair.impl}"
    j = judge(
        claim="a",
        scope=f"{mode} per {unit}, {PARTS[part]}{impl}",
        states_from=family,
        method=pair.label,
        statistic=f"smallest CBF/APF factor over M = {ms[0]}..{ms[-1]} ({len(ms)} values)",
        estimate=float(factors.min()),
        draws=None if per_m is None else per_m.min(axis=0),
        threshold=f"> {FASTER_FACTOR:g}",
        decide=lambda lo, hi: three_way(lo, hi, FASTER_FACTOR),
        points=[p for _, a, c in pts for p in (a, c)],
        basis=f"M = {', '.join(map(str, ms))}",
    )
    return j, rows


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
    """(a) APF is faster than CBF, centralized and distributed, at every common M.

    One judgement per state family x comparison (centralized: each CBF form against
    the APF, python and compiled APF; distributed: python, and both compiled) x part
    (wall time; geometry + build + solve). The distributed per-step figure (the
    slowest of M robot calls) is not judged: a maximum over M calls collects
    scheduler preemptions on a shared machine.
    """
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    for family in data.families():
        for pair in _pairs():
            for part in PARTS:
                j, r = _judge_pair(data, family, pair, part)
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
    factors = distributed_factors(table)
    explanation = (
        f"Smallest factor over all judgements: {fmt_g(worst.estimate)} ({worst.method}, "
        f"{worst.scope}, states of {worst.states_from}). Geometry + build + solve are the "
        "sections the controller times itself (tube geometry, rows or APF terms, the "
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
    missing = [
        f"{p.mode} ({p.label})"
        for p in _pairs()
        if p.impl == "python" and (p.label, p.mode) not in measured
    ]
    if missing:
        explanation += f" Not measured: {', '.join(missing)}."
    if not any(p.impl != "python" and (p.label, p.mode) in measured for p in _pairs()):
        explanation += " No compiled rows: judged on the python implementation only."
    numbers = {
        "threshold": FASTER_FACTOR,
        "units": dict(PRIMARY_UNIT),
        "distributed_factor": factors,
    }
    return ClaimResult("a", TITLE, PAPER, verdict, explanation, numbers, table, judgements)
