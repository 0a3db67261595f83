"""``figures/robustness.png`` (METHODS.md 3.2, 6): each measure against each disturbance axis.

One row of panels per axis run, one column per measure: success rate (all arrived
and no violation) with its Clopper-Pearson interval, min pair and boundary margins
(mean and t interval over seeds; below 0 is a violation), deepest penetration,
progress speed along the tube, last arrival (runs where everyone arrived). One line
per configuration (colour) and scenario (line style); the ideal robot at the
scenario's dt is the hollow marker at x = 0 (control period: at T_c = dt). The
acceleration limit is plotted as 1 / a_max, so that x = 0 is "no limit" there too. A
three-dimensional scenario is drawn like any other, "(3-D)" in its legend entry.
Margin-search rows (margin > 0) are not drawn. Styles: :mod:`bench.report.style`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from bench import files
from bench.report.robustness import three_d_scenarios
from bench.report.style import LIMIT_COLOR, new_figure, styled
from bench.robustness.plan import AXES, config_text
from bench.robustness.summary import AXIS_ORDER, PER_OBSERVER

# measure column prefix -> (panel title, error bar columns or None)
MEASURES = (
    ("success", "success rate", ("success_low", "success_high")),
    ("min_pair_margin_m", "min pair margin [m]", None),
    ("min_boundary_margin_m", "min boundary margin [m]", None),
    ("max_penetration_m", "deepest penetration [m]", ()),
    ("progress_speed_mps", "progress speed [m/s]", None),
    ("last_arrival_s", "last arrival [s]", None),
)
LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D")


def _x(axis: str, level: Any) -> Any:
    """The plotted level: 1 / a_max for the acceleration limit, else the level."""
    if axis == "a-max":
        return 1.0 / np.asarray(level, dtype=float)  # no limit (inf) -> 0
    return np.asarray(level, dtype=float)


def _label(axis: str) -> str:
    if axis == "a-max":
        return "1 / a_max [s^2/m] (0: no limit)"
    if axis == PER_OBSERVER:
        return "sensing noise sigma [m], per-observer"
    return AXES[axis].label


def _series(part: pd.DataFrame, col: str, bars: Any) -> tuple[Any, Any]:
    """y values and asymmetric error bars (or None) of one measure."""
    if bars == ():
        return part[col].to_numpy(), None
    y = part[col if bars else f"{col}_mean"].to_numpy()
    lo_col, hi_col = bars if bars else (f"{col}_low", f"{col}_high")
    lo, hi = part[lo_col].to_numpy(), part[hi_col].to_numpy()
    err = np.vstack([np.nan_to_num(y - lo), np.nan_to_num(hi - y)])
    return y, np.clip(err, 0.0, None)


@styled
def robustness_figure(summary: pd.DataFrame) -> Figure:
    """The figure of a ``bench.robustness.summary.summarize`` table (module docstring)."""
    rows = summary[summary["margin"].fillna(0.0) == 0.0]
    axes_run = [a for a in AXIS_ORDER if a in set(rows["axis"]) and a not in ("ideal", "combined")]
    ref = rows[rows["axis"] == "ideal"]
    configs = list(
        dict.fromkeys(
            config_text(c, r) for c, r in zip(rows["controller"], rows["relax"], strict=True)
        )
    )
    scen = list(dict.fromkeys(rows["scenario"]))
    solid = set(three_d_scenarios(scen))  # marked "(3-D)" in the legend (METHODS.md 2.10)
    colors = {c: f"C{i % 10}" for i, c in enumerate(configs)}
    n_rows = max(1, len(axes_run))
    lines = rows[["scenario", "controller", "relax"]].drop_duplicates()
    legend_rows = -(-len(lines) // 4)  # the legend's 4 columns
    width, height = 3.1 * len(MEASURES), 2.5 * n_rows + 0.8 + 0.22 * legend_rows
    # fixed margins [in] (constrained layout measured every tick label of the 36 panels:
    # 5 of the figure's 14 s): room for the row labels, the titles and the legend rows
    fig = new_figure(width, height, layout=None)
    bottom = 0.55 + 0.22 * legend_rows
    margins = {
        "left": 0.8 / width,
        "right": 1 - 0.15 / width,
        "top": 1 - 0.7 / height,
        "bottom": bottom / height,
        "wspace": 0.32,
        "hspace": 0.3,
    }
    grid = np.atleast_2d(fig.subplots(n_rows, len(MEASURES), squeeze=False, gridspec_kw=margins))
    for r, axis in enumerate(axes_run):
        data = rows[rows["axis"] == axis]
        for c, (col, title, bars) in enumerate(MEASURES):
            ax = grid[r, c]
            for (scenario, ctrl, relax), part in data.groupby(
                ["scenario", "controller", "relax"], sort=False
            ):
                cfg, si = config_text(ctrl, relax), scen.index(scenario)
                style = {"color": colors[cfg], "marker": MARKERS[si % len(MARKERS)]}
                base = ref[
                    (ref["scenario"] == scenario)
                    & (ref["controller"] == ctrl)
                    & (ref["relax"] == relax)
                ]
                if len(base) and axis != "control-period":  # the line starts at the ideal
                    part = pd.concat([base.assign(level=np.inf if axis == "a-max" else 0.0), part])
                part = part.sort_values("level", ascending=axis != "a-max")
                y, err = _series(part, col, bars)
                ax.errorbar(
                    _x(axis, part["level"]),
                    y,
                    yerr=err,
                    ls=LINESTYLES[si % len(LINESTYLES)],
                    ms=4,
                    lw=1.2,
                    capsize=2,
                    label=f"{cfg}, {scenario}" + (" (3-D)" if scenario in solid else ""),
                    **style,
                )
                if len(base):
                    y0, _ = _series(base, col, bars)
                    x0 = float(base["dt"].iloc[0]) if axis == "control-period" else 0.0
                    ax.plot([x0], y0[:1], mfc="white", ms=6, ls="none", **style)
            if col in ("min_pair_margin_m", "min_boundary_margin_m"):
                ax.axhline(0.0, color=LIMIT_COLOR, ls="--", lw=1.0)
            if r == 0:
                ax.set_title(title)
            if c == 0:
                ax.set_ylabel(_label(axis), fontsize=9)
            ax.grid(True, alpha=0.3)
    handles, labels = grid[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="lower center",
            bbox_to_anchor=(0.5, 0.08 / height),
            ncol=min(4, len(labels)),
            fontsize=8,
        )
    fig.suptitle(
        "Robustness: one disturbance at a time (hollow: the ideal robot)",
        y=1 - 0.12 / height,
        va="top",
    )
    return fig


def write_figures(summary: pd.DataFrame, folder: Path) -> list[Path]:
    """``robustness.png`` (every scenario) and, with several, ``robustness-<scenario>.png``."""
    if summary.empty or not (summary["axis"] != "ideal").any():
        return []
    written = [files.savefig(robustness_figure(summary), folder / "robustness.png")]
    scen = list(dict.fromkeys(summary["scenario"]))
    if len(scen) > 1:
        for name in scen:
            part = summary[summary["scenario"] == name]
            written.append(
                files.savefig(robustness_figure(part), folder / f"robustness-{Path(name).stem}.png")
            )
    return written
