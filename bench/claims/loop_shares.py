"""Claim (d)'s closed-loop sources (METHODS.md 9.d): the shares of infeasible first solves
in the runs of ``safety.csv`` (velocity-level, and the acceleration-level CBFs of
``bench.safety.order2``) and ``robustness.csv`` (the disturbed robots), each with a
Clopper-Pearson interval and what followed, and their sentences in the claim's text.
``bench.claims.feasibility`` judges the claim from them and from the timed solves.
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
    fmt_g,
    three_way,
)
from bench.intervals import clopper_pearson
from bench.robustness.summary import classify
from bench.safety.order2 import is_order2
from bench.safety.summary import series_texts
from bench.tables.schema import NA

PAPER = "the paper's scenarios"  # the label of the safety rows on defaults.SAFETY_SCENARIOS

CBF_KEY = ["controller", "relax", "pairs"]  # a closed-loop row's configuration columns


def share_verdict(lo: float, hi: float, threshold: float = INFEASIBLE_SHARE) -> str:
    """:func:`bench.claims.common.three_way` of the share's interval against ``threshold``;
    INSUFFICIENT without an interval (no solves)."""
    if math.isnan(lo) or math.isnan(hi):
        return INSUFFICIENT
    return three_way(lo, hi, threshold)


def share_row(source: str, controller: str, k: int, n: int, **more: Any) -> dict[str, Any]:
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


def loop_row(
    source: str, key: tuple[Any, ...], grp: pd.DataFrame, planned_runs: int
) -> dict[str, Any]:
    """One closed-loop row of the table: first solves (``solves`` less the re-solves, one
    per infeasible or failed first solve), infeasible (with a negative pair barrier),
    failed, recoveries, brakes, runs stalled or timed out, runs with a violation or with
    slack above ``SLACK_USED``; TRIMMED when it rests on fewer runs than ``planned_runs``."""
    ctrl, relax, pairs = key
    k, failed = int(grp["infeasible"].sum()), int(grp["failed"].sum())
    return share_row(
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
    """One row (:func:`loop_row`) per CBF controller, relaxation, pair form and scenario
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
        rows.append(loop_row(f"closed loop, {scen}", tuple(key), grp, planned_runs))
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
    (:func:`loop_row`) per scenario (with its sensing noise) and one for them all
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
            row = loop_row(f"{ORDER2_SOURCE}, {where}", key, part, planned_of(part))
            rows.append({**row, **extra, "stalled_runs": int(part["stalled"].sum())})
        row = loop_row(ORDER2_SOURCE, key, grp, planned_of(grp))
        if hard and row["verdict"] != TRIMMED:
            row["verdict"] = share_verdict(row["share_lo"], row["share_hi"])
        rows.append({**row, **extra, **recovery_figures(grp), "pooled": True})
    out = pd.DataFrame(rows)
    out["pooled"] = out["pooled"].astype("boolean").fillna(False).astype(bool)
    return out


