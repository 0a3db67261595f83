"""Figures of the calculation-speed report (METHODS.md sections 5-6, the paper's Fig. TimeCompare).

- :func:`timing_figure` (``figures/timing.png``): median time vs M, log-log, the
  four methods (APF centralized, APF distributed, CBF centralized, CBF
  distributed) with p5-p95 bands, in two panels: per step and per robot
  (METHODS.md 5); replay view, default solver configuration (``bench.claims.series``).
  When the compiled implementation was timed (METHODS.md 4.6), a second row of
  panels shows it (compiled APF both calls, compiled CBF centralized and distributed;
  the python cbf-central where its compiled impl was not timed), in the same colours per
  algorithm and on the same time axis.
  Cells that stopped at their time budget are drawn hollow.
- :func:`breakdown_figure` (``figures/timing_breakdown.png``): where one call's
  time goes (geometry, build, solve, overhead), per method, at M = 100 and at the
  largest M measured for all four. A call is the centralized call for all robots
  or one robot's distributed call; bars show shares of the sum of the part
  medians, and the label gives the median of the whole call.

Styles, fonts and resolution: :mod:`bench.report.style`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter

from bench import claims, files
from bench.report.style import METHOD_STYLES, NOTE_FONTSIZE, PART_COLORS, new_figure, styled

PARTS = (  # (column, part of a call)
    ("geometry_median_us", "geometry"),
    ("build_median_us", "build"),
    ("solve_median_us", "solve"),
    ("overhead_median_us", "overhead"),
)


def machine_line(env: dict[str, Any] | None, timing: pd.DataFrame | None = None) -> str:
    """'CPU, N cores, date' for figure titles, from environment.json or the table's metadata."""
    from bench.environment import cpu_description

    env = env or {}
    cpu = cpu_description(env) if env.get("cpu") else ""
    cpu = " ".join(cpu.replace("(R)", "").replace("(TM)", "").replace(" CPU", "").split())
    cores = env.get("cores_available") or env.get("cores")
    date = str(env.get("timestamp") or "")[:10]
    if timing is not None and not timing.empty:
        if not date:
            date = str(timing["timestamp"].max())[:10]
        if not cpu:
            cpu = str(timing["host"].iloc[0])
    parts = [p for p in (cpu, f"{cores} cores" if cores else "", date) if p]
    return ", ".join(parts)


def _format_us(value: float, _pos: int | None = None) -> str:
    """Tick label for a time in microseconds: 10 us, 1 ms, 2 s."""
    if value <= 0 or not math.isfinite(value):
        return ""
    for scale, unit in ((1e6, "s"), (1e3, "ms"), (1.0, "µs")):
        if value >= scale:
            v = value / scale
            return f"{v:.3g} {unit}"
    return f"{value:.2g} µs"


def _style_loglog(ax: Any) -> None:
    from matplotlib.ticker import FuncFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _p: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_locator(LogLocator(base=10, numticks=12))
    ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0), numticks=12))
    ax.yaxis.set_major_formatter(FuncFormatter(_format_us))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)


def _style_key(method: claims.Method) -> str:
    """The style of a method: its python counterpart's (one colour per algorithm)."""
    return method.key.removesuffix(f"-{method.impl}") if method.impl != "python" else method.key


def _draw_method(ax: Any, s: pd.DataFrame, method: claims.Method, label: str) -> None:
    """One method's median curve vs M with its p5-p95 band; budget stops drawn hollow."""
    style = METHOD_STYLES[_style_key(method)]
    m = s["robots"].to_numpy(dtype=float)
    median = s["median_us"].to_numpy()
    ax.fill_between(
        m, s["p5_us"].to_numpy(), s["p95_us"].to_numpy(), color=style.color, alpha=0.15, lw=0
    )
    ax.plot(
        m,
        median,
        color=style.color,
        ls=style.linestyle,
        marker=style.marker,
        ms=5,
        lw=1.8,
        label=label,
    )
    hit = s["budget_hit"].to_numpy(dtype=bool)
    if hit.any():
        ax.plot(
            m[hit],
            median[hit],
            ls="none",
            marker=style.marker,
            ms=9,
            mfc="white",
            mec=style.color,
            mew=1.5,
        )


