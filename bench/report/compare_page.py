"""The HTML page of ``tubebench compare`` (METHODS.md 6.2): two results folders side by
side, one offline file built from the report page's parts (``bench.report.html_page``).

It renders one :class:`bench.report.comparison.Comparison`, the numbers the text
tables print: a headline of the timing rows whose change B / A lies beyond the
threshold, with a table of them; per unit a forest plot of every row's B / A with its
interval, the no-change line (solid) and the threshold lines 1/T and T (dashed),
coloured by verdict (a legend click hides one); both folders' timing curves overlaid
(``bench.report.html_figures``, A pale with open markers, B full; a legend click
hides a curve); the claims' verdicts in both folders (``bench.report.claim_changes``);
the timing and safety differences as sortable tables, the safety runs also per series
(``bench.report.safety_changes``); the settings that differ; the two environments side
by side.
"""

from __future__ import annotations

import html
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from bench import files
from bench.report import changes as ch
from bench.report import claim_changes as cc
from bench.report import html_figures, html_forest
from bench.report.changes import Change
from bench.report.comparison import Comparison, safety_series, safety_table, timing_table
from bench.report.document import environment_rows, package_rows
from bench.report.figures import machine_line
from bench.report.html_page import badge, document, figure_html, inline, table_html
from bench.report.markdown import TextTable, fmt
from bench.tables import schema

STYLE = """
header code { background: rgba(255, 255, 255, .18); color: #fff; }
.tall { max-height: 85vh; overflow-y: auto; border: 1px solid #eee; }
.warn { color: #8a4b00; }
"""
ROW_HEIGHT = 16  # px per forest row: a comparison has hundreds
SHOWN_CHANGED = 40  # changed rows listed in the headline table (the largest changes)


def _order(c: Change) -> tuple[Any, ...]:
    """Forest order: one configuration's rows together, by M."""
    r = c.row
    cols = ("controller", "impl", "solver", "warm", "relax", "pairs", "states_from", "mode")
    return (*(str(r[k]) for k in cols), str(r["view"]), str(r["density"]), r["repeat"], r["robots"])


def _forest_row(c: Change) -> dict[str, Any]:
    lo, hi = (c.lo, c.hi) if math.isfinite(c.lo) and math.isfinite(c.hi) else (c.ratio, c.ratio)
    interval = "no interval" if math.isnan(c.lo) else f"[{c.lo:.3g}, {c.hi:.3g}]"
    label = f"{c.label}, {c.row['mode']}, {c.row['view']}"
    hover = (
        f"<b>{html.escape(label)}</b><br>A {fmt(c.median_a)} µs, B {fmt(c.median_b)} µs"
        f"<br>B / A {c.ratio:.3g} {interval}<br>{html.escape(c.basis)}<br>{c.verdict}"
    )
    return {
        "label": label,
        "estimate": c.ratio,
        "lo": lo,
        "hi": hi,
        "ticks": [],
        "verdict": c.verdict,
        "hover": hover,
    }


def forest_figures(comparison: Comparison) -> list[tuple[str, Any]]:
    """(div id, forest plot of B / A) per unit with a row whose ratio is known."""
    factor = comparison.factor
    out = []
    for unit, title in html_figures.UNITS:
        part = sorted(
            (c for c in comparison.changes if c.row["unit"] == unit and math.isfinite(c.ratio)),
            key=_order,
        )
        if not part:
            continue
        fig = html_forest.forest(
            [_forest_row(c) for c in part],
            f"B / A of the median, {title}: value, interval, verdict",
            f"B / A (no change: 1, solid; threshold {1 / factor:.3g} and {factor:g}, dashed)",
            [1.0 / factor, factor],
            True,
            colors=ch.COLORS,
            solid=[1.0],
            row_height=ROW_HEIGHT,
        )
        fig.update_layout(showlegend=True)  # the verdicts' legend, even with one verdict
        fig.update_yaxes(range=[-0.6, len(part) - 0.4])  # no padding beyond the rows
        out.append((f"change-{unit}", fig))
    return out


def _changed_table(changes: list[Change]) -> TextTable:
    top = sorted((c for c in changes if c.changed), key=lambda c: -abs(math.log(c.ratio)))[
        :SHOWN_CHANGED
    ]
    table = timing_table(top)
    title = (
        f"The {SHOWN_CHANGED} largest changes"
        if sum(c.changed for c in changes) > SHOWN_CHANGED
        else ""
    )
    return TextTable(title, table.headers, table.rows, table.align)


