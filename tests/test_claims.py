"""The paper's calculation-speed claims (bench.claims) on synthetic timing tables.

The tables are generated from closed-form time models (the ``synthetic_timing`` and
``synthetic_safety`` fixtures of tests/conftest.py), so every slope and factor is known;
no timing is measured here.
"""

from __future__ import annotations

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


def test_claim_d_fails_without_infeasibility(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    res = claims.claim_infeasibility(synthetic_timing(), synthetic_safety())
    assert res.verdict == claims.FAILS
    assert res.numbers["timed_infeasible"] == 0
    # 6 centralized replay cells x 40 steps + 8 distributed replay cells x 40 M robot calls
    robots = [5, 10, 20, 50, 100, 200]
    expected = 40 * len(robots) + 40 * (sum(robots) + 2 * 100)
    assert res.numbers["timed_solves"] == expected


def test_claim_d_holds_with_many_infeasible_solves(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    df = synthetic_timing(methods=("apf-central", "cbf-central"), infeasible=10)
    res = claims.claim_infeasibility(df, synthetic_safety(infeasible_runs=2))
    assert res.verdict == claims.HOLDS
    assert res.numbers["timed_infeasible_share"] == pytest.approx(0.25)
    # the infeasible safety runs had no violation, no slack and clear margins
    assert res.numbers["safety_infeasible_runs"] == {"violation": 0, "on_limit": 0, "clear": 2}
    assert "2 stayed clear of both limits (solver failures" in res.explanation


def test_claim_d_classifies_infeasible_runs(
    synthetic_timing: Factory, synthetic_safety: Factory
) -> None:
    safety = synthetic_safety(infeasible_runs=3)
    central = safety["controller"] == "cbf-central"
    safety.loc[central & (safety["seed"] == 0), "violation_steps"] = 4
    safety.loc[central & (safety["seed"] == 1), "min_pair_margin_m"] = -5e-9
    res = claims.claim_infeasibility(synthetic_timing(), safety)
    assert res.numbers["safety_infeasible_runs"] == {"violation": 1, "on_limit": 1, "clear": 1}
    assert res.table is not None
    row = res.table[res.table["source"] == "safety (relax=none)"].iloc[0]
    assert row["infeasible_runs"] == "3 (1/1/1)"


def test_claim_d_insufficient_without_cbf(synthetic_timing: Factory) -> None:
    df = synthetic_timing(methods=("apf-central", "apf-distributed"))
    assert claims.claim_infeasibility(df, None).verdict == claims.INSUFFICIENT
    assert claims.claim_infeasibility(None, None).verdict == claims.INSUFFICIENT


def test_evaluate_on_empty_table() -> None:
    results = claims.evaluate(TIMING.empty(), None)
    assert [r.key for r in results] == ["a", "b", "c", "d"]
    assert all(r.verdict == claims.INSUFFICIENT for r in results)
