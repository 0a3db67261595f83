"""The safety sweep's summaries (METHODS.md 4.1): series of ``safety.csv`` rows and the
statistics over seeds (:func:`summarize_safety`: mean, 95 % interval, worst and best seed).

Margins are distance minus limit (positive = safe): min pair distance - 2 r_s and
min boundary distance - r_s [m], over the whole run (``bench.sim.metrics``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from bench.intervals import CONFIDENCE, t_interval
from bench.tables.schema import NA, SAFETY, key_strings

GROUP_COLUMNS = tuple(c for c in SAFETY.cell_key if c != "seed")
MEASURES = SAFETY.measures


def series_texts(df: pd.DataFrame) -> list[str]:
    """The series of each row, its cell key but the seed, as text (``schema.key_strings``):
    for the rows of ``safety.csv`` and of :func:`summarize_safety` alike."""
    return key_strings(df, GROUP_COLUMNS)


def series_label(row: Any) -> str:
    """'paper-sine cbf-central relax=none pairs=all': a series as tables and notes name it
    (``row``: a row of ``safety.csv`` or of :func:`summarize_safety`), with its robot model,
    a_max and sensing noise where they are not the ideal robot's ('squeeze cbf-central
    relax=none pairs=neighbours robot=acceleration a_max=5')."""
    parts = [str(row["scenario"]), str(row["controller"])]
    parts += [f"{c}={row[c]}" for c in ("relax", "pairs") if str(row[c]) != NA]
    model = str(row.get("robot_model", "single"))
    if model not in ("single", NA):  # the order-2 runs' robot (bench.safety.order2)
        parts.append(f"robot={model}")
        parts += [f"a_max={row['a_max_mps2']:g}"] if math.isfinite(row["a_max_mps2"]) else []
    noise = float(row.get("sensing_noise_m", 0.0))
    parts += [f"noise={noise:g}"] if noise > 0 else []
    return " ".join(parts)


def summarize_safety(
    df: pd.DataFrame, confidence: float = CONFIDENCE, planned: Mapping[str, int] | None = None
) -> pd.DataFrame:
    """Statistics over seeds per (scenario, controller, solver, relax, gammas, ...).

    One row per group: the group columns, ``seeds`` (runs in the group),
    ``planned_seeds`` (the seeds ``planned`` for its series, :func:`planned_seeds`; a
    series it lacks, or with None: ``seeds``; fewer seeds than planned is a trimmed set)
    and, for each measure M of ``safety.csv`` (booleans as fractions of runs):
    ``M_mean``, ``M_ci_low`` and ``M_ci_high`` (the 95 % t interval of
    ``bench.intervals.t_interval``, NaN bounds with one seed), ``M_ci`` (its half
    width) and ``M_min``, ``M_max`` (the
    worst and best seed). NaN values, e.g. the last arrival of a run where none
    arrived, are left out of that measure. Sorted by the group columns.
    """
    stats = ("mean", "ci_low", "ci_high", "ci", "min", "max")
    out_cols = [
        *GROUP_COLUMNS,
        "seeds",
        "planned_seeds",
        *(f"{m}_{s}" for m in MEASURES for s in stats),
    ]
    if df.empty:
        return pd.DataFrame(columns=out_cols)
    records = []
    for group, part in df.groupby(list(GROUP_COLUMNS), dropna=False, sort=True):
        rec: dict[str, Any] = dict(zip(GROUP_COLUMNS, group, strict=True))
        rec["seeds"] = int(len(part))
        for m in MEASURES:
            values = part[m].astype(float)
            mean, lo, hi, _ = t_interval(values, confidence)
            rec[f"{m}_mean"], rec[f"{m}_ci_low"], rec[f"{m}_ci_high"] = mean, lo, hi
            rec[f"{m}_ci"] = (hi - lo) / 2.0
            rec[f"{m}_min"], rec[f"{m}_max"] = float(values.min()), float(values.max())
        records.append(rec)
    out = pd.DataFrame.from_records(records, columns=out_cols)
    for col in GROUP_COLUMNS:
        if SAFETY.columns[col] == "str":
            out[col] = out[col].fillna(NA)
    plan = planned or {}
    out["planned_seeds"] = [
        int(plan.get(text, n)) for text, n in zip(series_texts(out), out["seeds"], strict=True)
    ]
    return out.reset_index(drop=True)