def changes_part(c: Comparison) -> str:
    if not c.changes:
        return '<p class="note">No timing rows in both folders.</p>'
    out = [f"<p><strong>{inline(ch.headline(c.changes, c.factor))}.</strong></p>"]
    if any(x.changed for x in c.changes):
        out.append(table_html(_changed_table(c.changes)))
    out.append(
        "<p>Every timing row in both folders: B / A of its median with its "
        f"{ch.bootstrap.LEVEL:.0%} bootstrap interval (the recorded states resampled, "
        "A and B independently; docs/METHODS.md 6.2), coloured by verdict. Hover a row "
        "for its medians and what the interval rests on; click a legend entry to hide a "
        "verdict.</p>"
    )
    for div, fig in forest_figures(c):
        out.append(f'<div class="tall">{figure_html(f"fig-{div}", fig)}</div>')
    return "".join(out)


def curves_part(c: Comparison) -> str:
    figs = html_figures.timing_figures(c.data)
    if not figs:
        return '<p class="note">Neither folder has timing rows to draw.</p>'
    lead = (
        "<p>Median time against M on the dense scenario's recorded states (replay view, "
        "default configuration), with the p5-p95 band, as in REPORT.html: A pale with open "
        "markers, B full with filled ones; the legend names each (A: ..., B: ...). "
        "cbf-central's states are in the legend, hidden at first. Hover a point for its "
        "values; click a legend entry to hide or show a curve.</p>"
    )
    return lead + "".join(figure_html(f"fig-{i}", f) for i, f in figs)


def timing_part(c: Comparison) -> str:
    m = c.matched("timing")
    if m is None or not m.both:
        return '<p class="note">timing.csv is not in both folders.</p>'
    if not c.changes:
        return '<p class="note">No timing row is in both folders.</p>'
    return "<p>Click a header to sort.</p>" + table_html(timing_table(c.changes))


def safety_part(c: Comparison) -> str:
    m = c.matched("safety")
    if m is None or not m.both:
        return '<p class="note">safety.csv is not in both folders.</p>'
    if not m.keys:
        return '<p class="note">No safety run is in both folders.</p>'
    series = replace(
        safety_series(*m.rows()),
        title="Per series, paired by seed: the mean change B - A of each margin (95 % t interval)",
    )
    lead = "<p>Each run in both folders (its seed included). Click a header to sort.</p>"
    runs = replace(safety_table(*m.rows()), title="Per run")
    return table_html(series) + lead + table_html(runs)


def settings_part(c: Comparison) -> str:
    out = []
    for m in c.tables:
        name = f"{m.table.name}.csv"
        if not m.both:
            missing = m.paths[0] if m.frames[0] is None else m.paths[1]
            out.append(f"<h3>{name}</h3><p>Only one folder has it ({inline(str(missing))}).</p>")
            continue
        unit = "rows" if m.table is schema.TIMING else "runs"
        counts = f"{len(m.keys)} {unit} in both, {m.only[0]} only in A, {m.only[1]} only in B."
        diffs = m.differences()
        items = "".join(f"<li>{inline(d[2:])}</li>" for d in diffs)
        body = (
            f"<p>Settings that differ between the matched rows:</p><ul>{items}</ul>"
            if diffs
            else "<p>The matched rows were made with the same settings.</p>"
        )
        out.append(f"<h3>{name}</h3><p>{counts}</p>{body}")
    return "".join(out)


def _side_by_side(a: list[list[str]], b: list[list[str]], title: str) -> TextTable:
    va, vb = dict((k, v) for k, v in a), dict((k, v) for k, v in b)
    keys = list(dict.fromkeys([*va, *vb]))
    rows = []
    for k in keys:
        x, y = va.get(k, "–"), vb.get(k, "–")
        rows.append([k, x, y, "" if x == y else "differs"])
    return TextTable(title, ["", "A", "B", ""], rows, "llll")


def environment_part(c: Comparison) -> str:
    env_a, env_b = c.envs
    if env_a is None and env_b is None:
        return '<p class="note">Neither folder has an environment.json.</p>'
    ea, eb = env_a or {}, env_b or {}
    out = table_html(_side_by_side(environment_rows(ea), environment_rows(eb), ""))
    pa, pb = package_rows(ea), package_rows(eb)
    if pa or pb:
        out += table_html(_side_by_side(pa, pb, "Packages"))
    return out


