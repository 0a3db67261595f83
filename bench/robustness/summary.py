"""Summaries of ``robustness.csv`` (METHODS.md 3.2): per axis and level, over seeds.

A row belongs to the axis of its one disturbance (:func:`classify`); the ideal robot
at the scenario's dt is the reference, axis ``ideal``. Per (scenario, configuration,
margin, axis, level, and the rest of the row key: impl and dt), :func:`summarize` gives:

- success = every robot arrived and no violation step, as k of n seeds with its
  Clopper-Pearson interval (exact, two-sided 95 %; 10 of 10 still allows a failure
  rate up to 31 %);
- min pair and boundary margins: mean, 95 % t interval, worst seed;
- deepest penetration (worst seed), progress speed along the tube and last arrival
  (mean and t interval; last arrival over the runs where everyone arrived), runs that
  stalled or timed out, the chatter rate (``chatter_mps2``) [m/s^2], infeasible
  solves and brakes (totals).

:func:`margin_table` reads the margin search: per CBF configuration and point, the
smallest margin of the grid free of violations over every seed, and its cost.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pandas as pd

from bench.intervals import clopper_pearson, t_interval
from bench.robustness.plan import AXES
from bench.tables.schema import NA

CONFIG = ("scenario", "controller", "solver", "relax", "gamma_m", "gamma_t", "pairs")
GROUP = (*CONFIG, "margin", "axis", "level")
# The rest of a row's key but for the seed and the robot model (which axis and level
# name): rows that differ in one are other runs, never more seeds of one point.
SPLIT = ("impl", "dt")
LEVEL_OF = {
    "sensing-noise": "sensing_noise_m",
    "latency": "latency_s",
    "dropout": "dropout",
    "control-period": "control_period_s",
    "tau": "tau_s",
    "a-max": "a_max_mps2",
}
PER_OBSERVER = "sensing-noise/per-observer"  # the noise axis with per-observer noise
AXIS_ORDER = ("ideal", *AXES, PER_OBSERVER, "combined")


@functools.lru_cache(maxsize=64)
def _scenario_dt(name: str) -> float:
    from bench.sim import scenarios

    return float(scenarios.get(name).dt)


def classify(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with ``axis`` and ``level``: the one disturbance of each row (``ideal``, 0 for
    the ideal robot at the scenario's dt; ``combined``, NaN for a row with several)."""
    axes, levels = [], []
    for r in df.itertuples(index=False):
        found = []
        if r.sensing_noise_m > 0:
            noise = "sensing-noise" if r.noise_model == "shared" else PER_OBSERVER
            found.append((noise, r.sensing_noise_m))
        if r.latency_s > 0:
            found.append(("latency", r.latency_s))
        if r.dropout > 0:
            found.append(("dropout", r.dropout))
        if r.robot_model == "first-order":
            found.append(("tau", r.tau_s))
        if r.robot_model == "double":
            found.append(("a-max", r.a_max_mps2))
        period = r.dt if math.isnan(r.control_period_s) else r.control_period_s  # NaN: dt
        if not (math.isclose(period, r.dt) and math.isclose(r.dt, _scenario_dt(r.scenario))):
            found.append(("control-period", period))
        axis, level = (
            found[0] if len(found) == 1 else ("ideal", 0.0) if not found else ("combined", math.nan)
        )
        axes.append(axis)
        levels.append(float(level))
    return df.assign(axis=axes, level=levels)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (scenario, configuration, margin, axis, level); see the module docstring."""
    if df.empty:
        return pd.DataFrame(columns=[*GROUP, "seeds"])
    rows = []
    data = classify(df)
    for group, part in data.groupby([*GROUP, *SPLIT], dropna=False, sort=False):
        rec: dict[str, Any] = dict(zip((*GROUP, *SPLIT), group, strict=True))
        n = len(part)
        arrived = part["arrived"] == part["total"]
        ok = arrived & (part["violation_steps"] == 0)
        k = int(ok.sum())
        rec.update(dt=float(rec["dt"]), seeds=n, successes=k, success=k / n)
        rec["success_low"], rec["success_high"] = clopper_pearson(k, n)
        for col in ("min_pair_margin_m", "min_boundary_margin_m", "progress_speed_mps"):
            mean, lo, hi, _ = t_interval(part[col])
            rec.update({f"{col}_mean": mean, f"{col}_low": lo, f"{col}_high": hi})
            rec[f"{col}_worst"] = float(part[col].min())
        done = part.loc[arrived, "last_arrival_s"]
        mean, lo, hi, _ = t_interval(done)
        rec.update(last_arrival_s_mean=mean, last_arrival_s_low=lo, last_arrival_s_high=hi)
        rec["all_arrived"] = int(arrived.sum())
        rec["violation_runs"] = int((part["violation_steps"] > 0).sum())
        rec["max_penetration_m"] = float(part["max_penetration_m"].max())
        rec["stalled"] = int(part["stalled"].sum())
        rec["timeout"] = int(part["timeout"].sum())
        rec["chatter_rate_mps2"] = float(part["chatter_mps2"].mean())
        rec["infeasible"] = int(part["infeasible"].sum())
        rec["brakes"] = int(part["brakes"].sum())
        rows.append(rec)
    out = pd.DataFrame.from_records(rows)
    out["_axis"] = out["axis"].map({a: i for i, a in enumerate(AXIS_ORDER)})
    out = out.sort_values(["scenario", "_axis", "level", "controller", "relax", "margin"])
    return out.drop(columns="_axis").reset_index(drop=True)


def _split(summary: pd.DataFrame) -> tuple[str, ...]:
    """The :data:`SPLIT` columns a summary has (one made by an older tubebench may lack them)."""
    return tuple(c for c in SPLIT if c in summary.columns)


def breaking_points(summary: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, configuration at margin 0 or none, axis): the mildest level whose
    success is below 1 (``breaks_at``; NaN: none up to the harshest level run,
    ``harshest``) and that level's k of n. Mild to harsh: increasing levels, but
    decreasing a_max."""
    base = summary[(summary["margin"].fillna(0.0) == 0.0) & (summary["axis"] != "ideal")]
    rows = []
    for group, part in base.groupby([*CONFIG, *_split(base), "axis"], dropna=False, sort=False):
        part = part.sort_values("level", ascending=part["axis"].iloc[0] != "a-max")
        failing = part[part["successes"] < part["seeds"]]
        first = failing.iloc[0] if len(failing) else None
        rows.append(
            {
                **dict(zip((*CONFIG, *_split(base), "axis"), group, strict=True)),
                "breaks_at": float(first["level"]) if first is not None else math.nan,
                "successes": int(first["successes"]) if first is not None else -1,
                "seeds": int(first["seeds"]) if first is not None else int(part["seeds"].min()),
                "harshest": float(part["level"].iloc[-1]),
            }
        )
    return pd.DataFrame.from_records(rows)