def _draw_strongest(ax: Any, timing: pd.DataFrame, impl: str) -> list[int]:
    """The strongest CBF centralized of ``impl`` stitched per M (selected on pass 0, its
    later passes' median; ``bench.report.strongest``), each point labelled with its
    configuration; returns its M."""
    from bench.report.strongest import curve

    points = curve(timing, impl)
    if not points:
        return []
    style = METHOD_STYLES["cbf-central-strongest"]
    m = [p[0] for p in points]
    ax.plot(
        m,
        [p[1] for p in points],
        color=style.color,
        ls=style.linestyle,
        marker=style.marker,
        ms=7,
        lw=1.2,
        label="CBF centralized, strongest per M (selected on pass 0, later passes shown)",
    )
    for robots, us, text in points:
        ax.annotate(
            text,
            (robots, us),
            textcoords="offset points",
            xytext=(0, -11),
            ha="center",
            fontsize=6,
            color=style.color,
        )
    return m


# The panels of timing.png: (impl, the methods drawn, title of the row). The compiled row
# draws the python cbf-central where its compiled impl has no rows (older folders), so that
# the centralized comparison is on the panel.
PANEL_ROWS = (
    ("python", claims.METHODS, "python"),
    ("compiled", (*claims.COMPILED_METHODS, claims.CBF_CENTRAL), "compiled"),
)


def _series(data: claims.TimingData, method: claims.Method, unit: str) -> pd.DataFrame:
    s = data.series(method, unit)
    return s[s["median_us"] > 0] if not s.empty else s


def _has_compiled(data: claims.TimingData) -> bool:
    return any(not data.series(m, "robot").empty for m in claims.COMPILED_METHODS)


@styled
def timing_figure(
    data: claims.TimingData, env: dict[str, Any] | None = None, title: str | None = None
) -> Figure:
    """Median time vs M with p5-p95 bands; left per step, right per robot; a second row
    of panels with the compiled implementation when it was timed. title: the figure's
    first line (default: the dense scenario's)."""
    timing = data.table
    rows = PANEL_ROWS if _has_compiled(data) else PANEL_ROWS[:1]
    fig = new_figure(12.0, 1.2 + 4.0 * len(rows))
    axes = np.atleast_2d(fig.subplots(len(rows), 2, sharey="col", squeeze=False))
    robots: set[int] = set()
    letters = iter("abcd")
    for row_axes, (impl, methods, row_title) in zip(axes, rows, strict=True):
        for ax, unit, panel in (
            (row_axes[0], "step", "per step: one control step of the whole swarm"),
            (row_axes[1], "robot", "per robot: one robot's share or own call"),
        ):
            for method in methods:
                s = _series(data, method, unit)
                stand_in = method == claims.CBF_CENTRAL and impl != "python"
                if s.empty or (
                    stand_in and not _series(data, claims.CBF_CENTRAL_COMPILED, unit).empty
                ):
                    continue
                robots.update(int(v) for v in s["robots"])
                label = method.label
                if impl != "python" and method.impl == "python":
                    label += " (python)"
                _draw_method(ax, s, method, label)
            if unit == "step":
                robots.update(_draw_strongest(ax, timing, impl))
            _style_loglog(ax)
            ax.set_title(f"({next(letters)}) {row_title}, {panel}", loc="left", fontsize=10)
            ax.set_xlabel("robots M")
            ax.set_ylabel(f"median time per {unit} (band: p5-p95)")
        handles, labels = row_axes[0].get_legend_handles_labels()
        if not handles:
            handles, labels = row_axes[1].get_legend_handles_labels()
        if handles and len(rows) > 1:
            row_axes[1].legend(handles, labels, fontsize=NOTE_FONTSIZE, loc="upper left")
    if robots:
        ticks = sorted(robots)
        for ax in axes.ravel():
            ax.set_xticks(ticks)
            ax.set_xlim(min(ticks) / 1.25, max(ticks) * 1.25)
            ax.tick_params(axis="x", labelrotation=45 if len(ticks) > 8 else 0)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if not handles:
        handles, labels = axes[0][1].get_legend_handles_labels()
    if len(rows) > 1:  # each row has its legend
        handles, labels = [], []
    notes = [
        "distributed per step = the slowest robot's call at a state (a max over M calls: "
        "it catches every preemption on a busy machine)"
    ]
    if any(len(s) and s["budget_hit"].any() for s in _all_series(data)):
        notes.append("hollow marker: the pass stopped at its time budget")
    if handles or len(rows) > 1:
        leg = fig.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=4,
            frameon=False,
            title="; ".join(notes),
            title_fontsize=NOTE_FONTSIZE,
        )
        leg.get_title().set_color("0.35")
    where = machine_line(env, timing)
    first = title or (
        "Calculation speed, dense scenario, the APF's recorded states (replay), default solvers"
    )
    fig.suptitle(first + (f"\n{where}" if where else ""))
    return fig


