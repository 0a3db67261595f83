"""The paper's calculation-speed claims (bench.claims) on synthetic data with a known truth.

The tables and their raw samples come from closed-form time models with seeded noise
(the ``synthetic_run`` fixture of tests/conftest.py: every statistic's true value is
known); ``synthetic_timing`` gives rows without samples. No timing is measured here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
import pytest

from bench import claims
from bench.claims import bootstrap
from bench.tables.schema import TIMING

Factory = Callable[..., Any]  # a synthetic table factory fixture (tests/conftest.py)
ROBOTS = (5, 20, 100, 500)
DRAWS = 400  # enough for the tests' intervals, cheap


def flat(t: float) -> Callable[[float, float], float]:
    return lambda m, d: t


def linear(a: float, b: float) -> Callable[[float, float], float]:
    return lambda m, d: a + b * m


BASE = {  # the reference models: APF cheap, CBF dearer, distributed flat
    "apf-central": linear(200.0, 0.5),
    "cbf-central": linear(2000.0, 8.0),
    "apf-distributed": flat(8.0),
    "cbf-distributed": flat(27.0),
}


def data(synthetic_run: Factory, models: dict[str, Any] | None = None, **kw: Any) -> Any:
    kw.setdefault("robots", ROBOTS)
    kw.setdefault("states", 12)
    kw.setdefault("calls_per_state", 3)
    df, store = synthetic_run({**BASE, **(models or {})}, **kw)
    return claims.TimingData(df, store, draws=DRAWS)


def only(result: claims.ClaimResult, **where: str) -> claims.Judgement:
    hits = [j for j in result.judgements if all(getattr(j, k) == v for k, v in where.items())]
    assert len(hits) == 1, [(j.method, j.scope, j.states_from) for j in result.judgements]
    return hits[0]


# -- selection and resampling -------------------------------------------------------------


def test_rows_pick_default_configuration_and_main_density(synthetic_timing: Factory) -> None:
    df = synthetic_timing(extra_solvers={"cbf-central": ["clarabel"]})
    s = claims.method_rows(df, claims.CBF_CENTRAL, "step")
    assert set(s["solver"]) == {"osqp"} and set(s["warm"]) == {"warm"}
    assert set(s["density"]) == {1.0}
    assert list(s["robots"]) == [5, 10, 20, 50, 100, 200]
    assert s.loc[s["robots"] == 100, "median_us"].item() == pytest.approx(400 + 2 * 100**1.5)


def test_pair_forms_and_families_are_separate_series(synthetic_run: Factory) -> None:
    d = data(
        synthetic_run,
        {"cbf-central-all": linear(500.0, 50.0)},
        families=("apf", "cbf-central"),
        passes=2,
    )
    assert d.families() == ["apf", "cbf-central"]
    allp = d.series(claims.CBF_CENTRAL_ALL, "step", states_from="cbf-central")
    assert list(allp["robots"]) == list(ROBOTS)
    assert allp.loc[allp["robots"] == 100, "median_us"].item() == pytest.approx(5500, rel=0.05)
    assert set(allp["passes"]) == {2}  # one row per M, pooled over the passes
    neigh = d.series(claims.CBF_CENTRAL, "step")
    assert neigh.loc[neigh["robots"] == 100, "median_us"].item() == pytest.approx(2800, rel=0.05)


def test_weighted_median_with_unit_weights_is_the_lower_median() -> None:
    rng = np.random.default_rng(3)
    clusters = [np.sort(rng.normal(size=3)) for _ in range(5)]
    got = bootstrap.weighted_medians(clusters, np.ones((1, 5)))
    pooled = np.sort(np.concatenate(clusters))
    assert got[0] == pooled[(len(pooled) - 1) // 2]
    # many values: the quantile grid, interpolated, is within a grid step of the median
    big = [np.sort(rng.normal(size=2000)) for _ in range(4)]
    got = bootstrap.weighted_medians(big, np.array([[1.0, 1.0, 1.0, 1.0], [2.0, 0, 0, 2.0]]))
    assert got[0] == pytest.approx(np.median(np.concatenate(big)), abs=0.01)
    assert got[1] == pytest.approx(np.median(np.concatenate([big[0], big[3]])), abs=0.01)


def test_pass_draws_are_shared_and_intervals_cover_drift() -> None:
    r = bootstrap.Resampler(passes=3, draws=500)
    assert (r.pass_draws(3) == r.pass_draws(3)).all()
    assert r.pass_draws(1).max() == 0  # a one-pass point resamples its states only
    rng = np.random.default_rng(0)
    steady = [(100 + rng.normal(size=20), np.arange(20)) for _ in range(3)]
    drifting = [(100 * f + rng.normal(size=20), np.arange(20)) for f in (0.9, 1.0, 1.1)]
    width = {}
    for name, passes in (("steady", steady), ("drift", drifting)):
        lo, hi = bootstrap.interval(r.medians(passes, name))
        width[name] = hi - lo
    assert width["drift"] > 5 * width["steady"]


def test_ratio_orders_a_zero_denominator() -> None:
    out = bootstrap.ratio(np.array([4.0, 1.0, -1.0, np.nan]), np.array([2.0, 0.0, -3.0, 1.0]))
    assert out[0] == 2.0 and out[1] == math.inf and out[2] == -math.inf and math.isnan(out[3])


# -- claim (a) -------------------------------------------------------------------------


def test_claim_a_holds_with_its_factors(synthetic_run: Factory) -> None:
    res = claims.claim_apf_faster(data(synthetic_run))
    assert res.verdict == claims.HOLDS
    central = only(res, method="CBF centralized", scope="centralized per step, wall time")
    assert central.estimate == pytest.approx(2040 / 202.5, rel=0.05)  # smallest at M = 5
    assert central.lo < 2040 / 202.5 < central.hi
    dist = only(res, method="CBF distributed", scope="distributed per robot, wall time")
    assert dist.estimate == pytest.approx(27 / 8, rel=0.05)
    # APF geometry + build = 0.8 t, CBF geometry + build + solve = 0.9 t
    scope = "distributed per robot, geometry + build + solve"
    sections = only(res, method="CBF distributed", scope=scope)
    assert sections.estimate == pytest.approx(27 / 8 * 0.9 / 0.8, rel=0.05)


COMPILED = {  # the compiled kernels: the APF 0.5 us, the CBF 1.2 us a robot call
    "apf-central-compiled": linear(20.0, 0.3),
    "apf-distributed-compiled": flat(0.5),
    "cbf-distributed-compiled": flat(1.2),
}


def test_claim_a_on_the_compiled_rows_is_the_algorithmic_factor(synthetic_run: Factory) -> None:
    d = data(synthetic_run, COMPILED)
    # the python and compiled series are apart: neither pollutes the other's medians
    py = d.series(claims.CBF_DISTRIBUTED, "robot")
    assert set(py["impl"]) == {"python"} and py["median_us"].median() == pytest.approx(27, rel=0.05)
    comp = d.series(claims.CBF_DISTRIBUTED_COMPILED, "robot")
    assert set(comp["impl"]) == {"compiled"}
    res = claims.claim_apf_faster(d)
    assert res.verdict == claims.HOLDS
    dist = only(
        res, method="CBF distributed, compiled", scope="distributed per robot, wall time, compiled"
    )
    assert dist.estimate == pytest.approx(1.2 / 0.5, rel=0.05) and dist.lo < 2.4 < dist.hi
    # centralized: the compiled APF against cbf-central (python only), every pair form
    cent = only(
        res,
        method="CBF centralized / APF compiled",
        scope="centralized per step, wall time, compiled APF",
    )
    assert cent.estimate == pytest.approx(6000 / 170, rel=0.05)  # smallest at M = 500
    factors = res.numbers["distributed_factor"]["apf"]
    assert factors["compiled"][100] == pytest.approx(2.4, rel=0.05)
    assert factors["python"][100] == pytest.approx(27 / 8, rel=0.05)
    assert "the compiled one compares the algorithms" in res.explanation
    assert "No compiled rows" not in res.explanation


def test_claim_a_compiled_can_contradict_the_python_verdict(synthetic_run: Factory) -> None:
    # python CBF 27 us against APF 8 us, but compiled the CBF is the faster: mixed
    d = data(synthetic_run, {**COMPILED, "cbf-distributed-compiled": flat(0.3)})
    res = claims.claim_apf_faster(d)
    assert only(res, scope="distributed per robot, wall time").verdict == claims.HOLDS
    compiled = only(res, scope="distributed per robot, wall time, compiled")
    assert compiled.verdict == claims.FAILS and compiled.hi < 1
    assert res.verdict == claims.MIXED
    # equal compiled calls: inconclusive
    d = data(synthetic_run, {**COMPILED, "cbf-distributed-compiled": flat(0.5)})
    res = claims.claim_apf_faster(d)
    assert only(res, scope="distributed per robot, wall time, compiled").verdict == (
        claims.INCONCLUSIVE
    )


def test_claim_a_without_compiled_rows_says_so(synthetic_run: Factory) -> None:
    res = claims.claim_apf_faster(data(synthetic_run))
    assert not any("compiled" in j.scope for j in res.judgements)
    assert "No compiled rows" in res.explanation
    assert set(res.numbers["distributed_factor"]["apf"]) == {"python"}


def test_claim_a_fails_when_cbf_is_faster_and_is_inconclusive_when_equal(
    synthetic_run: Factory,
) -> None:
    res = claims.claim_apf_faster(data(synthetic_run, {"cbf-distributed": flat(5.0)}))
    assert only(res, scope="distributed per robot, wall time").verdict == claims.FAILS
    assert res.verdict == claims.MIXED
    res = claims.claim_apf_faster(data(synthetic_run, {"cbf-distributed": flat(8.0)}))
    assert only(res, scope="distributed per robot, wall time").verdict == claims.INCONCLUSIVE


def test_claim_a_on_trimmed_data_is_inconclusive_trimmed(synthetic_run: Factory) -> None:
    d = data(synthetic_run, budget_hit=lambda key, m: key == "cbf-central" and m == 500)
    res = claims.claim_apf_faster(d)
    assert only(res, method="CBF centralized", scope="centralized per step, wall time").verdict == (
        claims.TRIMMED
    )
    cut = claims.TimingData(d.table.drop(columns="_cell"), d.samples, {"cbf-distributed": "x"})
    res = claims.claim_apf_faster(cut)
    assert only(res, scope="distributed per robot, wall time").verdict == claims.TRIMMED


def test_claim_a_insufficient_without_data() -> None:
    res = claims.claim_apf_faster(claims.TimingData(TIMING.empty()))
    assert res.verdict == claims.INSUFFICIENT


def test_claims_without_raw_samples_have_no_interval(synthetic_timing: Factory) -> None:
    res = claims.claim_apf_faster(claims.TimingData(synthetic_timing()))
    j = only(res, method="CBF centralized", scope="centralized per step, wall time")
    assert math.isnan(j.lo) and j.verdict == claims.INCONCLUSIVE
    assert "no interval" in j.basis


# -- claim (b) -------------------------------------------------------------------------


def test_claim_b_the_cbf_adds_sixteen_times_more_per_robot(synthetic_run: Factory) -> None:
    res = claims.claim_central_growth(data(synthetic_run))
    j = only(res, method="CBF centralized")
    assert j.estimate == pytest.approx(16.0, rel=0.05)
    assert j.lo < 16.0 < j.hi
    assert j.verdict == claims.HOLDS == res.verdict
    assert "M = 5..500" in j.statistic
    t = res.table
    assert t is not None and list(t["robots"]) == [20, 100, 500]  # local increments
    assert t["cbf_added_us"].to_numpy() == pytest.approx(8.0, rel=0.15)


def test_claim_b_rests_on_the_centralized_apf_raw_samples(synthetic_run: Factory) -> None:
    """One pass: only raw samples give an interval (a single row median has none). The
    centralized APF shares its cell with the distributed one; both keep their samples."""
    d = data(synthetic_run, passes=1)
    for method in (claims.APF_CENTRAL, claims.APF_DISTRIBUTED):
        unit = "step" if method.mode == "centralized" else "robot"
        for m in ROBOTS:
            point = d.point(method, m, unit)
            assert point is not None and point.raw, (method.key, m)
            assert point.draws is not None and point.states == 12
    apf = d.point(claims.APF_CENTRAL, 100, "step")
    assert apf is not None and apf.estimate == pytest.approx(200.0 + 0.5 * 100, rel=0.05)
    j = only(claims.claim_central_growth(d), method="CBF centralized")
    assert math.isfinite(j.lo) and math.isfinite(j.hi) and j.lo < 16.0 < j.hi
    assert "no raw samples" not in j.basis and "no interval" not in j.basis
    assert j.verdict == claims.HOLDS


def test_claim_b_superlinear_growth_and_a_flat_apf(synthetic_run: Factory) -> None:
    models = {"cbf-central": lambda m, d: 400.0 + 2.0 * m**1.5, "apf-central": flat(300.0)}
    j = only(claims.claim_central_growth(data(synthetic_run, models)), method="CBF centralized")
    assert j.verdict == claims.HOLDS
    assert j.hi == math.inf or j.estimate > 100  # the APF adds (almost) nothing


@pytest.mark.parametrize(
    ("slope", "noise", "verdict"),
    [
        (1.0, 0.02, claims.FAILS),  # adds 2x the APF's time per robot: below 3
        (1.5, 0.02, claims.INCONCLUSIVE),  # exactly at the threshold
        (2.0, 0.6, claims.INCONCLUSIVE),  # 4x, but too noisy to tell
    ],
)
def test_claim_b_fails_or_is_inconclusive(
    synthetic_run: Factory, slope: float, noise: float, verdict: str
) -> None:
    d = data(synthetic_run, {"cbf-central": linear(2000.0, slope)}, noise=noise)
    assert only(claims.claim_central_growth(d), method="CBF centralized").verdict == verdict


def test_claim_b_never_contradicts_the_truth_over_seeded_runs(synthetic_run: Factory) -> None:
    """Slightly above the threshold (3.3 vs 3) with noise and drift between passes: across
    runs the verdict is holds or inconclusive, never does not hold."""
    seen = set()
    for seed in range(6):
        d = data(
            synthetic_run,
            {"cbf-central": linear(2000.0, 1.65)},
            noise=0.15,
            drift=0.05,
            seed=seed,
        )
        seen.add(only(claims.claim_central_growth(d), method="CBF centralized").verdict)
    assert claims.FAILS not in seen and seen


def test_claim_b_on_each_pair_form_and_family(synthetic_run: Factory) -> None:
    models = {
        "cbf-central-all": lambda m, d: 100.0 + 0.05 * m**2,
        "cbf-central-certified": linear(2100.0, 8.5),
    }
    d = data(synthetic_run, models, families=("apf", "cbf-central"), passes=2)
    res = claims.claim_central_growth(d)
    assert len(res.judgements) == 6
    for j in res.judgements:
        assert j.verdict == claims.HOLDS, j


def test_claim_b_insufficient_with_one_robot_count(synthetic_run: Factory) -> None:
    res = claims.claim_central_growth(data(synthetic_run, robots=(50,)))
    assert res.verdict == claims.INSUFFICIENT


# -- claim (c) -------------------------------------------------------------------------


def test_claim_c_holds_along_m_and_density(synthetic_run: Factory) -> None:
    res = claims.claim_distributed_flat(data(synthetic_run, densities=(0.5, 2.0)))
    assert res.verdict == claims.HOLDS
    j = only(res, method="CBF distributed", scope="along density, per robot")
    assert j.estimate == pytest.approx(1.0, rel=0.05)
    assert "0.5: 2, 1: 4, 2: 8" in j.basis  # neighbours per robot, from the samples


def test_claim_c_growth_in_m_fails(synthetic_run: Factory) -> None:
    d = data(synthetic_run, {"cbf-distributed": lambda m, d: 20.0 * m**0.5})
    j = only(claims.claim_distributed_flat(d), method="CBF distributed")
    assert j.verdict == claims.FAILS
    assert j.estimate == pytest.approx(10.0, rel=0.1)  # sqrt(500 / 5)


def test_claim_c_density_dependence_fails_and_near_two_is_inconclusive(
    synthetic_run: Factory,
) -> None:
    d = data(synthetic_run, {"cbf-distributed": lambda m, d: 27.0 * d}, densities=(0.5, 2.0))
    res = claims.claim_distributed_flat(d)
    assert only(res, method="CBF distributed", scope="along density, per robot").verdict == (
        claims.FAILS
    )
    assert only(res, method="CBF distributed", scope="along M, per robot").verdict == claims.HOLDS
    assert res.verdict == claims.MIXED
    d = data(synthetic_run, {"apf-distributed": lambda m, d: 8.0 * (m / 5) ** math.log(2, 100)})
    j = only(claims.claim_distributed_flat(d), method="APF distributed")
    assert j.estimate == pytest.approx(2.0, rel=0.05) and j.verdict == claims.INCONCLUSIVE


# -- claim (d) -------------------------------------------------------------------------


def _timed(res: claims.ClaimResult) -> pd.DataFrame:
    assert res.table is not None
    return res.table[res.table["source"].str.startswith("timing")]


def test_claim_d_fails_without_infeasibility(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    res = claims.claim_infeasibility(synthetic_timing(), synthetic_safety())
    assert res.verdict == claims.FAILS
    assert res.numbers["timed_infeasible"] == 0
    timed = _timed(res)
    # sources by view and state family (the synthetic rows: the APF's states)
    assert sorted(set(timed["source"])) == ["timing, apf, closed_loop", "timing, apf, replay"]
    # cbf-central per view: 6 centralized cells x 40 steps; 8 distributed cells x 40 M robot calls
    robots = [5, 10, 20, 50, 100, 200]
    central = timed[timed["controller"] == "cbf-central"]
    distributed = timed[timed["controller"] == "cbf-distributed"]
    assert list(central["solves"]) == [40 * len(robots)] * 2
    # its closed-loop rows count steps, not the robots' solves: left out
    assert list(distributed["source"]) == ["timing, apf, replay"]
    assert list(distributed["solves"]) == [40 * (sum(robots) + 2 * 100)]
    assert (timed["share_lo"] == 0.0).all() and (timed["share_hi"] < 0.1).all()


def _known_share(df: pd.DataFrame, share: float, calls: int, seed: int | None) -> pd.DataFrame:
    """The CBF rows of a timing table with ``calls`` calls each and infeasible solves at a
    known ``share``: exactly (seed None) or drawn binomially."""
    rng = np.random.default_rng(seed)
    cbf = df["controller"].str.startswith("cbf")
    df = df.copy()
    df.loc[cbf, "calls"] = calls
    draws = rng.binomial(calls, share, int(cbf.sum())) if seed is not None else None
    df.loc[cbf, "infeasible"] = draws if draws is not None else round(share * calls)
    return df


@pytest.mark.parametrize(
    ("share", "calls", "verdict"),
    [
        (0.25, 40, claims.HOLDS),  # 0.25 over thousands of solves: far above 10 %
        (0.02, 40, claims.FAILS),
        (0.3, 2000, claims.HOLDS),
        (0.03, 2000, claims.FAILS),
    ],
)
def test_claim_d_verdict_is_the_known_truth(
    synthetic_timing: Factory, share: float, calls: int, verdict: str
) -> None:
    for seed in (None, 1, 2):
        df = _known_share(synthetic_timing(), share, calls, seed)
        res = claims.claim_infeasibility(df, None)
        assert res.verdict == verdict, (share, calls, seed)
        if seed is None:  # the exact share lies inside its interval
            timed = _timed(res)
            assert ((timed["share_lo"] <= share) & (share <= timed["share_hi"])).all()


def test_claim_d_inconclusive_when_the_interval_straddles(synthetic_timing: Factory) -> None:
    """A share at the threshold, or too few solves to tell: inconclusive."""
    df = synthetic_timing(methods=("apf-central", "cbf-central"), robots=(5,))
    df = _known_share(df, 0.1, 30, None)  # 3 of 30 per view: interval about [2 %, 27 %]
    res = claims.claim_infeasibility(df, None)
    assert res.verdict == claims.INCONCLUSIVE
    timed = _timed(res)
    assert (timed["share_lo"] < 0.1).all() and (timed["share_hi"] > 0.1).all()


def test_claim_d_mixed_when_sources_differ(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "cbf-central"))
    replay = df["view"] == "replay"
    df.loc[~replay & (df["controller"] == "cbf-central"), "infeasible"] = 20  # of 40
    res = claims.claim_infeasibility(df, None)
    assert res.verdict == claims.MIXED
    assert res.numbers["verdicts"] == {
        "cbf-central (timing, apf, closed_loop)": claims.HOLDS,
        "cbf-central (timing, apf, replay)": claims.FAILS,
    }


def test_claim_d_trimmed_when_a_timed_pass_stopped_at_its_budget(
    synthetic_timing: Factory,
) -> None:
    df = synthetic_timing(methods=("apf-central", "cbf-central"))
    hit = (df["controller"] == "cbf-central") & (df["view"] == "replay") & (df["robots"] == 200)
    df.loc[hit, "budget_hit"] = True
    res = claims.claim_infeasibility(df, None)
    assert res.numbers["verdicts"] == {
        "cbf-central (timing, apf, closed_loop)": claims.FAILS,
        "cbf-central (timing, apf, replay)": claims.TRIMMED,
    }
    assert res.verdict == claims.MIXED and "stopped at their time budget" in res.explanation
    df.loc[hit, "calls"] = 0  # a pass skipped before any call is no trimmed set
    assert claims.claim_infeasibility(df, None).verdict == claims.FAILS


def test_claim_d_closed_loop_rows(synthetic_timing: Factory, synthetic_safety: Factory) -> None:
    safety = synthetic_safety(infeasible_runs=2)
    central = safety["controller"] == "cbf-central"
    safety.loc[central & (safety["seed"] == 0), ["infeasible_pair", "failed", "brakes"]] = (
        1,
        3,
        20,
    )
    stress = safety[central].assign(scenario="squeeze", stalled=True)
    res = claims.claim_infeasibility(synthetic_timing(), pd.concat([safety, stress]))
    assert res.table is not None
    loops = res.table[res.table["source"].str.startswith("closed loop")]
    row = loops[
        (loops["source"] == "closed loop, the paper's scenarios")
        & (loops["controller"] == "cbf-central")
    ].iloc[0]
    # first solves: 6,002 solves less one re-solve per infeasible (2) or failed (3) one
    assert (row["runs"], row["solves"], row["infeasible"]) == (3, 5997, 2)
    assert (row["infeasible_pair"], row["failed"], row["brakes"]) == (1, 3, 20)
    squeeze = loops[loops["source"] == "closed loop, squeeze"].iloc[0]
    assert squeeze["stalled_or_timeout"] == 3
    assert res.numbers["closed_loop_infeasible"] == 4 and res.numbers["closed_loop_failed"] == 6
    assert "1 with a pair barrier already negative" in res.explanation
    assert res.verdict == claims.FAILS  # judged on the timed solves only


def test_claim_d_reports_the_disturbed_runs(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    """Robustness rows: the ideal robot is left out (safety.csv has it), each disturbance
    level is its own row, and infeasible solves there are named in the explanation."""
    base = synthetic_safety().assign(
        margin=0.0,
        sensing_noise_m=0.0,
        noise_model="shared",
        latency_s=0.0,
        dropout=0.0,
        control_period_s=math.nan,
        robot_model="single",
        tau_s=math.nan,
        a_max_mps2=math.nan,
        dt=0.01,
    )
    lossy = base.assign(dropout=0.3)
    central = lossy["controller"] == "cbf-central"
    lossy.loc[central, ["infeasible", "infeasible_pair", "recoveries"]] = 20
    res = claims.claim_infeasibility(synthetic_timing(), None, None, pd.concat([base, lossy]))
    assert res.table is not None
    loops = res.table[res.table["source"].str.startswith("closed loop")]
    assert set(loops["source"]) == {"closed loop, paper-sine, dropout 0.3"}
    row = loops[loops["controller"] == "cbf-central"].iloc[0]
    assert (row["runs"], row["infeasible"], row["infeasible_pair"]) == (3, 60, 60)
    assert "dropout 0.3: 60" in res.explanation and "60 with a pair barrier" in res.explanation
    assert res.verdict == claims.FAILS  # the verdict stays the timed solves'


def test_claim_d_insufficient_without_cbf(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "apf-distributed"))
    assert claims.claim_infeasibility(df, None).verdict == claims.INSUFFICIENT
    assert claims.claim_infeasibility(None, None).verdict == claims.INSUFFICIENT


def test_evaluate_on_empty_table() -> None:
    results = claims.evaluate(TIMING.empty(), None)
    assert [r.key for r in results] == ["a", "b", "c", "d"]
    assert all(r.verdict == claims.INSUFFICIENT for r in results)
    # nothing to show: no table, no judgement, and the explanation says what is lacking
    assert [r.table for r in results] == [None] * 4
    assert all(not r.judgements for r in results)
    assert "No robot count was measured" in results[0].explanation
    assert results[3].numbers["timed_solves"] == 0
