"""``REPORT.md`` section 9: robustness, robots that are not ideal (METHODS.md 3.1-3.2).

From ``robustness.csv`` (``bench.robustness.summary``): where each configuration first
fails under each disturbance axis, the ideal reference, one table per axis (success
k/n with its Clopper-Pearson interval, margins, penetration, progress, arrival, stalls,
chatter rate), the margin search when it was run, and ``figures/robustness.png``. A
three-dimensional scenario (METHODS.md 2.10) has its rows like any other, and a note of
what its robot models are there (METHODS.md 3.1, "Dimension").
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from bench import files
from bench.report.markdown import DASH, TextTable, fmt, fmt_floor, md_table, not_run
from bench.robustness.plan import AXES, config_text
from bench.robustness.summary import PER_OBSERVER, breaking_points, margin_table, summarize
from bench.tables import schema, table_file

TITLE = "## 9. Robustness: robots that are not ideal\n"
FLOOR_M = 1e-6  # margins within the violation tolerance print as 0 (bench.sim.metrics)


def _axis_name(axis: str) -> str:
    if axis == PER_OBSERVER:
        return "sensing noise (per-observer) [m]"
    return AXES[axis].label if axis in AXES else axis


def three_d_scenarios(names: Any) -> list[str]:
    """The three-dimensional scenarios among ``names`` (presets and TOML files; a name no
    longer known is left out), in their order."""
    from bench.sim import scenarios
    from bench.sim.scenario_checks import ScenarioError

    out = []
    for name in dict.fromkeys(names):
        try:
            dim = scenarios.get(name).positions.shape[1]
        except ScenarioError:
            continue
        if dim == 3:
            out.append(name)
    return out


def _three_d_note(summary: pd.DataFrame) -> str:
    found = three_d_scenarios(summary["scenario"])
    if not found:
        return ""
    names = ", ".join(f"`{n}`" for n in found)
    return (
        f"{names} {'is' if len(found) == 1 else 'are'} three-dimensional (METHODS.md 2.10): "
        "the same robot models in 3-D, the sensing noise with three components, the "
        "acceleration limit a ball |a| <= a_max, the sensing radius a ball; its runs are "
        "python loops (the compiled closed loop is 2-D), calling the compiled 3-D "
        "controllers where the row's impl is compiled (METHODS.md 3.1).\n"
    )


def _k_of_n(r: pd.Series, interval: bool = True) -> str:
    text = f"{int(r['successes'])}/{int(r['seeds'])}"
    if interval:
        text += f" [{fmt(r['success_low'], 2)}, {fmt(r['success_high'], 2)}]"
    return text if r["successes"] == r["seeds"] else f"**{text}**"


def _mean_worst(r: pd.Series, col: str) -> str:
    mean = fmt_floor(r[f"{col}_mean"], FLOOR_M)
    if mean == DASH:
        return DASH
    lo, hi = r[f"{col}_low"], r[f"{col}_high"]
    half = (hi - lo) / 2 if math.isfinite(lo) and math.isfinite(hi) else math.nan
    ci = f" ± {fmt_floor(half, FLOOR_M, 2)}" if math.isfinite(half) and half > 0 else ""
    return f"{mean}{ci} ({fmt_floor(r[f'{col}_worst'], FLOOR_M)})"


def _detail_rows(part: pd.DataFrame) -> list[list[str]]:
    """One row per summary row; the integration step and the implementation are named
    when rows of other values sit in one table, so that no two rows look alike."""
    many_dt = "dt" in part and part["dt"].nunique() > 1
    many_impl = "impl" in part and part["impl"].nunique() > 1
    rows = []
    for _, r in part.iterrows():
        config = config_text(r["controller"], r["relax"])
        rows.append(
            [
                r["scenario"],
                config + (f" ({r['impl']})" if many_impl else ""),
                fmt(r["level"]) + (f" at dt {fmt(r['dt'])}" if many_dt else ""),
                _k_of_n(r),
                _mean_worst(r, "min_pair_margin_m"),
                _mean_worst(r, "min_boundary_margin_m"),
                fmt_floor(r["max_penetration_m"], FLOOR_M),
                fmt(r["progress_speed_mps_mean"]),
                fmt(r["last_arrival_s_mean"]),
                f"{int(r['stalled'])}/{int(r['timeout'])}",
                fmt(r["chatter_rate_mps2"]),
            ]
        )
    return rows


DETAIL_HEADERS = [
    "scenario",
    "configuration",
    "level",
    "success",
    "min pair margin [m]",
    "min boundary margin [m]",
    "deepest penetration [m]",
    "progress [m/s]",
    "last arrival [s]",
    "stalled/timeout",
    "chatter rate [m/s^2]",
]


def _breaks_cells(summary: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of "where each configuration first fails" (no rows: none)."""
    points = breaking_points(summary)
    if points.empty:
        return [], []
    axes = list(dict.fromkeys(points["axis"]))
    ideal = summary[summary["axis"] == "ideal"]
    ref = ideal.drop_duplicates(["scenario", "controller", "relax"]).set_index(
        ["scenario", "controller", "relax"]
    )
    rows = []
    for (scenario, ctrl, relax), part in points.groupby(
        ["scenario", "controller", "relax"], sort=False
    ):
        cells: dict[str, list[pd.Series]] = {}
        for _, r in part.iterrows():
            cells.setdefault(r["axis"], []).append(r)
        key = (scenario, ctrl, relax)
        ideal = _k_of_n(ref.loc[key], interval=False) if key in ref.index else DASH
        row = [scenario, config_text(ctrl, relax), ideal]
        for axis in axes:
            found = cells.get(axis, [])
            texts = []
            for r in found:
                text = (
                    f"holds to {fmt(r['harshest'])}"
                    if math.isnan(r["breaks_at"])
                    else f"**fails at {fmt(r['breaks_at'])}** ({r['successes']}/{r['seeds']})"
                )
                if len(found) > 1:  # other runs of one axis: other steps or implementations
                    text += f" at dt {fmt(r['dt'])}" if "dt" in r else ""
                texts.append(text)
            row.append("; ".join(texts) if texts else DASH)
        rows.append(row)
    headers = ["scenario", "configuration", "ideal robot", *(_axis_name(a) for a in axes)]
    return headers, rows


