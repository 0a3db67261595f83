"""What the claims share (``bench.claims``): verdicts, thresholds, the result types and the
selection of the timing rows every claim compares (the methods compared:
``bench.claims.methods``).

The rules (which scenario, density and configuration; the thresholds and why) are
stated in the ``bench.claims`` docstring and in docs/METHODS.md section 9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from bench import defaults
from bench.claims.methods import Method, Pair
from bench.tables.schema import NA

HOLDS = "holds"
FAILS = "does not hold"
INCONCLUSIVE = "inconclusive"  # the interval straddles the threshold
TRIMMED = "inconclusive (trimmed)"  # judged on a pass or a range cut to fit a budget
INSUFFICIENT = "insufficient data"
MIXED = "mixed"  # a claim whose variants differ (the table says where)

# The reading of a judgement: the headline decides the claim, a second reading is shown
# beside it with its own threshold, context (a pairing of two implementations) never counts.
HEADLINE = "headline"
SECOND = "second reading"
CONTEXT = "context (mixed impl)"

# Thresholds, each named once (METHODS.md 9 says why these values), fixed before the data.
MUCH_FACTOR = 2.0  # (a) headline, "much higher speed": CBF time / APF time above this at every M
FASTER_FACTOR = 1.0  # (a) second reading, "faster": above this at every M
GROWTH_RATIO = 3.0  # (b) headline: CBF growth factor over the range / the APF's above this
ADDED_TIME_RATIO = 3.0  # (b) second reading: CBF adds this times the APF's time per robot
FLAT_FACTOR = 1.25  # (c) headline: per-robot time changes within (1/1.25, 1.25) = (0.8, 1.25)
LENIENT_FLAT_FACTOR = 2.0  # (c) second reading: within (1/2, 2)
NEIGHBOUR_SPAN = 4.0  # (c): the density axis should move neighbours per robot this much
INFEASIBLE_SHARE = 0.1  # (d)
# a run "used slack" when its max slack exceeds the solver tolerance (METHODS.md 9): a slack
# at its bound 0 is known only to the solver's feasibility tolerance (seen: up to 8e-8)
SLACK_USED = 1e-6

SCENARIO = defaults.SCALING_SCENARIO
VIEW = "replay"
CONFIG_COLUMNS = ("solver", "warm", "relax", "gamma_m", "gamma_t", "tol")
SECTION_COLUMNS = ("geometry_median_us", "build_median_us", "solve_median_us")
STATE_FAMILIES = defaults.STATE_FAMILIES


@dataclass
class Judgement:
    """One verdict of a claim on one variant (state family, pair form, mode or axis).

    statistic: what was computed, in words; estimate and [lo, hi]: its value and
    two-sided bootstrap interval (NaN when it has none); threshold: the condition
    for "holds", in words; basis: the range and the samples it rests on; reading:
    ``HEADLINE`` (decides the claim), ``SECOND`` or ``CONTEXT`` (shown beside); impl:
    the implementation compared (python, compiled; a mixed pairing is context).
    """

    claim: str
    scope: str
    states_from: str
    method: str
    statistic: str
    estimate: float
    lo: float
    hi: float
    threshold: str
    verdict: str
    basis: str = ""
    reading: str = HEADLINE
    impl: str = "python"


@dataclass
class ClaimResult:
    """One claim: its verdict, the numbers behind it and a paragraph explaining both."""

    key: str  # "a", "b", "c", "d"
    title: str  # the claim in a line
    paper: str  # the paper's own words
    verdict: str  # HOLDS, FAILS, INCONCLUSIVE, TRIMMED, MIXED or INSUFFICIENT
    explanation: str
    numbers: dict[str, Any] = field(default_factory=dict)
    table: pd.DataFrame | None = None  # per-M (or per-controller) figures behind the verdict
    judgements: list[Judgement] = field(default_factory=list)


def combine(verdicts: list[str]) -> str:
    """One verdict from several: theirs if they agree, else MIXED."""
    kinds = set(verdicts)
    if not kinds:
        return INSUFFICIENT
    if len(kinds) == 1:
        return verdicts[0]
    return MIXED


def conjunction(verdicts: list[str]) -> str:
    """The verdict of "every one of these holds": FAILS if one fails, HOLDS if all hold,
    else TRIMMED if one rests on trimmed data, else INCONCLUSIVE."""
    kinds = set(verdicts)
    if not kinds:
        return INSUFFICIENT
    if FAILS in kinds:
        return FAILS
    if kinds == {HOLDS}:
        return HOLDS
    return TRIMMED if TRIMMED in kinds else INCONCLUSIVE


def variant_verdicts(judgements: list[Judgement]) -> dict[tuple[str, str], str]:
    """Per variant (state family, implementation): the conjunction of its headline
    judgements (every mode, method, CBF form and axis the paper's sentence covers, so the
    strongest CBF configuration decides)."""
    groups: dict[tuple[str, str], list[str]] = {}
    for j in judgements:
        if j.reading == HEADLINE:
            groups.setdefault((j.states_from, j.impl), []).append(j.verdict)
    return {k: conjunction(v) for k, v in groups.items()}


def claim_verdict(judgements: list[Judgement]) -> str:
    """A claim's verdict: its variants' (:func:`variant_verdicts`) when they agree, else
    MIXED; INSUFFICIENT without a headline judgement."""
    return combine(list(variant_verdicts(judgements).values()))


def variants_text(judgements: list[Judgement]) -> str:
    """'python, states of apf: holds; compiled, states of apf: does not hold'."""
    return "; ".join(
        f"{impl}, states of {family}: {v}"
        for (family, impl), v in variant_verdicts(judgements).items()
    )


def three_way(lo: float, hi: float, holds_above: float) -> str:
    """HOLDS when the interval lies above ``holds_above``, FAILS when below, else
    INCONCLUSIVE (it straddles the threshold, or there is no interval)."""
    if math.isnan(lo) or math.isnan(hi):
        return INCONCLUSIVE
    if lo > holds_above:
        return HOLDS
    if hi < holds_above:
        return FAILS
    return INCONCLUSIVE


def reading_of(pair: Pair, reading: str = HEADLINE) -> str:
    """``reading``, or CONTEXT for a pairing of two implementations (METHODS.md 9)."""
    return reading if pair.like else CONTEXT


def within(lo: float, hi: float, factor: float) -> str:
    """HOLDS when [lo, hi] lies inside (1/factor, factor), FAILS when it lies wholly
    outside [1/factor, factor], else INCONCLUSIVE."""
    if math.isnan(lo) or math.isnan(hi):
        return INCONCLUSIVE
    if lo > 1.0 / factor and hi < factor:
        return HOLDS
    if lo > factor or hi < 1.0 / factor:
        return FAILS
    return INCONCLUSIVE


# -- row selection -------------------------------------------------------------------


def _defaults() -> dict[str, dict[str, Any]]:
    """Default configuration per controller (``controllers.defaults``), as table values."""
    from controllers import defaults as ctrl_defaults

    out: dict[str, dict[str, Any]] = {}
    for name, params in (
        ("cbf-central", ctrl_defaults.CBF_CENTRAL),
        ("cbf-distributed", ctrl_defaults.CBF_DISTRIBUTED),
    ):
        out[name] = {c: params.get(c) for c in ("solver", "relax", "gamma_m", "gamma_t", "tol")}
    return out


def density_key(s: pd.Series) -> pd.Series:
    """Density values with NaN as -1, so a missing density groups and compares."""
    return s.fillna(-1.0)


def main_scenario(df: pd.DataFrame) -> str | None:
    """``dense`` if the table has it, else the scenario with the most rows."""
    if df.empty:
        return None
    names = df["scenario"].value_counts()
    return SCENARIO if SCENARIO in names.index else str(names.index[0])


def main_density(df: pd.DataFrame) -> float | None:
    """The density measured at the most robot counts (NaN counts as a value)."""
    if df.empty:
        return None
    counts = df.assign(_d=density_key(df["density"])).groupby("_d")["robots"].nunique()
    best = counts[counts == counts.max()].index
    # ties: the density with the most rows
    rows = density_key(df["density"]).value_counts()
    d = float(max(best, key=lambda v: rows.get(v, 0)))
    return float("nan") if d == -1.0 else d


def _config_rank(cfg: pd.Series, want: dict[str, Any], n_m: int) -> tuple[Any, ...]:
    def match(col: str) -> int:
        value = want.get(col)
        if value is None:
            return 0
        have = cfg[col]
        if isinstance(value, float | int) and not isinstance(value, bool):
            try:
                return int(math.isclose(float(have), float(value), rel_tol=1e-9))
            except (TypeError, ValueError):
                return 0
        return int(str(have) == str(value))

    warm_rank = {"warm": 2, NA: 1, "cold": 0}.get(str(cfg["warm"]), 0)
    return (
        match("solver"),
        match("relax"),
        warm_rank,
        match("gamma_m"),
        match("gamma_t"),
        match("tol"),
        n_m,
    )


def default_rows(df: pd.DataFrame, controller: str) -> pd.DataFrame:
    """Rows of ``controller`` in its default configuration (see the ``bench.claims`` docstring)."""
    rows = df[df["controller"] == controller]
    if rows.empty:
        return rows
    want = _defaults().get(controller, {})
    keys = np.array(["|".join(map(str, k)) for k in rows[list(CONFIG_COLUMNS)].to_numpy()])
    robots = rows["robots"].to_numpy()
    best: tuple[Any, ...] | None = None
    best_key = ""
    for key in np.unique(keys):
        mask = keys == key
        first = rows.iloc[int(np.argmax(mask))]
        rank = _config_rank(first, want, len(np.unique(robots[mask])))
        if best is None or rank > best:
            best, best_key = rank, str(key)
    return rows[keys == best_key]


def config_of(rows: pd.DataFrame) -> dict[str, Any]:
    """The configuration columns of a one-configuration row set, for captions."""
    if rows.empty:
        return {}
    first = rows.iloc[0]
    return {c: first[c] for c in CONFIG_COLUMNS}


def method_rows(
    df: pd.DataFrame | None,
    method: Method,
    unit: str,
    *,
    view: str = VIEW,
    density: float | None | str = "main",
    states_from: str = defaults.REFERENCE_CONTROLLER,
) -> pd.DataFrame:
    """Every row (all repeats) of one method in one unit, view and state family.

    Main scenario; ``density="main"`` selects its main density (:func:`main_density`),
    ``None`` keeps every density. The method's pair form selects among cbf-central's
    rows (a table without that column's values: ``neighbours`` is the only form), its
    impl among the implementations (a table without the column: python only), its
    free check among cbf-distributed's (a table without the column: off).
    """
    if df is None or df.empty:
        return empty_like(df)
    scen = main_scenario(df)
    if isinstance(density, str) and density == "main":
        density = main_density(df[df["scenario"] == scen])
    rows = df[
        (df["controller"] == method.controller)
        & (df["scenario"] == scen)
        & (df["mode"] == method.mode)
        & (df["unit"] == unit)
        & (df["view"] == view)
        & (df["states_from"] == states_from)
    ]
    if method.pairs != NA:
        rows = rows[rows["pairs"].replace({NA: "neighbours"}) == method.pairs]
    if "impl" in rows:
        rows = rows[rows["impl"].replace({NA: "python"}) == method.impl]
    elif method.impl != "python":
        rows = rows.iloc[0:0]
    if "decompose" in rows:
        rows = rows[rows["decompose"] == method.decompose]
    elif method.decompose != NA:
        rows = rows.iloc[0:0]
    if method.config is not None:
        solver, warm = method.config
        rows = rows[(rows["solver"] == solver) & (rows["warm"] == warm)]
        rows = rows[rows["repeat"] >= method.from_pass]
    if "free_check" in rows:  # a table without the column: the free check off
        rows = rows[rows["free_check"] == method.free_check]
    elif method.free_check != NA:
        rows = rows.iloc[0:0]
    rows = default_rows(rows, method.controller)
    if density is not None:
        dk = density_key(rows["density"])
        target = -1.0 if (isinstance(density, float) and math.isnan(density)) else float(density)
        rows = rows[np.isclose(dk.to_numpy(dtype=float), target)]
    return rows.sort_values(["robots", "density", "repeat"]).reset_index(drop=True)


def empty_like(df: pd.DataFrame | None) -> pd.DataFrame:
    """An empty timing table (``df``'s columns if given)."""
    from bench.tables.schema import TIMING

    return TIMING.empty() if df is None else df.iloc[0:0]


def fmt_g(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, ``n/a`` when not finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a" if x is None or math.isnan(x) else ("inf" if x > 0 else "-inf")
    return f"{x:.{digits}g}"
