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
    """The one judgement matching ``where``; of one comparison's readings (same method,
    scope and family) the first, the headline's (context pairings: its position), unless
    ``reading`` or ``threshold`` is given."""
    hits = [j for j in result.judgements if all(getattr(j, k) == v for k, v in where.items())]
    if len({(j.method, j.scope, j.states_from) for j in hits}) == 1:
        hits = hits[:1]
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


def test_draws_are_unbiased_over_passes_and_states() -> None:
    """Each of n passes (and states) is drawn with probability 1/n: n = 2, the two passes
    of M = 10,000, included (the former draw folded onto them by ``% n``: 0.67 / 0.33)."""
    rng = np.random.default_rng(0)
    for n in (2, 3, 7):
        pick, used = bootstrap.picks(rng, np.full(20000, n), n)
        share = np.bincount(pick[used], minlength=n) / used.sum()
        assert share == pytest.approx(np.full(n, 1 / n), abs=0.01)
    r = bootstrap.Resampler(passes=3, draws=20000)
    # 10 states in 3 passes: every (state, pass) unit is drawn equally often on average,
    # the states 10 times and the passes P - 1 = 2 times a draw
    states, passes = np.tile(np.arange(10), 3), np.repeat(np.arange(3), 10)
    w = r.weights(states, passes, "k")
    assert w.mean(axis=0) == pytest.approx(np.full(30, 2 / 3), abs=0.04)
    assert w.sum(axis=1) == pytest.approx(20)  # 10 states x 2 passes drawn per draw
    assert (r.weights(states, passes, "k") == w).all()  # seeded
    # crossed: a draw takes the same passes for every state (a unit's count is its
    # state's count times its pass's), so a pass is in or out for all its states at once
    by_pass = w.reshape(-1, 3, 10)  # per draw, a (pass x state) table of rank one
    assert (np.linalg.svd(by_pass, compute_uv=False)[:, 1] < 1e-9).all()
    same = (by_pass.sum(axis=2) == 20).any(axis=1).mean()  # both picks one pass: 1/3
    assert same == pytest.approx(1 / 3, abs=0.02)


def test_a_pass_slow_for_every_state_widens_the_interval() -> None:
    """The machine slowed down while one pass ran (1.6x for every state of a point): the
    interval must reach from the steady passes' median towards the slow one's. Drawing
    the passes within each state, as the bootstrap once did, averaged that pass over the
    states and gave an interval a tenth as wide, which two runs of the bench then missed
    by far (METHODS.md 9)."""
    rng = np.random.default_rng(4)
    effect = 0.1 * rng.normal(size=40)

    def point(factors: tuple[float, ...]) -> list:
        values = [100 * f * np.exp(effect + 0.01 * rng.normal(size=40)) for f in factors]
        return [(v, np.arange(40)) for v in values]

    episode, steady = point((1, 1, 1.6)), point((1, 1, 1))
    r = bootstrap.Resampler(passes=3, draws=2000)
    lo, hi = bootstrap.interval(r.medians(episode, "episode"))
    lo_s, hi_s = bootstrap.interval(r.medians(steady, "steady"))
    assert hi / lo > 1.4 * (hi_s / lo_s)
    assert hi > 1.4 * float(np.median(episode[0][0]))  # the slow pass's level is inside


def test_a_pass_slow_for_both_methods_cancels_in_their_ratio() -> None:
    """The APF and the CBF at one M, timed back to back in each pass, share its draws of
    the passes as of the states: a pass slow for both leaves their ratio alone."""
    rng = np.random.default_rng(5)
    effect = 0.3 * rng.normal(size=40)
    slow = (1, 1, 1.6)
    apf = [(100 * f * np.exp(effect + 0.01 * rng.normal(size=40)), np.arange(40)) for f in slow]
    cbf = [(300 * f * np.exp(effect + 0.01 * rng.normal(size=40)), np.arange(40)) for f in slow]
    r = bootstrap.Resampler(passes=3, draws=1000)
    lo, hi = bootstrap.interval(bootstrap.ratio(r.medians(cbf, "M"), r.medians(apf, "M")))
    assert lo < 3 < hi and hi - lo < 0.2
    apart = bootstrap.ratio(r.medians(cbf, "M, cbf"), r.medians(apf, "M, apf"))
    lo2, hi2 = bootstrap.interval(apart)  # drawn apart, the slow pass and the states stay in
    assert hi2 - lo2 > 4 * (hi - lo)