def _breaks_table(summary: pd.DataFrame) -> str:
    headers, rows = _breaks_cells(summary)
    if not rows:
        return ""
    text = md_table(headers, rows, align="ll" + "r" * (len(headers) - 2)) + "\n"
    return (
        text
        + "\n"
        + (
            "`ideal robot`: success of the reference (k/n). `holds to X`: success n/n at every "
            "level run up to the harshest, X; `fails at X`: the mildest level with a failure, "
            "and its k/n. Where the ideal robot already fails, a failure under a disturbance "
            "is no news: compare the margins with the reference below.\n"
        )
    )


def _margin_section(summary: pd.DataFrame) -> list[str]:
    table = margin_table(summary)
    if table.empty or not (summary["margin"].fillna(0.0) > 0).any():
        return []
    rows = []
    for _, r in table.iterrows():
        star = r["delta_star"]
        rows.append(
            [
                r["scenario"],
                config_text(r["controller"], r["relax"]),
                f"{_axis_name(r['axis'])} {fmt(r['level'])}" if r["axis"] != "ideal" else "ideal",
                r["margins_run"],
                f"{fmt(star)}" if math.isfinite(star) else "**none of the grid**",
                f"{r['all_arrived']}/{r['seeds']}" if r["all_arrived"] >= 0 else DASH,
                fmt(r["last_arrival_s"]),
                fmt(r["cost_s"]),
                f"{r['apf_successes']}/{r['seeds']}" if r["apf_successes"] >= 0 else DASH,
                fmt(r["apf_last_arrival_s"]),
            ]
        )
    headers = [
        "scenario",
        "configuration",
        "point",
        "margins run [m]",
        "delta* [m]",
        "all arrived at delta*",
        "last arrival at delta* [s]",
        "cost vs delta = 0 [s]",
        "APF success",
        "APF last arrival [s]",
    ]
    return [
        "### Robust margin\n",
        "Barriers on r_s + delta (the `margin` parameter of the CBFs). delta* is the "
        "smallest margin of the grid that kept every seed free of violations, tried in "
        "increasing order (margins run: the ones needed). Its cost is the change of the "
        "mean last arrival against delta = 0 (runs where everyone arrived). A margin "
        "with stalls is still listed: arrivals show it.\n",
        md_table(headers, rows, align="lll" + "r" * 7) + "\n",
    ]


