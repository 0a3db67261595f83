"""Where the report's inputs sit in a results folder: the names the bench's phases write
and REPORT.md reads (``bench.job`` writes them, ``bench.report`` reads them; neither
imports the other's modules for them: docs/ARCHITECTURE.md, "Contracts").
"""

from __future__ import annotations

import os
from pathlib import Path

from bench import defaults

SIM_FOLDER = "sim"  # figures/sim/<controller>/{distances,snapshots}.png
APF_FORMS_CSV = "apf_forms.csv"  # the paper's two APF forms compared (bench.report.apf_forms)
HTML_REPORT = "REPORT.html"  # the interactive page beside REPORT.md (bench.report.html_page)


def animation_path(out: Path) -> Path | None:
    """The side-by-side animation under ``out/figures`` (.mp4, or its .gif fallback), if any."""
    mp4 = out / "figures" / defaults.ANIMATION
    for path in (mp4, mp4.with_suffix(".gif")):
        if path.exists():
            return path
    return None


def link_base(run_dir: Path, report_dir: Path | None) -> str:
    """The prefix of links from ``report_dir`` to the files of ``run_dir`` ("" when the
    report sits in ``run_dir``)."""
    if report_dir is None or report_dir.resolve() == run_dir.resolve():
        return ""
    return Path(os.path.relpath(run_dir.resolve(), report_dir.resolve())).as_posix() + "/"
