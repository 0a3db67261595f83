"""The summary files of a robustness run (METHODS.md 3.2): :func:`write_summaries`.

Written after the sweep by ``tubebench robustness`` and the bench's robustness phase,
who then draw ``figures/robustness.png`` from the summary
(``bench.report.robustness_figure``; the report reads this family, not the reverse).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench import files
from bench.robustness import summary as robustness_summary
from bench.tables import schema, table_file


def write_summaries(out: Path) -> tuple[pd.DataFrame, list[Path]]:
    """robustness_summary.csv and margins.csv (when margins were run) of
    ``out/robustness.csv``: the summary and the paths written."""
    df = table_file.read(out / "robustness.csv", schema.ROBUSTNESS)
    summary = robustness_summary.summarize(df)
    written = [files.write_csv(out / "robustness_summary.csv", summary)]
    if (summary["margin"].fillna(0.0) > 0).any():
        margins = robustness_summary.margin_table(summary)
        written.append(files.write_csv(out / "margins.csv", margins))
    return summary, written
