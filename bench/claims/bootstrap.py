"""Bootstrap intervals for the timing claims (METHODS.md 9): pure numpy, seeded.

A *point* is one method at one M in one unit: its timed values in one or more
passes (``repeat``s of the sweep), each value belonging to a recorded state. Its
statistic is the median of all its values. Every pass replays the same K recorded
states, so the values fall into (state, pass) units, and states and passes are two
*crossed* sources of variation: a state is slow or fast in every pass, and a pass,
timed at one time, is slow or fast for every state (the machine's speed changes over
seconds; METHODS.md 9). The estimand is the median over the population of states the
run visits and of the machine's conditions while it runs. A draw resamples both
factors at once, independently:

1. states: draw K states with replacement;
2. passes: draw P - 1 passes (one if P = 1) with replacement, the same passes for
   every state;

and counts each (state, pass) unit as often as its state was drawn times its pass was
drawn. A unit's values stay together: the M robot calls of one distributed state in one
pass are one unit. Drawing the passes within each state instead (once per state) would
average a pass's effect over the states and leave it out of the interval. Why P - 1:
with few passes the spread of P values drawn with replacement understates the
variance of their mean by (P - 1) / P (a half at two passes); drawing P - 1
of them makes it unbiased (the variance of a mean of P - 1 values drawn from P is
s^2 / P, s^2 the passes' sample variance).

The draws of a point are seeded by its *states key* (state family, M, density,
view: which recorded states it was timed on), so two methods timed on the same
states (with the same layout of states and passes) get the same draws: the APF and
the CBF at one M are resampled as pairs, and whatever a state or a pass costs both
stays in both. Points on different states draw independently.

A draw's median is that of the pooled values of the drawn (state, pass) units,
weighted by how often each was drawn; it is computed on a grid of the pooled
values' quantiles (:data:`GRID` points; exact when there are fewer distinct
values), with linear interpolation of the weighted counts, so a draw costs one
matrix product.

A point resting on fewer than :data:`MIN_STATES` distinct states has no interval:
repeating one state's calls, however often, says nothing of the states not recorded.

Without raw samples (:meth:`Resampler.lognormal`) a point's draws come from its rows'
figures: the log of its median is normal with the standard error of a median of K
states, sqrt(pi / 2) sigma / sqrt(K), sigma the log spread of the calls from the
rows' 5th and 95th percentiles; every point draws independently.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

DRAWS = 2000  # bootstrap draws per statistic
LEVEL = 0.95  # two-sided percentile interval
GRID = 512  # quantile grid of a draw's weighted median
SEED = 20211201  # fixed: the same data give the same interval
MIN_STATES = 5  # fewer distinct states: no interval (one state's repeats say nothing of others)
CACHE = 8  # weight matrices kept (the APF and the CBF at one M ask in turn)
Z95 = 1.6448536269514722  # the standard normal's 95th percentile (p5..p95 spread)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def rng_for(key: str) -> np.random.Generator:
    """A generator seeded by ``key`` (and :data:`SEED`): draws do not depend on the order
    in which points are evaluated."""
    digest = hashlib.sha1(key.encode()).digest()
    return np.random.default_rng([SEED, int.from_bytes(digest[:8], "little")])


def picks(
    rng: np.random.Generator, sizes: IntArray, width: int
) -> tuple[IntArray, NDArray[np.bool_]]:
    """Per entry of ``sizes``, ``width`` indices drawn uniformly from 0..size-1 with
    replacement (floor(u * size), u uniform on [0, 1): every index equally likely), and
    which of the ``width`` slots are used (the first ``size``)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    u = rng.random((*sizes.shape, width), dtype=np.float32)
    top = np.maximum(sizes[..., None] - 1, 0)
    pick = np.minimum((u * sizes[..., None].astype(np.float32)).astype(np.int64), top)
    used = np.arange(width) < sizes[..., None]
    return pick, used


