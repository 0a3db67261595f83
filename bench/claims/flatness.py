"""Claim (c): distributed per-robot times are limitedly affected by the number of robots.

Statistic, per state family and distributed method: the change factor of the
per-robot median over the named range, t(M_n) / t(M_1), on the robot counts measured
for both distributed methods. Holds when its interval lies inside
(1 / ``FLAT_FACTOR``, ``FLAT_FACTOR``), fails when it lies wholly outside.

The ``dense`` family keeps neighbours per robot about constant as M grows, so flat in
M is close to true by construction. (c) is judged along density too: at the M timed
at several densities, the change factor from the sparsest to the densest, with the
neighbours per robot each density gives (from the recorded states). See
docs/METHODS.md 9.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from bench.claims.bootstrap import ratio
from bench.claims.common import (
    APF_DISTRIBUTED,
    CBF_DISTRIBUTED,
    FLAT_FACTOR,
    INSUFFICIENT,
    ClaimResult,
    Judgement,
    Method,
    combine,
    density_key,
    fmt_g,
    within,
)
from bench.claims.judging import draws_of, judge
from bench.claims.points import Point, TimingData

TITLE = "Distributed per-robot times are limitedly affected by the number of robots"
PAPER = (
    "for the distributed version, the calculation time of both methods are limitedly "
    "affected by the increase of robots' number"
)
UNIT = "robot"
THRESHOLD = f"in (1/{FLAT_FACTOR:g}, {FLAT_FACTOR:g})"


def _change(lo_pt: Point, hi_pt: Point) -> tuple[float, np.ndarray | None]:
    est = hi_pt.estimate / lo_pt.estimate
    d = draws_of([lo_pt, hi_pt])
    return est, None if d is None else ratio(d[1], d[0])


def _along_m(data: TimingData, family: str) -> tuple[list[Judgement], list[dict[str, Any]]]:
    where = {"states_from": family}
    methods = (APF_DISTRIBUTED, CBF_DISTRIBUTED)
    common = sorted(set.intersection(*(set(data.robots(m, UNIT, **where)) for m in methods)))
    out: list[Judgement] = []
    rows: list[dict[str, Any]] = []
    if len(common) < 2:
        return out, rows
    m0, m1 = common[0], common[-1]
    for method in methods:
        pts = [data.point(method, m, UNIT, **where) for m in common]
        if any(p is None for p in pts):
            continue
        points: list[Point] = [p for p in pts if p is not None]
        est, draws = _change(points[0], points[-1])
        out.append(
            judge(
                claim="c",
                scope="along M, per robot",
                states_from=family,
                method=method.label,
                statistic=f"per-robot time at M = {m1} / at M = {m0}",
                estimate=est,
                draws=draws,
                threshold=THRESHOLD,
                decide=lambda lo, hi: within(lo, hi, FLAT_FACTOR),
                points=[points[0], points[-1]],
                basis=f"M = {', '.join(map(str, common))}",
            )
        )
        rows += [
            {"states_from": family, "method": method.label, "axis": "M", "robots": m,
             "density": np.nan, "neighbours": np.nan, "us": p.estimate}
            for m, p in zip(common, points, strict=True)
        ]  # fmt: skip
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
    for method in (APF_DISTRIBUTED, CBF_DISTRIBUTED):
        found = _density_points(data, method, family)
        if found is None:
            continue
        m, pts = found
        nb = {d: data.neighbours(method, m, family, d) for d, _ in pts}
        (d0, p0), (d1, p1) = pts[0], pts[-1]
        est, draws = _change(p0, p1)
        nb_text = ", ".join(f"{fmt_g(d)}: {fmt_g(nb[d])}" for d, _ in pts)
        out.append(
            judge(
                claim="c",
                scope="along density, per robot",
                states_from=family,
                method=method.label,
                statistic=f"per-robot time at density {fmt_g(d1)} / at {fmt_g(d0)}, M = {m}",
                estimate=est,
                draws=draws,
                threshold=THRESHOLD,
                decide=lambda lo, hi: within(lo, hi, FLAT_FACTOR),
                points=[p0, p1],
                basis=f"neighbours per robot by density: {nb_text}",
            )
        )
        rows += [
            {"states_from": family, "method": method.label, "axis": "density", "robots": m,
             "density": d, "neighbours": nb[d], "us": p.estimate}
            for d, p in pts
        ]  # fmt: skip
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
            "c", TITLE, PAPER, INSUFFICIENT,
            "The table lacks distributed APF or distributed CBF per-robot timings at two "
            "robot counts or two densities.",
        )  # fmt: skip
    explanation = (
        f"'Limitedly affected' is read as a change of less than {FLAT_FACTOR:g}x either way "
        "over the range. Along M the dense family keeps neighbours per robot about constant, "
        "so a flat per-robot time there is close to true by construction; along density "
        "(the neighbours per robot change) is the test that could fail."
    )
    numbers = {"threshold": FLAT_FACTOR}
    verdict = combine([j.verdict for j in judgements])
    return ClaimResult(
        "c", TITLE, PAPER, verdict, explanation, numbers, pd.DataFrame(rows), judgements
    )
