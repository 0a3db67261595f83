"""The first-timed check (bench.claims.first_timed, METHODS.md 5) on synthetic truths: no
effect, a planted one, a drift between passes that must not pass for one, one pass."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest

from bench.claims import first_timed

KEYS = ("apf-central", "cbf-central", "cbf-distributed")  # the series keys of the methods


def _run(
    synthetic_timing: Callable[..., pd.DataFrame],
    *,
    passes: int = 3,
    effect: float = 1.0,
    drift: float = 1.0,
    noise: float = 0.03,
    seed: int = 7,
) -> tuple[pd.DataFrame, dict[str, list[str]]]:
    """``passes`` passes of a synthetic series, the methods at each M in a random order;
    a method timed first at its M is ``effect`` x slower, pass r is ``drift``^r x slower,
    and every cell has its own lognormal noise."""
    rng = np.random.default_rng(seed)
    base = synthetic_timing(
        methods=("apf-central", "apf-distributed", "cbf-central", "cbf-distributed")
    )
    base = base[base["density"] == 1.0]
    orders: dict[str, list[str]] = {}
    frames = []
    for r in range(passes):
        df = base.copy()
        df["repeat"] = r
        key = df["controller"].map({"apf": "apf-central"}).fillna(df["controller"])
        scale = np.ones(len(df))
        for m in sorted(df["robots"].unique()):
            order = [KEYS[i] for i in rng.permutation(len(KEYS))]
            orders[f"pass {r} apf M={m}"] = order
            first = (df["robots"] == m).to_numpy() & (key == order[0]).to_numpy()
            scale[first] *= effect
        for cell in df.groupby(["controller", "robots"]).groups.values():
            scale[df.index.get_indexer(cell)] *= float(np.exp(rng.normal(0.0, noise)))
        df["median_us"] = df["median_us"] * scale * drift**r
        frames.append(df)
    return pd.concat(frames, ignore_index=True), orders


def test_no_effect_is_found_none(synthetic_timing: Callable[..., pd.DataFrame]) -> None:
    timing, orders = _run(synthetic_timing)
    got = first_timed.check(timing, orders)
    assert got.comparisons >= 10
    assert got.verdict == "no first-timed effect", got
    assert got.low < 1.0 < got.high
    assert "no first-timed effect" in got.sentence()


def test_a_planted_effect_is_found(synthetic_timing: Callable[..., pd.DataFrame]) -> None:
    timing, orders = _run(synthetic_timing, effect=1.5)
    got = first_timed.check(timing, orders)
    assert got.verdict == "a first-timed effect", got
    assert got.low < 1.5 < got.high and got.low > first_timed.MARGIN


@pytest.mark.parametrize("drift", [1.3, 1 / 1.3])
def test_a_drift_between_passes_is_not_an_effect(
    synthetic_timing: Callable[..., pd.DataFrame], drift: float
) -> None:
    """Every method slower in every later pass: first positions are random over passes, so
    the drift widens the interval but never reads as a first-timed effect."""
    timing, orders = _run(synthetic_timing, drift=drift, passes=2)
    got = first_timed.check(timing, orders)
    assert got.verdict != "a first-timed effect", got


def test_one_pass_or_no_order_is_not_judged(
    synthetic_timing: Callable[..., pd.DataFrame],
) -> None:
    timing, orders = _run(synthetic_timing, passes=1)
    assert first_timed.check(timing, orders).verdict == "not judged"
    timing, _ = _run(synthetic_timing)
    got = first_timed.from_bench(timing, {"timing": {}})
    assert got.comparisons == 0 and "not judged" in got.sentence()


def test_orders_of_another_family_are_not_read() -> None:
    orders = {"pass 0 apf M=5": ["a", "b"], "pass 1 cbf-central M=5": ["b", "a"], "junk": []}
    assert first_timed.positions(orders, "apf") == {(0, 5): ["a", "b"]}
