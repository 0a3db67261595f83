"""One look for every figure of the report (METHODS.md 6): resolution, fonts, colours.

Figures are built with the object-oriented matplotlib API on the Agg canvas
(:func:`new_figure`), never pyplot, so no global state or display is involved;
:func:`styled` applies :data:`FONTS` while a figure's artists are created (fonts
are fixed then). Colours: a style per curve of the timing figures
(:data:`METHOD_STYLES`, keyed by ``bench.claims.Method.key``), the parts of a call,
and the lines, limits and speeds of the simulation figures.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 130
FONTS: Any = {  # rcParams (Any: mypy wants rcParams literals)
    "font.size": 11,
    "axes.titlesize": 11,
    "axes.labelsize": 11,
    "legend.fontsize": 10,
    "xtick.labelsize": 10,
    "ytick.labelsize": 10,
    "figure.titlesize": 12,
}
NOTE_FONTSIZE = 8.5  # small print in a figure (a legend's title of notes)

LINE_COLOR = "#1f4e79"  # a measured quantity over time (the simulation figures)
LIMIT_COLOR = "#c0392b"  # safety limits: 2 r_s, r_s, the safety discs' edges
SPEED_CMAP = "viridis"  # robots coloured by v_m


@dataclass(frozen=True)
class MethodStyle:
    """How one curve of Fig. TimeCompare is drawn."""

    color: str
    marker: str
    linestyle: str


METHOD_STYLES = {
    "apf-central": MethodStyle("#1f77b4", "o", "-"),
    "apf-distributed": MethodStyle("#17becf", "s", "--"),
    "cbf-central": MethodStyle("#d62728", "^", "-"),
    "cbf-central-all": MethodStyle("#8c564b", "v", ":"),
    "cbf-central-certified": MethodStyle("#9467bd", "P", "-."),
    "cbf-central-decomposed": MethodStyle("#e377c2", "<", "-"),
    # the strongest CBF centralized stitched per M (bench.report.strongest), not a method
    "cbf-central-strongest": MethodStyle("#222222", "*", ":"),
    "cbf-distributed": MethodStyle("#ff7f0e", "D", "--"),
    "cbf-distributed-free": MethodStyle("#bcbd22", "X", ":"),  # its free check
}
PART_COLORS = {  # the parts of a call (timing_breakdown.png)
    "geometry": "#4c72b0",
    "build": "#55a868",
    "solve": "#c44e52",
    "overhead": "#bbbbbb",
}


def new_figure(
    width: float, height: float, layout: Literal["constrained"] | None = "constrained"
) -> Figure:
    """A figure of ``width`` x ``height`` inches at :data:`DPI`, constrained layout (or
    ``layout``: None for margins the caller fixes), Agg."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def styled(build: Callable[..., Figure]) -> Callable[..., Figure]:
    """Build the figure under :data:`FONTS`."""

    @functools.wraps(build)
    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with rc_context(FONTS):
            return build(*args, **kwargs)

    return wrapper
