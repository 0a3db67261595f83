"""The paper's two APF forms in the report (METHODS.md 4.2): ``apf_forms.csv``
(``bench.safety.apf_forms``) as two tables read over seeds.

- :func:`table`: each form on each scenario at its default settings, per impl: the runs'
  arrivals, violations (the mean count with its 95 % t interval over seeds, clipped at 0,
  and the share of runs with one), the worst margins, chatter and call times (the
  centralized call in the impl that ran, the distributed call in python).
- :func:`grid_table`: ``apf-panel`` per (back-extent cap, k3): the shares of panel nodes
  where DirL / DirR fail, and the same figures over seeds.

The exact count of one run is chaotic and differs between CPUs and impls; the mean over
seeds and its interval are what a reader can compare (:data:`CHAOS_NOTE`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from bench.intervals import t_interval
from bench.report.markdown import fmt, md_table

CHAOS_NOTE = (
    "The closed loop is chaotic: the violation count of a single run moves with the last "
    "bits of the arithmetic (another CPU, the python or the compiled impl, a start moved "
    "by 1e-12 m), so it is not a property of the controller; read the mean over seeds and "
    "its interval."
)

HEADERS = (
    "scenario",
    "controller",
    "impl",
    "seeds",
    "all arrived (runs)",
    "violation steps: mean [95 % CI]",
    "runs with a violation",
    "deepest [m]",
    "min pair margin [m]",
    "min boundary margin [m]",
    "chatter [m/s²]",
    "centralized call [us]",
    "distributed call, python [us/robot]",
    "all arrive, no violation (runs)",
)

GRID_HEADERS = (
    "scenario",
    "back cap [m]",
    "k3 [1/s]",
    "DirL fails [% of nodes]",
    "DirR fails [% of nodes]",
    "seeds",
    "violation steps: mean [95 % CI]",
    "deepest [m]: mean [95 % CI]",
    "runs with a violation",
    "all arrived (runs)",
    "min pair margin [m]",
)


def mean_ci(values: Any, floor: float | None = 0.0) -> str:
    """``mean [lo, hi]`` of a t interval over seeds (the mean alone for one seed), its
    bounds clipped at ``floor``, the figure's own lower limit (a count or a depth is never
    below 0; None: no limit)."""
    mean, lo, hi, n = t_interval(values)
    if n == 0:
        return fmt(None)
    if n < 2 or not math.isfinite(lo):
        return fmt(mean)
    if floor is not None:
        lo, hi = max(lo, floor), max(hi, floor)
    return f"{fmt(mean)} [{fmt(lo)}, {fmt(hi)}]"


def _runs(flags: pd.Series) -> str:
    return f"{int(flags.sum())}/{len(flags)}"


def frame_of(rows: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """``rows`` as a frame with every column the tables read (a file from before the seed
    columns: one python run of seed 0 per form)."""
    df = pd.DataFrame(list(rows))
    if "impl" not in df:  # a file written before the impl column: python runs
        df["impl"] = "python"
    for col in ("back_cap", "seed", "dirl_fail", "dirr_fail"):
        if col not in df:
            df[col] = math.nan if col != "seed" else 0
    return df


def _order(df: pd.DataFrame, by: list[str]) -> list[tuple[Any, pd.DataFrame]]:
    """Groups of ``df`` by ``by`` in order of first appearance."""
    return list(df.groupby(by, sort=False, dropna=False))


def table(rows: Sequence[dict[str, Any]]) -> str:
    """The forms at their default settings (rows without a back-extent cap), a row per
    (scenario, controller, impl) in file order."""
    df = frame_of(rows)
    df = df[df["back_cap"].isna()]
    body = []
    for (scenario, controller, impl), g in _order(df, ["scenario", "controller", "impl"]):
        steps = g["violation_steps"].astype(float)
        first = g.sort_values("seed").iloc[0]
        body.append(
            (
                scenario,
                controller,
                impl,
                len(g),
                _runs(g["arrived"] == g["robots"]),
                mean_ci(steps),
                _runs(steps > 0),
                fmt(float(g["max_penetration_m"].max())),
                fmt(float(g["min_pair_margin_m"].min())),
                fmt(float(g["min_boundary_margin_m"].min())),
                fmt(float(g["chatter_mps2"].mean())) if "chatter_mps2" in g else fmt(None),
                fmt(float(g["call_median_us"].median())),
                fmt(first.get("distributed_call_us")),
                _runs(g["promise"].astype(bool)),
            )
        )
    return md_table(HEADERS, body, align="lll" + "r" * (len(HEADERS) - 3))


def grid_table(rows: Sequence[dict[str, Any]]) -> str | None:
    """``apf-panel`` per (scenario, back cap, k3) over seeds; None without grid rows."""
    df = frame_of(rows)
    df = df[(df["controller"] == "apf-panel") & df["back_cap"].notna()]
    if df.empty:
        return None
    df = df.sort_values(["scenario", "back_cap", "k3", "seed"], kind="stable")
    body = []
    for (scenario, cap, k3), g in _order(df, ["scenario", "back_cap", "k3"]):
        steps = g["violation_steps"].astype(float)
        body.append(
            (
                scenario,
                fmt(float(cap)),
                fmt(float(k3)),
                fmt(100.0 * float(g["dirl_fail"].iloc[0])),
                fmt(100.0 * float(g["dirr_fail"].iloc[0])),
                len(g),
                mean_ci(steps),
                mean_ci(g["max_penetration_m"].astype(float)),
                _runs(steps > 0),
                _runs(g["arrived"] == g["robots"]),
                fmt(float(g["min_pair_margin_m"].min())),
            )
        )
    return md_table(GRID_HEADERS, body, align="l" + "r" * (len(GRID_HEADERS) - 1))


def seeds_of(rows: Sequence[dict[str, Any]]) -> int:
    """The most seeds any default-settings group has (for the section's text)."""
    df = frame_of(rows)
    df = df[df["back_cap"].isna()]
    if df.empty:
        return 0
    return int(df.groupby(["scenario", "controller", "impl"])["seed"].nunique().max())