def disturbed_shares(robustness: pd.DataFrame | None) -> pd.DataFrame:
    """One row (:func:`loop_row`) per scenario, disturbance (axis and level, METHODS.md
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
        rows.append(loop_row(f"closed loop, {scen}, {where}", tuple(key), grp, len(grp)))
    return pd.DataFrame(rows)


def total(df: pd.DataFrame, col: str) -> int:
    return int(df[col].sum()) if not df.empty else 0


def percent(x: float) -> str:
    return f"{fmt_g(100 * x, 2)} %" if math.isfinite(x) else "n/a"


def share_interval(r: pd.Series) -> str:
    return f"{percent(r['share'])} [{percent(r['share_lo'])}, {percent(r['share_hi'])}]"


def recovery_figures(runs: pd.DataFrame) -> dict[str, Any]:
    """The recovery path's cost over ``runs`` (safety rows; METHODS.md 4.8): per run, the
    share of the controller time in calls that ran it and their median time over a clean
    call's (``bench.sim.metrics.recovery_cost``); the median over the runs that measured it,
    its range, and how many runs. One run's calls share one machine state, so the runs, not
    the calls, are the samples; NaN where no run measured it."""
    out: dict[str, Any] = {}
    for col in ("recovery_time_share", "recovery_cost_factor"):
        vals = pd.to_numeric(runs.get(col, pd.Series(dtype=float)), errors="coerce").dropna()
        out[col] = float(vals.median()) if len(vals) else math.nan
        out[f"{col}_lo"] = float(vals.min()) if len(vals) else math.nan
        out[f"{col}_hi"] = float(vals.max()) if len(vals) else math.nan
        out[f"{col}_runs"] = len(vals)
    return out


def recovery_text(r: Mapping[str, Any]) -> str:
    """'calls that ran the recovery path took 29 % of the controller's time (median over 10
    runs, range 25-35 %), each 1.74 times a clean call's (median over 10 runs with such
    calls, range 1.36-2.11)', or '' when no run had such a call."""
    n_share = int(r.get("recovery_time_share_runs", 0) or 0)
    if not n_share or not float(r["recovery_time_share_hi"]) > 0:
        return ""
    pct = {k: 100.0 * float(r[f"recovery_time_share{k}"]) for k in ("", "_lo", "_hi")}
    text = (
        f"calls that ran the recovery path took {pct['']:.0f} % of the controller's time "
        f"(median over {_runs(n_share)}, range {pct['_lo']:.0f}-{pct['_hi']:.0f} %)"
    )
    n = int(r.get("recovery_cost_factor_runs", 0) or 0)
    if not n:
        return text
    factor = fmt_g(r["recovery_cost_factor"])
    if n == 1:
        return f"{text}, each {factor} times a clean call's (1 run with such calls)"
    lo, hi = fmt_g(r["recovery_cost_factor_lo"]), fmt_g(r["recovery_cost_factor_hi"])
    return (
        f"{text}, each {factor} times a clean call's (median over {n} runs with such calls, "
        f"range {lo}-{hi})"
    )


def _runs(n: int) -> str:
    return f"{n} run" + ("s" if n != 1 else "")


def order2_numbers(o2_hard: pd.DataFrame, o2_relaxed: pd.DataFrame) -> dict[str, Any]:
    """Claim (d)'s numbers of the order-2 source: first solves, infeasible and what followed
    over the hard runs, the relaxed runs' first solves and infeasible (apart), the trimmed."""
    out: dict[str, Any] = {
        f"order2_{col}": total(o2_hard, col)
        for col in ("solves", "infeasible", "infeasible_pair", "failed", "recoveries", "brakes")
    }
    out["order2_runs"] = total(o2_hard, "runs")
    out["order2_violation_runs"] = total(o2_hard, "violation_runs")
    out["order2_relaxed_solves"] = total(o2_relaxed, "solves")
    out["order2_relaxed_infeasible"] = total(o2_relaxed, "infeasible")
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


def order2_text(o2: pd.DataFrame) -> str:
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
            f"{s['source'].removeprefix(f'{ORDER2_SOURCE}, ')} {share_interval(s)}"
            for _, s in scen.iterrows()
        )
        head = f"{r['controller']} relax={r['relax']}: {r['infeasible']:,} of {r['solves']:,} "
        head += f"first solves infeasible ({share_interval(r)}"
        head += f"; {r['infeasible_pair']:,} with a pair barrier already negative)"
        if r["hard"]:
            verdict = r["verdict"]
            runs = f"{r['runs']} of {r['planned_runs']} runs" if verdict == TRIMMED else ""
            head += f", {verdict}" + (f" ({runs})" if runs else "")
        else:
            head += ", relaxed (apart, no verdict)"
        cost = recovery_text(r)
        parts.append(
            f"{head}; by scenario {each}; then {_followed(r)}" + (f"; {cost}" if cost else "")
        )
    return text + " " + "; ".join(parts) + "."


def closed_loop_text(loops: pd.DataFrame, name: str = "") -> str:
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
            f"{loop_config(r)}: {r['infeasible']:,} ({share_interval(r)}; {r['infeasible_pair']:,} "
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
                f"{loop_config(r)}: {r['runs']} of {r['planned_runs']} runs"
                for _, r in trimmed.iterrows()
            )
            + "."
        )
    return text


def loop_config(r: pd.Series) -> str:
    """'cbf-central relax=none pairs=all on squeeze': a closed-loop row's configuration."""
    pairs = f" pairs={r['pairs']}" if r["pairs"] not in (NA, "neighbours") else ""
    where = r["source"].removeprefix("closed loop, ")
    return f"{r['controller']} relax={r['relax']}{pairs} on {where}"