def robustness_tables(summary: pd.DataFrame) -> list[TextTable]:
    """Section 9's tables as cells, for the HTML page: where each configuration first
    fails, and every point of every axis (the ideal robot first; no margin search)."""
    out = []
    headers, rows = _breaks_cells(summary)
    if rows:
        align = "ll" + "r" * (len(headers) - 2)
        out.append(TextTable("Where each configuration first fails", headers, rows, align))
    base = summary[summary["margin"].fillna(0.0) == 0.0]
    order = ["ideal", *(a for a in dict.fromkeys(base["axis"]) if a != "ideal")]
    detail = []
    for axis in order:
        part = base[base["axis"] == axis]
        detail += [[_axis_name(axis), *row] for row in _detail_rows(part)]
    if detail:
        align = "lll" + "r" * 9
        out.append(TextTable("Every point", ["axis", *DETAIL_HEADERS], detail, align))
    return out


def robustness_section(run_dir: Path) -> str:
    """The section for ``run_dir`` (a "not run" note without ``robustness.csv``)."""
    path = run_dir / "robustness.csv"
    out = [TITLE]
    if not path.exists():
        out.append(not_run("robustness.csv", "make bench-full or tubebench robustness"))
        return "\n".join(out)
    try:
        df = table_file.read(path, schema.ROBUSTNESS)
    except schema.SchemaError as exc:
        out.append(f"_Could not read robustness.csv: {exc}._\n")
        return "\n".join(out)
    if df.empty:
        out.append("_robustness.csv has no rows._\n")
        return "\n".join(out)
    summary = summarize(df)
    seeds = sorted({int(s) for s in summary["seeds"]})
    out.append(
        "Closed-loop runs with one disturbance at a time, every other at zero (METHODS.md "
        "3.1-3.2); metrics on the true positions. No controller knows the disturbance (no "
        f"higher-order CBF). Seeds per point: {'/'.join(map(str, seeds))} (the seed also "
        "draws the noise and dropouts). *Success*: every robot arrived and no violation "
        "step, k of n seeds with the Clopper-Pearson 95 % interval (3/3 still allows a "
        "failure rate of 71 %, 10/10 of 31 %). Margins: mean ± half width of the 95 % t "
        "interval (worst seed); below 0 is a violation, within 1e-6 m prints as 0.\n"
    )
    note = _three_d_note(summary)
    if note:
        out.append(note)
    out.append("### Where each configuration first fails\n")
    out.append(_breaks_table(summary))
    ref = summary[summary["axis"] == "ideal"]
    if len(ref):
        out.append("### Reference: the ideal robot\n")
        out.append(md_table(DETAIL_HEADERS, _detail_rows(ref), align="ll" + "r" * 9) + "\n")
    base = summary[summary["margin"].fillna(0.0) == 0.0]
    for axis in dict.fromkeys(base["axis"]):
        if axis == "ideal":
            continue
        part = base[base["axis"] == axis]
        out.append(f"### {_axis_name(axis)}\n")
        headers = [*DETAIL_HEADERS[:2], _axis_name(axis), *DETAIL_HEADERS[3:]]
        out.append(md_table(headers, _detail_rows(part), align="ll" + "r" * 9) + "\n")
    out.append(
        "`chatter rate`: mean |v(t) - v(t - dt)| / dt of the velocity flown, a total "
        "variation per second, comparable across dt (METHODS.md 3.2). `stalled/timeout`: "
        "runs that ended so.\n"
    )
    out += _margin_section(summary)
    if (run_dir / "figures" / "robustness.png").exists():
        out.append("![robustness](figures/robustness.png)\n")
    errors = run_dir / "robustness.errors.json"
    if errors.exists():
        failed = files.read_json(errors)
        out.append(f"**{len(failed)} run(s) failed**; see `robustness.errors.json`.\n")
    return "\n".join(out)
