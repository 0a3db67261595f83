"""REPORT.html (bench.report.html_page, html_figures, html_forest) without a browser:
what the file holds. tests/test_html_browser.py renders it in Chromium."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from bench.cli import main
from bench.report import html_figures, html_forest, html_page, inputs
from bench.report.markdown import TextTable


@pytest.fixture(scope="module")
def synthetic_page(report_page: Callable[[str], Path]) -> str:
    return report_page("synthetic").read_text(encoding="utf-8")


def test_the_report_command_writes_the_page_beside_report_md(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], report_folders: dict[str, Path]
) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(report_folders["synthetic"], run)
    assert main(["report", str(run)]) == 0
    out = capsys.readouterr().out
    assert (run / "REPORT.md").exists() and (run / "REPORT.html").exists()
    assert "REPORT.html" in out


def test_the_page_is_self_contained(synthetic_page: str) -> None:
    """plotly's JavaScript inlined once; no script, style or image from elsewhere."""
    scripts = re.findall(r"<script[^>]*>(.*?)</script>", synthetic_page, flags=re.S)
    big = [s for s in scripts if len(s) > 1_000_000]
    assert len(big) == 1  # plotly.js, once
    ours = synthetic_page.replace(big[0], "")  # the page less plotly.js itself
    assert not re.search(r"<script[^>]+src=", ours)
    assert not re.search(r"<link[^>]+href=", ours)
    assert not re.search(r"(src|href)=\"(https?:)?//", ours)


def test_the_page_holds_every_part(synthetic_page: str) -> None:
    for div in ("fig-timing-step", "fig-timing-robot", "fig-claim-a", "fig-claim-b"):
        assert f'id="{div}"' in synthetic_page
    assert 'id="fig-robustness"' in synthetic_page
    assert synthetic_page.count('class="sortable"') >= 4  # safety and robustness tables
    assert '<img src="figures/animation.gif"' in synthetic_page  # the GIF beside it
    assert "test CPU" in synthetic_page  # the environment


def test_the_page_and_report_md_agree(report_folders: dict[str, Path]) -> None:
    """Both render one Inputs: the verdicts and a safety cell read the same."""
    from bench.report.document import build_report
    from bench.report.safety import safety_tables

    got = inputs.load(report_folders["synthetic"])
    text = build_report(got.run_dir, figures=False, inputs=got)
    page = html_page.build_page(got)
    for c in got.results:
        assert f"({c.key}) {c.verdict}" in text and f"({c.key}) {c.verdict}" in page
    assert got.safety is not None
    table = safety_tables(got.safety, got.safety_run)[0]
    cell = table.rows[0][6]  # min pair margin
    assert cell in text and html_page.inline(cell) in page


def test_a_folder_without_animation_says_so(report_folders: dict[str, Path]) -> None:
    assert html_page.animation_part(report_folders["reference"]).count("holds no animation") == 1


def test_an_empty_folder_gives_notes(tmp_path: Path) -> None:
    page = html_page.write_html(tmp_path).read_text(encoding="utf-8")
    assert "Not run: no timing.csv" in page and "Not run: no safety.csv" in page


def test_tables_escape_and_keep_the_markup() -> None:
    table = TextTable("t", ["a", "b"], [["<x>", "**1/2**"], ["`c`", "3"]], "lr")
    text = html_page.table_html(table)
    assert "&lt;x&gt;" in text and "<strong>1/2</strong>" in text and "<code>c</code>" in text
    assert '<td class="r">3</td>' in text


def test_thresholds_and_ticks() -> None:
    assert html_forest.thresholds("> 2") == [2.0]
    assert html_forest.thresholds("in (0.8, 1.25)") == [0.8, 1.25]
    assert html_forest.thresholds("in (1/2, 2)") == [0.5, 2.0]
    assert html_forest.log_ticks(1.0, 10.0) == [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
    assert html_figures.time_text(1000.0) == "1 ms" and html_figures.time_text(10.0) == "10 µs"


def test_a_forest_with_a_negative_estimate_draws_on_a_linear_axis() -> None:
    """A noisy run's added time can be negative with an open interval (lo = -inf): no log
    axis then (its ticks need positive values); with all values positive, a log axis."""
    row = {"label": "CBF / APF (context, > 3)", "ticks": [], "verdict": "inconclusive"}
    bad = [{**row, "estimate": -2234.7, "lo": -math.inf, "hi": 92.5, "hover": "x"}]
    fig = html_forest.forest(bad, "t", "x", [3.0], True)
    assert fig.layout.xaxis.type == "linear"
    good = [{**row, "estimate": 5.0, "lo": 4.0, "hi": 6.0, "hover": "x"}]
    assert html_forest.forest(good, "t", "x", [3.0], True).layout.xaxis.type == "log"


def test_timing_hover_names_median_p95_and_states(report_folders: dict[str, Path]) -> None:
    got = inputs.load(report_folders["synthetic"])
    (_, fig), _ = html_figures.timing_figures(got.data)
    medians = [t for t in fig.data if t.hovertemplate]
    assert medians and all(
        "median" in t.hovertemplate and "p95" in t.hovertemplate and "states" in t.hovertemplate
        for t in medians
    )
    families = {t.name.rsplit("states of ", 1)[1] for t in medians}
    assert families == {"apf", "cbf-central"}
    assert any("compiled" in t.name for t in medians)


def test_forest_rows_sharing_a_label_name_their_statistic() -> None:
    rows = [
        {"label": "CBF (context, > 3)", "what": "growth factor"},
        {"label": "CBF (context, > 3)", "what": "added time"},
        {"label": "APF (> 3)", "what": "growth factor"},
        {"label": "APF (> 3)", "what": "growth factor"},
    ]
    html_forest._distinct(rows)
    assert [r["label"] for r in rows] == [
        "CBF (context, > 3): growth factor",
        "CBF (context, > 3): added time",
        "APF (> 3): growth factor",
        "APF (> 3): growth factor #2",
    ]
