"""REPORT.html in a real browser: headless Chromium (Debian's ``chromium`` package,
/usr/bin/chromium) driven by playwright, offline.

For a copy of the committed results/reference and a tiny synthetic folder: the page
loads with no console error and no request beyond the file itself, at least four
figures draw (plotly divs with rendered SVG), a hover over a timing point shows its
values, a legend click hides a curve, a header click sorts a table; a full-page
screenshot goes to results/browser/<folder>.png (git-ignored) for review.

Without Chromium or playwright the test skips, saying how to run it; with
``TUBEBENCH_REQUIRE_BROWSER=1`` (set by .ci/run, which installs Chromium) it fails instead.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path(os.environ.get("TUBEBENCH_CHROMIUM", "/usr/bin/chromium"))
REQUIRED = os.environ.get("TUBEBENCH_REQUIRE_BROWSER") == "1"
HOW = (
    "the browser test needs Debian's chromium (apt-get install -y chromium: /usr/bin/chromium) "
    "and playwright (make setup installs it); TUBEBENCH_REQUIRE_BROWSER=1 makes this a failure"
)
# As the machine notes say: no background traffic on a machine with no network.
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
SHOTS = Path(__file__).resolve().parents[1] / "results" / "browser"


def _missing() -> str | None:
    if not CHROMIUM.exists():
        return f"no {CHROMIUM}"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed"
    return None


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    why = _missing()
    if why is not None:
        if REQUIRED:
            pytest.fail(f"{why}: {HOW}")
        pytest.skip(f"{why}: {HOW}")
    from playwright.sync_api import sync_playwright

    profile = tmp_path_factory.mktemp("chromium-profile")  # a fresh profile, never reused
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(profile),
            executable_path=str(CHROMIUM),
            headless=True,
            args=ARGS,
            viewport={"width": 1400, "height": 900},
        )
        yield context
        context.close()


FIGURES_DRAWN = """() => Array.from(document.querySelectorAll('.js-plotly-plot'))
  .filter(div => div.querySelector('svg.main-svg .scatterlayer .trace path'))
  .map(div => div.id)"""


def open_page(browser: Any, path: Path) -> tuple[Any, list[str], list[str]]:
    """A new page showing ``path``, with the console errors and uncaught exceptions it
    gives and the requests beyond local files it makes, collected as it runs."""
    page = browser.new_page()
    errors: list[str] = []
    foreign: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: None if r.url.startswith("file:") else foreign.append(r.url))
    page.goto(path.as_uri())
    return page, errors, foreign


@pytest.mark.parametrize("name", ["reference", "synthetic"])
def test_the_page_in_chromium(browser: Any, report_page: Callable[[str], Path], name: str) -> None:
    page_path = report_page(name)
    page, errors, foreign = open_page(browser, page_path)
    page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= 4")
    drawn = page.evaluate(FIGURES_DRAWN)
    assert len(drawn) >= 4, drawn
    assert {"fig-timing-step", "fig-timing-robot", "fig-claim-a"} <= set(drawn)

    # hover: the mouse over the first median point of the per-step curves shows its values
    plot = "#fig-timing-step"
    text = _hover(page, plot, trace=2)
    assert "median" in text and "p95" in text and "states" in text, text

    # legend click: the first curve's entry hides it (and its band)
    hidden = f"document.getElementById('{plot[1:]}').data.filter(t => t.visible === 'legendonly')"
    before = page.evaluate(f"{hidden}.length")
    page.locator(f"{plot} .legend .traces").first.click()
    page.wait_for_function(f"{hidden}.length > {before}")
    name0 = page.evaluate(f"document.getElementById('{plot[1:]}').data[1].name")
    assert page.evaluate(f"document.getElementById('{plot[1:]}').data[1].visible") == "legendonly"
    assert name0 in (page.locator(f"{plot} .legend .traces").first.text_content() or "")
    page.locator(f"{plot} .legend .traces").first.click()  # back, for the screenshot

    # a header click sorts a table (descending on a second click)
    header = page.locator("#safety table.sortable th").nth(3)  # seeds
    header.click()
    assert header.get_attribute("aria-sort") == "ascending"
    cells = page.locator("#safety table.sortable").first.locator("tbody tr td:nth-child(4)")
    values = [float(v.replace(",", "").split()[0]) for v in cells.all_text_contents()]
    assert values == sorted(values)

    SHOTS.mkdir(parents=True, exist_ok=True)
    page.mouse.move(0, 0)
    page.evaluate("window.scrollTo(0, 0)")
    shot = SHOTS / f"{name}.png"
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    assert not errors, errors
    assert not foreign, foreign  # offline: nothing but the file itself
    page.close()


@pytest.fixture(scope="module")
def compare_page(report_folders: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The page of ``tubebench compare`` for the synthetic folder (A) against a copy made
    twice as slow, with noise of its own (B), written beside B."""
    from conftest import write_synthetic_timing

    from bench.report.compare_page import write_page
    from bench.report.comparison import compare_folders

    a = report_folders["synthetic"]
    b = tmp_path_factory.mktemp("compare") / "slower"
    write_synthetic_timing(b, scale=2.0, seed=1)
    for name in ("safety.csv", "environment.json"):
        shutil.copy(a / name, b / name)
    got = compare_folders(a, b, ["timing", "safety"])
    return write_page(b.parent / "compare-synthetic-vs-slower.html", got)


