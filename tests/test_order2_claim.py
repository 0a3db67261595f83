"""Claim (d) at order 2 (docs/METHODS.md 4.8, 9.d): the acceleration-level CBFs' closed-loop
rows in the bench's safety plan, their verdict on data whose truth is known, the report's
table of them, and one real run giving the counted columns."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from bench import claims
from bench.claims.loop_shares import ORDER2_SOURCE, closed_loop_shares, order2_shares
from bench.job.plan import DEFAULT, FULL, QUICK, BenchPlan
from bench.job.safety_phase import safety_plan_cells, seeds_record
from bench.report.claims import claims_section
from bench.report.safety import safety_section
from bench.safety.order2 import is_order2, order2_cells, row_orders
from bench.tables.schema import SAFETY, normalize

Factory = Callable[..., pd.DataFrame]


def order2_rows(
    base: pd.DataFrame, scenario: str, infeasible: int, solves: int, relax: str = "none"
) -> pd.DataFrame:
    """``base``'s CBF rows as order-2 runs on ``scenario``: the acceleration robot (a_max 5),
    python, ``order`` 2 in their settings, each run with ``solves`` first solves of which
    ``infeasible`` were infeasible (each re-solved once, recovered)."""
    df = base[base["controller"] != "apf"].copy()
    df = df.assign(
        scenario=scenario,
        impl="python",
        relax=relax,
        robot_model="acceleration",
        a_max_mps2=5.0,
        tau_s=0.1,
        settings=json.dumps({"order": 2, "a_max": None}),
        cbf_order=2,
        solves=solves + infeasible,
        infeasible=infeasible,
        recoveries=infeasible,
        failed=0,
        brakes=0,
    )
    return normalize(df, SAFETY)


def _pooled(res: claims.ClaimResult) -> pd.DataFrame:
    assert res.table is not None
    t = res.table
    return t[t["source"] == ORDER2_SOURCE]


@pytest.mark.parametrize(
    ("infeasible", "solves", "verdict"),
    [
        (0, 4000, claims.FAILS),  # 0 of 12,000 first solves: the interval ends below 0.1 %
        (1200, 4000, claims.HOLDS),  # 30 % of 12,000: far above 10 %
        (1, 8, claims.INCONCLUSIVE),  # 3 of 24: the interval straddles 10 %
    ],
)
def test_order2_source_verdict_is_the_known_truth(
    synthetic_safety: Factory, infeasible: int, solves: int, verdict: str
) -> None:
    """Each controller's order-2 hard runs are a source of their own, judged on their first
    solves (solves less one re-solve per infeasible one) against INFEASIBLE_SHARE."""
    base = synthetic_safety()
    df = pd.concat([base, order2_rows(base, "squeeze", infeasible, solves)], ignore_index=True)
    res = claims.claim_infeasibility(None, df)
    pooled = _pooled(res)
    assert set(pooled["controller"]) == {"cbf-central", "cbf-distributed"}
    assert list(pooled["solves"]) == [3 * solves] * 2  # three seeds, first solves only
    assert list(pooled["infeasible"]) == [3 * infeasible] * 2
    share = infeasible / solves
    assert ((pooled["share_lo"] <= share) & (share <= pooled["share_hi"])).all()
    assert set(pooled["verdict"]) == {verdict}
    assert res.verdict == verdict  # no timed rows: the order-2 sources alone
    assert res.numbers["verdicts"] == {
        f"{c} ({ORDER2_SOURCE})": verdict for c in ("cbf-central", "cbf-distributed")
    }
    assert res.numbers["order2_infeasible"] == 6 * infeasible
    assert "acceleration-level (order 2)" in res.explanation
    assert "Order 2 (acceleration-level QPs on the acceleration robot, |a| <= 5" in (
        res.explanation
    )


def test_order2_sources_join_the_timed_ones(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    """Velocity-level timed solves that never contradict (does not hold) and an order-2
    source that does (holds): mixed; the velocity-level rows are what they were."""
    base = synthetic_safety()
    before = claims.claim_infeasibility(synthetic_timing(), base)
    stress = order2_rows(base, "squeeze", 1200, 4000)
    noisy = order2_rows(base, "paper-sine", 1000, 4000).assign(sensing_noise_m=0.02)
    df = pd.concat([base, stress, noisy], ignore_index=True)
    res = claims.claim_infeasibility(synthetic_timing(), df)
    assert before.verdict == claims.FAILS and res.verdict == claims.MIXED
    assert {k: v for k, v in res.numbers["verdicts"].items() if "order 2" not in k} == (
        before.numbers["verdicts"]
    )
    for key in ("timed_solves", "timed_infeasible", "closed_loop_infeasible"):
        assert res.numbers[key] == before.numbers[key]
    pd.testing.assert_frame_equal(closed_loop_shares(df), closed_loop_shares(base))
    o2 = order2_shares(df)
    per_scenario = o2[~o2["pooled"]]
    assert set(per_scenario["source"]) == {
        f"{ORDER2_SOURCE}, squeeze",
        f"{ORDER2_SOURCE}, paper-sine, noise 0.02 m (shared)",
    }
    assert per_scenario["verdict"].isna().all()  # reported beside the source
    pooled = o2[o2["pooled"]]
    assert list(pooled["runs"]) == [6, 6] and list(pooled["solves"]) == [24_000] * 2
    assert list(pooled["infeasible"]) == [6600] * 2
    assert list(pooled["recoveries"]) == [6600] * 2


def test_order2_relaxed_rows_are_apart_and_trimmed_rows_say_so(synthetic_safety: Factory) -> None:
    base = synthetic_safety()
    hard = order2_rows(base, "squeeze", 1200, 4000)
    relaxed = order2_rows(base, "squeeze", 0, 4000, relax="quadratic")
    df = pd.concat([hard, relaxed], ignore_index=True)
    o2 = order2_shares(df)
    assert o2.loc[o2["pooled"] & ~o2["hard"], "verdict"].isna().all()
    res = claims.claim_infeasibility(None, df)
    assert res.verdict == claims.HOLDS  # the relaxed rows move no verdict
    assert res.numbers["order2_relaxed_solves"] == 2 * 3 * 4000
    assert "relaxed (apart, no verdict)" in res.explanation
    # a series planned on 10 seeds that ran 3: trimmed, and the claim says so
    from bench.safety.summary import series_texts

    planned = {t: 10 for t in series_texts(df)}
    res = claims.claim_infeasibility(None, df, planned)
    assert res.verdict == claims.TRIMMED
    assert "3 of 20 runs" in res.explanation or "3 of 10 runs" in res.explanation


def test_order2_rows_in_the_report(synthetic_safety: Factory) -> None:
    """Section 3 shows the order-2 runs in a table of their own (the others as they were);
    section 4's claim (d) table lists the order-2 source."""
    base = synthetic_safety()
    df = pd.concat([base, order2_rows(base, "squeeze", 1200, 4000)], ignore_index=True)
    before, after = safety_section(base), safety_section(df)
    head = "### Acceleration-level CBFs (order 2)"
    assert head not in before and head in after
    start = after.index(head)
    end = after.index("### Motion")
    assert after[:start] + after[end:] == before  # the other tables as they were
    section = after[start:end]
    lines = [line for line in section.splitlines() if line.startswith("| squeeze ")]
    assert len(lines) == 2 and "cbf-distributed" in lines[1]
    assert "3,600 (max 1,200)" in lines[1]  # infeasible over three seeds
    report = claims_section([claims.claim_infeasibility(None, df)])
    rows = [
        [c.strip() for c in line.split("|")[1:-1]]
        for line in report.splitlines()
        if line.startswith(f"| {ORDER2_SOURCE} ")
    ]
    assert [(r[0], r[1], r[-1]) for r in rows] == [
        (ORDER2_SOURCE, "cbf-central", claims.HOLDS),
        (ORDER2_SOURCE, "cbf-distributed", claims.HOLDS),
    ]


