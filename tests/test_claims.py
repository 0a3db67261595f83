"""The paper's calculation-speed claims (bench.claims) on synthetic timing tables.

The tables are generated from closed-form time models (the ``synthetic_timing`` and
``synthetic_safety`` fixtures of tests/conftest.py), so every slope and factor is known;
no timing is measured here.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest

from bench import claims
from bench.schema import TIMING

Factory = Callable[..., pd.DataFrame]  # a synthetic table factory fixture (tests/conftest.py)

# -- selection -----------------------------------------------------------------------


def test_series_picks_default_configuration_and_main_density(synthetic_timing: Factory) -> None:
    df = synthetic_timing(extra_solvers={"cbf-central": ["clarabel"]})
    s = claims.series(df, claims.CBF_CENTRAL, "step")
    assert set(s["solver"]) == {"osqp"}
    assert set(s["warm"]) == {"warm"}
    assert set(s["density"]) == {1.0}
    assert list(s["robots"]) == [5, 10, 20, 50, 100, 200]
    assert s.loc[s["robots"] == 100, "median_us"].item() == pytest.approx(400 + 2 * 100**1.5)


def test_fit_slope_recovers_power_law() -> None:
    m = np.array([10, 20, 50, 100, 200])
    slope, se = claims.fit_slope(m, 3.0 * m**1.7)
    assert slope == pytest.approx(1.7)
    assert se == pytest.approx(0.0, abs=1e-9)


def test_fit_range_floor_rule() -> None:
    idx = [5, 10, 20, 50, 100, 200]
    flat = pd.Series([100, 101, 102, 104, 110, 120], index=idx, dtype=float)
    grow = pd.Series([100, 150, 250, 600, 1500, 4000], index=idx, dtype=float)
    rng, floors = claims.fit_range({"apf": flat, "cbf": grow})
    assert floors == {"apf": None, "cbf": 20}
    assert rng == [20, 50, 100, 200]
    # both leave the floor: the later one sets the start; too few points extends it down
    late = pd.Series([100, 100, 100, 100, 150, 250], index=idx, dtype=float)
    rng, floors = claims.fit_range({"apf": late, "cbf": grow})
    assert floors == {"apf": 200, "cbf": 20}
    assert rng == [50, 100, 200]
    # one noisy point above 2x does not end the floor
    blip = pd.Series([100, 100, 250, 100, 150, 250], index=idx, dtype=float)
    assert claims.fit_range({"apf": blip, "cbf": grow})[1]["apf"] == 200


# -- claim (a) -----------------------------------------------------------------------


def test_claim_a_holds(synthetic_timing: Factory) -> None:
    res = claims.claim_apf_faster(synthetic_timing())
    assert res.verdict == claims.HOLDS
    t = res.table
    assert t is not None
    row = t[(t["mode"] == "centralized") & (t["unit"] == "step") & (t["robots"] == 100)].iloc[0]
    assert row["factor"] == pytest.approx((400 + 2 * 100**1.5) / (80 + 50))
    # algorithmic: APF geometry + build = 0.8 t, CBF geometry + build + solve = 0.9 t
    assert row["factor_alg"] == pytest.approx(row["factor"] * 0.9 / 0.8)
    dist = t[(t["mode"] == "distributed") & (t["unit"] == "robot")]
    assert dist["factor"].to_numpy() == pytest.approx(5.0)
    assert sorted(dist["robots"]) == [5, 10, 20, 50, 100, 200]  # common M only
    assert res.numbers["distributed_factor_min"] == pytest.approx(5.0)


def test_claim_a_fails_when_cbf_faster_somewhere(synthetic_timing: Factory) -> None:
    # the distributed CBF is faster than the APF at small M
    df = synthetic_timing(models={"cbf-distributed": lambda m, d: 10.0 + 0.5 * m})
    res = claims.claim_apf_faster(df)
    assert res.verdict == claims.FAILS
    assert "distributed" in res.explanation and "M = 5" in res.explanation


def test_claim_a_insufficient_without_a_mode(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "apf-distributed", "cbf-central"))
    res = claims.claim_apf_faster(df)
    assert res.verdict == claims.INSUFFICIENT
    assert "distributed" in res.explanation


# -- claim (b) -----------------------------------------------------------------------


def test_claim_b_holds(synthetic_timing: Factory) -> None:
    res = claims.claim_central_growth(synthetic_timing())
    assert res.verdict == claims.HOLDS
    n = res.numbers
    # APF 80 + 0.5 M first reaches 2 x 82.5 us at M = 200, CBF 400 + 2 M^1.5 2 x 422.4 at
    # M = 50; the range from 200 has one point, so it extends down to three common counts
    assert n["floor_apf"] == 200
    assert n["floor_cbf"] == 50
    assert n["robots"] == [50, 100, 200]
    assert n["slope_cbf"] > 1.0 and n["slope_apf"] < 0.4
    assert n["slope_difference"] > claims.MUCH_FASTER_SLOPE


def test_claim_b_fails_when_growth_is_similar(synthetic_timing: Factory) -> None:
    df = synthetic_timing(models={"cbf-central": lambda m, d: 5.0 * (80.0 + 0.5 * m)})
    res = claims.claim_central_growth(df)
    assert res.verdict == claims.FAILS
    assert abs(res.numbers["slope_difference"]) < 1e-9


def test_claim_b_fails_when_the_apf_is_only_hidden_by_its_floor(synthetic_timing: Factory) -> None:
    # APF: a 300 us floor, then linear; CBF: a power law of the same local slope
    df = synthetic_timing(
        robots=(5, 10, 20, 50, 100, 200, 500, 1000),
        qp_max_robots=None,
        models={
            "apf-central": lambda m, d: 300.0 + 0.7 * m,
            "cbf-central": lambda m, d: 40.0 * m**0.62,
        },
    )
    res = claims.claim_central_growth(df)
    assert res.verdict == claims.FAILS
    assert res.numbers["floor_apf"] == 500
    assert res.numbers["robots"] == [200, 500, 1000]
    assert res.numbers["slope_cbf_all"] - res.numbers["slope_apf_all"] > 0.3
    assert "fixed-overhead floor, as METHODS.md 5 asks" in res.explanation


def test_claim_b_flags_a_verdict_within_noise(synthetic_timing: Factory) -> None:
    rng = np.random.default_rng(0)  # slope difference 0.34 +- 0.19 against 0.3
    noise = {m: float(np.exp(rng.normal(0.0, 0.3))) for m in (5, 10, 20, 50, 100, 200)}
    df = synthetic_timing(
        models={
            "apf-central": lambda m, d: 100.0 * m**0.2,
            "cbf-central": lambda m, d: 100.0 * m**0.48 * noise[int(m)],
        },
    )
    res = claims.claim_central_growth(df)
    assert res.numbers["fragile"]
    assert "could flip with measurement noise" in res.explanation


def test_claim_b_insufficient_with_two_robot_counts(synthetic_timing: Factory) -> None:
    res = claims.claim_central_growth(synthetic_timing(robots=(5, 10)))
    assert res.verdict == claims.INSUFFICIENT


# -- claim (c) -----------------------------------------------------------------------


def test_claim_c_holds_and_reports_density(synthetic_timing: Factory) -> None:
    res = claims.claim_distributed_flat(synthetic_timing())
    assert res.verdict == claims.HOLDS
    assert res.numbers["slope_apf"] == pytest.approx(0.0, abs=1e-12)
    dens = res.numbers["density"]["cbf"]
    assert dens["robots"] == 100
    assert dens["densities"] == [0.5, 1.0, 2.0]
    assert dens["ratio"] == pytest.approx(4.0)
    assert "x4 from density 0.5 to 2" in res.explanation


def test_claim_c_fails_when_per_robot_time_grows(synthetic_timing: Factory) -> None:
    df = synthetic_timing(models={"cbf-distributed": lambda m, d: 20.0 * m**0.5})
    res = claims.claim_distributed_flat(df)
    assert res.verdict == claims.FAILS
    assert res.numbers["slope_cbf"] == pytest.approx(0.5)
    assert "CBF" in res.explanation


def test_claim_c_insufficient_without_distributed_cbf(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "apf-distributed", "cbf-central"))
    assert claims.claim_distributed_flat(df).verdict == claims.INSUFFICIENT


# -- claim (d) -----------------------------------------------------------------------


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
    assert sorted(set(timed["source"])) == ["timing, closed_loop", "timing, replay"]
    # cbf-central per view: 6 centralized cells x 40 steps; 8 distributed cells x 40 M robot calls
    robots = [5, 10, 20, 50, 100, 200]
    central = timed[timed["controller"] == "cbf-central"]
    distributed = timed[timed["controller"] == "cbf-distributed"]
    assert list(central["solves"]) == [40 * len(robots)] * 2
    # its closed-loop rows count steps, not the robots' solves: left out
    assert list(distributed["source"]) == ["timing, replay"]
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
    assert res.verdict == claims.FEASIBILITY_INCONCLUSIVE
    timed = _timed(res)
    assert (timed["share_lo"] < 0.1).all() and (timed["share_hi"] > 0.1).all()


def test_claim_d_mixed_when_sources_differ(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "cbf-central"))
    replay = df["view"] == "replay"
    df.loc[~replay & (df["controller"] == "cbf-central"), "infeasible"] = 20  # of 40
    res = claims.claim_infeasibility(df, None)
    assert res.verdict == claims.FEASIBILITY_MIXED
    assert res.numbers["verdicts"] == {
        "cbf-central (timing, closed_loop)": claims.HOLDS,
        "cbf-central (timing, replay)": claims.FAILS,
    }


def test_clopper_pearson_covers_a_known_share() -> None:
    """Seeded binomial draws: the 95 % interval covers the true share at least 95 % of the
    time (exact intervals are conservative), and matches closed forms at k = 0 and k = n."""
    from bench.claims.feasibility import clopper_pearson

    rng = np.random.default_rng(0)
    for share, n in ((0.1, 50), (0.01, 400), (0.5, 20)):
        ks = rng.binomial(n, share, 400)
        covered = [lo <= share <= hi for lo, hi in (clopper_pearson(int(k), n) for k in ks)]
        assert np.mean(covered) >= 0.95, (share, n)
    assert clopper_pearson(0, 100)[0] == 0.0
    assert clopper_pearson(0, 100)[1] == pytest.approx(1 - 0.025 ** (1 / 100), rel=1e-9)
    assert clopper_pearson(100, 100) == (pytest.approx(0.025 ** (1 / 100), rel=1e-9), 1.0)
    assert all(math.isnan(b) for b in clopper_pearson(0, 0))
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(5, 3)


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


def test_claim_d_insufficient_without_cbf(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "apf-distributed"))
    assert claims.claim_infeasibility(df, None).verdict == claims.INSUFFICIENT
    assert claims.claim_infeasibility(None, None).verdict == claims.INSUFFICIENT


def test_evaluate_on_empty_table() -> None:
    results = claims.evaluate(TIMING.empty(), None)
    assert [r.key for r in results] == ["a", "b", "c", "d"]
    assert all(r.verdict == claims.INSUFFICIENT for r in results)
