"""The safety runs of two folders per series (``tubebench compare``, METHODS.md 6.2):
:func:`series_table`.

A series is the runs that share every row-key column but the seed. Its runs in both
folders are paired by seed, so the change of a margin is the mean over seeds of the
per-seed difference B - A, with the two-sided 95 % Student t interval of that mean
(``bench.intervals.t_interval``; none for one seed). A margin is marked *smaller in B*
or *larger in B* when that interval excludes 0; runs that arrived and runs with a
violation are counted in each folder.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from bench.intervals import t_interval
from bench.report.markdown import DASH, TextTable, fmt

MARGINS = (("min_pair_margin_m", "pair margin"), ("min_boundary_margin_m", "boundary margin"))


def margin_change(differences: Any) -> tuple[str, str]:
    """'mean [lo, hi]' of per-seed differences B - A, and 'smaller in B' / 'larger in B'
    when the t interval excludes 0 ('' otherwise, or with fewer than two seeds)."""
    mean, lo, hi, n = t_interval(np.asarray(differences, dtype=float))
    if n == 0 or not math.isfinite(mean):
        return DASH, ""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return fmt(mean), ""
    text = f"{fmt(mean)} [{fmt(lo)}, {fmt(hi)}]"
    return text, "smaller in B" if hi < 0 else "larger in B" if lo > 0 else ""


def series_table(a: pd.DataFrame, b: pd.DataFrame, labels: list[str]) -> TextTable:
    """Per series (``labels``: each matched run's name, ending in `` seed N``): seeds,
    runs arrived and runs with a violation in A and B, each margin's change B - A."""
    series = [label.rsplit(" seed ", 1)[0] for label in labels]
    rows = []
    for name in dict.fromkeys(series):
        at = [i for i, s in enumerate(series) if s == name]
        ra, rb = a.iloc[at], b.iloc[at]
        row = [name, str(len(at))]
        for r in (ra, rb):
            row.append(f"{int((r['arrived'] == r['total']).sum())}/{len(at)}")
        for r in (ra, rb):
            row.append(str(int((r["violation_steps"] > 0).sum())))
        for column, _ in MARGINS:
            diff = rb[column].to_numpy(dtype=float) - ra[column].to_numpy(dtype=float)
            row.extend(margin_change(diff))
        rows.append(row)
    headers = ["series", "seeds", "all arrived A", "all arrived B", "violating A", "violating B"]
    for _, title in MARGINS:
        headers += [f"{title} B - A [m] (95 % t interval)", ""]
    return TextTable("", headers, rows, "lrrrrrrlrl")