def _verdict_cell(v: str | None) -> str:
    return "–" if v is None else badge(v)


def claims_part(c: Comparison) -> str:
    if not c.verdicts:
        return '<p class="note">No claims judged.</p>'
    lead = (
        f"<p><strong>{inline(cc.headline(c.verdicts))}.</strong> Each folder's claims are "
        "judged as its own REPORT.md judges them (docs/METHODS.md 9); a row changed when "
        "its verdict differs between A and B. Click a header to sort.</p>"
    )
    head = "".join(f"<th>{h}</th>" for h in ("claim", "A", "B", "verdict", "rows changed"))
    body = "".join(
        f"<tr><td>({v.key}) {inline(v.title)}</td><td>{_verdict_cell(v.verdict_a)}</td>"
        f"<td>{_verdict_cell(v.verdict_b)}</td><td>{'changed' if v.changed else ''}</td>"
        f'<td class="r">{v.rows_changed} of {len(v.rows)}</td></tr>'
        for v in c.verdicts
    )
    verdicts = (
        f'<div class="scroll"><table class="sortable" id="claim-verdicts"><thead><tr>{head}'
        f"</tr></thead><tbody>{body}</tbody></table></div>"
    )
    moved = cc.row_table(c.verdicts, only_changed=True)
    rows = cc.row_table(c.verdicts)
    out = [lead, verdicts]
    if moved.rows:
        out.append(table_html(replace(moved, title="Claim rows whose verdict changed")))
    title = "Every claim row: its statistic [interval] and verdict in each folder"
    out.append(table_html(replace(rows, title=title)))
    return "".join(out)


SECTIONS = (
    ("changes", "What changed", changes_part),
    ("claims", "The paper's claims", claims_part),
    ("curves", "Timing curves", curves_part),
    ("timing", "Timing rows", timing_part),
    ("safety", "Safety runs", safety_part),
    ("settings", "Settings", settings_part),
    ("environment", "Environment", environment_part),
)


def _machine_warning(c: Comparison) -> str:
    hosts = [str((e or {}).get("hostname") or "") for e in c.envs]
    cpus = [str((e or {}).get("cpu") or "") for e in c.envs]
    if all(hosts) and hosts[0] != hosts[1] or all(cpus) and cpus[0] != cpus[1]:
        return (
            '<p class="warn"><strong>Two machines</strong>: timings compare only on one '
            "machine (see Environment).</p>"
        )
    return ""


def build_page(c: Comparison) -> str:
    """The HTML text of the comparison page."""
    sides = []
    for side, path, env, data in zip("AB", c.dirs, c.envs, c.data, strict=True):
        where = machine_line(env, data.table if len(data.table) else None)
        commit = (env or {}).get("commit")
        meta = "; ".join(p for p in (where, f"commit {commit}" if commit else "") if p)
        sides.append(f"<p>{side} = <code>{html.escape(str(path))}</code> ({html.escape(meta)})</p>")
    n = ch.counts(c.changes)
    badges = "".join(
        badge(v, f"{n[v]} {v}", ch.COLORS) for v in ch.VERDICTS if n[v] or v in ch.CHANGED
    )
    if c.verdicts:
        moved = sum(v.changed for v in c.verdicts)
        text = f"claims: {moved} of {len(c.verdicts)} changed verdict"
        look = ch.SLOWER if moved else ch.UNCHANGED
        badges += (
            f'<a href="#claims" style="text-decoration:none">{badge(look, text, ch.COLORS)}</a>'
        )
    header = (
        "<h1>tubebench compare</h1><p>B against A, cell by cell: calculation speed "
        f"(B / A, threshold x{c.factor:g}) and safety.</p>{''.join(sides)}"
        f'<div class="badges">{badges}</div>'
    )
    nav = "".join(f'<a href="#{key}">{title}</a>' for key, title, _ in SECTIONS)
    body = "".join(
        f'<section id="{key}"><h2>{title}</h2>{part(c)}</section>' for key, title, part in SECTIONS
    )
    main = (
        f'{_machine_warning(c)}{body}<p class="note">The same numbers as the text '
        "tables of <code>tubebench compare</code>.</p>"
    )
    return document(
        f"tubebench compare: {c.dirs[0].name} vs {c.dirs[1].name}", header, nav, main, STYLE
    )


def write_page(path: str | Path, comparison: Comparison) -> Path:
    """Write the comparison page to ``path``."""
    return files.write_text(Path(path), build_page(comparison))
