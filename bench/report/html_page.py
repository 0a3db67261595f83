"""``REPORT.html``: the interactive report of a results folder, beside REPORT.md (METHODS.md 6).

One self-contained file that works offline: plotly's JavaScript is inlined once in the
head, nothing is fetched from a network; a file: URL opens it in any browser. It renders
the same :class:`bench.report.inputs.Inputs` as REPORT.md: the timing curves
(``bench.report.html_figures``) and the claims' forest plots (``bench.report.html_forest``),
the safety and robustness tables (``bench.report.safety.safety_tables``,
``bench.report.robustness.robustness_tables``;
a click on a header sorts), the robustness curves, the animation when the folder has
one (a ``<video>`` of the file beside the page, not copied in) and the environment.
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Any

from bench import files
from bench.report import html_figures, html_forest
from bench.report.document import environment_rows, package_rows
from bench.report.figures import machine_line
from bench.report.inputs import Inputs
from bench.report.inputs import load as load_inputs
from bench.report.markdown import TextTable
from bench.report.paths import HTML_REPORT, animation_path, link_base

PLOT_CONFIG = {"displaylogo": False, "responsive": True, "showTips": False}

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
  color: #222; background: #f6f7f9; line-height: 1.45; }
header { background: #1f4e79; color: #fff; padding: 18px 32px 14px; }
header h1 { margin: 0 0 4px; font-size: 1.6em; }
header p { margin: 2px 0; opacity: .9; }
nav { position: sticky; top: 0; z-index: 10; background: #fff; border-bottom: 1px solid #ddd;
  padding: 8px 32px; }
nav a { margin-right: 18px; color: #1f4e79; text-decoration: none; font-weight: 600; }
main { max-width: 1360px; margin: 0 auto; padding: 8px 32px 48px; }
section { background: #fff; border: 1px solid #e2e4e8; border-radius: 8px; padding: 8px 20px 16px;
  margin: 18px 0; }
h2 { color: #1f4e79; border-bottom: 2px solid #e2e4e8; padding-bottom: 4px; }
.badges { display: flex; flex-wrap: wrap; gap: 8px; margin: 10px 0 2px; }
.badge { display: inline-block; padding: 3px 10px; border-radius: 12px; color: #fff;
  font-size: .9em; font-weight: 600; }
.claim { border-top: 1px solid #eee; padding-top: 6px; }
blockquote { margin: 6px 0; padding: 4px 12px; border-left: 4px solid #c9d6e3; color: #444; }
.note { color: #555; font-size: .92em; }
.plot { width: 100%; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: .86em; margin: 6px 0 14px; }
th, td { border: 1px solid #e0e0e0; padding: 3px 7px; }
td { white-space: nowrap; }
th { background: #eef2f6; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th:hover { background: #dde6ef; }
th[aria-sort=ascending]::after { content: " ▲"; }
th[aria-sort=descending]::after { content: " ▼"; }
td.r { text-align: right; font-variant-numeric: tabular-nums; }
tbody tr:nth-child(even) { background: #fafbfc; }
code { background: #f0f2f4; padding: 0 3px; border-radius: 3px; }
video { max-width: 100%; }
"""

# A click on a header sorts its table by that column: numbers (the first one in a cell,
# "1,234" read as 1234) numerically, other cells as text; a second click reverses.
SORT_JS = """
document.querySelectorAll("table.sortable th").forEach(function (th, _) {
  th.addEventListener("click", function () {
    var table = th.closest("table"), body = table.tBodies[0];
    var col = Array.prototype.indexOf.call(th.parentNode.children, th);
    var asc = th.getAttribute("aria-sort") !== "ascending";
    table.querySelectorAll("th").forEach(function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    function key(row) {
      var text = row.children[col].textContent.trim();
      var number = /^[^0-9+\\-.]*([+\\-]?[0-9]*\\.?[0-9]+(e[+\\-]?[0-9]+)?)/i;
      var m = text.replace(/,/g, "").match(number);
      return m ? parseFloat(m[1]) : text.toLowerCase();
    }
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a), y = key(b);
      var c = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0)
        : (typeof x === "number" ? -1 : 1);
      return asc ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""


def inline(text: str) -> str:
    """Escaped text with the report's inline markdown: `code` and **bold**."""
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)