def test_order2_in_the_bench_plan(tmp_path: Path) -> None:
    """The default plan runs both CBFs at order 2, hard, on 10 seeds each, python, on the
    acceleration robot; FULL adds scenarios and the relaxed variant with the same settings
    for the cells both have (FULL resumes the default folder)."""
    assert DEFAULT.order2 is not None and FULL.order2 is not None and QUICK.order2 is None
    planned = safety_plan_cells(DEFAULT)
    cells = [c for c in planned if c.params.get("order") == 2]
    keys = pd.DataFrame([c.key() for c in cells])
    assert set(keys["controller"]) == {"cbf-central", "cbf-distributed"}
    assert set(keys["relax"]) == {"none"} and set(keys["impl"]) == {"python"}
    assert set(keys["robot_model"]) == {"acceleration"} and set(keys["a_max_mps2"]) == {5.0}
    seeds = keys.groupby(["scenario", "controller", "relax"])["seed"].nunique()
    assert (seeds == 10).all() and set(keys["scenario"]) == {"squeeze"}
    full = [c for c in safety_plan_cells(FULL) if c.params.get("order") == 2]
    full_keys = pd.DataFrame([c.key() for c in full])
    assert set(full_keys["relax"]) == {"none", "quadratic"}
    assert set(full_keys["scenario"]) == {"squeeze", "crowd", "paper-sine"}
    assert set(full_keys.loc[full_keys["scenario"] == "paper-sine", "sensing_noise_m"]) == {0.02}
    full_seeds = full_keys.groupby(["scenario", "controller", "relax"])["seed"].nunique()
    assert (full_seeds == 10).all() and len(full_seeds) == 12
    both = {str(sorted(c.key().items())): c.settings() for c in cells}
    shared = [c for c in full if str(sorted(c.key().items())) in both]
    assert len(shared) == len(cells)
    assert all(c.settings() == both[str(sorted(c.key().items()))] for c in shared)
    # bench.json names every series apart: the order-2 ones by their robot
    record = seeds_record(tmp_path / "safety.csv", planned)
    assert len(record["seeds"]) == len(record["planned"])
    assert "squeeze cbf-distributed relax=none robot=acceleration a_max=5" in record["seeds"]
    assert "squeeze cbf-distributed relax=none" in record["seeds"]
    # the velocity-level cells are the ones the plan had without the order-2 set
    without: BenchPlan = replace(DEFAULT, order2=None)
    rest = [c.key() for c in planned if c.params.get("order") != 2]
    assert sorted(map(str, rest)) == sorted(str(c.key()) for c in safety_plan_cells(without))


