"""The committed reference folder rebuilds its own report: ``results/reference`` holds the
raw samples of its timing passes (``samples/``), so a report written from a copy of it
gives the committed REPORT.md's speed and claims sections exactly (docs/METHODS.md 9:
results a reader can rebuild)."""

from __future__ import annotations

import shutil
from pathlib import Path

from bench.report.document import write_report

REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"
SECTIONS = (("## 1. Calculation speed", "## 2."), ("## 4. The paper's claims", "## 5."))


def test_a_copy_of_the_reference_folder_rebuilds_its_speed_and_claims_sections(
    tmp_path: Path,
) -> None:
    samples = sorted((REFERENCE / "samples").glob("*.npz"))
    assert samples, "results/reference/samples/ is empty: regenerate it with make reference"
    copy = tmp_path / "reference"
    shutil.copytree(REFERENCE, copy)
    write_report(copy, tmp_path / "rebuilt")
    committed = (REFERENCE / "REPORT.md").read_text(encoding="utf-8")
    rebuilt = (tmp_path / "rebuilt" / "REPORT.md").read_text(encoding="utf-8")
    for start, end in SECTIONS:
        want = committed[committed.index(start) : committed.index(end)]
        got = rebuilt[rebuilt.index(start) : rebuilt.index(end)]
        assert got == want, f"{start}: the committed REPORT.md is not what its folder gives"