def table_html(table: TextTable, sortable: bool = True) -> str:
    """A table of formatted cells; ``sortable``: a header click sorts it."""
    head = "".join(f"<th>{inline(h)}</th>" for h in table.headers)
    align = table.align.ljust(len(table.headers), "l")
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="{a}">{inline(str(c))}</td>' for c, a in zip(row, align, strict=False)
        )
        + "</tr>"
        for row in table.rows
    )
    cls = ' class="sortable"' if sortable else ""
    title = f"<h3>{inline(table.title)}</h3>" if table.title else ""
    return (
        f'{title}<div class="scroll"><table{cls}><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table></div>"
    )


def figure_html(div_id: str, fig: Any) -> str:
    return str(
        fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id, config=PLOT_CONFIG)
    ).replace("<div>", '<div class="plot">', 1)


def badge(verdict: str, text: str | None = None, colors: dict[str, str] | None = None) -> str:
    """A verdict in its colour (``text``: what the badge says, the verdict if None;
    ``colors``: verdict -> colour, default the claims' ``VERDICT_COLORS``)."""
    color = (html_figures.VERDICT_COLORS if colors is None else colors).get(verdict, "#555")
    shown = html.escape(verdict if text is None else text)
    return f'<span class="badge" style="background:{color}">{shown}</span>'


def timing_part(got: Inputs) -> str:
    figs = html_figures.timing_figures(got.data)
    if not figs:
        return '<p class="note">Not run: no timing.csv (<code>tubebench timing</code>).</p>'
    lead = (
        "<p>Median time against the swarm size M on the recorded states of the dense "
        "scenario (replay view, default solver configuration), with the p5-p95 band. "
        "Solid: the APF's states; dotted (hidden at first, in the legend): cbf-central's; "
        "dashed, diamonds: the compiled implementation. Hover a point for median, p5, p95 "
        "and the state count; click a legend entry to hide or show a curve.</p>"
    )
    return lead + "".join(figure_html(f"fig-{i}", f) for i, f in figs)


def claims_part(got: Inputs) -> str:
    figs = dict(html_forest.claim_figures(got.results))
    out = [
        "<p>Each claim of the paper's section V-C as a forest plot: one row per judgement "
        "(method and mode [state family, implementation] (reading, threshold): '2nd' a "
        "second reading, 'context' a pairing of two implementations, neither decides), its "
        "statistic with its interval, the threshold (a tick on its row; dashed: the "
        "headline thresholds) and the verdict (colour; a legend click hides one). "
        "docs/METHODS.md 9 gives the statistics and thresholds.</p>"
    ]
    for c in got.results:
        out.append(f'<div class="claim" id="claim-{c.key}-text">')
        out.append(f"<h3>({c.key}) {inline(c.title)} {badge(c.verdict)}</h3>")
        out.append(f"<blockquote>Paper: “{inline(c.paper)}”.</blockquote>")
        if f"claim-{c.key}" in figs:
            out.append(figure_html(f"fig-claim-{c.key}", figs[f"claim-{c.key}"]))
        out.append(f'<p class="note">{inline(c.explanation)}</p></div>')
    return "".join(out)


def safety_part(got: Inputs) -> str:
    from bench.report.safety import safety_tables

    if got.safety is None or got.safety.empty:
        return '<p class="note">Not run: no safety.csv (<code>tubebench safety</code>).</p>'
    lead = (
        "<p>Closed-loop runs over seeds: mean ± half width of the 95 % t interval (worst "
        "seed in parentheses). Click a header to sort.</p>"
    )
    return lead + "".join(table_html(t) for t in safety_tables(got.safety, got.safety_run))


def robustness_part(got: Inputs) -> str:
    from bench.report.robustness import robustness_tables
    from bench.robustness.summary import summarize

    if got.robustness is None or got.robustness.empty:
        return '<p class="note">Not run: no robustness.csv (<code>tubebench robustness</code>).</p>'
    summary = summarize(got.robustness)
    fig = html_figures.robustness_figure(summary)
    plot = figure_html("fig-robustness", fig) if fig is not None else ""
    tables = "".join(table_html(t) for t in robustness_tables(summary))
    return plot + tables


