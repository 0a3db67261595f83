"""Claim (d): the paper's explanation of the CBF's cost, contradictory constraints.

The measurement (METHODS.md 9, claim (d)): the share of infeasible solves among the
timed hard CBF solves (relax = none; a relaxed QP is feasible by construction, so its
solves are reported apart, outside the verdict), from ``timing.csv``: ``infeasible`` /
``calls`` where each call is one first solve (cbf-central per step, cbf-distributed per
robot call in the replay; its closed-loop rows count steps, not solves, and are left
out), per source of states, with a two-sided ``CONFIDENCE`` Clopper-Pearson interval.
The explanation holds when the interval lies above ``INFEASIBLE_SHARE``, does not hold
when it lies below, and is inconclusive when it straddles it; the claim's verdict is the
sources' common verdict (``MIXED`` when they differ). "Infeasible" is a solver's
certificate for a QP without a known feasible point (``controllers.cbf_base.outcome``);
solver failures (iteration limit, inaccurate) are counted apart, as ``failed``.

Those timed sources are velocity-level (order 1) QPs, feasible whenever every barrier h >= 0
(``FEASIBILITY_NOTE``). The acceleration-level CBFs (``order=2``, METHODS.md 4.8) can be
infeasible with every h >= 0: their closed-loop runs in ``safety.csv`` (the acceleration
robot, ``bench.safety.order2``) are a source of their own per controller
(:func:`order2_shares`): the infeasible first solves of the hard runs (relax = none) over
their first solves, judged as the timed sources (:func:`share_verdict`), with what followed
(recoveries, brakes, failures, violations); the relaxed order-2 runs are reported apart.

Beside the verdict, the velocity-level closed-loop runs of ``safety.csv`` (the paper's
scenarios and the stress scenarios ``bench.defaults.STRESS_SCENARIOS``) give the same share
per controller and relaxation, with the infeasible solves whose QP had a pair barrier
already negative (``infeasible_pair``), the failures, and what followed (recoveries,
brakes, stalls, violations).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from bench.claims.common import (
    INFEASIBLE_SHARE,
    TRIMMED,
    ClaimResult,
    combine,
)
from bench.claims.loop_shares import (
    HARD,
    closed_loop_shares,
    closed_loop_text,
    disturbed_shares,
    loop_config,
    order2_numbers,
    order2_shares,
    order2_text,
    share_interval,
    share_row,
    share_verdict,
    total,
)
from bench.intervals import CONFIDENCE

# (controller, unit, views) whose timing.csv calls are one first solve each (METHODS.md 5)
CBF_UNITS = (
    ("cbf-central", "step", ("replay", "closed_loop")),
    ("cbf-distributed", "robot", ("replay",)),
)

FEASIBILITY_NOTE = (
    "Why the hard CBF-QP can seldom be infeasible. With every barrier value h >= 0, v = 0 "
    "satisfies every row (pair rows -2 p_ij^T (v_i - v_j) <= gamma_m h_ij, tube rows "
    "-grad d_t^T v_i <= gamma_t h_t, and the speed polygon, which contains the origin), and "
    "a relaxed QP is feasible with v = 0 and enough slack: only a hard QP with a negative "
    "barrier can be infeasible. Under forward Euler a pair barrier stays nonnegative while "
    "its row holds, since h_ij(t + dt) = h_ij + 2 p_ij^T (v_i - v_j) dt + |v_i - v_j|^2 "
    "dt^2 >= (1 - gamma_m dt) h_ij. The tube barrier h_t = d_t - r_s' is not quadratic in "
    "p: on a curved or narrowing wall an Euler step along the chord lowers d_t by a "
    "second-order term e, so a CBF riding its tube limit settles near h_t = -e / "
    "(gamma_t dt) < 0. Contradiction then needs a tube row with h_t < 0 whose inward "
    "motion the pair rows block, or a state already past a pair limit (after slack or a "
    "brake): a squeeze is expected to stall the swarm, not to make its QP infeasible. "
    "A solver that stops at its iteration limit or inaccurately is counted as failed, "
    "not infeasible; a certificate for a QP with a known feasible point counts as failed."
)


def timed_shares(timing: pd.DataFrame | None) -> pd.DataFrame:
    """One row per CBF controller, relaxation and source of timed states (the view, and the
    state family where the table has one): timed solves, infeasible, failed, share and its
    interval, ``hard`` (relax = none: the solves that can be infeasible; a relaxed QP is
    feasible by construction, its rows are reported apart and carry no verdict) and
    ``trimmed_cells``: its rows whose pass stopped at its time budget after some calls (the
    source's verdict is then TRIMMED)."""
    rows: list[dict[str, Any]] = []
    if timing is None or timing.empty:
        return pd.DataFrame(rows)
    keys = [c for c in ("states_from", "view") if c in timing.columns]
    for ctrl, unit, views in CBF_UNITS:
        sub = timing[
            (timing["controller"] == ctrl) & (timing["unit"] == unit) & timing["view"].isin(views)
        ]
        for key, grp in sub.groupby([*keys, "relax"], sort=True):
            parts = key if isinstance(key, tuple) else (key,)
            relax = str(parts[-1])
            source = "timing, " + ", ".join(str(p) for p in parts[:-1])
            n, k = int(grp["calls"].sum()), int(grp["infeasible"].sum())
            # passes that stopped at their budget after some calls: a trimmed set
            trimmed = int((grp["budget_hit"].astype(bool) & (grp["calls"] > 0)).sum())
            if n:
                rows.append(
                    share_row(
                        source,
                        ctrl,
                        k,
                        n,
                        relax=relax,
                        hard=relax == HARD,
                        failed=int(grp["failed"].sum()),
                        runs=len(grp),
                        trimmed_cells=trimmed,
                    )
                )
    return pd.DataFrame(rows)


def claim_infeasibility(
    timing: pd.DataFrame | None,
    safety: pd.DataFrame | None,
    planned: Mapping[str, int] | None = None,
    robustness: pd.DataFrame | None = None,
) -> ClaimResult:
    """(d) The paper's explanation of CBF slowness: contradictory constraints, no solution.

    Verdict per source of timed states (:func:`timed_shares`, :func:`share_verdict`),
    combined; the closed-loop runs (:func:`closed_loop_shares`, with the seeds
    ``planned`` per series, and the disturbed robots' runs of ``robustness``,
    :func:`disturbed_shares`) are reported beside it, marked where trimmed.
    ``numbers``: threshold, confidence, the timed totals and, per source, its verdict.
    """
    title = "CBF slowness comes from contradictory constraints (no QP solution)"
    paper = (
        "for a dense and complex environment, inequality constraints of the CBF method may "
        "become contradictory, which leads to no solution to the QP problem"
    )
    timed = timed_shares(timing)
    o2 = order2_shares(safety, planned)
    o2_pooled = o2[o2["pooled"]] if not o2.empty else o2
    o2_hard = o2_pooled[o2_pooled["hard"]] if not o2.empty else o2
    o2_relaxed = o2_pooled[~o2_pooled["hard"]] if not o2.empty else o2
    parts = [closed_loop_shares(safety, planned), disturbed_shares(robustness)]
    parts = [t for t in parts if not t.empty]
    loops = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    if not timed.empty:
        timed["verdict"] = [
            (TRIMMED if cut else share_verdict(lo, hi)) if hard else math.nan
            for lo, hi, cut, hard in zip(
                timed["share_lo"],
                timed["share_hi"],
                timed["trimmed_cells"],
                timed["hard"],
                strict=True,
            )
        ]
    hard = timed[timed["hard"]] if not timed.empty else timed
    relaxed = timed[~timed["hard"]] if not timed.empty else timed
    parts = [t for t in (timed, o2, loops) if not t.empty]
    table = pd.concat(parts, ignore_index=True) if parts else None
    numbers: dict[str, Any] = {
        "threshold_share": INFEASIBLE_SHARE,
        "confidence": CONFIDENCE,
        "timed_solves": total(hard, "solves"),
        "timed_infeasible": total(hard, "infeasible"),
        "timed_failed": total(hard, "failed"),
        "timed_relaxed_solves": total(relaxed, "solves"),
        "timed_relaxed_infeasible": total(relaxed, "infeasible"),
        "closed_loop_infeasible": total(loops, "infeasible"),
        "closed_loop_failed": total(loops, "failed"),
        "closed_loop_trimmed": (
            [loop_config(r) for _, r in loops.iterrows() if r["verdict"] == TRIMMED]
            if not loops.empty
            else []
        ),
    }
    if not o2.empty:
        numbers.update(order2_numbers(o2_hard, o2_relaxed))
    verdicts = list(hard["verdict"]) if not hard.empty else []
    verdicts += list(o2_hard["verdict"]) if not o2_hard.empty else []
    numbers["verdicts"] = {
        f"{r['controller']} ({r['source']})": r["verdict"]
        for part in (hard, o2_hard)
        if not part.empty
        for _, r in part.iterrows()
    }
    verdict = combine(verdicts)
    if o2.empty:  # velocity-level sources only: the text of a run without order-2 rows
        rule = (
            f"Statistic: the share of infeasible solves among the timed hard CBF solves (relax "
            f"= none: the only QPs that can be infeasible), with its {CONFIDENCE:.0%} "
            f"Clopper-Pearson interval; it holds if the interval lies above "
            f"{INFEASIBLE_SHARE:.0%} (enough for recovery re-solves to explain part of the "
            "cost), does not hold below, and is inconclusive across it. Relaxed solves are "
            "feasible by construction: reported apart, outside the verdict."
        )
        none_timed = "No hard CBF solves were timed, so the cost cannot be attributed."
        timed_head = "Timed hard solves"
    else:
        rule = (
            "Statistic: the share of infeasible solves among the hard CBF solves (relax = "
            f"none: the only QPs that can be infeasible) of each source, with its "
            f"{CONFIDENCE:.0%} Clopper-Pearson interval; it holds if the interval lies above "
            f"{INFEASIBLE_SHARE:.0%} (enough for recovery re-solves to explain part of the "
            "cost), does not hold below, and is inconclusive across it. Sources: the timed "
            "solves of the velocity-level (order 1) QPs, per view and state family, which are "
            "feasible whenever every barrier h >= 0; and, per controller, the first solves of "
            "the acceleration-level (order 2) closed loops, which can be infeasible with "
            "every h >= 0. Relaxed solves are feasible by construction: reported apart, "
            "outside the verdict."
        )
        none_timed = "No hard velocity-level CBF solves were timed."
        timed_head = "Timed hard solves (order 1)"
    if hard.empty:
        explanation = f"{rule} {none_timed}"
    else:
        parts = [
            f"{r['controller']} on {r['source'].removeprefix('timing, ')}: "
            f"{r['infeasible']:,} of {r['solves']:,} ({share_interval(r)}), {r['verdict']}"
            + (
                f" ({r['trimmed_cells']} row(s) of passes stopped at their time budget)"
                if r["trimmed_cells"]
                else ""
            )
            for _, r in hard.iterrows()
        ]
        explanation = f"{rule} {timed_head}: " + "; ".join(parts) + "."
        if numbers["timed_failed"]:
            explanation += f" {numbers['timed_failed']:,} timed solves failed (counted apart)."
    if not relaxed.empty:
        explanation += (
            f" Relaxed (apart): {numbers['timed_relaxed_solves']:,} timed solves, "
            f"{numbers['timed_relaxed_infeasible']:,} infeasible."
        )
    explanation += order2_text(o2)
    explanation += closed_loop_text(loops, "velocity-level closed loops" if len(o2) else "")
    return ClaimResult("d", title, paper, verdict, explanation, numbers, table)
