"""Claim (c): distributed per-robot times are limitedly affected by the number of robots.

Statistic, per state family and distributed method: the change factor of the
per-robot median over the named range, t(M_n) / t(M_1), on the robot counts measured
for both distributed methods of one implementation (python; compiled where timed,
METHODS.md 4.6: over their own range, to M = 10,000). Headline: an equivalence margin
fixed before the data, holds when the interval lies inside (1 / ``FLAT_FACTOR``,
``FLAT_FACTOR``) = (0.8, 1.25), does not hold when it lies wholly outside; the lenient
band (1 / ``LENIENT_FLAT_FACTOR``, ``LENIENT_FLAT_FACTOR``) is a second reading.

The ``dense`` family keeps neighbours per robot about constant as M grows, so flat in
M is close to true by construction. (c) is judged along density too: at the M timed
at several densities, the change factor from the sparsest to the densest, with the
neighbours per robot each density gives (from the recorded states) and their ratio
(the plan aims at ``NEIGHBOUR_SPAN``), for each implementation timed there. Within a
state family and implementation both methods must hold on both axes
(``common.claim_verdict``). See docs/METHODS.md 9.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from bench.claims.bootstrap import ratio
from bench.claims.common import (
    FLAT_FACTOR,
    HEADLINE,
    INSUFFICIENT,
    LENIENT_FLAT_FACTOR,
    NEIGHBOUR_SPAN,
    SECOND,
    ClaimResult,
    Judgement,
    density_key,
    fmt_g,
    variants_text,
    within,
)
from bench.claims.judging import claim_result, draws_of, judge
from bench.claims.methods import DISTRIBUTED_PAIRS, Method
from bench.claims.points import FloatArray, Point, TimingData

TITLE = "Distributed per-robot times are limitedly affected by the number of robots"
PAPER = (
    "for the distributed version, the calculation time of both methods are limitedly "
    "affected by the increase of robots' number"
)
UNIT = "robot"


def change_factor(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """(c)'s statistic per draw: the per-robot time at the range's end over its start."""
    return ratio(hi, lo)


def _judgement(
    family: str, method: Method, scope: str, statistic: str, lo: Point, hi: Point, basis: str
) -> list[Judgement]:
    """The change factor hi / lo judged against the margin (1 / FLAT_FACTOR, FLAT_FACTOR),
    the headline, and the lenient band (1 / LENIENT_FLAT_FACTOR, LENIENT_FLAT_FACTOR)."""
    d = draws_of([lo, hi])
    out = []
    for factor, reading in ((FLAT_FACTOR, HEADLINE), (LENIENT_FLAT_FACTOR, SECOND)):
        out.append(
            judge(
                claim="c",
                scope=scope if method.impl == "python" else f"{scope}, {method.impl}",
                states_from=family,
                method=method.label,
                statistic=statistic,
                estimate=hi.estimate / lo.estimate,
                draws=None if d is None else change_factor(d[0], d[1]),
                threshold=f"in ({fmt_g(1 / factor)}, {fmt_g(factor)})",
                decide=functools.partial(within, factor=factor),
                points=[lo, hi],
                basis=basis,
                reading=reading,
                impl=method.impl,
            )
        )
    return out


def _row(
    family: str, method: Method, axis: str, m: int, density: float, nb: float, us: float
) -> dict[str, Any]:
    return {
        "states_from": family,
        "method": method.label,
        "impl": method.impl,
        "axis": axis,
        "robots": m,
        "density": density,
        "neighbours": nb,
        "us": us,
    }


def _along_m(data: TimingData, family: str) -> tuple[list[Judgement], list[dict[str, Any]]]:
    where = {"states_from": family}
    out: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    seen: set[tuple[str, tuple[int, ...]]] = set()  # an APF method in two pairs: judged once
    for pair in DISTRIBUTED_PAIRS:
        methods = (pair.apf, pair.cbf)
        common = sorted(set.intersection(*(set(data.robots(m, UNIT, **where)) for m in methods)))
        if len(common) < 2:
            continue
        m0, m1 = common[0], common[-1]
        for method in methods:
            if (method.key, tuple(common)) in seen:
                continue
            seen.add((method.key, tuple(common)))
            pts = [data.point(method, m, UNIT, **where) for m in common]
            points = [p for p in pts if p is not None]
            if len(points) < len(pts):
                continue
            statistic = f"per-robot time at M = {m1} / at M = {m0}"
            basis = f"M = {', '.join(map(str, common))}"
            out += _judgement(
                family, method, "along M, per robot", statistic, points[0], points[-1], basis
            )
            rows += [
                _row(family, method, "M", m, np.nan, np.nan, p.estimate)
                for m, p in zip(common, points, strict=True)
            ]
    return out, rows


def _density_points(
    data: TimingData, method: Method, family: str
) -> tuple[int, list[tuple[float, Point]]] | None:
    rows = data.rows(method, UNIT, density=None, states_from=family)
    if rows.empty:
        return None
    per_m = rows.assign(_d=density_key(rows["density"])).groupby("robots")["_d"].nunique()
    per_m = per_m[per_m >= 2]
    if per_m.empty:
        return None
    m = int(per_m[per_m == per_m.max()].index.max())
    dens = sorted({float(d) for d in rows.loc[rows["robots"] == m, "density"].dropna()})
    pts = [(d, data.point(method, m, UNIT, states_from=family, density=d)) for d in dens]
    found = [(d, p) for d, p in pts if p is not None]
    return (m, found) if len(found) >= 2 else None


def _along_density(data: TimingData, family: str) -> tuple[list[Judgement], list[dict[str, Any]]]:
    out: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    methods = {m.key: m for pair in DISTRIBUTED_PAIRS for m in (pair.apf, pair.cbf)}
    for method in methods.values():
        found = _density_points(data, method, family)
        if found is None:
            continue
        m, pts = found
        nb = {d: data.neighbours(method, m, family, d) for d, _ in pts}
        (d0, p0), (d1, p1) = pts[0], pts[-1]
        statistic = f"per-robot time at density {fmt_g(d1)} / at {fmt_g(d0)}, M = {m}"
        basis = "neighbours per robot by density: " + ", ".join(
            f"{fmt_g(d)}: {fmt_g(nb[d])}" for d, _ in pts
        )
        span = nb[d1] / nb[d0] if nb[d0] > 0 else math.nan
        if math.isfinite(span):
            basis += f" ({fmt_g(span, 2)}x"
            basis += ")" if span >= NEIGHBOUR_SPAN else f", less than {NEIGHBOUR_SPAN:g}x)"
        out += _judgement(family, method, "along density, per robot", statistic, p0, p1, basis)
        rows += [_row(family, method, "density", m, d, nb[d], p.estimate) for d, p in pts]
    return out, rows


def claim_distributed_flat(data: TimingData) -> ClaimResult:
    """(c) along M and along density, on every state family (module docstring)."""
    judgements: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    for family in data.families():
        for part in (_along_m, _along_density):
            j, r = part(data, family)
            judgements += j
            rows += r
    if not judgements:
        return ClaimResult(
            "c",
            TITLE,
            PAPER,
            INSUFFICIENT,
            "The table lacks distributed APF or distributed CBF per-robot timings at two "
            "robot counts or two densities.",
        )
    explanation = (
        f"Headline reading: 'limitedly affected' is read as a per-robot time that changes by "
        f"less than 25 % either way over the range, the equivalence margin "
        f"({fmt_g(1 / FLAT_FACTOR)}, {fmt_g(FLAT_FACTOR)}), fixed before the data; the lenient "
        f"band (1/{LENIENT_FLAT_FACTOR:g}, {LENIENT_FLAT_FACTOR:g}) is a second reading. "
        "Within a state family and implementation both methods must hold on both axes. "
        f"Verdicts: {variants_text(judgements) or 'none'}. Along M the dense family keeps "
        "neighbours per robot about constant, so a flat per-robot time there is close to true "
        "by construction; along density (the neighbours per robot change, by the factor in "
        f"the basis column; the plan aims at {NEIGHBOUR_SPAN:g}x) is the test that could fail."
    )
    compiled = any(j.impl == "compiled" for j in judgements)
    return claim_result(
        "c",
        TITLE,
        PAPER,
        judgements,
        rows,
        explanation,
        {"threshold": FLAT_FACTOR, "lenient_threshold": LENIENT_FLAT_FACTOR},
        "The compiled APF and CBF (METHODS.md 4.6) are judged apart from the python ones, "
        "along M over their own range and along density where timed."
        if compiled
        else None,
    )
