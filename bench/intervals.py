"""The project's two confidence intervals: :func:`t_interval` of a mean over seeds and
:func:`clopper_pearson` of a share (METHODS.md 6 and 9.d).

Both are two-sided at ``CONFIDENCE`` (95 %) unless told otherwise; both return NaN
bounds where the data cannot give an interval (fewer than two values, no trials).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

CONFIDENCE = 0.95


def t_interval(values: Any, confidence: float = CONFIDENCE) -> tuple[float, float, float, int]:
    """Mean and two-sided t interval of the mean: (mean, low, high, n), NaNs ignored.

    low = mean - t_{(1+c)/2, n-1} s / sqrt(n) with s the sample standard deviation
    (ddof 1): the interval for the mean over seeds if the per-seed figures are
    independent draws. NaN bounds for fewer than two values.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[~np.isnan(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan, math.nan, n
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    return mean, mean - half, mean + half, n


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided exact binomial interval [lo, hi] of a share k / n; (NaN, NaN) for n = 0.

    lo = Beta^-1(a/2; k, n - k + 1) (0 when k = 0), hi = Beta^-1(1 - a/2; k + 1, n - k)
    (1 when k = n), a = 1 - confidence: at least ``confidence`` coverage for any share
    (10 of 10 still allows a failure rate up to 31 %).
    """
    from scipy import stats

    if n <= 0:
        return math.nan, math.nan
    if not 0 <= k <= n:
        raise ValueError(f"a share needs 0 <= k <= n, got k={k}, n={n}")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi
