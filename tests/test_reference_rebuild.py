"""The committed reference folder rebuilds its own report: ``results/reference`` holds the
raw samples of its timing passes (``samples/``), so a report written from a copy of it
gives the committed REPORT.md's speed and claims sections exactly (docs/METHODS.md 9:
results a reader can rebuild)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from conftest import rebuilt_sections

from bench.report.document import build_report

REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"


def test_a_copy_of_the_reference_folder_rebuilds_its_speed_and_claims_sections(
    report_folders: dict[str, Path], reference_inputs: Callable[[], Any]
) -> None:
    """The copy is the session's (tests/conftest.py ``report_folders``), and so are its
    inputs and the claims judged on them (``reference_inputs``: read from the copy once,
    shared with the HTML page and the docs' blocks). The report's text only: its figures
    are drawn by every bench run's report (tests/test_report.py checks they are embedded),
    so the two links to them are compared as present, not redrawn."""
    samples = sorted((REFERENCE / "samples").glob("*.npz"))
    assert samples, "results/reference/samples/ is empty: regenerate it with make reference"
    copy = report_folders["reference"]
    assert sorted((copy / "samples").glob("*.npz")) == [copy / "samples" / p.name for p in samples]
    rebuilt = build_report(copy, figures=False, inputs=reference_inputs())
    committed = (REFERENCE / "REPORT.md").read_text(encoding="utf-8")
    for want, got in rebuilt_sections(committed, rebuilt):
        assert got == want, f"{want[:30]}: the committed REPORT.md is not what its folder gives"