def test_points_on_the_same_states_share_their_draws() -> None:
    """The APF and the CBF timed on the same states resample them as pairs: a state that
    is slow for both cancels in their ratio."""
    rng = np.random.default_rng(1)
    effect = 0.3 * rng.normal(size=40)
    apf = [(100 * np.exp(effect + 0.01 * rng.normal(size=40)), np.arange(40)) for _ in range(3)]
    cbf = [(300 * np.exp(effect + 0.01 * rng.normal(size=40)), np.arange(40)) for _ in range(3)]
    r = bootstrap.Resampler(passes=3, draws=1000)
    paired = bootstrap.ratio(r.medians(cbf, "M=100"), r.medians(apf, "M=100"))
    apart = bootstrap.ratio(r.medians(cbf, "M=100, cbf"), r.medians(apf, "M=100, apf"))
    lo, hi = bootstrap.interval(paired)
    assert lo < 3 < hi and hi - lo < 0.1
    lo2, hi2 = bootstrap.interval(apart)
    assert hi2 - lo2 > 5 * (hi - lo)


def test_a_drift_between_passes_widens_the_interval() -> None:
    r = bootstrap.Resampler(passes=3, draws=500)
    rng = np.random.default_rng(0)
    steady = [(100 + rng.normal(size=20), np.arange(20)) for _ in range(3)]
    drifting = [(100 * f + rng.normal(size=20), np.arange(20)) for f in (0.9, 1.0, 1.1)]
    width = {}
    for name, passes in (("steady", steady), ("drift", drifting)):
        lo, hi = bootstrap.interval(r.medians(passes, name))
        width[name] = hi - lo
    assert width["drift"] > 3 * width["steady"]


def test_smallest_interval_is_conservative() -> None:
    """Four factors alike: the percentile interval of the draws' minimum lies below the
    true smallest value; the conservative form (Bonferroni, smallest bounds) covers it."""
    rng = np.random.default_rng(2)
    draws = 3.0 * np.exp(0.05 * rng.normal(size=(8, 2000)))
    naive = bootstrap.interval(draws.min(axis=0))
    assert naive[1] < 3.0  # the naive form misses the truth 3
    lo, hi = bootstrap.smallest_interval(draws)
    assert lo < 3.0 < hi and lo < naive[0]


def test_ratio_orders_a_zero_denominator() -> None:
    out = bootstrap.ratio(np.array([4.0, 1.0, -1.0, np.nan]), np.array([2.0, 0.0, -3.0, 1.0]))
    assert out[0] == 2.0 and out[1] == math.inf and out[2] == -math.inf and math.isnan(out[3])


def test_one_state_repeated_gives_no_interval(synthetic_run: Factory) -> None:
    """Points timed on one recorded state, 3 passes x 30 calls: one cluster, so no
    interval (``MIN_STATES``) and no verdict, however many calls were timed."""
    d = data(synthetic_run, states=1, calls_per_state=30, passes=3)
    for res in (claims.claim_apf_faster(d), claims.claim_distributed_flat(d)):
        assert res.judgements
        for j in res.judgements:
            assert math.isnan(j.lo) and j.verdict == claims.INCONCLUSIVE, j
            assert "no interval" in j.basis
    assert bootstrap.MIN_STATES == 5


# -- claim (a) -------------------------------------------------------------------------


