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

Beside the verdict, the closed-loop runs of ``safety.csv`` (the paper's scenarios and
the stress scenarios ``bench.defaults.STRESS_SCENARIOS``) give the same share per
controller and relaxation, with the infeasible solves whose QP had a pair barrier
already negative (``infeasible_pair``), the failures, and what followed (recoveries,
brakes, stalls, violations).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from bench import defaults
from bench.claims.common import (
    INFEASIBLE_SHARE,
    INSUFFICIENT,
    SLACK_USED,
    TRIMMED,
    ClaimResult,
    combine,
    fmt_g,
    three_way,
)
from bench.intervals import CONFIDENCE, clopper_pearson
from bench.robustness.summary import classify
from bench.safety.summary import series_texts
from bench.tables.schema import NA

# (controller, unit, views) whose timing.csv calls are one first solve each (METHODS.md 5)
CBF_UNITS = (
    ("cbf-central", "step", ("replay", "closed_loop")),
    ("cbf-distributed", "robot", ("replay",)),
)
CBF_KEY = ["controller", "relax", "pairs"]  # a closed-loop row's configuration columns
PAPER = "the paper's scenarios"  # the label of the safety rows on defaults.SAFETY_SCENARIOS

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


def share_verdict(lo: float, hi: float, threshold: float = INFEASIBLE_SHARE) -> str:
    """:func:`bench.claims.common.three_way` of the share's interval against ``threshold``;
    INSUFFICIENT without an interval (no solves)."""
    if math.isnan(lo) or math.isnan(hi):
        return INSUFFICIENT
    return three_way(lo, hi, threshold)


def _share_row(source: str, controller: str, k: int, n: int, **more: Any) -> dict[str, Any]:
    lo, hi = clopper_pearson(k, n)
    return {
        "source": source,
        "controller": controller,
        "solves": n,
        "infeasible": k,
        "share": k / n if n else math.nan,
        "share_lo": lo,
        "share_hi": hi,
        **more,
    }


