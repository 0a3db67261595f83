"""Bootstrap intervals for the timing claims (METHODS.md 9): pure numpy, seeded.

A *point* is one method at one M in one unit: its timed values in one or more
passes (``repeat``s of the sweep), each value belonging to a recorded state. Its
statistic is the median of all its values. The resampling has two stages, so that
an interval covers both what varies within a pass and what drifts between passes:

1. passes: draw as many passes as there are, with replacement. The draw is shared
   by every point of one statistic (:class:`Resampler`): pass r of the APF and pass
   r of the CBF were measured in the same sweep, so a slow pass stays slow for both;
2. states: within each drawn pass, draw its states with replacement (a state's
   values stay together: the M calls of one distributed step are one cluster).

A draw's median is that of the pooled values of the drawn states, weighted by how
often each was drawn; it is computed on a grid of the pooled values' quantiles
(:data:`GRID` points; exact when there are fewer distinct values), with linear
interpolation of the weighted counts, so a draw costs one matrix product.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

DRAWS = 2000  # bootstrap draws per statistic
LEVEL = 0.95  # two-sided percentile interval
GRID = 512  # quantile grid of a draw's weighted median
SEED = 20211201  # fixed: the same data give the same interval

FloatArray = NDArray[np.float64]


class Resampler:
    """Draws shared by every point of one statistic (the pass stage).

    passes: the largest number of passes of any point; draws: bootstrap draws.
    """

    def __init__(self, passes: int, draws: int = DRAWS, seed: int = SEED) -> None:
        self.draws = int(draws)
        self.passes = max(1, int(passes))
        rng = np.random.default_rng(seed)
        self._pass_draws = rng.integers(0, self.passes, size=(self.draws, self.passes))

    def pass_draws(self, n: int) -> NDArray[np.int64]:
        """(draws, n) indices into a point's n passes: the shared draw when n is the
        largest number of passes, folded onto its own passes otherwise."""
        return self._pass_draws[:, :n] % n

    def medians(
        self, passes: Sequence[tuple[FloatArray, NDArray[np.int64]]], label: str
    ) -> FloatArray:
        """Bootstrap draws (``draws``,) of the median of a point.

        passes: per pass, its values and the state each belongs to; label: names the
        point (seeds its state stage, so draws do not depend on evaluation order).
        """
        clusters = []
        counts = []
        for values, state in passes:
            keep = np.isfinite(values)
            values, state = values[keep], state[keep]
            ids, inverse = np.unique(state, return_inverse=True)
            order = np.argsort(inverse, kind="stable")
            bounds = np.searchsorted(inverse[order], np.arange(len(ids) + 1))
            srt = values[order]
            clusters.append([np.sort(srt[a:b]) for a, b in zip(bounds, bounds[1:], strict=False)])
            counts.append(len(ids))
        if not any(counts):
            return np.full(self.draws, math.nan)
        flat = [c for per_pass in clusters for c in per_pass]
        offsets = np.cumsum([0, *counts])
        weights = self._weights(np.asarray(counts), offsets, len(flat), label)
        return weighted_medians(flat, weights)

    def _weights(
        self, counts: NDArray[np.int64], offsets: NDArray[np.int64], n: int, label: str
    ) -> FloatArray:
        """(draws, clusters) how often each state of each pass is drawn."""
        digest = hashlib.sha1(label.encode()).digest()
        rng = np.random.default_rng([SEED, int.from_bytes(digest[:8], "little")])
        passes = self.pass_draws(len(counts))
        b = self.draws
        w = np.zeros(b * n)
        rows = np.arange(b)
        for slot in range(passes.shape[1]):
            r = passes[:, slot]
            k = counts[r]
            kmax = int(k.max())
            pick = np.floor(rng.random((b, kmax)) * k[:, None]).astype(np.int64)
            valid = np.arange(kmax)[None, :] < k[:, None]
            cell = rows[:, None] * n + offsets[r][:, None] + pick
            w += np.bincount(cell[valid], minlength=b * n)
        return w.reshape(b, n)


def weighted_medians(clusters: list[FloatArray], weights: FloatArray) -> FloatArray:
    """Median of the pooled ``clusters`` (each sorted) under each row of ``weights``.

    With at most :data:`GRID` distinct values the grid is those values and the result
    is the weighted lower median; otherwise the grid is :data:`GRID` quantiles of the
    pooled values and the weighted counts are interpolated linearly between them.
    """
    pooled = np.concatenate(clusters)
    grid = np.unique(pooled)
    exact = len(grid) <= GRID
    if not exact:
        grid = np.unique(np.quantile(pooled, np.linspace(0.0, 1.0, GRID)))
    # below[c, g]: values of cluster c at or below grid[g]
    below = np.stack([np.searchsorted(c, grid, side="right") for c in clusters]).astype(float)
    sizes = np.asarray([len(c) for c in clusters], dtype=float)
    counts = weights @ below  # (draws, grid)
    half = 0.5 * (weights @ sizes)
    g = np.argmax(counts >= half[:, None] - 1e-9, axis=1)  # first grid point holding half
    out = grid[g].astype(float)
    if exact:
        return out
    inner = g > 0
    lo_c, hi_c = counts[inner, g[inner] - 1], counts[inner, g[inner]]
    frac = (half[inner] - lo_c) / np.maximum(hi_c - lo_c, 1e-300)
    out[inner] = grid[g[inner] - 1] + np.clip(frac, 0.0, 1.0) * (
        grid[g[inner]] - grid[g[inner] - 1]
    )
    return out


def interval(draws: FloatArray, level: float = LEVEL) -> tuple[float, float]:
    """Two-sided percentile interval of bootstrap ``draws`` (inf allowed; NaN if any NaN)."""
    if len(draws) == 0 or np.isnan(draws).any():
        return math.nan, math.nan
    tail = (1.0 - level) / 2.0
    lo = np.quantile(draws, tail, method="lower")
    hi = np.quantile(draws, 1.0 - tail, method="higher")
    return float(lo), float(hi)


def ratio(num: FloatArray, den: FloatArray) -> FloatArray:
    """num / den per draw, where a denominator <= 0 (the method added no time) gives
    +inf for a positive numerator and -inf otherwise: the ordering a threshold needs."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / den
    bad = ~(den > 0)
    out[bad] = np.where(num[bad] > 0, math.inf, -math.inf)
    out[np.isnan(num) | np.isnan(den)] = math.nan
    return out
