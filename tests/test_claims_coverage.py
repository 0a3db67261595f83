"""Do the claims' 95 % intervals cover the truth? A seeded Monte-Carlo (METHODS.md 9).

Synthetic points as a bench records them: K recorded states, each replayed in every
pass, a state effect (log sigma ``STATE``) that every pass of a state shares, a pass
effect that every state of one point's pass shares (the machine's speed while that pass
ran: log sigma ``PASS``, and with probability ``EPISODE_SHARE`` a slow episode of
``EPISODE_FACTOR``, as five runs of the bench on one machine showed), and call noise
(``CALL``). Every point's effects have one distribution, so a statistic's truth is that
of the times' population medians, whatever that distribution's median is. Each replicate
draws new states, passes and calls and computes the claims' own statistics and intervals
(``bench.claims``: states and passes resampled crossed, the APF and the CBF at one M
paired on their shared states and passes); the coverage is the share of replicates whose
interval holds the truth. METHODS.md 9 states the figures of :func:`coverage_text`, and
:func:`test_methods_states_the_measured_coverage` checks
that it states exactly these.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from bench.claims import bootstrap
from bench.claims.factors import smallest_factor
from bench.claims.flatness import change_factor
from bench.claims.increments import growth_ratio

REPLICATES = 400
STATES = 20  # K: half the bench's 40, the harder case for a cluster bootstrap
PASSES = 3
STATE, CALL, ROBOT = 0.3, 0.03, 0.1  # log sigmas: state effect, call noise, robot effect
PASS = 0.05  # log sigma of a point's pass effect
EPISODE_SHARE, EPISODE_FACTOR = 0.1, 1.7  # a pass of a point slowed down by 1.7x, 1 in 10
RHO = 0.5  # correlation of a state's effect on the APF and the CBF
CALLS = 4  # robot calls per state of the distributed points
DRAWS = 1000
ROBOTS = (5, 100, 5000)
APF = {m: 200.0 + 0.5 * m for m in ROBOTS}
CBF = {m: 3.0 * APF[m] for m in ROBOTS}  # a constant factor: every M ties for (a)'s minimum
DIST = {5: 8.0, 5000: 8.0 * 1.8}  # a distributed per-robot time rising 1.8x
METHODS = Path(__file__).resolve().parents[1] / "docs" / "METHODS.md"


def _passes(rng: np.random.Generator, t: float, state: np.ndarray, calls: int = 1) -> list:
    """Per pass, the values and states of a point whose states' effects are ``state``."""
    robot = ROBOT * rng.normal(size=(len(state), calls)) if calls > 1 else 0.0
    base = (state[:, None] + robot).ravel()
    ids = np.repeat(np.arange(len(state)), calls)
    out = []
    for _ in range(PASSES):
        shift = PASS * rng.normal() + math.log(EPISODE_FACTOR) * (rng.random() < EPISODE_SHARE)
        out.append((t * np.exp(base + shift + CALL * rng.normal(size=len(base))), ids))
    return out


def _row_draws(res: bootstrap.Resampler, passes: list, key: str) -> np.ndarray:
    """The table-alone draws of a point: its passes' medians and p5-p95 spreads."""
    meds = [float(np.median(v)) for v, _ in passes]
    p5, p95 = zip(*(np.percentile(v, [5, 95]) for v, _ in passes), strict=True)
    sigma = bootstrap.row_sigma(p5, p95, meds, STATES)
    return res.lognormal(float(np.median(meds)), sigma, STATES, key)


def _covers(lo: float, hi: float, truth: float) -> bool:
    return bool(lo <= truth <= hi)