class Resampler:
    """The crossed draws (states x passes) of the points of a run (module docstring).

    passes: the largest number of passes of any point (reported); draws: bootstrap
    draws per point.
    """

    def __init__(self, passes: int, draws: int = DRAWS, seed: int = SEED) -> None:
        self.draws = int(draws)
        self.passes = max(1, int(passes))
        self.seed = int(seed)
        self._weights: dict[tuple[str, bytes], FloatArray] = {}

    def weights(self, unit_state: IntArray, unit_pass: IntArray, key: str) -> FloatArray:
        """(draws, units) how often each (state, pass) unit is drawn; ``unit_state`` and
        ``unit_pass``: the state and the pass of each unit. The states and the passes are
        drawn independently (module docstring); cached (the points timed on the same
        states ask for the same weights)."""
        memo = (key, unit_state.tobytes() + b"|" + unit_pass.tobytes())
        if memo not in self._weights:
            if len(self._weights) >= CACHE:
                self._weights.pop(next(iter(self._weights)))
            self._weights[memo] = self._draw_weights(unit_state, unit_pass, key)
        return self._weights[memo]

    def _draw_weights(self, unit_state: IntArray, unit_pass: IntArray, key: str) -> FloatArray:
        rng = rng_for(f"{self.seed}|{key}")
        states = _counts(rng, unit_state, self.draws)
        return states * _counts(rng, unit_pass, self.draws, fewer=1)

    def medians(self, passes: Sequence[tuple[FloatArray, IntArray]], key: str) -> FloatArray:
        """Bootstrap draws (``draws``,) of the median of a point.

        passes: per pass, its values and the state each belongs to; key: the point's
        states key (seeds its draws: points timed on the same states share them).
        """
        values, labels, unit_state, unit_pass = units_of(passes)
        if not len(values):
            return np.full(self.draws, math.nan)
        return pooled_medians(values, labels, self.weights(unit_state, unit_pass, key))

    def lognormal(self, estimate: float, sigma: float, states: int, key: str) -> FloatArray:
        """Draws of a point known only from its rows' figures (module docstring): its
        median ``estimate``, the log spread ``sigma`` of its calls, ``states`` K."""
        se = math.sqrt(math.pi / 2.0) * sigma / math.sqrt(max(int(states), 1))
        z = rng_for(f"{self.seed}|rows|{key}").standard_normal(self.draws)
        return estimate * np.exp(se * z)


def row_sigma(p5: ArrayLike, p95: ArrayLike, medians: ArrayLike, states: int) -> float:
    """The log spread of a point known only from its rows (one per pass; METHODS.md 9):
    sigma of the calls from each row's 5th and 95th percentiles (median over the rows),
    widened so that the standard error of the log median, sqrt(pi / 2) sigma / sqrt(K),
    also holds the variance of the passes' medians over the passes, var(log medians) /
    passes, scaled by (t / z)^2 (Student's t of passes - 1 degrees of freedom against the
    normal quantile, both at the interval's level: a variance from a few passes is itself
    uncertain); NaN without a spread."""
    lows, highs = np.asarray(p5, dtype=float), np.asarray(p95, dtype=float)
    sig = [log_spread(a, b) for a, b in zip(lows, highs, strict=True)]
    finite = [x for x in sig if math.isfinite(x)]
    if not finite:
        return math.nan
    sigma = float(np.median(finite))
    meds = np.asarray(medians, dtype=float)
    logs = np.log(meds[np.isfinite(meds) & (meds > 0)])
    if len(logs) < 2:
        return sigma
    from scipy import stats  # only here: importing it costs the CLI a third of a second

    tail = 0.5 + LEVEL / 2.0
    widen = (float(stats.t.ppf(tail, len(logs) - 1)) / float(stats.norm.ppf(tail))) ** 2
    extra = (2.0 / math.pi) * max(int(states), 1) * float(np.var(logs, ddof=1)) / len(logs)
    return math.sqrt(sigma**2 + widen * extra)


def log_spread(p5: float, p95: float) -> float:
    """The log-normal sigma whose 5th and 95th percentiles are ``p5`` and ``p95``."""
    if not (p5 > 0 and p95 >= p5):
        return math.nan
    return (math.log(p95) - math.log(p5)) / (2.0 * Z95)