def _hover(page: Any, plot: str, trace: int = 1) -> str:
    """The hover label of the first point of ``trace`` (1-based) of the figure ``plot``."""
    point = page.locator(f"{plot} .scatterlayer .trace:nth-child({trace}) .points path").first
    point.scroll_into_view_if_needed()
    box = point.bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    label = page.locator(f"{plot} .hoverlayer .hovertext").first
    label.wait_for(timeout=5000)
    return label.text_content() or ""


def test_the_compare_page_in_chromium(browser: Any, compare_page: Path) -> None:
    page, errors, foreign = open_page(browser, compare_page)
    page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= 4")
    drawn = set(page.evaluate(FIGURES_DRAWN))
    assert {"fig-change-step", "fig-change-robot", "fig-timing-step", "fig-timing-robot"} <= drawn

    # hover over a forest row: its medians, B / A with its interval, the verdict
    text = _hover(page, "#fig-change-step")
    assert "B / A 2" in text and "µs" in text and "slower" in text, text
    # hover over a timing curve (B's APF): median, p95, states
    text = _hover(page, "#fig-timing-step", trace=2)
    assert "median" in text and "p95" in text and "states" in text, text

    # a legend click hides a verdict in the forest plot
    plot = "change-step"
    hidden = f"document.getElementById('fig-{plot}').data.filter(t => t.visible === 'legendonly')"
    page.locator(f"#fig-{plot} .legend .traces").first.click()
    page.wait_for_function(f"{hidden}.length > 0")
    page.locator(f"#fig-{plot} .legend .traces").first.click()  # back, for the screenshot

    # a header click sorts the timing rows by B / A
    table = page.locator("#timing table.sortable").first
    header = table.locator("th").nth(6)
    assert (header.text_content() or "").strip() == "B / A"
    header.click()
    assert header.get_attribute("aria-sort") == "ascending"
    values = [float(v) for v in table.locator("tbody tr td:nth-child(7)").all_text_contents()]
    assert len(values) > 20 and values == sorted(values)
    assert all(1.8 < v < 2.2 for v in values)
    # the claims side by side: one row per claim
    assert page.locator("#claim-verdicts tbody tr").count() == 4

    SHOTS.mkdir(parents=True, exist_ok=True)
    page.mouse.move(0, 0)
    page.evaluate("window.scrollTo(0, 0)")
    shot = SHOTS / "compare.png"
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    assert not errors, errors
    assert not foreign, foreign
    page.close()