@cache
def coverage() -> dict[str, float]:
    """The share of replicates covering the truth, per statistic (and interval form)."""
    hits = dict.fromkeys(
        ("ratio", "growth", "flatness", "smallest", "smallest_naive", "table_ratio"), 0
    )
    hits.update(table_growth=0, table_flatness=0)
    for rep in range(REPLICATES):
        rng = np.random.default_rng([7, rep])
        res = bootstrap.Resampler(PASSES, DRAWS)
        apf, cbf, rows_a, rows_c = {}, {}, {}, {}
        for m in ROBOTS:
            z1, z2 = rng.normal(size=STATES), rng.normal(size=STATES)
            pa = _passes(rng, APF[m], STATE * z1)
            pc = _passes(rng, CBF[m], STATE * (RHO * z1 + math.sqrt(1 - RHO**2) * z2))
            key = f"{rep}|{m}"  # the states key: both methods timed on these states
            apf[m], cbf[m] = res.medians(pa, key), res.medians(pc, key)
            rows_a[m], rows_c[m] = _row_draws(res, pa, f"a{key}"), _row_draws(res, pc, f"c{key}")
        dist = {}
        for m, t in DIST.items():
            passes = _passes(rng, t, STATE * rng.normal(size=STATES), CALLS)
            dist[m] = (res.medians(passes, f"{rep}|d{m}"), _row_draws(res, passes, f"d{rep}{m}"))
        m0, m1 = ROBOTS[0], ROBOTS[-1]
        per_m = np.stack([bootstrap.ratio(cbf[m], apf[m]) for m in ROBOTS])
        truth_growth = (CBF[m1] / CBF[m0]) / (APF[m1] / APF[m0])
        truth_flat = DIST[5000] / DIST[5]
        hits["ratio"] += _covers(*bootstrap.interval(per_m[0]), 3.0)
        hits["smallest"] += _covers(*smallest_factor(per_m), 3.0)
        hits["smallest_naive"] += _covers(*bootstrap.interval(per_m.min(axis=0)), 3.0)
        g = growth_ratio(cbf[m0], cbf[m1], apf[m0], apf[m1])
        hits["growth"] += _covers(*bootstrap.interval(g), truth_growth)
        f = change_factor(dist[5][0], dist[5000][0])
        hits["flatness"] += _covers(*bootstrap.interval(f), truth_flat)
        hits["table_ratio"] += _covers(
            *bootstrap.interval(bootstrap.ratio(rows_c[m0], rows_a[m0])), 3.0
        )
        g = growth_ratio(rows_c[m0], rows_c[m1], rows_a[m0], rows_a[m1])
        hits["table_growth"] += _covers(*bootstrap.interval(g), truth_growth)
        f = change_factor(dist[5][1], dist[5000][1])
        hits["table_flatness"] += _covers(*bootstrap.interval(f), truth_flat)
    return {k: v / REPLICATES for k, v in hits.items()}


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def coverage_text(cov: dict[str, float]) -> str:
    """The sentence METHODS.md 9 states (whitespace aside)."""
    return (
        f"Measured coverage of the nominal 95 % intervals ({REPLICATES} seeded replicates, "
        f"K = {STATES} states x {PASSES} passes, state effect sigma {STATE:g}, pass effect "
        f"sigma {PASS:g} with a {EPISODE_FACTOR:g}x slow pass of a point at probability "
        f"{EPISODE_SHARE:g}, call noise {CALL:g}, {DRAWS} draws; "
        "`tests/test_claims_coverage.py`): ratio "
        f"{_pct(cov['ratio'])}, growth factor ratio {_pct(cov['growth'])}, change factor "
        f"{_pct(cov['flatness'])}; (a)'s smallest factor over 3 tied M "
        f"{_pct(cov['smallest'])} in the conservative form, against "
        f"{_pct(cov['smallest_naive'])} for the percentile interval of the draws' minimum; "
        f"from the table alone (one row per pass): ratio {_pct(cov['table_ratio'])}, growth "
        f"factor ratio {_pct(cov['table_growth'])}, change factor "
        f"{_pct(cov['table_flatness'])}."
    )


@pytest.mark.parametrize("statistic", ["ratio", "growth", "flatness", "smallest"])
def test_intervals_cover_the_truth(statistic: str) -> None:
    assert coverage()[statistic] >= 0.93, coverage()


def test_the_naive_smallest_factor_interval_falls_short() -> None:
    """Why (a) uses the conservative form: with tied factors the percentile interval of
    the draws' minimum lies below the truth too often."""
    assert coverage()["smallest_naive"] < 0.93


def test_intervals_from_the_table_alone_cover_the_truth() -> None:
    cov = coverage()
    assert min(cov["table_ratio"], cov["table_growth"], cov["table_flatness"]) >= 0.93, cov


def test_methods_states_the_measured_coverage() -> None:
    text = " ".join(METHODS.read_text(encoding="utf-8").split())
    want = coverage_text(coverage())
    assert want in text, f"docs/METHODS.md 9 should state:\n{want}"


def test_repeating_the_same_states_does_not_narrow_the_interval() -> None:
    """Three passes over the same 20 states, whose effects dominate, give an interval
    about as wide as one pass (the former (pass, state) clusters: sqrt(3) narrower)."""
    rng = np.random.default_rng(11)
    state = STATE * rng.normal(size=STATES)
    passes = [(100 * np.exp(state + CALL * rng.normal(size=STATES)), np.arange(STATES))]
    passes += [(100 * np.exp(state + CALL * rng.normal(size=STATES)), np.arange(STATES))]
    passes += [(100 * np.exp(state + CALL * rng.normal(size=STATES)), np.arange(STATES))]
    res = bootstrap.Resampler(3, DRAWS)
    one = np.subtract(*bootstrap.interval(res.medians(passes[:1], "k")))
    three = np.subtract(*bootstrap.interval(res.medians(passes, "k")))
    assert three / one > 0.8
