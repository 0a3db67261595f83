"""Claims (b) and (c): how the time per step and per robot grows with M (log-log slope fits).

(b) centralized CBF grows much faster than centralized APF, fitted above the
fixed-overhead floor (:func:`fit_range`); (c) distributed per-robot times are nearly
flat in M. See the ``bench.claims`` docstring for the thresholds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from bench.claims.common import (
    APF_CENTRAL,
    APF_DISTRIBUTED,
    CBF_CENTRAL,
    CBF_DISTRIBUTED,
    FAILS,
    FLAT_SLOPE,
    FLOOR_FACTOR,
    HOLDS,
    INSUFFICIENT,
    MIN_POINTS,
    MUCH_FASTER_SLOPE,
    ClaimResult,
    Method,
    density_key,
    fmt_g,
    series,
)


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


def _slope(x: float) -> str:
    """A slope to two decimals ('1.40', '0.00')."""
    if not math.isfinite(x):
        return "n/a"
    return f"{x + 0.0:.2f}".replace("-0.00", "0.00")


def _range_text(ms: list[int]) -> str:
    return f"M = {ms[0]}..{ms[-1]} ({len(ms)} values: {', '.join(str(m) for m in ms)})"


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
        f"slope CBF = {_slope(sc)} (time x{fmt_g(numbers['growth_cbf'])} over the range), "
        f"slope APF = {_slope(sa)} (x{fmt_g(numbers['growth_apf'])}), difference {_slope(diff)} "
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
        f"x{fmt_g(numbers['growth_cbf_all'])} (slope {_slope(sc_all)}) and the APF's "
        f"x{fmt_g(numbers['growth_apf_all'])} (slope {_slope(sa_all)})"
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
                "the fixed-overhead floor, as METHODS.md 5 asks, since below it a method's time "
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
    per_m = rows.assign(_d=density_key(rows["density"])).groupby("robots")["_d"].nunique()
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
                f"{label} x{fmt_g(d['ratio'])} from density {fmt_g(d['sparse_density'])} to "
                f"{fmt_g(d['dense_density'])} at M = {d['robots']}"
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
