"""The project's confidence intervals (bench.intervals): t interval of a mean, Clopper-Pearson
interval of a share, against closed forms and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bench.intervals import clopper_pearson, t_interval


def test_t_interval_closed_form():
    x = [0.1, 0.3, 0.2, 0.5]
    mean, lo, hi, n = t_interval(x)
    half = stats.t.ppf(0.975, 3) * np.std(x, ddof=1) / 2.0
    assert n == 4 and mean == pytest.approx(0.275)
    assert (lo, hi) == (pytest.approx(0.275 - half), pytest.approx(0.275 + half))
    assert t_interval([2.0, 2.0, 2.0])[1:3] == (2.0, 2.0)
    one = t_interval([1.0, math.nan])
    assert one[0] == 1.0 and math.isnan(one[1]) and one[3] == 1
    assert math.isnan(t_interval([])[0])


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (3, 7), (1, 2), (0, 1)])
def test_clopper_pearson_matches_scipy(k, n):
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert clopper_pearson(10, 10)[0] == pytest.approx(0.025 ** (1 / 10), rel=1e-12)


def test_clopper_pearson_covers_a_known_share() -> None:
    """Seeded binomial draws: the 95 % interval covers the true share at least 95 % of the
    time (exact intervals are conservative), and matches closed forms at k = 0 and k = n."""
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
