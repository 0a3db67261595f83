"""What a report reads from a results folder, read once (METHODS.md 6).

:func:`load` reads ``timing.csv``, ``safety.csv``, ``robustness.csv``,
``environment.json``, ``bench.json`` and the raw samples, and judges the claims
(``bench.claims.evaluate``): REPORT.md (``bench.report.document``) and the HTML page
(``bench.report.html_page``) both render one :class:`Inputs`, so the two cannot
disagree about a number. Every input is optional; one that cannot be read is
``None`` with its error in ``errors``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from bench import claims, files
from bench.report import three_d
from bench.tables import schema, table_file


@dataclass
class Inputs:
    """The tables, records and claims of one results folder."""

    run_dir: Path
    timing: pd.DataFrame | None
    safety: pd.DataFrame | None
    robustness: pd.DataFrame | None
    env: dict[str, Any] | None
    bench: dict[str, Any] | None
    data: claims.TimingData
    results: list[claims.ClaimResult]
    errors: dict[str, str] = field(default_factory=dict)  # file name -> why it is unread
    # timing.csv's rows on three-dimensional tubes (section 10), apart from ``timing``,
    # which holds the others (sections 1-2 and the claims)
    timing3d: pd.DataFrame | None = None

    @property
    def safety_run(self) -> dict[str, Any]:
        """What ``bench.json`` records of the bench's safety phase ({} without one)."""
        return (self.bench or {}).get("safety") or {}


def read_table(path: Path, table: schema.Table) -> tuple[pd.DataFrame | None, str | None]:
    """The table at ``path`` (None if absent), or None and why it cannot be read."""
    if not path.exists():
        return None, None
    try:
        return table_file.read(path, table), None
    except schema.SchemaError as exc:
        return None, str(exc)


def read_json(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """The JSON object at ``path`` (None if absent or not an object), or None and why."""
    if not path.exists():
        return None, None
    try:
        value = files.read_json(path)
    except (OSError, ValueError) as exc:
        return None, f"cannot read {path}: {exc}"
    return (value if isinstance(value, dict) else None), None


# the files a report reads: (name, schema table or None for a JSON record)
INPUTS: tuple[tuple[str, schema.Table | None], ...] = (
    ("timing.csv", schema.TIMING),
    ("safety.csv", schema.SAFETY),
    ("robustness.csv", schema.ROBUSTNESS),
    ("environment.json", None),
    ("bench.json", None),
)


def unreadable(run_dir: str | Path) -> list[str]:
    """Why each input of ``run_dir`` that exists cannot be read (the file, and for a table
    the line); empty when every one reads. Reads only, judges nothing."""
    run_dir = Path(run_dir)
    out = []
    for name, table in INPUTS:
        path = run_dir / name
        err = read_table(path, table)[1] if table is not None else read_json(path)[1]
        if err:
            out.append(err)
    return out


def timing_data(
    run_dir: Path, timing: pd.DataFrame | None, bench: dict[str, Any] | None
) -> claims.TimingData:
    """``timing`` with the raw samples of ``run_dir`` and the series ``bench.json`` cut."""
    from bench.timing.store import SAMPLES_DIR, SampleStore

    cut = ((bench or {}).get("timing") or {}).get("cut") or {}
    return claims.TimingData(timing, SampleStore(run_dir / SAMPLES_DIR), cut)


def load(run_dir: str | Path) -> Inputs:
    """Read every input of ``run_dir`` and judge the claims on them."""
    run_dir = Path(run_dir)
    errors: dict[str, str] = {}
    timing, err = read_table(run_dir / "timing.csv", schema.TIMING)
    if err:
        errors["timing.csv"] = err
    timing, timing3d = three_d.split(timing)
    safety, err = read_table(run_dir / "safety.csv", schema.SAFETY)
    if err:
        errors["safety.csv"] = err
    robust, err = read_table(run_dir / "robustness.csv", schema.ROBUSTNESS)
    if err:
        errors["robustness.csv"] = err
    env, err = read_json(run_dir / "environment.json")
    if err:
        errors["environment.json"] = err
    bench, _ = read_json(run_dir / "bench.json")
    data = timing_data(run_dir, timing, bench)
    planned = ((bench or {}).get("safety") or {}).get("planned")
    results = claims.evaluate(data, safety, safety_planned=planned, robustness=robust)
    return Inputs(run_dir, timing, safety, robust, env, bench, data, results, errors, timing3d)
