"""The interactive figures of the HTML report (METHODS.md 6): plotly, from the numbers
REPORT.md prints (``bench.report.inputs``).

- :func:`timing_figures`: median time vs M, log-log, one figure per unit (per step, per
  robot), every method in both implementations and both state families, with p5-p95
  bands; the hover gives median, p5, p95, states and passes; a legend click hides a
  curve and its band (one legend group). The APF's states show; cbf-central's are in
  the legend, a click away. Given two folders' data (``tubebench compare``) it overlays
  them, A pale with open markers, B full (:data:`LOOKS`).
- the claims' forest plots are in ``bench.report.html_forest``.
- :func:`robustness_figure`: success rate and margins against each disturbance level
  (the ideal robot at level 0), one legend entry per configuration and scenario.

Colours per method are ``bench.report.style``'s, so the page and the PNGs agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bench import claims, defaults
from bench.report.style import LIMIT_COLOR, METHOD_STYLES

VERDICT_COLORS = {
    claims.HOLDS: "#2e7d32",
    claims.FAILS: "#c62828",
    claims.INCONCLUSIVE: "#9e9e9e",
    claims.TRIMMED: "#f9a825",
    claims.INSUFFICIENT: "#6d4c41",
    claims.MIXED: "#6a1b9a",
}
UNITS = (("step", "per step: one control step of the whole swarm"), ("robot", "per robot"))
FONT = {"family": "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", "size": 13}
SYMBOLS = {"python": "circle", "compiled": "diamond"}


def layout(fig: Any, title: str, height: int) -> None:
    fig.update_layout(
        title={"text": title, "x": 0.01, "xanchor": "left"},
        height=height,
        font=FONT,
        template="plotly_white",
        margin={"l": 70, "r": 20, "t": 60, "b": 50},
        hoverlabel={"align": "left"},
    )


def rgba(hex_color: str, alpha: float) -> str:
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) for i in (0, 2, 4))
    return f"rgba({r},{g},{b},{alpha})"


def _style_key(method: claims.Method) -> str:
    return method.key.removesuffix(f"-{method.impl}") if method.impl != "python" else method.key


def time_text(us: float) -> str:
    """A time in microseconds as a tick label: '10 µs', '1 ms', '2 s'."""
    for scale, unit in ((1e6, "s"), (1e3, "ms"), (1.0, "µs")):
        if us >= scale:
            return f"{us / scale:g} {unit}"
    return f"{us:g} µs"


@dataclass(frozen=True)
class Look:
    """How one folder's curves are drawn when two are overlaid (``tubebench compare``):
    a prefix of each legend name, open markers, the line width, the trace opacity."""

    prefix: str
    open: bool
    width: float
    opacity: float


LOOKS = (Look("A: ", True, 1.5, 0.6), Look("B: ", False, 2.5, 1.0))  # A pale, B full


def _add_curves(fig: Any, data: claims.TimingData, unit: str, look: Look | None) -> None:
    """One band and one median trace per method and state family with data (``look``:
    None for the report's own look)."""
    import plotly.graph_objects as go

    for family in data.families():
        for method in claims.ALL_METHODS:
            s = data.series(method, unit, states_from=family)
            if s.empty:
                continue
            s = s[s["median_us"] > 0].sort_values("robots")
            if s.empty:
                continue
            color = METHOD_STYLES[_style_key(method)].color
            name = f"{look.prefix if look else ''}{method.label}, states of {family}"
            shown: Any = True if family == defaults.REFERENCE_CONTROLLER else "legendonly"
            x = s["robots"].to_numpy(dtype=float)
            lo, hi = s["p5_us"].to_numpy(dtype=float), s["p95_us"].to_numpy(dtype=float)
            fig.add_trace(
                go.Scatter(
                    x=np.concatenate([x, x[::-1]]),
                    y=np.concatenate([hi, lo[::-1]]),
                    fill="toself",
                    mode="lines",
                    fillcolor=rgba(color, 0.13),
                    line={"width": 0},
                    hoverinfo="skip",
                    legendgroup=name,
                    showlegend=False,
                    visible=shown,
                    name=f"{name} p5-p95",
                )
            )
            custom = np.column_stack(
                [lo, hi, s["states"].to_numpy(dtype=float), s["passes"].to_numpy(dtype=float)]
            )
            dash = "solid" if family == defaults.REFERENCE_CONTROLLER else "dot"
            line: dict[str, Any] = {
                "color": color,
                "dash": dash if method.impl == "python" else "dash",
            }
            symbol = SYMBOLS.get(method.impl, "circle")
            extra: dict[str, Any] = {}
            if look is not None:
                line["width"] = look.width
                symbol = f"{symbol}-open" if look.open else symbol
                extra["opacity"] = look.opacity
            fig.add_trace(
                go.Scatter(
                    x=x,
                    y=s["median_us"].to_numpy(dtype=float),
                    customdata=custom,
                    mode="lines+markers",
                    name=name,
                    legendgroup=name,
                    visible=shown,
                    line=line,
                    marker={"symbol": symbol, "size": 7},
                    hovertemplate=(
                        "<b>%{fullData.name}</b><br>M = %{x}<br>median %{y:.4g} µs<br>"
                        "p5 %{customdata[0]:.4g} µs, p95 %{customdata[1]:.4g} µs<br>"
                        "states %{customdata[2]:.0f}, passes %{customdata[3]:.0f}<extra></extra>"
                    ),
                    **extra,
                )
            )


def _finish(fig: Any, unit: str, title: str) -> Any | None:
    """Log axes with round ticks, the layout; None without a curve."""
    if not fig.data:
        return None
    layout(fig, title, 560)
    robots = sorted({int(x) for trace in fig.data[1::2] for x in trace.x})
    fig.update_xaxes(
        type="log", title="robots M", tickvals=robots, ticktext=[f"{m:g}" for m in robots]
    )
    ys = [float(v) for trace in fig.data[0::2] for v in trace.y if v > 0]
    powers = range(math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys))) + 1)
    fig.update_yaxes(
        type="log",
        title=f"median time per {unit} (band: p5-p95)",
        tickvals=[10.0**k for k in powers],
        ticktext=[time_text(10.0**k) for k in powers],
    )
    fig.update_layout(legend={"font": {"size": 11}, "groupclick": "togglegroup"})
    return fig


