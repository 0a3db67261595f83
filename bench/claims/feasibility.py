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
from bench.safety.order2 import is_order2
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
    group of ``safety.csv``'s velocity-level runs (the paper's scenarios together, each
    other scenario apart; the order-2 runs are :func:`order2_shares`').

    planned: the seeds planned per series (``bench.safety.planned_seeds``, from
    ``bench.json``): ``planned_runs`` sums them over the row's series, and a row with
    fewer runs rests on a trimmed set: its verdict is TRIMMED (the others have none; they
    are reported beside the claim's verdict).
    """
    rows: list[dict[str, Any]] = []
    if safety is None or safety.empty:
        return pd.DataFrame(rows)
    df = safety[(safety["controller"] != "apf") & ~is_order2(safety)]  # order 2: order2_shares
    if df.empty:
        return pd.DataFrame(rows)
    df = df.assign(_series=series_texts(df))
    group = df["scenario"].where(~df["scenario"].isin(defaults.SAFETY_SCENARIOS), PAPER)
    for (scen, *key), grp in df.groupby([group, *CBF_KEY], sort=True):
        runs = grp.groupby("_series")["seed"].nunique()
        planned_runs = sum(int((planned or {}).get(t, n)) for t, n in runs.items())
        rows.append(_loop_row(f"closed loop, {scen}", tuple(key), grp, planned_runs))
    return pd.DataFrame(rows)


ORDER2_SOURCE = "closed loop, order 2"  # the order-2 source's label (one per controller)


def _order2_where(r: pd.Series) -> str:
    """'crowd', or 'paper-sine, noise 0.02 m (shared)': an order-2 row's scenario."""
    sigma = float(r["sensing_noise_m"])
    return r["scenario"] + (f", noise {fmt_g(sigma)} m ({r['noise_model']})" if sigma else "")


def order2_shares(
    safety: pd.DataFrame | None, planned: Mapping[str, int] | None = None
) -> pd.DataFrame:
    """The acceleration-level CBFs' closed-loop runs of ``safety.csv``
    (``bench.safety.order2.is_order2``): per controller, relaxation and pair form, one row
    (:func:`_loop_row`) per scenario (with its sensing noise) and one for them all
    (source ``ORDER2_SOURCE``), with ``order`` 2, ``hard`` (relax = none), ``a_max``
    [m/s^2] (the robot's bound, or the bounds joined by '/'), ``stalled_runs`` and
    ``pooled`` (the all-scenarios row). The all-scenarios row of a hard configuration is
    claim (d)'s order-2 source: its verdict is :func:`share_verdict` of its share, TRIMMED
    when it rests on fewer runs than ``planned`` (seeds planned per series, as
    :func:`closed_loop_shares`); the per-scenario rows and the relaxed ones carry none (a
    relaxed QP is feasible by construction)."""
    rows: list[dict[str, Any]] = []
    if safety is None or safety.empty:
        return pd.DataFrame(rows)
    df = safety[(safety["controller"] != "apf") & is_order2(safety)]
    if df.empty:
        return pd.DataFrame(rows)
    df = df.assign(_series=series_texts(df), _where=[_order2_where(r) for _, r in df.iterrows()])

    def planned_of(grp: pd.DataFrame) -> int:
        runs = grp.groupby("_series")["seed"].nunique()
        return sum(int((planned or {}).get(t, n)) for t, n in runs.items())

    for key, grp in df.groupby(CBF_KEY, sort=True):
        key = tuple(key)
        hard = key[1] == HARD
        extra = {
            "order": 2,
            "stalled_runs": int(grp["stalled"].sum()),
            "hard": hard,
            "a_max": "/".join(fmt_g(float(a)) for a in sorted(grp["a_max_mps2"].unique())),
        }
        for where, part in grp.groupby("_where", sort=True):
            row = _loop_row(f"{ORDER2_SOURCE}, {where}", key, part, planned_of(part))
            rows.append({**row, **extra, "stalled_runs": int(part["stalled"].sum())})
        row = _loop_row(ORDER2_SOURCE, key, grp, planned_of(grp))
        if hard and row["verdict"] != TRIMMED:
            row["verdict"] = share_verdict(row["share_lo"], row["share_hi"])
        rows.append({**row, **extra, "pooled": True})
    out = pd.DataFrame(rows)
    out["pooled"] = out["pooled"].astype("boolean").fillna(False).astype(bool)
    return out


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
    if not o2.empty:
        numbers.update(_order2_numbers(o2_hard, o2_relaxed))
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
            f"{r['infeasible']:,} of {r['solves']:,} ({_interval(r)}), {r['verdict']}"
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
    explanation += _order2_text(o2)
    explanation += _closed_loop_text(loops, "velocity-level closed loops" if len(o2) else "")
    return ClaimResult("d", title, paper, verdict, explanation, numbers, table)


def _order2_numbers(o2_hard: pd.DataFrame, o2_relaxed: pd.DataFrame) -> dict[str, Any]:
    """Claim (d)'s numbers of the order-2 source: first solves, infeasible and what followed
    over the hard runs, the relaxed runs' first solves and infeasible (apart), the trimmed."""
    out: dict[str, Any] = {
        f"order2_{col}": _total(o2_hard, col)
        for col in ("solves", "infeasible", "infeasible_pair", "failed", "recoveries", "brakes")
    }
    out["order2_runs"] = _total(o2_hard, "runs")
    out["order2_violation_runs"] = _total(o2_hard, "violation_runs")
    out["order2_relaxed_solves"] = _total(o2_relaxed, "solves")
    out["order2_relaxed_infeasible"] = _total(o2_relaxed, "infeasible")
    pooled = pd.concat([t for t in (o2_hard, o2_relaxed) if not t.empty])
    out["order2_trimmed"] = [
        f"{r['controller']} relax={r['relax']}"
        for _, r in pooled.iterrows()
        if r["runs"] < r["planned_runs"]
    ]
    return out


def _followed(r: pd.Series) -> str:
    """'3 failed, 120 recovered ..., 0 robot brakes; 2 of 10 runs with violation steps,
    1 stalled, 9 ended at the horizon': what followed in an order-2 row's runs."""
    return (
        f"{r['failed']:,} failed, {r['recoveries']:,} recovered by the l1 re-solve, "
        f"{r['brakes']:,} robot brakes; {r['violation_runs']} of {r['runs']} runs with "
        f"violation steps, {r['stalled_runs']} stalled, "
        f"{r['stalled_or_timeout'] - r['stalled_runs']} ended at the horizon"
    )


def _order2_text(o2: pd.DataFrame) -> str:
    """The order-2 source per controller (its verdict), its scenarios, the relaxed runs."""
    if o2.empty:
        return ""
    pooled = o2[o2["pooled"]]
    a_max = "/".join(sorted(set(o2["a_max"])))
    where = sorted({s.removeprefix(f"{ORDER2_SOURCE}, ") for s in o2.loc[~o2["pooled"], "source"]})
    text = (
        f" Order 2 (acceleration-level QPs on the acceleration robot, |a| <= {a_max} m/s^2; "
        f"closed loops on {'; '.join(where)}):"
    )
    parts = []
    for _, r in pooled.iterrows():
        scen = o2[
            ~o2["pooled"] & (o2["controller"] == r["controller"]) & (o2["relax"] == r["relax"])
        ]
        each = ", ".join(
            f"{s['source'].removeprefix(f'{ORDER2_SOURCE}, ')} {_interval(s)}"
            for _, s in scen.iterrows()
        )
        head = f"{r['controller']} relax={r['relax']}: {r['infeasible']:,} of {r['solves']:,} "
        head += f"first solves infeasible ({_interval(r)}"
        head += f"; {r['infeasible_pair']:,} with a pair barrier already negative)"
        if r["hard"]:
            verdict = r["verdict"]
            runs = f"{r['runs']} of {r['planned_runs']} runs" if verdict == TRIMMED else ""
            head += f", {verdict}" + (f" ({runs})" if runs else "")
        else:
            head += ", relaxed (apart, no verdict)"
        parts.append(f"{head}; by scenario {each}; then {_followed(r)}")
    return text + " " + "; ".join(parts) + "."


def _closed_loop_text(loops: pd.DataFrame, name: str = "") -> str:
    """Where the closed loops (``name``; '' the closed loops) met infeasibility, of which
    kind, and what followed."""
    name = name or "closed loops"
    if loops.empty:
        return ""
    hit = loops[loops["infeasible"] > 0]
    total = int(loops["solves"].sum())
    if hit.empty:
        text = (
            f" In the {name} ({total:,} CBF solves over {int(loops['runs'].sum())} runs, "
            "the stress scenarios and the disturbed robots included) no solve was infeasible."
        )
    else:
        where = "; ".join(
            f"{_config(r)}: {r['infeasible']:,} ({_interval(r)}; {r['infeasible_pair']:,} "
            "with a pair barrier already negative, the rest only tube rows with h_t < 0)"
            for _, r in hit.iterrows()
        )
        text = f" In the {name} ({total:,} CBF solves) infeasible solves occurred: {where}."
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