HARD = "none"  # the relaxation of a hard QP: the only kind that can be infeasible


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
                    _share_row(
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


def _loop_row(
    source: str, key: tuple[Any, ...], grp: pd.DataFrame, planned_runs: int
) -> dict[str, Any]:
    """One closed-loop row of the table: first solves (``solves`` less the re-solves, one
    per infeasible or failed first solve), infeasible (with a negative pair barrier),
    failed, recoveries, brakes, runs stalled or timed out, runs with a violation or with
    slack above ``SLACK_USED``; TRIMMED when it rests on fewer runs than ``planned_runs``."""
    ctrl, relax, pairs = key
    k, failed = int(grp["infeasible"].sum()), int(grp["failed"].sum())
    return _share_row(
        source,
        ctrl,
        k,
        int(grp["solves"].sum()) - k - failed,
        relax=relax,
        pairs=pairs,
        runs=len(grp),
        planned_runs=max(planned_runs, len(grp)),
        verdict=TRIMMED if len(grp) < planned_runs else math.nan,
        infeasible_pair=int(grp["infeasible_pair"].sum()),
        failed=failed,
        recoveries=int(grp["recoveries"].sum()),
        brakes=int(grp["brakes"].sum()),
        stalled_or_timeout=int((grp["stalled"] | grp["timeout"]).sum()),
        violation_runs=int((grp["violation_steps"] > 0).sum()),
        slack_runs=int((grp["max_slack"].fillna(0.0) > SLACK_USED).sum()),
    )


def closed_loop_shares(
    safety: pd.DataFrame | None, planned: Mapping[str, int] | None = None
) -> pd.DataFrame:
    """One row (:func:`_loop_row`) per CBF controller, relaxation, pair form and scenario
    group of ``safety.csv`` (the paper's scenarios together, each other scenario apart).

    planned: the seeds planned per series (``bench.safety.planned_seeds``, from
    ``bench.json``): ``planned_runs`` sums them over the row's series, and a row with
    fewer runs rests on a trimmed set: its verdict is TRIMMED (the others have none; they
    are reported beside the claim's verdict).
    """
    rows: list[dict[str, Any]] = []
    if safety is None or safety.empty:
        return pd.DataFrame(rows)
    df = safety[safety["controller"] != "apf"]
    df = df.assign(_series=series_texts(df))
    group = df["scenario"].where(~df["scenario"].isin(defaults.SAFETY_SCENARIOS), PAPER)
    for (scen, *key), grp in df.groupby([group, *CBF_KEY], sort=True):
        runs = grp.groupby("_series")["seed"].nunique()
        planned_runs = sum(int((planned or {}).get(t, n)) for t, n in runs.items())
        rows.append(_loop_row(f"closed loop, {scen}", tuple(key), grp, planned_runs))
    return pd.DataFrame(rows)


def disturbed_shares(robustness: pd.DataFrame | None) -> pd.DataFrame:
    """One row (:func:`_loop_row`) per scenario, disturbance (axis and level, METHODS.md
    3.2), robust margin and CBF configuration of ``robustness.csv``, the ideal robot left
    out (the safety rows have it): where sensed states, delays and lost messages can put a
    hard QP past a barrier's limit."""
    rows: list[dict[str, Any]] = []
    if robustness is None or robustness.empty:
        return pd.DataFrame(rows)
    df = classify(robustness[robustness["controller"] != "apf"])
    df = df[df["axis"] != "ideal"]
    keys = ["scenario", "axis", "level", "margin", *CBF_KEY]
    for (scen, axis, level, margin, *key), grp in df.groupby(keys, sort=True, dropna=False):
        where = f"{axis} {fmt_g(float(level))}" + (f", margin {fmt_g(margin)} m" if margin else "")
        rows.append(_loop_row(f"closed loop, {scen}, {where}", tuple(key), grp, len(grp)))
    return pd.DataFrame(rows)


def _total(df: pd.DataFrame, col: str) -> int:
    return int(df[col].sum()) if not df.empty else 0


def _pct(x: float) -> str:
    return f"{fmt_g(100 * x, 2)} %" if math.isfinite(x) else "n/a"


def _interval(r: pd.Series) -> str:
    return f"{_pct(r['share'])} [{_pct(r['share_lo'])}, {_pct(r['share_hi'])}]"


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
    parts = [t for t in (timed, loops) if not t.empty]
    table = pd.concat(parts, ignore_index=True) if parts else None
    numbers: dict[str, Any] = {
        "threshold_share": INFEASIBLE_SHARE,
        "confidence": CONFIDENCE,
        "timed_solves": _total(hard, "solves"),
        "timed_infeasible": _total(hard, "infeasible"),
        "timed_failed": _total(hard, "failed"),
        "timed_relaxed_solves": _total(relaxed, "solves"),
        "timed_relaxed_infeasible": _total(relaxed, "infeasible"),
        "closed_loop_infeasible": _total(loops, "infeasible"),
        "closed_loop_failed": _total(loops, "failed"),
        "closed_loop_trimmed": (
            [_config(r) for _, r in loops.iterrows() if r["verdict"] == TRIMMED]
            if not loops.empty
            else []
        ),
    }
    verdicts = list(hard["verdict"]) if not hard.empty else []
    numbers["verdicts"] = (
        {f"{r['controller']} ({r['source']})": r["verdict"] for _, r in hard.iterrows()}
        if not hard.empty
        else {}
    )
    verdict = combine(verdicts)
    rule = (
        f"Statistic: the share of infeasible solves among the timed hard CBF solves (relax = "
        f"none: the only QPs that can be infeasible), with its {CONFIDENCE:.0%} Clopper-Pearson "
        f"interval; it holds if the interval lies above {INFEASIBLE_SHARE:.0%} (enough for "
        "recovery re-solves to explain part of the cost), does not hold below, and is "
        "inconclusive across it. Relaxed solves are feasible by construction: reported apart, "
        "outside the verdict."
    )
    if hard.empty:
        explanation = f"{rule} No hard CBF solves were timed, so the cost cannot be attributed."
    else:
        parts = [
            f"{r['controller']} on {r['source'].removeprefix('timing, ')}: "
            f"{r['infeasible']:,} of {r['solves']:,} ({_interval(r)}), {r['verdict']}"
            + (
                f" ({r['trimmed_cells']} row(s) of passes stopped at their time budget)"
                if r["trimmed_cells"]
                else ""
            )
            for _, r in hard.iterrows()
        ]
        explanation = f"{rule} Timed hard solves: " + "; ".join(parts) + "."
        if numbers["timed_failed"]:
            explanation += f" {numbers['timed_failed']:,} timed solves failed (counted apart)."
    if not relaxed.empty:
        explanation += (
            f" Relaxed (apart): {numbers['timed_relaxed_solves']:,} timed solves, "
            f"{numbers['timed_relaxed_infeasible']:,} infeasible."
        )
    explanation += _closed_loop_text(loops)
    return ClaimResult("d", title, paper, verdict, explanation, numbers, table)


def _closed_loop_text(loops: pd.DataFrame) -> str:
    """Where the closed loops met infeasibility, of which kind, and what followed."""
    if loops.empty:
        return ""
    hit = loops[loops["infeasible"] > 0]
    total = int(loops["solves"].sum())
    if hit.empty:
        text = (
            f" In the closed loops ({total:,} CBF solves over {int(loops['runs'].sum())} runs, "
            "the stress scenarios and the disturbed robots included) no solve was infeasible."
        )
    else:
        where = "; ".join(
            f"{_config(r)}: {r['infeasible']:,} ({_interval(r)}; {r['infeasible_pair']:,} "
            "with a pair barrier already negative, the rest only tube rows with h_t < 0)"
            for _, r in hit.iterrows()
        )
        text = f" In the closed loops ({total:,} CBF solves) infeasible solves occurred: {where}."
    failed = int(loops["failed"].sum())
    brakes, stuck = int(loops["brakes"].sum()), int(loops["stalled_or_timeout"].sum())
    runs = int(loops["runs"].sum())
    text += (
        f" Solver failures: {failed:,}; robot brakes: {brakes:,}; runs that stalled or timed "
        f"out: {stuck} of {runs}; runs with violation steps: {int(loops['violation_runs'].sum())}"
        f"; runs that used slack (above {fmt_g(SLACK_USED)}): {int(loops['slack_runs'].sum())}."
    )
    trimmed = loops[loops["verdict"] == TRIMMED]
    if len(trimmed):
        text += (
            " Inconclusive (trimmed): the bench's safety phase left seeds out at its deadline, "
            "so these closed-loop rows rest on fewer runs than planned: "
            + "; ".join(
                f"{_config(r)}: {r['runs']} of {r['planned_runs']} runs"
                for _, r in trimmed.iterrows()
            )
            + "."
        )
    return text


def _config(r: pd.Series) -> str:
    """'cbf-central relax=none pairs=all on squeeze': a closed-loop row's configuration."""
    pairs = f" pairs={r['pairs']}" if r["pairs"] not in (NA, "neighbours") else ""
    where = r["source"].removeprefix("closed loop, ")
    return f"{r['controller']} relax={r['relax']}{pairs} on {where}"
