"""The paper's calculation-speed claims (section V-C, Fig. TimeCompare), computed from data.

The paper states, around Fig. TimeCompare:

(a) "our method possesses a much higher calculation speed than the CBF method
    whether centralized or distributed";
(b) "for the centralized version, the calculation time of the CBF method will
    increase rapidly when the number of robots increases, while the calculation
    time of our method only increases just a little";
(c) "for the distributed version, the calculation time of both methods are
    limitedly affected by the increase of robots' number";
(d) and explains (b) by "inequality constraints of the CBF method may become
    contradictory, which leads to no solution to the QP problem".

Each ``claim_*`` function takes the timing table (``bench.schema.TIMING``; (d)
also the safety table) and returns a :class:`ClaimResult`: a verdict
(``"holds"``, ``"does not hold"`` or ``"insufficient data"``), the numbers
behind it (a dict and a small table) and a one-paragraph explanation. A claim
that does not hold on the data is reported as not holding.

Which rows are compared (:func:`series`)
    The ``replay`` view (every controller timed on the same recorded states,
    SPEC 5) of the ``dense`` scenario at its *main density* (the density value
    measured at the most robot counts; the other densities at a fixed M are the
    density variation of claim (c)). Per controller, one configuration: the
    default solver, relaxation, gains and tolerance of ``controllers.defaults``,
    warm-started where the table has both warm and cold cells; if the default
    is absent, the configuration measured at the most robot counts.

The four methods are APF centralized (``apf``, mode centralized), APF
distributed (``apf``, mode distributed), CBF centralized (``cbf-central``) and
CBF distributed (``cbf-distributed``). Units follow SPEC 5: *per step* is the
time one control step takes (centralized: the call for all robots;
distributed: the slowest robot's call, each robot on its own processor), *per
robot* is the per-step time / M (centralized) or one robot's call
(distributed).

Thresholds (module constants, stated in the report):

- ``FLOOR_FACTOR`` = 2: the fixed-overhead floor of a method is its time at the
  smallest common M; a method has left its floor at the first M from which its
  median per step stays at least twice that. Below that M, more than half of a call
  could be fixed overhead (interpreter, solver set-up), which dilutes a slope.
- ``MUCH_FASTER_SLOPE`` = 0.3: "grows much faster" means the CBF's log-log
  slope exceeds the APF's by more than 0.3; over a tenfold range of M that is
  a factor 10**0.3 = 2 more growth.
- ``FLAT_SLOPE`` = 0.15: "nearly flat" means |slope| < 0.15; over a tenfold
  range of M the time changes by less than 10**0.15 = 1.41x.
- ``MIN_POINTS`` = 3: a slope is fitted on at least three robot counts.
- ``INFEASIBLE_SHARE`` = 0.1: the infeasibility explanation of (d) could
  account for the CBF's cost only if at least 10 % of its timed solves were
  infeasible (each one costs a second, relaxed solve).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from bench.schema import NA

HOLDS = "holds"
FAILS = "does not hold"
INSUFFICIENT = "insufficient data"

FLOOR_FACTOR = 2.0
MUCH_FASTER_SLOPE = 0.3
FLAT_SLOPE = 0.15
MIN_POINTS = 3
INFEASIBLE_SHARE = 0.1
SLACK_USED = 1e-9  # a run "used slack" when its max slack exceeds this (solver round-off)
ON_LIMIT_M = 1e-6  # a run "rode a limit" when a min margin is below this (bench.metrics tolerance)

SCENARIO = "dense"
VIEW = "replay"
CONFIG_COLUMNS = ("solver", "warm", "relax", "gamma_m", "gamma_t", "tol")
ALGORITHMIC_COLUMNS = ("geometry_median_us", "build_median_us", "solve_median_us")


@dataclass(frozen=True)
class Method:
    """One curve of Fig. TimeCompare: a controller in one call mode."""

    key: str
    label: str
    controller: str
    mode: str


APF_CENTRAL = Method("apf-central", "APF centralized", "apf", "centralized")
APF_DISTRIBUTED = Method("apf-distributed", "APF distributed", "apf", "distributed")
CBF_CENTRAL = Method("cbf-central", "CBF centralized", "cbf-central", "centralized")
CBF_DISTRIBUTED = Method("cbf-distributed", "CBF distributed", "cbf-distributed", "distributed")
METHODS = (APF_CENTRAL, APF_DISTRIBUTED, CBF_CENTRAL, CBF_DISTRIBUTED)


@dataclass
class ClaimResult:
    """One claim: its verdict, the numbers behind it and a paragraph explaining both."""

    key: str  # "a", "b", "c", "d"
    title: str  # the claim in a line
    paper: str  # the paper's own words
    verdict: str  # HOLDS, FAILS or INSUFFICIENT
    explanation: str
    numbers: dict[str, Any] = field(default_factory=dict)
    table: pd.DataFrame | None = None  # per-M (or per-controller) figures behind the verdict


# -- row selection -------------------------------------------------------------------


def _defaults() -> dict[str, dict[str, Any]]:
    """Default configuration per controller (``controllers.defaults``), as table values."""
    try:
        from controllers import defaults
    except ImportError:  # pragma: no cover - the package is always there in practice
        return {}
    out: dict[str, dict[str, Any]] = {}
    for name, params in (
        ("cbf-central", getattr(defaults, "CBF_CENTRAL", {})),
        ("cbf-distributed", getattr(defaults, "CBF_DISTRIBUTED", {})),
    ):
        out[name] = {
            "solver": params.get("solver"),
            "relax": params.get("relax"),
            "gamma_m": params.get("gamma_m"),
            "gamma_t": params.get("gamma_t"),
            "tol": params.get("tol"),
        }
    return out


def _density_key(s: pd.Series) -> pd.Series:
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
    counts = df.assign(_d=_density_key(df["density"])).groupby("_d")["robots"].nunique()
    best = counts[counts == counts.max()].index
    # ties: the density with the most rows
    rows = _density_key(df["density"]).value_counts()
    d = float(max(best, key=lambda v: rows.get(v, 0)))
    return float("nan") if d == -1.0 else d


def _config_rank(cfg: pd.Series, defaults: dict[str, Any], n_m: int) -> tuple[Any, ...]:
    def match(col: str) -> int:
        want = defaults.get(col)
        if want is None:
            return 0
        have = cfg[col]
        if isinstance(want, float | int) and not isinstance(want, bool):
            try:
                return int(math.isclose(float(have), float(want), rel_tol=1e-9))
            except (TypeError, ValueError):
                return 0
        return int(str(have) == str(want))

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
    """Rows of ``controller`` in its default configuration (see the module docstring)."""
    rows = df[df["controller"] == controller]
    if rows.empty:
        return rows
    defaults = _defaults().get(controller, {})
    cfg_cols = list(CONFIG_COLUMNS)
    keyed = rows.assign(**{f"_k_{c}": rows[c].astype(object).map(str) for c in cfg_cols})
    kcols = [f"_k_{c}" for c in cfg_cols]
    best: tuple[Any, ...] | None = None
    best_keys: tuple[str, ...] | None = None
    for keys, grp in keyed.groupby(kcols, sort=True):
        rank = _config_rank(grp.iloc[0], defaults, int(grp["robots"].nunique()))
        if best is None or rank > best:
            best, best_keys = rank, tuple(str(k) for k in keys)
    assert best_keys is not None
    mask = np.ones(len(keyed), dtype=bool)
    for col, k in zip(kcols, best_keys, strict=True):
        mask &= (keyed[col] == k).to_numpy()
    return rows[mask]


def config_of(rows: pd.DataFrame) -> dict[str, Any]:
    """The configuration columns of a one-configuration row set, for captions."""
    if rows.empty:
        return {}
    first = rows.iloc[0]
    return {c: first[c] for c in CONFIG_COLUMNS}


def series(
    df: pd.DataFrame,
    method: Method,
    unit: str,
    *,
    view: str = VIEW,
    density: float | None | str = "main",
) -> pd.DataFrame:
    """One method's rows for one unit and view, one row per robot count, sorted by M.

    ``density="main"`` selects the main density (:func:`main_density`) of the main
    scenario; ``None`` keeps every density (then several rows may share an M).
    """
    if df is None or df.empty:
        return _empty_like(df)
    scen = main_scenario(df)
    base = df[df["scenario"] == scen]
    if isinstance(density, str) and density == "main":
        density = main_density(base)
    rows = default_rows(base, method.controller)
    rows = rows[(rows["mode"] == method.mode) & (rows["unit"] == unit) & (rows["view"] == view)]
    if density is not None:
        dk = _density_key(rows["density"])
        target = -1.0 if (isinstance(density, float) and math.isnan(density)) else float(density)
        rows = rows[np.isclose(dk.to_numpy(dtype=float), target)]
        rows = rows.drop_duplicates(subset=["robots"], keep="last")
    return rows.sort_values(["robots", "density"]).reset_index(drop=True)


def _empty_like(df: pd.DataFrame | None) -> pd.DataFrame:
    from bench.schema import TIMING

    return TIMING.empty() if df is None else df.iloc[0:0]


def algorithmic_us(rows: pd.DataFrame) -> pd.Series:
    """Geometry + build + solve medians [us] per row: the call without interpreter overhead.

    This is the work each controller reports itself (``CallInfo``): tube queries,
    rows or APF terms, and the solver's own time; ``overhead`` (argument checks,
    glue, allocation outside the timed sections) is left out. It is a sum of
    medians, not the median of sums; a missing part (the APF has no solve) counts 0.
    """
    parts = rows[list(ALGORITHMIC_COLUMNS)].to_numpy(dtype=float)
    total = np.nansum(parts, axis=1)
    total[np.all(np.isnan(parts), axis=1)] = np.nan
    return pd.Series(total, index=rows.index)


def fit_slope(m: Any, t: Any) -> tuple[float, float]:
    """Least-squares slope of log t vs log M, and its standard error (NaN under 3 points)."""
    x = np.log(np.asarray(m, dtype=float))
    y = np.log(np.asarray(t, dtype=float))
    if len(x) < 2:
        return float("nan"), float("nan")
    coef, res, *_ = np.polyfit(x, y, 1, full=True)
    slope = float(coef[0])
    if len(x) < 3:
        return slope, float("nan")
    resid = y - np.polyval(coef, x)
    s2 = float(resid @ resid) / (len(x) - 2)
    se = math.sqrt(s2 / float(((x - x.mean()) ** 2).sum()))
    return slope, se


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def _slope(x: float) -> str:
    """A slope to two decimals ('1.40', '0.00')."""
    if not math.isfinite(x):
        return "n/a"
    return f"{x + 0.0:.2f}".replace("-0.00", "0.00")


def _span(lo: float, hi: float) -> str:
    """'5x' or '5.12-69x'."""
    a, b = _fmt(lo), _fmt(hi)
    return f"{a}x" if a == b else f"{a}-{b}x"


def _range_text(ms: list[int]) -> str:
    return f"M = {ms[0]}..{ms[-1]} ({len(ms)} values: {', '.join(str(m) for m in ms)})"


# -- claim (a) ------------------------------------------------------------------------

_PAIRS = (
    ("centralized", APF_CENTRAL, CBF_CENTRAL),
    ("distributed", APF_DISTRIBUTED, CBF_DISTRIBUTED),
)
PRIMARY_UNIT = {"centralized": "step", "distributed": "robot"}


def claim_apf_faster(df: pd.DataFrame) -> ClaimResult:
    """(a) APF is faster than CBF, centralized and distributed, at every common M.

    Factor = CBF time / APF time at each robot count measured for both, for both
    units (per step and per robot), on the total median and on the algorithmic
    part (:func:`algorithmic_us`). The verdict uses each mode's own unit
    (``PRIMARY_UNIT``): per step for centralized (the one call; per robot is the
    same ratio), per robot for distributed (what each robot's processor computes).
    The distributed per-step figure, the slowest of M robot calls at a state, is
    in the table but not in the verdict: a maximum over M calls picks up every
    scheduler preemption (a time slice of milliseconds on a shared machine), so it
    measures the machine's load more than the controller. Holds when every
    verdict factor exceeds 1 in both modes; does not hold when any is <= 1;
    insufficient data when a mode has no common M (and no mode fails).
    """
    title = "APF is faster than CBF, both centralized and distributed"
    paper = (
        "our method possesses a much higher calculation speed than the CBF method "
        "whether centralized or distributed"
    )
    rows: list[dict[str, Any]] = []
    missing: list[str] = []
    for mode, apf_m, cbf_m in _PAIRS:
        found = False
        for unit in ("step", "robot"):
            primary = unit == PRIMARY_UNIT[mode]
            a = series(df, apf_m, unit).set_index("robots")
            c = series(df, cbf_m, unit).set_index("robots")
            common = sorted(set(a.index) & set(c.index))
            if not common:
                continue
            found = found or primary
            a_alg, c_alg = algorithmic_us(a), algorithmic_us(c)
            for m in common:
                rows.append(
                    {
                        "mode": mode,
                        "unit": unit,
                        "robots": int(m),
                        "apf_us": float(a.at[m, "median_us"]),
                        "cbf_us": float(c.at[m, "median_us"]),
                        "factor": float(c.at[m, "median_us"] / a.at[m, "median_us"]),
                        "apf_alg_us": float(a_alg.at[m]),
                        "cbf_alg_us": float(c_alg.at[m]),
                        "factor_alg": float(c_alg.at[m] / a_alg.at[m]),
                        "primary": primary,
                    }
                )
        if not found:
            missing.append(mode)
    table = pd.DataFrame(
        rows,
        columns=[
            "mode", "unit", "robots", "apf_us", "cbf_us", "factor",
            "apf_alg_us", "cbf_alg_us", "factor_alg", "primary",
        ],
    )  # fmt: skip
    numbers: dict[str, Any] = {"units": dict(PRIMARY_UNIT)}
    verdict_rows = table[table["primary"].astype(bool)]
    for mode in ("centralized", "distributed"):
        sub = verdict_rows[verdict_rows["mode"] == mode]
        if sub.empty:
            continue
        numbers[f"{mode}_factor_min"] = float(sub["factor"].min())
        numbers[f"{mode}_factor_max"] = float(sub["factor"].max())
        numbers[f"{mode}_factor_alg_min"] = float(sub["factor_alg"].min())
        numbers[f"{mode}_factor_alg_max"] = float(sub["factor_alg"].max())
        numbers[f"{mode}_robots"] = sorted(int(m) for m in sub["robots"].unique())
    failing_total = verdict_rows[~(verdict_rows["factor"] > 1.0)]
    failing_alg = verdict_rows[
        verdict_rows["factor_alg"].notna() & ~(verdict_rows["factor_alg"] > 1.0)
    ]
    parts = []
    for mode in ("centralized", "distributed"):
        if f"{mode}_factor_min" in numbers:
            ms = numbers[f"{mode}_robots"]
            total = _span(numbers[f"{mode}_factor_min"], numbers[f"{mode}_factor_max"])
            alg = _span(numbers[f"{mode}_factor_alg_min"], numbers[f"{mode}_factor_alg_max"])
            parts.append(
                f"{mode} (per {PRIMARY_UNIT[mode]}), CBF/APF = {total} on the total median and "
                f"{alg} on the algorithmic part over M = {ms[0]}..{ms[-1]}"
            )
    summary = "; ".join(parts)
    if not failing_total.empty or not failing_alg.empty:
        verdict = FAILS
        bad = pd.concat([failing_total, failing_alg]).drop_duplicates()
        where = ", ".join(
            f"{r.mode} per {r.unit} at M = {r.robots} (total {_fmt(r.factor)}x, "
            f"algorithmic {_fmt(r.factor_alg)}x)"
            for r in bad.itertuples()
        )
        explanation = (
            f"Does not hold: the CBF is as fast as or faster than the APF at {where}. "
            f"Over all common robot counts, {summary}."
        )
    elif missing:
        verdict = INSUFFICIENT
        explanation = (
            f"No robot count was measured for both APF and CBF in the {' and '.join(missing)} "
            "mode, so the claim cannot be checked there."
        )
        if summary:
            explanation += f" Where it can: {summary}."
    else:
        verdict = HOLDS
        explanation = (
            f"The APF is faster at every robot count measured for both, on the total time and "
            f"on the algorithmic part alone (geometry + build + solve, without interpreter "
            f"overhead): {summary}."
        )
    other = table[(table["mode"] == "distributed") & ~table["primary"].astype(bool)]
    if not other.empty:
        explanation += (
            f" The distributed per-step factor (slowest of M robot calls at a state; "
            f"{_span(float(other['factor'].min()), float(other['factor'].max()))}) is in the "
            "table but not in the verdict: a maximum over M calls picks up scheduler "
            "preemptions on a shared machine."
        )
    return ClaimResult("a", title, paper, verdict, explanation, numbers, table)


# -- claim (b) ------------------------------------------------------------------------


def fit_range(curves: dict[str, pd.Series]) -> tuple[list[int], dict[str, int | None]]:
    """The common range of M above the fixed-overhead floor, for slope fits.

    ``curves`` maps a method to its median per step [us] indexed by M. On the
    robot counts common to all methods, each method's floor M is the first M from
    which its time stays at least ``FLOOR_FACTOR`` times its time at the smallest
    common M (so one noisy point does not end the floor; None if it never gets
    there: that method is overhead-bound over the whole common range). The range
    starts at the largest floor M of the methods that left their floor (or at the
    smallest common M if none did) and ends at the largest common M; if that
    leaves fewer than ``MIN_POINTS`` counts, it is extended down to the
    ``MIN_POINTS`` largest common counts. The same rule is applied to every method
    and all are fitted on the same range.
    """
    common = sorted(set.intersection(*(set(c.index) for c in curves.values())))
    floors: dict[str, int | None] = {}
    if not common:
        return [], {k: None for k in curves}
    for key, c in curves.items():
        t0 = float(c.loc[common[0]])
        above = [float(c.loc[m]) >= FLOOR_FACTOR * t0 for m in common]
        # the first M from which every larger M stays above (one noisy point does not count)
        first = next((i for i in range(len(common)) if all(above[i:])), None)
        floors[key] = int(common[first]) if first is not None else None
    reached = [f for f in floors.values() if f is not None]
    lo = max(reached) if reached else common[0]
    rng = [int(m) for m in common if m >= lo]
    if len(rng) < MIN_POINTS:
        rng = [int(m) for m in common[-MIN_POINTS:]]
    return rng, floors


def claim_central_growth(df: pd.DataFrame) -> ClaimResult:
    """(b) Centralized CBF time per step grows much faster with M than centralized APF.

    Slopes of log(median per step) vs log(M), least squares, over the common range
    of :func:`fit_range`. Holds when slope(CBF) - slope(APF) > ``MUCH_FASTER_SLOPE``.
    """
    title = "Centralized CBF time grows much faster with M than centralized APF"
    paper = (
        "for the centralized version, the calculation time of the CBF method will increase "
        "rapidly when the number of robots increases, while the calculation time of our "
        "method only increases just a little"
    )
    a = series(df, APF_CENTRAL, "step").set_index("robots")["median_us"]
    c = series(df, CBF_CENTRAL, "step").set_index("robots")["median_us"]
    curves = {"apf": a, "cbf": c}
    if a.empty or c.empty:
        return ClaimResult(
            "b", title, paper, INSUFFICIENT,
            "The table lacks centralized APF or centralized CBF timings (per step, replay view).",
        )  # fmt: skip
    rng, floors = fit_range(curves)
    if len(rng) < MIN_POINTS:
        return ClaimResult(
            "b", title, paper, INSUFFICIENT,
            f"Centralized APF and CBF share only {len(rng)} robot count(s); a slope needs "
            f"at least {MIN_POINTS}.",
            {"robots": rng},
        )  # fmt: skip
    sa, sea = fit_slope(rng, a.loc[rng])
    sc, sec = fit_slope(rng, c.loc[rng])
    diff = sc - sa
    common = sorted(int(m) for m in set(a.index) & set(c.index))
    sa_all, _ = fit_slope(common, a.loc[common])
    sc_all, _ = fit_slope(common, c.loc[common])
    table = pd.DataFrame(
        {"robots": rng, "apf_us": a.loc[rng].to_numpy(), "cbf_us": c.loc[rng].to_numpy()}
    )
    numbers: dict[str, Any] = {
        "slope_apf": sa,
        "slope_apf_se": sea,
        "slope_cbf": sc,
        "slope_cbf_se": sec,
        "slope_difference": diff,
        "threshold": MUCH_FASTER_SLOPE,
        "robots": rng,
        "floor_apf": floors["apf"],
        "floor_cbf": floors["cbf"],
        "growth_apf": float(a.loc[rng[-1]] / a.loc[rng[0]]),
        "growth_cbf": float(c.loc[rng[-1]] / c.loc[rng[0]]),
        "robots_all": common,
        "slope_apf_all": sa_all,
        "slope_cbf_all": sc_all,
        "growth_apf_all": float(a.loc[common[-1]] / a.loc[common[0]]),
        "growth_cbf_all": float(c.loc[common[-1]] / c.loc[common[0]]),
    }

    def floor_text(name: str, f: int | None) -> str:
        if f is None:
            return f"{name} stays within {FLOOR_FACTOR:g}x of its smallest-M time"
        return f"{name} leaves its floor at M = {f}"

    basis = (
        f"Fitted on {_range_text(rng)}, common to both and above the fixed-overhead floor "
        f"({floor_text('APF', floors['apf'])}, {floor_text('CBF', floors['cbf'])}): "
        f"slope CBF = {_slope(sc)} (time x{_fmt(numbers['growth_cbf'])} over the range), "
        f"slope APF = {_slope(sa)} (x{_fmt(numbers['growth_apf'])}), difference {_slope(diff)} "
        f"against the threshold {MUCH_FASTER_SLOPE}."
    )
    se_diff = math.hypot(sea, sec) if math.isfinite(sea) and math.isfinite(sec) else math.nan
    numbers["slope_difference_se"] = se_diff
    fragile = math.isfinite(se_diff) and abs(diff - MUCH_FASTER_SLOPE) < se_diff
    numbers["fragile"] = fragile
    if fragile:
        basis += (
            f" The difference is within one standard error (± {_slope(se_diff)}) of the "
            "threshold: this verdict could flip with measurement noise."
        )
    context = (
        f" Over all common M ({common[0]}..{common[-1]}, floor included) the CBF's time grows "
        f"x{_fmt(numbers['growth_cbf_all'])} (slope {_slope(sc_all)}) and the APF's "
        f"x{_fmt(numbers['growth_apf_all'])} (slope {_slope(sa_all)})"
    )
    if diff > MUCH_FASTER_SLOPE:
        verdict = HOLDS
        explanation = f"{basis} The CBF's time grows markedly faster than the APF's.{context}."
    else:
        verdict = FAILS
        explanation = (
            f"{basis} The CBF's time does not grow much faster than the APF's over this range."
            f"{context}"
            + (
                f" (difference {_slope(sc_all - sa_all)}): the verdict rests on leaving out "
                "the fixed-overhead floor, as SPEC 5 asks, since below it a method's time "
                "hardly depends on M."
                if sc_all - sa_all > MUCH_FASTER_SLOPE
                else "; the CBF does not grow much faster there either."
            )
        )
    return ClaimResult("b", title, paper, verdict, explanation, numbers, table)


# -- claim (c) ------------------------------------------------------------------------


def density_effect(df: pd.DataFrame, method: Method) -> dict[str, Any] | None:
    """Per-robot time at the densest vs the sparsest density, at the M with most densities."""
    rows = series(df, method, "robot", density=None)
    if rows.empty:
        return None
    per_m = rows.assign(_d=_density_key(rows["density"])).groupby("robots")["_d"].nunique()
    per_m = per_m[per_m >= 2]
    if per_m.empty:
        return None
    m = int(per_m[per_m == per_m.max()].index.max())
    at = rows[rows["robots"] == m].dropna(subset=["density"]).sort_values("density")
    if len(at) < 2:
        return None
    lo, hi = at.iloc[0], at.iloc[-1]
    return {
        "robots": m,
        "densities": [float(d) for d in at["density"]],
        "median_us": [float(t) for t in at["median_us"]],
        "sparse_density": float(lo["density"]),
        "dense_density": float(hi["density"]),
        "ratio": float(hi["median_us"] / lo["median_us"]),
    }


def claim_distributed_flat(df: pd.DataFrame) -> ClaimResult:
    """(c) Distributed per-robot times are nearly flat in M.

    Slopes of log(per-robot median) vs log(M) for APF distributed and CBF
    distributed over the robot counts common to both (all of them: a fixed
    overhead is part of what each robot pays, so there is no floor here); each
    method's slope over all its own counts is reported too. Holds when both
    common-range slopes satisfy |slope| < ``FLAT_SLOPE``. The density variation
    (:func:`density_effect`) is reported beside the verdict: the ``dense`` family
    keeps neighbours per robot constant by construction, so flatness in M says
    nothing about density.
    """
    title = "Distributed per-robot times are nearly flat in M"
    paper = (
        "for the distributed version, the calculation time of both methods are limitedly "
        "affected by the increase of robots' number"
    )
    a = series(df, APF_DISTRIBUTED, "robot").set_index("robots")["median_us"]
    c = series(df, CBF_DISTRIBUTED, "robot").set_index("robots")["median_us"]
    dens = {
        "apf": density_effect(df, APF_DISTRIBUTED),
        "cbf": density_effect(df, CBF_DISTRIBUTED),
    }
    dens_parts = []
    for name, label in (("apf", "APF"), ("cbf", "CBF")):
        d = dens[name]
        if d is not None:
            dens_parts.append(
                f"{label} x{_fmt(d['ratio'])} from density {_fmt(d['sparse_density'])} to "
                f"{_fmt(d['dense_density'])} at M = {d['robots']}"
            )
    dens_text = (
        "Density at fixed M (per-robot time, densest / sparsest): " + "; ".join(dens_parts) + "."
        if dens_parts
        else "No density variation at a fixed M was measured."
    )
    numbers: dict[str, Any] = {"threshold": FLAT_SLOPE, "density": dens}
    if a.empty or c.empty:
        return ClaimResult(
            "c", title, paper, INSUFFICIENT,
            "The table lacks distributed APF or distributed CBF per-robot timings. " + dens_text,
            numbers,
        )  # fmt: skip
    common = sorted(int(m) for m in set(a.index) & set(c.index))
    if len(common) < MIN_POINTS:
        return ClaimResult(
            "c", title, paper, INSUFFICIENT,
            f"Distributed APF and CBF share {len(common)} robot count(s); a slope needs at "
            f"least {MIN_POINTS}. " + dens_text,
            {**numbers, "robots": common},
        )  # fmt: skip
    sa, sea = fit_slope(common, a.loc[common])
    sc, sec = fit_slope(common, c.loc[common])
    sa_all, _ = fit_slope(a.index, a.to_numpy())
    sc_all, _ = fit_slope(c.index, c.to_numpy())
    numbers.update(
        {
            "slope_apf": sa,
            "slope_apf_se": sea,
            "slope_cbf": sc,
            "slope_cbf_se": sec,
            "robots": common,
            "slope_apf_all": sa_all,
            "robots_apf_all": [int(m) for m in a.index],
            "slope_cbf_all": sc_all,
            "robots_cbf_all": [int(m) for m in c.index],
        }
    )
    table = pd.DataFrame(
        {
            "robots": common,
            "apf_us": a.loc[common].to_numpy(),
            "cbf_us": c.loc[common].to_numpy(),
        }
    )
    basis = (
        f"Per-robot slopes on {_range_text(common)}: APF {_slope(sa)}, CBF {_slope(sc)} "
        f"(threshold |slope| < {FLAT_SLOPE}); over each method's own range, APF "
        f"{_slope(sa_all)} (M = {int(a.index[0])}..{int(a.index[-1])}) and CBF {_slope(sc_all)} "
        f"(M = {int(c.index[0])}..{int(c.index[-1])})."
    )
    fragile = [
        n
        for n, sl, se in (("APF", sa, sea), ("CBF", sc, sec))
        if math.isfinite(se) and abs(abs(sl) - FLAT_SLOPE) < se
    ]
    numbers["fragile"] = bool(fragile)
    if fragile:
        basis += (
            f" The {' and '.join(fragile)} slope is within one standard error of the "
            "threshold: this verdict could flip with measurement noise."
        )
    flat = abs(sa) < FLAT_SLOPE and abs(sc) < FLAT_SLOPE
    if flat:
        verdict = HOLDS
        explanation = f"{basis} Both are nearly flat in M. {dens_text}"
    else:
        which = [n for n, s in (("APF", sa), ("CBF", sc)) if not abs(s) < FLAT_SLOPE]
        verdict = FAILS
        explanation = (
            f"{basis} {' and '.join(which)} per-robot time changes with M beyond the "
            f"threshold. {dens_text}"
        )
    return ClaimResult("c", title, paper, verdict, explanation, numbers, table)


# -- claim (d) ------------------------------------------------------------------------


FEASIBILITY_NOTE = (
    "With every barrier value h >= 0 the hard CBF-QP is always feasible: v = 0 satisfies "
    "every row (pair rows -2 p_ij^T (v_i - v_j) <= gamma_m h_ij, tube rows "
    "-grad d_t^T v_i <= gamma_t h_t, and the speed polygon, which contains the origin). "
    "Infeasibility can therefore only follow a state that already violates a barrier "
    "(h < 0): the forward-Euler step overshooting a boundary the continuous-time "
    "controller would keep, or slack used by a relaxed controller. A solve counted as "
    "infeasible while every h >= 0 is a solver failure (iteration limit, tolerance), not a "
    "contradiction between constraints."
)


def claim_infeasibility(timing: pd.DataFrame | None, safety: pd.DataFrame | None) -> ClaimResult:
    """(d) The paper's explanation of CBF slowness: contradictory constraints, no solution.

    Counts infeasible solves of the CBF controllers in the timing table (per view;
    centralized cells count per step, distributed cells per robot call, from the
    rows of that unit, so a cell is not counted twice) and infeasible solves,
    recoveries, violation steps and slack in the safety runs. The explanation holds
    only if at least ``INFEASIBLE_SHARE`` of the timed CBF solves were infeasible;
    safety runs with infeasible solves are classified by what preceded them (see
    ``FEASIBILITY_NOTE``): a violation or slack; a margin within ``ON_LIMIT_M`` of
    the limit or below it (a barrier value a hair below zero, within the violation
    tolerance, already makes the hard QP infeasible); or both margins clear (a
    solver failure, or a tube row: h_t = d_t - r_s' can be negative while the wall
    is still r_s away).
    """
    title = "CBF slowness comes from contradictory constraints (no QP solution)"
    paper = (
        "for a dense and complex environment, inequality constraints of the CBF method may "
        "become contradictory, which leads to no solution to the QP problem"
    )
    rows: list[dict[str, Any]] = []
    numbers: dict[str, Any] = {"threshold_share": INFEASIBLE_SHARE}
    timed_calls = timed_infeasible = 0
    if timing is not None and not timing.empty:
        for ctrl, unit in (("cbf-central", "step"), ("cbf-distributed", "robot")):
            sub = timing[(timing["controller"] == ctrl) & (timing["unit"] == unit)]
            for view, grp in sub.groupby("view", sort=True):
                calls = int(grp["calls"].sum())
                inf = int(grp["infeasible"].sum())
                rows.append(
                    {
                        "source": f"timing ({view})",
                        "controller": ctrl,
                        "cells_or_runs": len(grp),
                        "solves": calls,
                        "infeasible": inf,
                        "recoveries": np.nan,
                        "runs_with_violation": np.nan,
                        "infeasible_runs": "",
                        "max_slack": np.nan,
                    }
                )
                if view == VIEW:
                    timed_calls += calls
                    timed_infeasible += inf
    inf_kinds = {"violation": 0, "on_limit": 0, "clear": 0}
    safety_infeasible = 0
    if safety is not None and not safety.empty:
        for (ctrl, relax), grp in safety[safety["controller"] != "apf"].groupby(
            ["controller", "relax"], sort=True
        ):
            viol = grp["violation_steps"] > 0
            slack = grp["max_slack"].fillna(0.0) > SLACK_USED
            has_inf = grp["infeasible"] > 0
            margin = grp[["min_pair_margin_m", "min_boundary_margin_m"]].min(axis=1)
            on_limit = margin.fillna(np.inf) < ON_LIMIT_M
            kinds = {
                "violation": int((has_inf & (viol | slack)).sum()),
                "on_limit": int((has_inf & ~viol & ~slack & on_limit).sum()),
                "clear": int((has_inf & ~viol & ~slack & ~on_limit).sum()),
            }
            for k, v in kinds.items():
                inf_kinds[k] += v
            safety_infeasible += int(grp["infeasible"].sum())
            rows.append(
                {
                    "source": f"safety (relax={relax})",
                    "controller": ctrl,
                    "cells_or_runs": len(grp),
                    "solves": np.nan,
                    "infeasible": int(grp["infeasible"].sum()),
                    "recoveries": int(grp["recoveries"].sum()),
                    "runs_with_violation": int(viol.sum()),
                    "infeasible_runs": (
                        f"{int(has_inf.sum())} ({kinds['violation']}/{kinds['on_limit']}/"
                        f"{kinds['clear']})"
                    ),
                    "max_slack": float(grp["max_slack"].max()),
                }
            )
    table = pd.DataFrame(
        rows,
        columns=[
            "source", "controller", "cells_or_runs", "solves", "infeasible",
            "recoveries", "runs_with_violation", "infeasible_runs", "max_slack",
        ],
    )  # fmt: skip
    numbers.update(
        {
            "timed_solves": timed_calls,
            "timed_infeasible": timed_infeasible,
            "safety_infeasible": safety_infeasible,
            "safety_infeasible_runs": dict(inf_kinds),
        }
    )
    if table.empty:
        return ClaimResult(
            "d", title, paper, INSUFFICIENT,
            "No CBF timing cells or CBF safety runs were measured. " + FEASIBILITY_NOTE,
            numbers, table,
        )  # fmt: skip
    share = timed_infeasible / timed_calls if timed_calls else float("nan")
    numbers["timed_infeasible_share"] = share
    n_inf_runs = sum(inf_kinds.values())
    failures = ""
    if n_inf_runs:
        failures = (
            f" Of the {n_inf_runs} safety run(s) with infeasible solves, {inf_kinds['violation']} "
            f"had a violation or used slack, {inf_kinds['on_limit']} rode a limit (a min margin "
            f"below {_fmt(ON_LIMIT_M)} m: a barrier value at or a hair below zero, within the "
            f"violation tolerance, already makes the hard QP infeasible) and "
            f"{inf_kinds['clear']} stayed clear of both limits (solver failures, or tube rows, "
            "whose h_t = d_t - r_s' can be negative while the wall is still r_s away)."
        )
    counts = (
        f"{timed_infeasible:,} of {timed_calls:,} timed CBF solves (replay view) were infeasible "
        f"({_fmt(100 * share, 2) if timed_calls else 'n/a'} %), and the safety runs counted "
        f"{safety_infeasible:,} infeasible solves in total."
    )
    if timed_calls and share >= INFEASIBLE_SHARE:
        verdict = HOLDS
        explanation = (
            f"{counts} At least {INFEASIBLE_SHARE:.0%} of the timed solves were infeasible, "
            "so recovery re-solves can account for part of the CBF's cost; by the "
            "feasibility argument below each of them follows a state on or past a limit." + failures
        )
    elif not timed_calls:
        verdict = INSUFFICIENT
        explanation = f"{counts} No CBF solves were timed, so the cost cannot be attributed."
    else:
        verdict = FAILS
        explanation = (
            f"{counts} Infeasibility is too rare to explain the CBF's calculation time: its "
            "cost is that of building and solving a feasible QP at every step." + failures
        )
    return ClaimResult("d", title, paper, verdict, explanation, numbers, table)


def evaluate(timing: pd.DataFrame | None, safety: pd.DataFrame | None = None) -> list[ClaimResult]:
    """All four claims, (a)-(d), from the timing and (optional) safety tables."""
    t = timing if timing is not None else _empty_like(None)
    return [
        claim_apf_faster(t),
        claim_central_growth(t),
        claim_distributed_flat(t),
        claim_infeasibility(timing, safety),
    ]
