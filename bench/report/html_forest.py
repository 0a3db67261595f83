"""The claims of the HTML report as forest plots (METHODS.md 9), plotly.

:func:`claim_figures`: one figure per claim, one row per judgement (``bench.claims``):
its statistic and interval (error bar), its threshold (a tick on its row; dashed lines
at the headline thresholds) and its verdict (colour; one trace per verdict, so a legend
click hides one). Claim (d) has no judgements: its rows are the table's sources, the
infeasible share [%] with its Clopper-Pearson interval against ``INFEASIBLE_SHARE``.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

import pandas as pd

from bench import claims
from bench.report.html_figures import VERDICT_COLORS, layout

_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_NUMBER = re.compile(rf"({_FLOAT})(?:\s*/\s*({_FLOAT}))?")  # a number, or a fraction a/b
_READING = {claims.HEADLINE: "", claims.SECOND: "2nd, ", claims.CONTEXT: "context, "}


def thresholds(text: str) -> list[float]:
    """The numbers of a threshold in words: '> 2' -> [2.0], 'in (0.8, 1.25)' -> [0.8, 1.25],
    'in (1/2, 2)' -> [0.5, 2.0]."""
    return [float(a) / (float(b) if b else 1.0) for a, b in _NUMBER.findall(text)]


def _row_label(j: claims.Judgement) -> str:
    impl = "" if j.impl == "python" else f", {j.impl}"
    tag = f"{_READING.get(j.reading, '')}{j.threshold}"
    return f"{j.method}, {j.scope} [{j.states_from}{impl}] ({tag})"


def _finite(values: list[float], fallback: float) -> list[float]:
    return [v if math.isfinite(v) else fallback for v in values]


def _distinct(rows: list[dict[str, Any]]) -> None:
    """One category per row: rows sharing a label name their statistic (``what``), then
    a number if that is not enough."""
    counts = Counter(r["label"] for r in rows)
    for r in rows:
        if counts[r["label"]] > 1 and r.get("what"):
            r["label"] = f"{r['label']}: {r['what']}"
    seen: Counter[str] = Counter()
    for r in rows:
        seen[r["label"]] += 1
        if seen[r["label"]] > 1:
            r["label"] = f"{r['label']} #{seen[r['label']]}"


def forest(
    rows: list[dict[str, Any]],
    title: str,
    x_title: str,
    lines: list[float],
    log: bool,
    *,
    colors: dict[str, str] | None = None,
    solid: Sequence[float] = (),
    row_height: int = 22,
) -> Any:
    """A forest plot: rows of {label, estimate, lo, hi, ticks, verdict, hover}, one trace
    per verdict (a legend click hides one; ``colors``: verdict -> colour, default the
    claims' ``VERDICT_COLORS``), threshold ticks, dashed lines at ``lines``, solid ones
    at ``solid`` (``tubebench compare``'s no-change line), ``row_height`` px a row."""
    import plotly.graph_objects as go

    colors = VERDICT_COLORS if colors is None else colors

    fig = go.Figure()
    _distinct(rows)
    labels = [r["label"] for r in rows]
    values = [v for r in rows for v in (r["estimate"], r["lo"], r["hi"]) if math.isfinite(v)]
    top = max([*values, *lines, *solid, 1e-12]) * 1.5
    # a log axis only when every value drawn is positive: a noisy run's estimate can be
    # negative with an open interval (claim (b)'s added time, lo = -inf)
    log = log and all(v > 0 for v in [*values, *lines, *solid])
    for verdict in dict.fromkeys(r["verdict"] for r in rows):
        part = [r for r in rows if r["verdict"] == verdict]
        est = _finite([r["estimate"] for r in part], math.nan)
        hi = _finite([r["hi"] for r in part], top)
        lo = _finite([r["lo"] for r in part], math.nan)
        fig.add_trace(
            go.Scatter(
                x=est,
                y=[r["label"] for r in part],
                mode="markers",
                name=verdict,
                marker={"color": colors.get(verdict, "#555"), "size": 10},
                error_x={
                    "type": "data",
                    "symmetric": False,
                    "array": [
                        h - e if math.isfinite(e) else 0 for h, e in zip(hi, est, strict=True)
                    ],
                    "arrayminus": [
                        e - v if math.isfinite(e) and math.isfinite(v) else 0
                        for v, e in zip(lo, est, strict=True)
                    ],
                    "thickness": 2,
                    "width": 5,
                },
                customdata=[r["hover"] for r in part],
                hovertemplate="%{customdata}<extra></extra>",
            )
        )
    tick_x = [t for r in rows for t in r["ticks"]]
    tick_y = [r["label"] for r in rows for _ in r["ticks"]]
    if tick_x:
        fig.add_trace(
            go.Scatter(
                x=tick_x,
                y=tick_y,
                mode="markers",
                name="threshold",
                marker={
                    "symbol": "line-ns-open",
                    "size": 16,
                    "color": "#333",
                    "line": {"width": 2},
                },
                hovertemplate="threshold %{x:.4g}<extra></extra>",
            )
        )
    for value in lines:
        fig.add_vline(x=value, line={"dash": "dash", "color": "#555", "width": 1})
    for value in solid:
        fig.add_vline(x=value, line={"color": "#222", "width": 1.5})
    layout(fig, title, 150 + row_height * len(rows))
    fig.update_yaxes(
        categoryorder="array", categoryarray=labels[::-1], automargin=True, tickfont={"size": 11}
    )
    fig.update_xaxes(title=x_title, type="log" if log else "linear", zeroline=False)
    if log and values:
        fig.update_xaxes(
            tickvals=(ticks := log_ticks(min([*values, *lines, *solid]), top)),
            ticktext=[f"{t:g}" for t in ticks],
        )
    fig.update_layout(margin={"t": 50})
    fig.update_layout(
        legend={"orientation": "h", "y": 1.0, "yanchor": "bottom", "x": 1.0, "xanchor": "right"}
    )
    return fig


def log_ticks(lo: float, hi: float) -> list[float]:
    """1-2-5 ticks from ``lo`` / 2 to ``hi`` * 2 (both > 0); only the powers of ten when
    that would give more than 12."""
    ticks = [
        (m, m * 10.0**k)
        for k in range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1)
        for m in (1, 2, 5)
    ]
    inside = [(m, t) for m, t in ticks if lo / 2 <= t <= hi * 2]
    if len(inside) > 12:
        inside = [(m, t) for m, t in inside if m == 1]
    return [t for _, t in inside]


def _judgement_rows(c: claims.ClaimResult) -> list[dict[str, Any]]:
    rows = []
    for j in c.judgements:
        hover = (
            f"<b>{j.statistic}</b><br>{j.method}, {j.scope}<br>states of {j.states_from}, "
            f"{j.impl}, {j.reading}<br>value {j.estimate:.4g} [{j.lo:.4g}, {j.hi:.4g}]"
            f"<br>threshold {j.threshold}: {j.verdict}"
        )
        rows.append(
            {
                "label": _row_label(j),
                "what": j.statistic.split(" over ")[0],
                "estimate": j.estimate,
                "lo": j.lo,
                "hi": j.hi,
                "ticks": thresholds(j.threshold),
                "verdict": j.verdict,
                "hover": hover,
            }
        )
    return rows


def _share_rows(t: pd.DataFrame) -> list[dict[str, Any]]:
    """(d): the infeasible share [%] of each source, with its interval."""
    rows: list[dict[str, Any]] = []
    for _, r in t.iterrows():
        relax = r.get("relax")
        pairs = r.get("pairs")
        form = (
            f", {pairs} pairs"
            if isinstance(pairs, str) and pairs not in ("-", "neighbours")
            else ""
        )
        label = f"{r['source']}: {r['controller']}, relax {relax}{form}"
        context = "context (relaxed)" if relax != "none" else "context"  # no verdict of its own
        verdict = r.get("verdict") if isinstance(r.get("verdict"), str) else context
        share, lo, hi = (100.0 * float(r[c]) for c in ("share", "share_lo", "share_hi"))
        hover = (
            f"<b>{label}</b><br>{int(r['infeasible'])} infeasible of {int(r['solves'])} solves"
            f"<br>share {share:.3g} % [{lo:.3g}, {hi:.3g}]<br>{verdict}"
        )
        rows.append(
            {
                "label": label,
                "estimate": share,
                "lo": lo,
                "hi": hi,
                "ticks": [],
                "verdict": verdict,
                "hover": hover,
            }
        )
    return rows


def claim_rows(c: claims.ClaimResult) -> list[dict[str, Any]]:
    """The forest rows of one claim ({label, estimate, lo, hi, ticks, verdict, hover},
    labels made distinct): its judgements, or (d)'s sources; [] without numbers."""
    if c.judgements:
        rows = _judgement_rows(c)
    elif c.table is not None and not c.table.empty and "share" in c.table:
        rows = _share_rows(c.table)
    else:
        return []
    _distinct(rows)
    return rows


def claim_figures(results: list[claims.ClaimResult]) -> list[tuple[str, Any]]:
    """(div id, forest plot) per claim with numbers."""
    out = []
    for c in results:
        title = f"({c.key}) per judgement: value, interval, threshold, verdict"
        if c.judgements:
            rows = claim_rows(c)
            lines = sorted(
                {
                    t
                    for j in c.judgements
                    if j.reading == claims.HEADLINE
                    for t in thresholds(j.threshold)
                }
            )
            positive = all(r["lo"] > 0 for r in rows if math.isfinite(r["lo"]))
            x_title = "statistic, with its interval"
            out.append((f"claim-{c.key}", forest(rows, title, x_title, lines, positive)))
        elif c.table is not None and not c.table.empty and "share" in c.table:
            rows = claim_rows(c)
            x_title = (
                f"infeasible share of the solves [%] ({claims.FEASIBILITY_CONFIDENCE:.0%} interval)"
            )
            lines = [100.0 * claims.INFEASIBLE_SHARE]
            out.append((f"claim-{c.key}", forest(rows, title, x_title, lines, False)))
    return out
