"""What the claims share (``bench.claims``): verdicts, thresholds, methods, the result type
and the selection of the timing rows every claim compares.

The rules (which scenario, density and configuration; the thresholds) are stated in
the ``bench.claims`` docstring.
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
# a run "used slack" when its max slack exceeds the solver tolerance (METHODS.md 9): a slack
# at its bound 0 is known only to the solver's feasibility tolerance (seen: up to 8e-8)
SLACK_USED = 1e-6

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
    """Rows of ``controller`` in its default configuration (see the ``bench.claims`` docstring)."""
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
        return empty_like(df)
    scen = main_scenario(df)
    base = df[df["scenario"] == scen]
    if isinstance(density, str) and density == "main":
        density = main_density(base)
    rows = default_rows(base, method.controller)
    rows = rows[(rows["mode"] == method.mode) & (rows["unit"] == unit) & (rows["view"] == view)]
    if density is not None:
        dk = density_key(rows["density"])
        target = -1.0 if (isinstance(density, float) and math.isnan(density)) else float(density)
        rows = rows[np.isclose(dk.to_numpy(dtype=float), target)]
        rows = rows.drop_duplicates(subset=["robots"], keep="last")
    return rows.sort_values(["robots", "density"]).reset_index(drop=True)


def empty_like(df: pd.DataFrame | None) -> pd.DataFrame:
    """An empty timing table (``df``'s columns if given)."""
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


def fmt_g(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, ``n/a`` when not finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"