def test_a_real_order2_run_gives_the_counted_columns() -> None:
    """One order-2 cell on a short horizon: a safety.csv row with the counts claim (d) reads,
    order 2 in its settings, picked up by order2_shares."""
    (cell,) = order2_cells(
        scenarios_=[("squeeze", 0.0)],
        controllers_=["cbf-central"],
        relax=["none"],
        a_max=5.0,
        seeds=1,
        t_max=0.2,
    )
    rows: list[dict[str, Any]] = cell.run()
    df = normalize(pd.DataFrame(rows), SAFETY)
    r = df.iloc[0]
    steps = round(0.2 / 0.01)
    assert (r["robot_model"], r["a_max_mps2"], r["impl"]) == ("acceleration", 5.0, "python")
    assert int(r["solves"]) == steps + int(r["infeasible"]) + int(r["failed"])
    assert int(r["infeasible"]) >= int(r["infeasible_pair"]) >= 0
    assert int(r["recoveries"]) + int(r["brakes"]) >= int(r["infeasible"]) + int(r["failed"])
    assert list(row_orders(df)) == [2] and bool(is_order2(df).iloc[0])
    assert bool(r["timeout"]) and not math.isnan(float(r["min_pair_margin_m"]))
    o2 = order2_shares(df)
    pooled = o2[o2["pooled"]].iloc[0]
    assert pooled["solves"] == steps and pooled["verdict"] in (
        claims.FAILS,
        claims.INCONCLUSIVE,
        claims.HOLDS,
    )


def test_the_recovery_path_s_cost_is_the_runs_median_in_claim_d(synthetic_safety: Factory) -> None:
    """The runs' own figures (share of controller time in calls that ran the recovery path,
    their median time over a clean call's) give the median over the runs and its range; a
    configuration without recovery calls says nothing of it."""
    base = synthetic_safety()
    o2 = order2_rows(base, "squeeze", 1200, 4000)
    dist = o2["controller"] == "cbf-distributed"
    seeds = o2.loc[dist, "seed"].astype(int).to_numpy()
    o2.loc[dist, "recovery_cost_factor"] = 2.0 + 0.5 * seeds  # 2.0, 2.5, 3.0: median 2.5
    o2.loc[dist, "recovery_time_share"] = 0.2 + 0.1 * seeds  # 20, 30, 40 %
    o2.loc[~dist, "recovery_cost_factor"] = np.nan  # no run measured a recovery call
    res = claims.claim_infeasibility(None, pd.concat([base, o2], ignore_index=True))
    pooled = _pooled(res).set_index("controller")
    assert pooled.loc["cbf-distributed", "recovery_cost_factor"] == 2.5
    assert pooled.loc["cbf-distributed", "recovery_cost_factor_runs"] == 3
    assert math.isnan(pooled.loc["cbf-central", "recovery_cost_factor"])
    text = (
        "calls that ran the recovery path took 30 % of the controller's time (median over 3 "
        "runs, range 20-40 %), each 2.5 times a clean call's (median over 3 runs with such "
        "calls, range 2-3)"
    )
    assert text in res.explanation
    # one run with recovery calls among three: the share over all three, the factor its own
    o2.loc[dist & (o2["seed"] > 0), "recovery_cost_factor"] = np.nan
    o2.loc[dist, "recovery_time_share"] = [0.0, 0.0, 0.1]
    res = claims.claim_infeasibility(None, pd.concat([base, o2], ignore_index=True))
    text = (
        "calls that ran the recovery path took 0 % of the controller's time (median over 3 "
        "runs, range 0-10 %), each 2 times a clean call's (1 run with such calls)"
    )
    assert text in res.explanation
    assert res.explanation.count("calls that ran the recovery path") == 1