def _all_series(data: claims.TimingData) -> list[pd.DataFrame]:
    return [data.series(m, u) for m in claims.ALL_METHODS for u in ("step", "robot")]


def _call_rows(data: claims.TimingData, method: claims.Method) -> pd.DataFrame:
    unit = claims.PRIMARY_UNIT[method.mode]
    rows = data.series(method, unit)
    return rows.set_index("robots") if not rows.empty else rows


def breakdown_robots(data: claims.TimingData) -> list[int]:
    """M = 100 (if measured for every method present) and the largest M common to them."""
    present = [s for s in (_call_rows(data, m) for m in claims.METHODS) if not s.empty]
    if not present:
        return []
    common = sorted(set.intersection(*(set(s.index) for s in present)))
    if not common:
        return []
    out = [100] if 100 in common else []
    if common[-1] not in out:
        out.append(int(common[-1]))
    return out


def _draw_call_shares(ax: Any, y: float, r: pd.DataFrame, m: int, call: str) -> None:
    """One bar: the shares [%] of the parts of a call at M = m, and the call's median."""
    parts = np.array([r.at[m, col] for col, _ in PARTS], dtype=float)
    parts = np.nan_to_num(parts, nan=0.0).clip(min=0.0)
    total = parts.sum()
    left = 0.0
    for value, (_, label) in zip(parts, PARTS, strict=True):
        share = 100.0 * value / total if total > 0 else 0.0
        ax.barh(
            y,
            share,
            left=left,
            color=PART_COLORS[label],
            height=0.62,
            label=label,
            edgecolor="white",
            lw=0.6,
        )
        if share >= 9:
            ax.text(
                left + share / 2,
                y,
                f"{share:.0f}%",
                ha="center",
                va="center",
                fontsize=9,
                color="white",
            )
        left += share
    median = _format_us(float(r.at[m, "median_us"]))
    ax.text(101.5, y, f"{median}\nper {call}", va="center", fontsize=9)


@styled
def breakdown_figure(data: claims.TimingData, env: dict[str, Any] | None = None) -> Figure:
    """Shares of geometry, build, solve and overhead in one call, per method, at 1-2 M values."""
    timing = data.table
    ms = breakdown_robots(data)
    rows = {m.key: _call_rows(data, m) for m in claims.METHODS}
    methods = [m for m in claims.METHODS if not rows[m.key].empty]
    n = max(len(ms), 1)
    fig = new_figure(6.2 * n, 1.0 + 0.75 * max(len(methods), 1) + 1.2)
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False)).ravel()
    if not ms:
        axes[0].text(0.5, 0.5, "no common robot count", ha="center", va="center")
        axes[0].set_axis_off()
    for ax, m in zip(axes, ms, strict=False):
        y = np.arange(len(methods))[::-1]
        for yi, method in zip(y, methods, strict=True):
            if m in rows[method.key].index:
                call = "step" if method.mode == "centralized" else "robot call"
                _draw_call_shares(ax, yi, rows[method.key], m, call)
        ax.set_yticks(y, [m_.label for m_ in methods] if ax is axes[0] else [])
        ax.set_xlim(0, 100)
        ax.set_xlabel("share of the call's time [%]")
        ax.set_title(f"M = {m}", loc="left")
        ax.spines[["top", "right"]].set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=False))
    if uniq:
        fig.legend(uniq.values(), uniq.keys(), loc="outside lower center", ncol=4, frameon=False)
    where = machine_line(env, timing)
    fig.suptitle(
        "Where one controller call spends its time (medians of each part, replay view)"
        + (f"\n{where}" if where else "")
    )
    return fig


def write_timing_figures(
    data: claims.TimingData, folder: str | Path, env: dict[str, Any] | None = None
) -> list[Path]:
    """Write ``timing.png`` and ``timing_breakdown.png`` into ``folder`` (none without data)."""
    folder = Path(folder)
    if data.table.empty:
        return []
    out = [files.savefig(timing_figure(data, env), folder / "timing.png")]
    if breakdown_robots(data):
        out.append(files.savefig(breakdown_figure(data, env), folder / "timing_breakdown.png"))
    return out