def test_claim_a_much_faster_is_the_headline_and_faster_beside(synthetic_run: Factory) -> None:
    res = claims.claim_apf_faster(data(synthetic_run))
    assert res.verdict == claims.HOLDS
    central = only(res, method="CBF centralized", scope="centralized per step, wall time")
    assert central.reading == claims.HEADLINE and central.threshold == "> 2"
    assert central.estimate == pytest.approx(2040 / 202.5, rel=0.05)  # smallest at M = 5
    assert central.lo < 2040 / 202.5 < central.hi
    faster = only(
        res, method="CBF centralized", scope="centralized per step, wall time", threshold="> 1"
    )
    assert faster.reading == claims.SECOND and faster.verdict == claims.HOLDS
    dist = only(res, method="CBF distributed", scope="distributed per robot, wall time")
    assert dist.estimate == pytest.approx(27 / 8, rel=0.05)
    # APF geometry + build = 0.8 t, CBF geometry + build + solve = 0.9 t: a second reading
    scope = "distributed per robot, geometry + build + solve"
    sections = only(res, method="CBF distributed", scope=scope)
    assert sections.estimate == pytest.approx(27 / 8 * 0.9 / 0.8, rel=0.05)
    assert sections.reading == claims.SECOND
    assert "Headline reading" in res.explanation


def test_claim_a_faster_but_not_much_faster_does_not_hold(synthetic_run: Factory) -> None:
    """CBF distributed 1.5x the APF: 'faster' holds, 'much faster' (2x) does not, and the
    headline decides: (a) does not hold (both modes must hold)."""
    res = claims.claim_apf_faster(data(synthetic_run, {"cbf-distributed": flat(12.0)}))
    much = only(res, scope="distributed per robot, wall time", method="CBF distributed")
    assert much.verdict == claims.FAILS and much.hi < 2
    faster = only(res, scope="distributed per robot, wall time", threshold="> 1")
    assert faster.verdict == claims.HOLDS
    assert only(res, method="CBF centralized", scope="centralized per step, wall time").verdict == (
        claims.HOLDS
    )
    assert res.verdict == claims.FAILS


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
    assert dist.reading == claims.HEADLINE and dist.impl == "compiled"
    # centralized: the compiled APF against cbf-central (python only) is context
    cent = only(
        res,
        method="CBF centralized / APF compiled",
        scope="centralized per step, wall time, compiled APF",
    )
    assert cent.estimate == pytest.approx(6000 / 170, rel=0.05)  # smallest at M = 500
    assert cent.reading == claims.CONTEXT
    factors = res.numbers["distributed_factor"]["apf"]
    assert factors["compiled"][100] == pytest.approx(2.4, rel=0.05)
    assert factors["python"][100] == pytest.approx(27 / 8, rel=0.05)
    assert "the compiled one compares the algorithms" in res.explanation
    assert "No compiled rows" not in res.explanation


def test_claim_a_mixed_pairings_do_not_count(synthetic_run: Factory) -> None:
    """A compiled APF slower than the python cbf-central: the context row does not hold,
    the verdict (python with python, compiled with compiled) still does."""
    d = data(synthetic_run, {**COMPILED, "apf-central-compiled": linear(5000.0, 10.0)})
    res = claims.claim_apf_faster(d)
    cent = only(
        res,
        method="CBF centralized / APF compiled",
        scope="centralized per step, wall time, compiled APF",
    )
    assert cent.verdict == claims.FAILS and cent.reading == claims.CONTEXT
    assert res.verdict == claims.HOLDS


def test_claim_a_compiled_can_contradict_the_python_verdict(synthetic_run: Factory) -> None:
    # python CBF 27 us against APF 8 us, but compiled the CBF is the faster: mixed
    d = data(synthetic_run, {**COMPILED, "cbf-distributed-compiled": flat(0.3)})
    res = claims.claim_apf_faster(d)
    assert only(res, scope="distributed per robot, wall time").verdict == claims.HOLDS
    compiled = only(res, scope="distributed per robot, wall time, compiled")
    assert compiled.verdict == claims.FAILS and compiled.hi < 1
    assert res.verdict == claims.MIXED
    assert "compiled, states of apf: does not hold" in res.explanation
    # compiled CBF exactly twice the APF: "much" is inconclusive
    d = data(synthetic_run, {**COMPILED, "cbf-distributed-compiled": flat(1.0)})
    res = claims.claim_apf_faster(d)
    assert only(res, scope="distributed per robot, wall time, compiled").verdict == (
        claims.INCONCLUSIVE
    )


def test_claim_a_without_compiled_rows_says_so(synthetic_run: Factory) -> None:
    res = claims.claim_apf_faster(data(synthetic_run))
    assert not any("compiled" in j.scope for j in res.judgements)
    assert "No compiled rows" in res.explanation
    assert set(res.numbers["distributed_factor"]["apf"]) == {"python"}


def test_claim_a_fails_when_cbf_is_faster_and_is_inconclusive_when_twice(
    synthetic_run: Factory,
) -> None:
    res = claims.claim_apf_faster(data(synthetic_run, {"cbf-distributed": flat(5.0)}))
    assert only(res, scope="distributed per robot, wall time").verdict == claims.FAILS
    assert res.verdict == claims.FAILS  # one mode fails: the claim (both modes) fails
    res = claims.claim_apf_faster(data(synthetic_run, {"cbf-distributed": flat(16.0)}))
    assert only(res, scope="distributed per robot, wall time").verdict == claims.INCONCLUSIVE
    assert res.verdict == claims.INCONCLUSIVE


def test_claim_a_on_trimmed_data_is_inconclusive_trimmed(synthetic_run: Factory) -> None:
    d = data(synthetic_run, budget_hit=lambda key, m: key == "cbf-central" and m == 500)
    res = claims.claim_apf_faster(d)
    assert only(res, method="CBF centralized", scope="centralized per step, wall time").verdict == (
        claims.TRIMMED
    )
    assert res.verdict == claims.TRIMMED
    cut = claims.TimingData(d.table.drop(columns="_cell"), d.samples, {"cbf-distributed": "x"})
    res = claims.claim_apf_faster(cut)
    assert only(res, scope="distributed per robot, wall time").verdict == claims.TRIMMED


def test_claim_a_insufficient_without_data() -> None:
    res = claims.claim_apf_faster(claims.TimingData(TIMING.empty()))
    assert res.verdict == claims.INSUFFICIENT


def test_claims_without_raw_samples_decide_from_the_table(synthetic_timing: Factory) -> None:
    """timing.csv alone (no samples, one pass): each point's interval comes from its row
    (median, p5-p95 spread, K states), and the verdicts are decided."""
    res = claims.claim_apf_faster(claims.TimingData(synthetic_timing()))
    j = only(res, method="CBF centralized", scope="centralized per step, wall time")
    assert j.lo < j.estimate < j.hi and j.verdict == claims.HOLDS
    assert "row figures" in j.basis
    assert res.verdict == claims.HOLDS


# -- the done-when cases, with and without raw samples --------------------------------------

WIDE = (5, 50, 500, 5000, 10_000)  # M = 5..10,000, as the bench's python APF


def _both(synthetic_run: Factory, models: dict[str, Any], **kw: Any) -> list[Any]:
    """The same synthetic truth with its raw samples and as the table alone (one pass:
    the samples' spread survives only as each row's p5 and p95)."""
    with_samples = data(synthetic_run, models, **kw)
    table = with_samples.table.drop(columns="_cell")
    alone = claims.TimingData(table[table["repeat"] == 0], draws=DRAWS)
    return [with_samples, alone]


def test_claim_b_a_constant_factor_does_not_hold(synthetic_run: Factory) -> None:
    """CBF = 5 x APF at every M (and 10 x): the same relative growth, (b) does not hold,
    although the CBF adds 5 times the APF's time per robot (the second reading)."""
    for k in (5.0, 10.0):
        models = {"apf-central": linear(200.0, 0.5), "cbf-central": linear(200.0 * k, 0.5 * k)}
        for d in _both(synthetic_run, models, robots=WIDE):
            res = claims.claim_central_growth(d)
            j = only(res, method="CBF centralized", reading=claims.HEADLINE)
            assert j.estimate == pytest.approx(1.0, rel=0.05), k
            assert j.verdict == claims.FAILS and j.hi < claims.GROWTH_RATIO
            added = only(res, method="CBF centralized", reading=claims.SECOND)
            assert added.estimate == pytest.approx(k, rel=0.1) and added.verdict == claims.HOLDS
            assert res.verdict == claims.FAILS