def animation_part(run_dir: Path, link_base: str = "") -> str:
    """The folder's animation, linked from the page's folder through ``link_base``."""
    movie = animation_path(run_dir)
    if movie is None:
        return (
            '<p class="note">This folder holds no animation (the committed '
            "<code>results/reference</code> keeps none). <code>tubebench bench</code> writes "
            "<code>figures/animation.mp4</code> into its output folder, and "
            "<code>tubebench animate</code> draws one; the page shows it when it is there.</p>"
        )
    rel = html.escape(link_base + movie.relative_to(run_dir).as_posix())
    if movie.suffix == ".gif":
        media = f'<img src="{rel}" alt="every controller side by side">'
    else:
        media = f'<video controls loop muted preload="metadata" src="{rel}"></video>'
    return (
        f'<p>Every controller\'s run side by side, one clock (<a href="{rel}">{rel}</a>, '
        "beside this page: safety discs to scale, coloured by v_m; links between "
        f"neighbours; a red edge marks a violation).</p>{media}"
    )


def environment_part(got: Inputs) -> str:
    if got.env is None:
        why = got.errors.get("environment.json", "no environment.json")
        return f'<p class="note">Not recorded: {inline(why)}.</p>'
    out = table_html(TextTable("", ["", "value"], environment_rows(got.env), "ll"), False)
    packages = package_rows(got.env)
    if packages:
        out += table_html(TextTable("Packages", ["package", "version"], packages, "ll"))
    return out


SECTIONS = (
    ("timing", "Calculation speed", timing_part),
    ("claims", "The paper's claims", claims_part),
    ("safety", "Safety", safety_part),
    ("robustness", "Robustness", robustness_part),
    ("animation", "Animation", None),  # linked from the page's folder: build_page
    ("environment", "Environment", environment_part),
)


def build_page(got: Inputs, link_base: str = "") -> str:
    """The HTML text of the page for ``got``; ``link_base`` leads from the page's folder
    to the results folder (``bench.report.paths.link_base``)."""
    where = machine_line(got.env, got.timing)
    commit = (got.env or {}).get("commit")
    meta = "; ".join(p for p in (where, f"commit {commit}" if commit else "") if p)
    badges = "".join(
        f'<a href="#claim-{c.key}-text" style="text-decoration:none">'
        f"{badge(c.verdict, f'({c.key}) {c.verdict}')}</a>"
        for c in got.results
    )
    warnings = "".join(
        f"<p><strong>Warning</strong>: {inline(n)} could not be read: {inline(e)}</p>"
        for n, e in got.errors.items()
    )
    nav = "".join(f'<a href="#{key}">{title}</a>' for key, title, _ in SECTIONS)
    body = "".join(
        f'<section id="{key}"><h2>{title}</h2>'
        f"{part(got) if part else animation_part(got.run_dir, link_base)}</section>"
        for key, title, part in SECTIONS
    )
    header = (
        "<h1>tubebench report</h1><p>APF against centralized and distributed "
        "CBF-QPs in curve virtual tubes: calculation speed, the paper's claims, safety "
        f"and robustness.</p><p>{html.escape(meta)}</p>"
        f'<div class="badges">{badges}</div>'
    )
    main = f'{warnings}{body}<p class="note">The same numbers as REPORT.md beside this page.</p>'
    return document(f"tubebench report: {got.run_dir.name}", header, nav, main)


def document(title: str, header: str, nav: str, main: str, style: str = "") -> str:
    """An offline page: ``title`` (text), the ``header``, ``nav`` and ``main`` markup, the
    report's style (and ``style``), plotly's JavaScript inlined, the tables' sort script."""
    from plotly.offline import get_plotlyjs

    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title>"
        f"<style>{STYLE}{style}</style><script>{get_plotlyjs()}</script></head><body>"
        f"<header>{header}</header><nav>{nav}</nav><main>{main}"
        f"</main><script>{SORT_JS}</script></body></html>\n"
    )


def write_html(
    run_dir: str | Path, inputs: Inputs | None = None, report_dir: str | Path | None = None
) -> Path:
    """Write ``REPORT.html`` into ``report_dir`` (default ``run_dir``) from ``inputs`` (read
    from ``run_dir`` if not given)."""
    run_dir = Path(run_dir)
    report_dir = run_dir if report_dir is None else Path(report_dir)
    got = inputs if inputs is not None else load_inputs(run_dir)
    page = build_page(got, link_base(run_dir, report_dir))
    return files.write_text(report_dir / HTML_REPORT, page)