def timing_figure(data: claims.TimingData, unit: str, title: str) -> Any | None:
    """One unit's curves (module docstring); None without a curve."""
    import plotly.graph_objects as go

    fig = go.Figure()
    _add_curves(fig, data, unit, None)
    return _finish(fig, unit, title)


def compare_timing_figure(
    data: tuple[claims.TimingData, claims.TimingData], unit: str, title: str
) -> Any | None:
    """Two folders' curves of one unit overlaid, drawn in :data:`LOOKS`; None without one."""
    import plotly.graph_objects as go

    fig = go.Figure()
    for d, look in zip(data, LOOKS, strict=True):
        _add_curves(fig, d, unit, look)
    return _finish(fig, unit, title)


def timing_figures(
    data: claims.TimingData | tuple[claims.TimingData, claims.TimingData],
) -> list[tuple[str, Any]]:
    """(div id, figure) per unit with data; two folders' data overlaid in one figure."""
    out = []
    for unit, title in UNITS:
        text = f"Calculation speed, {title} (replay view)"
        if isinstance(data, tuple):
            fig = compare_timing_figure(data, unit, f"{text}: A pale, B full")
        else:
            fig = timing_figure(data, unit, text)
        if fig is not None:
            out.append((f"timing-{unit}", fig))
    return out


# -- robustness ------------------------------------------------------------------------

MEASURES = (
    ("success", "success", ("success_low", "success_high")),
    ("min_pair_margin_m_mean", "pair margin [m]", None),
    ("min_boundary_margin_m_mean", "boundary margin [m]", None),
)


def robustness_figure(summary: pd.DataFrame) -> Any | None:
    """Each measure (row: success rate with its Clopper-Pearson interval, min pair and
    boundary margins with their t intervals, means over seeds) against each axis's level
    (column); the ideal robot at 0."""
    from plotly.subplots import make_subplots

    from bench.robustness.plan import config_text
    from bench.robustness.summary import AXIS_ORDER

    rows = summary[summary["margin"].fillna(0.0) == 0.0]
    axes = [a for a in AXIS_ORDER if a in set(rows["axis"]) and a not in ("ideal", "combined")]
    if not axes:
        return None
    ref = rows[rows["axis"] == "ideal"]
    keys = ["scenario", "controller", "relax"]
    groups = list(rows.groupby(keys, sort=False).groups)
    fig = make_subplots(
        rows=len(MEASURES),
        cols=len(axes),
        shared_xaxes=True,
        shared_yaxes=True,
        column_titles=[("1 / a_max" if a == "a-max" else a) for a in axes],
        row_titles=[m[1] for m in MEASURES],
        horizontal_spacing=0.02,
        vertical_spacing=0.06,
    )
    palette = ["#1f77b4", "#d62728", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf"]
    for gi, (scenario, ctrl, relax) in enumerate(groups):
        name = f"{config_text(ctrl, relax)}, {scenario}"
        color = palette[gi % len(palette)]
        base = ref[
            (ref["scenario"] == scenario) & (ref["controller"] == ctrl) & (ref["relax"] == relax)
        ]
        for ci, axis in enumerate(axes, start=1):
            part = rows[
                (rows["axis"] == axis)
                & (rows["scenario"] == scenario)
                & (rows["controller"] == ctrl)
                & (rows["relax"] == relax)
            ]
            if axis != "control-period" and len(base):
                part = pd.concat([base.assign(level=np.inf if axis == "a-max" else 0.0), part])
            part = part.sort_values("level", ascending=axis != "a-max")
            x = part["level"].to_numpy(dtype=float)
            x = 1.0 / x if axis == "a-max" else x
            for ri, (col, label, bars) in enumerate(MEASURES, start=1):
                y = part[col].to_numpy(dtype=float)
                lo_col, hi_col = bars or (
                    col.replace("_mean", "_low"),
                    col.replace("_mean", "_high"),
                )
                lo, hi = part[lo_col].to_numpy(dtype=float), part[hi_col].to_numpy(dtype=float)
                fig.add_scatter(
                    x=x,
                    y=y,
                    row=ri,
                    col=ci,
                    mode="lines+markers",
                    name=name,
                    legendgroup=name,
                    showlegend=ri == 1 and ci == 1,
                    line={"color": color},
                    error_y={
                        "type": "data",
                        "symmetric": False,
                        "array": np.nan_to_num(hi - y).clip(0),
                        "arrayminus": np.nan_to_num(y - lo).clip(0),
                        "thickness": 1,
                        "color": rgba(color, 0.45),
                    },
                    hovertemplate=(
                        f"<b>{name}</b><br>{axis} %{{x:.3g}}<br>{label} %{{y:.3g}}<extra></extra>"
                    ),
                )
    for ri in (2, 3):
        for ci in range(1, len(axes) + 1):
            fig.add_hline(
                y=0.0, row=ri, col=ci, line={"dash": "dash", "color": LIMIT_COLOR, "width": 1}
            )
    layout(fig, "Robustness: one disturbance at a time (level 0: the ideal robot)", 720)
    fig.update_layout(legend={"orientation": "h", "y": -0.06, "yanchor": "top"})
    return fig