def test_claim_b_superlinear_cbf_against_a_nearly_flat_apf_holds(synthetic_run: Factory) -> None:
    """CBF = 300 + 2 M^1.5 us against APF = 200 + 0.5 M us: (b) holds; the APF's own growth
    factor and exponent are reported beside, not judged."""
    models = {"cbf-central": lambda m, d: 300.0 + 2.0 * m**1.5, "apf-central": linear(200.0, 0.5)}
    for d in _both(synthetic_run, models):
        res = claims.claim_central_growth(d)
        j = only(res, method="CBF centralized", reading=claims.HEADLINE)
        truth = ((300 + 2 * 500**1.5) / (300 + 2 * 5**1.5)) / (450 / 202.5)
        assert j.estimate == pytest.approx(truth, rel=0.05)
        assert j.verdict == claims.HOLDS == res.verdict
        assert "APF x2." in j.basis and "not judged" in j.basis
        (g,) = res.numbers["growth"]
        assert g["apf_growth"] == pytest.approx(450 / 202.5, rel=0.1)
        assert g["apf_exponent"] == pytest.approx(math.log(450 / 202.5) / math.log(100), rel=0.2)


def test_claim_b_added_time_is_a_labelled_second_reading(synthetic_run: Factory) -> None:
    """BASE: the CBF adds 16x the APF's time per robot (8 against 0.5 us), but with its
    large offset it grows only 1.3x as much (2.94x against 2.22x): the headline decides."""
    res = claims.claim_central_growth(data(synthetic_run))
    head = only(res, method="CBF centralized", reading=claims.HEADLINE)
    assert head.estimate == pytest.approx((6000 / 2040) / (450 / 202.5), rel=0.05)
    assert head.verdict == claims.FAILS == res.verdict
    added = only(res, method="CBF centralized", reading=claims.SECOND)
    assert added.estimate == pytest.approx(16.0, rel=0.05) and added.lo < 16.0 < added.hi
    assert added.verdict == claims.HOLDS
    assert "M = 5..500" in added.statistic
    t = res.table
    assert t is not None and list(t["robots"]) == [20, 100, 500]  # local increments
    assert t["cbf_added_us"].to_numpy() == pytest.approx(8.0, rel=0.15)
    assert "Headline reading: the ratio of the growth factors" in res.explanation


def power(t: float, growth: float, m0: float = 5.0, m1: float = 500.0) -> Any:
    """A time t at M = m0 that is ``growth`` times larger at M = m1 (power law)."""
    return lambda m, d: t * (m / m0) ** (math.log(growth) / math.log(m1 / m0))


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
    j = only(claims.claim_central_growth(d), method="CBF centralized", reading=claims.SECOND)
    assert math.isfinite(j.lo) and math.isfinite(j.hi) and j.lo < 16.0 < j.hi
    assert "no raw samples" not in j.basis and "no interval" not in j.basis
    assert j.verdict == claims.HOLDS


@pytest.mark.parametrize(
    ("growth", "noise", "verdict"),
    [
        (2.0, 0.02, claims.FAILS),  # grows 2x the APF's growth: below 3
        (3.0, 0.02, claims.INCONCLUSIVE),  # exactly at the threshold
        (4.0, 0.6, claims.INCONCLUSIVE),  # 4x, but too noisy to tell
        (6.0, 0.02, claims.HOLDS),
    ],
)
def test_claim_b_against_its_threshold(
    synthetic_run: Factory, growth: float, noise: float, verdict: str
) -> None:
    models = {"apf-central": power(200.0, 1.5), "cbf-central": power(1000.0, 1.5 * growth)}
    d = data(synthetic_run, models, noise=noise)
    j = only(claims.claim_central_growth(d), method="CBF centralized")
    assert j.verdict == verdict, (j.estimate, j.lo, j.hi)