def _counts(
    rng: np.random.Generator, unit_level: IntArray, draws: int, fewer: int = 0
) -> FloatArray:
    """(draws, units): per draw, how often the level of each unit (its state, or its pass)
    was drawn when n - ``fewer`` levels (at least one) of the n there are were drawn with
    replacement, each with probability 1 / n."""
    ids, level_of = np.unique(unit_level, return_inverse=True)
    n = len(ids)
    pick, _ = picks(rng, np.full(draws, n), max(n - fewer, 1))  # (draws, n - fewer)
    counts = np.bincount((np.arange(draws)[:, None] * n + pick).ravel(), minlength=draws * n)
    return counts.reshape(draws, n)[:, level_of].astype(float)


def units_of(
    passes: Sequence[tuple[FloatArray, IntArray]],
) -> tuple[FloatArray, IntArray, IntArray, IntArray]:
    """The finite values of a point's passes, the (state, pass) unit of each (numbered
    pass by pass, states ascending), and each unit's state and pass."""
    vals, labs, states, pass_of = [], [], [], []
    offset = 0
    for p, (values, state) in enumerate(passes):
        values, state = np.asarray(values, dtype=float), np.asarray(state, dtype=np.int64)
        keep = np.isfinite(values)
        ids, inverse = np.unique(state[keep], return_inverse=True)
        vals.append(values[keep])
        labs.append(inverse.astype(np.int64) + offset)
        states.append(ids.astype(np.int64))
        pass_of.append(np.full(len(ids), p, dtype=np.int64))
        offset += len(ids)
    if not vals:
        empty = np.zeros(0, dtype=np.int64)
        return np.zeros(0), empty, empty, empty
    return (
        np.concatenate(vals),
        np.concatenate(labs),
        np.concatenate(states),
        np.concatenate(pass_of),
    )


def weighted_medians(clusters: list[FloatArray], weights: FloatArray) -> FloatArray:
    """Median of the pooled ``clusters`` under each row of ``weights`` (:func:`pooled_medians`)."""
    labels = np.repeat(np.arange(len(clusters)), [len(c) for c in clusters])
    return pooled_medians(np.concatenate(clusters), labels, weights)


def pooled_medians(values: FloatArray, labels: IntArray, weights: FloatArray) -> FloatArray:
    """Median of ``values`` (of units ``labels``) with each unit counted as often as each
    row of ``weights`` (draws, units) says.

    With at most :data:`GRID` distinct values the grid is those values and the result
    is the weighted lower median; otherwise the grid is :data:`GRID` quantiles of the
    pooled values and the weighted counts are interpolated linearly between them.
    """
    grid = np.unique(values)
    exact = len(grid) <= GRID
    if not exact:
        grid = np.unique(np.quantile(values, np.linspace(0.0, 1.0, GRID)))
    n_units = weights.shape[1]
    # below[c, g]: values of unit c at or below grid[g]
    at = np.searchsorted(grid, values, side="left")
    width = len(grid) + 1
    hist = np.bincount(labels * width + at, minlength=n_units * width)
    below = np.cumsum(hist.reshape(n_units, width)[:, :-1], axis=1).astype(float)
    sizes = np.bincount(labels, minlength=n_units).astype(float)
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


def smallest_interval(per_point: FloatArray, level: float = LEVEL) -> tuple[float, float]:
    """A conservative interval of the smallest of n quantities from their draws
    (``per_point``: (n, draws)): each one's percentile interval at level 1 - (1 - level) / n
    (Bonferroni), then [min of the lower bounds, min of the upper bounds]. It covers the
    smallest true value with probability at least ``level`` whatever the others are; the
    percentile interval of the draws' minimum does not (METHODS.md 9, claim (a))."""
    per_point = np.atleast_2d(np.asarray(per_point, dtype=float))
    n = len(per_point)
    each = 1.0 - (1.0 - level) / n
    bounds = [interval(d, each) for d in per_point]
    if any(math.isnan(lo) for lo, _ in bounds):
        return math.nan, math.nan
    return min(lo for lo, _ in bounds), min(hi for _, hi in bounds)