def margin_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The margin search per CBF configuration and point (scenario, axis, level).

    delta_star: the smallest margin run whose every seed was violation-free (NaN: none
    of those run); at it: the runs where everyone arrived, stalled runs and the mean last
    arrival; cost_s: that minus the mean last arrival at margin 0 (where everyone
    arrived in some run). apf_success, apf_last_arrival_s: the APF at the same point.
    """
    cbf = summary[summary["relax"] != NA]
    apf = summary[(summary["relax"] == NA) & (summary["margin"].isna())]
    rows = []
    keys = (*CONFIG, *_split(cbf), "axis", "level")
    for group, part in cbf.groupby(list(keys), dropna=False, sort=False):
        part = part.sort_values("margin")
        zero = part[part["margin"] == 0.0]
        clean = part[part["violation_runs"] == 0]
        star = clean.iloc[0] if len(clean) else None
        rec: dict[str, Any] = dict(zip(keys, group, strict=True))
        rec["margins_run"] = ", ".join(f"{m:g}" for m in part["margin"])
        rec["delta_star"] = float(star["margin"]) if star is not None else math.nan
        rec["seeds"] = int(star["seeds"]) if star is not None else int(part["seeds"].iloc[-1])
        rec["all_arrived"] = int(star["all_arrived"]) if star is not None else -1
        rec["stalled"] = int(star["stalled"]) if star is not None else -1
        last = float(star["last_arrival_s_mean"]) if star is not None else math.nan
        last0 = float(zero["last_arrival_s_mean"].iloc[0]) if len(zero) else math.nan
        rec.update(last_arrival_s=last, last_arrival_s_at_0=last0, cost_s=last - last0)
        rec["violation_runs_at_0"] = int(zero["violation_runs"].iloc[0]) if len(zero) else -1
        same = apf[
            (apf["scenario"] == rec["scenario"])
            & (apf["axis"] == rec["axis"])
            & np.isclose(apf["level"], rec["level"])
            & (np.isclose(apf["dt"], rec["dt"]) if "dt" in rec else True)
        ]
        rec["apf_successes"] = int(same["successes"].iloc[0]) if len(same) else -1
        rec["apf_last_arrival_s"] = (
            float(same["last_arrival_s_mean"].iloc[0]) if len(same) else math.nan
        )
        rows.append(rec)
    return pd.DataFrame.from_records(rows)