def test_claim_b_never_contradicts_the_truth_over_seeded_runs(synthetic_run: Factory) -> None:
    """Slightly above the threshold (3.3 vs 3) with noise and drift between passes: across
    runs the verdict is holds or inconclusive, never does not hold."""
    seen = set()
    models = {"apf-central": power(200.0, 1.5), "cbf-central": power(1000.0, 1.5 * 3.3)}
    for seed in range(6):
        d = data(synthetic_run, models, noise=0.15, drift=0.05, seed=seed)
        seen.add(only(claims.claim_central_growth(d), method="CBF centralized").verdict)
    assert claims.FAILS not in seen and seen


def test_claim_b_the_strongest_cbf_form_decides(synthetic_run: Factory) -> None:
    """Every form and family is judged; within a family the claim needs every form: an
    R*-sparse form that grows like the APF makes (b) fail although all pairs hold."""
    models = {
        "cbf-central": lambda m, d: 300.0 + 2.0 * m**1.5,
        "cbf-central-all": lambda m, d: 100.0 + 0.05 * m**2,
        "cbf-central-certified": linear(2100.0, 8.5),
    }
    d = data(synthetic_run, models, families=("apf", "cbf-central"), passes=2)
    res = claims.claim_central_growth(d)
    head = [j for j in res.judgements if j.reading == claims.HEADLINE]
    assert len(head) == 6 and len(res.judgements) == 12
    for j in head:
        want = claims.FAILS if "R*-sparse" in j.method else claims.HOLDS
        assert j.verdict == want, j
    assert res.verdict == claims.FAILS


def test_claim_b_insufficient_with_one_robot_count(synthetic_run: Factory) -> None:
    res = claims.claim_central_growth(data(synthetic_run, robots=(50,)))
    assert res.verdict == claims.INSUFFICIENT


# -- claim (c) -------------------------------------------------------------------------


def test_claim_c_holds_along_m_and_density(synthetic_run: Factory) -> None:
    res = claims.claim_distributed_flat(data(synthetic_run, densities=(0.5, 2.0)))
    assert res.verdict == claims.HOLDS
    j = only(res, method="CBF distributed", scope="along density, per robot")
    assert j.estimate == pytest.approx(1.0, rel=0.05)
    assert j.threshold == "in (0.8, 1.25)" and j.reading == claims.HEADLINE
    assert "0.5: 2, 1: 4, 2: 8 (4x)" in j.basis  # neighbours per robot, from the samples
    lenient = only(
        res, method="CBF distributed", scope="along density, per robot", threshold="in (0.5, 2)"
    )
    assert lenient.reading == claims.SECOND


def test_claim_c_says_when_the_density_axis_moves_the_neighbours_too_little(
    synthetic_run: Factory,
) -> None:
    res = claims.claim_distributed_flat(data(synthetic_run, densities=(2.0,)))
    j = only(res, method="CBF distributed", scope="along density, per robot")
    assert "(2x, less than 4x)" in j.basis


def test_claim_c_growth_in_m_fails(synthetic_run: Factory) -> None:
    d = data(synthetic_run, {"cbf-distributed": lambda m, d: 20.0 * m**0.5})
    j = only(claims.claim_distributed_flat(d), method="CBF distributed")
    assert j.verdict == claims.FAILS
    assert j.estimate == pytest.approx(10.0, rel=0.1)  # sqrt(500 / 5)


def test_claim_c_a_slow_rise_of_the_apf_does_not_hold(synthetic_run: Factory) -> None:
    """APF per robot rising 1.8x over M = 5..10,000 (no step between consecutive M above
    1.25x: a slow drift) with a flat CBF: (c) does not hold, from the samples and from the
    table alone."""
    models = {"apf-distributed": power(8.0, 1.8, 5.0, 10_000.0)}
    for d in _both(synthetic_run, models, robots=WIDE):
        res = claims.claim_distributed_flat(d)
        j = only(res, method="APF distributed", scope="along M, per robot")
        assert j.estimate == pytest.approx(1.8, rel=0.05)
        assert j.verdict == claims.FAILS and j.lo > claims.FLAT_FACTOR
        lenient = only(res, method="APF distributed", threshold="in (0.5, 2)")
        assert lenient.verdict == claims.HOLDS  # the old band would have said holds
        assert only(res, method="CBF distributed").verdict == claims.HOLDS
        assert res.verdict == claims.FAILS
        t = res.table
        apf = t[(t["method"] == "APF distributed") & (t["axis"] == "M")]["us"].to_numpy()
        assert (apf[1:] / apf[:-1]).max() < claims.FLAT_FACTOR


