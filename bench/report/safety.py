"""``REPORT.md`` section 3: safety margins and QP diagnostics over seeds."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd

from bench import claims
from bench.report.markdown import DASH, fmt, fmt_floor, md_table, not_run
from bench.safety import summarize_safety
from bench.schema import NA

MARGIN_FLOOR_M = 1e-6  # margins below the violation tolerance (bench.metrics) print as 0


def _mean_ci(
    row: pd.Series, col: str, sig: int = 3, worst: str | None = None, floor: float | None = None
) -> str:
    """'mean ± half width (worst)'; values below ``floor`` in magnitude print as 0."""
    mean, ci = row.get(f"{col}_mean", np.nan), row.get(f"{col}_ci", np.nan)
    text = fmt_floor(mean, floor, sig)
    if text == DASH:
        return DASH
    if isinstance(ci, float) and math.isfinite(ci) and ci > 0 and fmt_floor(ci, floor) != "0":
        text += f" ± {fmt(ci, 2)}"
    if worst is not None:
        w = row.get(f"{col}_{worst}", np.nan)
        text += f" ({fmt_floor(w, floor, sig)})"
    return text


def _counts(row: pd.Series, col: str) -> str:
    """A count over seeds: the total over seeds, and the largest of one run if not 0."""
    mean, n = row.get(f"{col}_mean", np.nan), int(row["seeds"])
    if not (isinstance(mean, float) and math.isfinite(mean)):
        return DASH
    total = int(round(mean * n))
    if total == 0:
        return "0"
    return f"{fmt(total)} (max {fmt(int(row.get(f'{col}_max', 0)))})"


def _arrived(row: pd.Series) -> str:
    """Mean arrived / total robots per run ('20/20' when every seed arrived fully)."""
    return f"{fmt(row['arrived_mean'])}/{fmt(row['total_mean'])}"


# A table column: header, alignment ("l" or "r"), and the cell of a summary row.
Column = tuple[str, str, Callable[[pd.Series], str]]


def _table(summ: pd.DataFrame, columns: list[Column]) -> str:
    rows = [[cell(r) for _, _, cell in columns] for _, r in summ.iterrows()]
    headers = [header for header, _, _ in columns]
    return md_table(headers, rows, align="".join(a for _, a, _ in columns)) + "\n"


def _margin_columns(variant: Callable[[pd.Series], str]) -> list[Column]:
    def margin(col: str) -> Callable[[pd.Series], str]:
        return lambda r: _mean_ci(r, col, worst="min", floor=MARGIN_FLOOR_M)

    def ended(r: pd.Series) -> str:
        n = r["seeds"]
        return f"{round(r['stalled_mean'] * n)}/{round(r['timeout_mean'] * n)}"

    return [
        ("scenario", "l", lambda r: r["scenario"]),
        ("controller", "l", lambda r: r["controller"]),
        ("relax", "l", variant),
        ("seeds", "r", lambda r: str(int(r["seeds"]))),
        ("arrived", "r", _arrived),
        ("last arrival [s]", "r", lambda r: _mean_ci(r, "last_arrival_s")),
        ("min pair margin [m]", "r", margin("min_pair_margin_m")),
        ("min boundary margin [m]", "r", margin("min_boundary_margin_m")),
        ("violation steps", "r", lambda r: _counts(r, "violation_steps")),
        (
            "max penetration [m]",
            "r",
            lambda r: fmt_floor(r["max_penetration_m_max"], MARGIN_FLOOR_M),
        ),
        ("stalled/timeout", "r", ended),
    ]


def _diagnostics_columns(variant: Callable[[pd.Series], str]) -> list[Column]:
    return [
        ("scenario", "l", lambda r: r["scenario"]),
        ("controller", "l", lambda r: r["controller"]),
        ("solver", "l", lambda r: r["solver"]),
        ("relax", "l", variant),
        ("infeasible", "r", lambda r: _counts(r, "infeasible")),
        ("recoveries", "r", lambda r: _counts(r, "recoveries")),
        ("brakes", "r", lambda r: _counts(r, "brakes")),
        ("max slack", "r", lambda r: fmt_floor(r["max_slack_max"], claims.SLACK_USED)),
        ("chatter [m/s]", "r", lambda r: _mean_ci(r, "chatter_mps")),
        ("throughput [robots/s]", "r", lambda r: _mean_ci(r, "throughput_robots_per_s")),
        ("mean speed [m/s]", "r", lambda r: _mean_ci(r, "mean_speed_mps")),
    ]


def safety_section(safety: pd.DataFrame | None) -> str:
    out = ["## 3. Safety margins\n"]
    if safety is None:
        out.append(not_run("safety.csv", "tubebench safety"))
        return "\n".join(out)
    if safety.empty:
        out.append("_safety.csv has no rows._\n")
        return "\n".join(out)
    summ = summarize_safety(safety)
    seeds = sorted({int(s) for s in summ["seeds"]})
    out.append(
        f"Closed-loop runs, {'/'.join(map(str, seeds))} seeds per configuration (seed 0: "
        "the preset's start; seed n > 0: every start jittered, see `tubebench safety -h`). "
        "Cells: mean ± half width of the 95 % t-interval over seeds; margins also give the "
        "worst seed in parentheses. Margins: min pair distance - 2 r_s and min "
        "boundary distance - r_s [m]; negative is a violation; magnitudes below the 1e-6 m "
        "violation tolerance print as 0 (a CBF riding exactly on its limit).\n"
    )
    gammas = summ.loc[summ["controller"] != "apf", ["gamma_m", "gamma_t"]].drop_duplicates()
    vary_gamma = len(gammas) > 1

    def variant(r: pd.Series) -> str:
        if vary_gamma and r["relax"] != NA:
            return f"{r['relax']}, gamma {fmt(r['gamma_m'])}/{fmt(r['gamma_t'])}"
        return str(r["relax"])

    out.append("### Arrival and margins\n")
    out.append(_table(summ, _margin_columns(variant)))
    out.append(
        "`arrived`: mean over seeds / robots; `violation steps`: total over seeds (largest "
        "of one run); `stalled/timeout`: runs that ended so.\n"
    )
    out.append("### QP diagnostics and flow\n")
    out.append(_table(summ, _diagnostics_columns(variant)))
    out.append(
        "Counts are totals over seeds (largest of one run); max slack is the largest over seeds.\n"
    )
    return "\n".join(out)