def test_claim_c_a_slowdown_episode_at_the_largest_m(synthetic_run: Factory) -> None:
    """A flat truth (APF and CBF per robot constant) with the machine 1.7x slow while M =
    10,000 was timed. Hitting both of its passes alike (the two passes back to back, as
    the timing phase no longer schedules them), it moves the pooled median and reads "does
    not hold": no interval over passes can see it. Hitting one of the two (the passes a
    whole pass apart, ``TimingPhase.pass_robots``), it never reads "does not hold"."""
    robots = (5, 100, 1_000, 10_000)
    both = {(0, 10_000): 1.7, (1, 10_000): 1.7}
    d = data(synthetic_run, robots=robots, passes=2, episodes=both)
    assert only(claims.claim_distributed_flat(d), method="APF distributed").verdict == (
        claims.FAILS
    )
    for seed in range(4):
        for slow_pass in (0, 1):
            d = data(
                synthetic_run,
                robots=robots,
                passes=2,
                episodes={(slow_pass, 10_000): 1.7},
                seed=seed,
            )
            j = only(claims.claim_distributed_flat(d), method="APF distributed")
            assert j.verdict != claims.FAILS, (seed, slow_pass, j.estimate, j.lo, j.hi)
            assert j.lo < claims.FLAT_FACTOR < j.hi  # inconclusive: the interval sees it


def test_claim_c_density_dependence_fails_and_near_the_margin_is_inconclusive(
    synthetic_run: Factory,
) -> None:
    d = data(synthetic_run, {"cbf-distributed": lambda m, d: 27.0 * d}, densities=(0.5, 2.0))
    res = claims.claim_distributed_flat(d)
    assert only(res, method="CBF distributed", scope="along density, per robot").verdict == (
        claims.FAILS
    )
    assert only(res, method="CBF distributed", scope="along M, per robot").verdict == claims.HOLDS
    assert res.verdict == claims.FAILS  # both methods on both axes: one fails
    d = data(synthetic_run, {"apf-distributed": power(8.0, 1.25)}, noise=0.02)
    j = only(claims.claim_distributed_flat(d), method="APF distributed")
    assert j.estimate == pytest.approx(1.25, rel=0.05) and j.verdict == claims.INCONCLUSIVE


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


def test_claim_d_counts_only_the_solves_that_can_be_infeasible(
    synthetic_timing: Factory,
) -> None:
    """The relaxed solves (cbf-distributed, relax = quadratic: feasible by construction)
    are reported apart: even half of them 'infeasible' moves no verdict, and without hard
    solves there is nothing to judge."""
    df = synthetic_timing()
    relaxed = df["relax"] == "quadratic"
    df.loc[relaxed, "infeasible"] = df.loc[relaxed, "calls"] // 2
    res = claims.claim_infeasibility(df, None)
    assert res.verdict == claims.FAILS
    timed = _timed(res)
    hard = timed[timed["hard"]]
    assert set(hard["controller"]) == {"cbf-central"} and set(hard["relax"]) == {"none"}
    assert res.numbers["timed_solves"] == int(hard["solves"].sum())
    assert res.numbers["timed_infeasible"] == 0
    assert res.numbers["timed_relaxed_infeasible"] == int(
        df.loc[relaxed & (df["unit"] == "robot") & (df["view"] == "replay"), "infeasible"].sum()
    )
    assert timed.loc[~timed["hard"], "verdict"].isna().all()
    assert "Relaxed (apart)" in res.explanation
    only_relaxed = df[~(df["controller"] == "cbf-central")]
    assert claims.claim_infeasibility(only_relaxed, None).verdict == claims.INSUFFICIENT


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
