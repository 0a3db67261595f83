"""REPORT.md section 10 (bench.report.three_d): the three-dimensional rows apart from the
2-D ones, their tables and the helix runs' margins. Synthetic tables, no run."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench import files
from bench.report import document, three_d
from bench.tables.schema import SAFETY, TIMING, normalize


def _as_3d(table: pd.DataFrame, scale: float) -> pd.DataFrame:
    """The rows of ``table`` renamed to dense-3d, every time times ``scale``."""
    out = table.copy()
    out["scenario"] = "dense-3d"
    for col in ("median_us", "mean_us", "p5_us", "p95_us", "max_us"):
        out[col] = out[col] * scale
    return normalize(out, TIMING)


def test_split_keeps_each_dimension_apart(synthetic_timing) -> None:
    flat = synthetic_timing(robots=(5, 50))
    both = pd.concat([flat, _as_3d(flat, 3.0)], ignore_index=True)
    two, three = three_d.split(both)
    assert two is not None and three is not None
    assert set(two["scenario"]) == {"dense"} and set(three["scenario"]) == {"dense-3d"}
    assert len(two) == len(three) == len(flat)
    assert three_d.split(flat)[1] is None  # no 3-D rows: nothing for section 10
    only = three_d.split(_as_3d(flat, 1.0))
    assert only[0] is None and only[1] is not None


def test_a_toml_scenario_on_a_3d_tube_is_split_as_3d(synthetic_timing, tmp_path) -> None:
    flat = synthetic_timing(robots=(5, 50))
    example = Path(__file__).parents[1] / "examples"
    plane, solid = flat.copy(), flat.copy()
    plane["scenario"] = str(example / "scenario.toml")
    solid["scenario"] = str(example / "scenario3d.toml")
    gone = flat.copy()
    gone["scenario"] = str(tmp_path / "moved.toml")  # not readable here: plane
    both = normalize(pd.concat([plane, solid, gone], ignore_index=True), TIMING)
    two, three = three_d.split(both)
    assert two is not None and three is not None
    assert set(three["scenario"]) == {str(example / "scenario3d.toml")}
    assert len(two) == 2 * len(flat)


def _helix_safety(synthetic_safety, arrived: list[int]) -> pd.DataFrame:
    """conftest's safety rows of apf as helix-3d runs: seed k has ``arrived[k]`` of 20,
    pair margins 0.05 + 0.01 k [m]."""
    rows = synthetic_safety(seeds=len(arrived))
    rows = rows[rows["controller"] == "apf"].copy()
    rows["scenario"] = "helix-3d"
    rows["arrived"] = arrived
    rows["t_max"] = 120.0  # helix-3d's own horizon: whole runs
    return normalize(rows, SAFETY)


def test_the_section_reads_the_3d_rows_and_the_2d_sections_ignore_them(
    synthetic_timing, synthetic_safety, tmp_path: Path
) -> None:
    flat = synthetic_timing(robots=(5, 50))
    files.write_csv(tmp_path / "timing.csv", pd.concat([flat, _as_3d(flat, 3.0)]))
    files.write_csv(tmp_path / "safety.csv", _helix_safety(synthetic_safety, [20, 19]))
    text = document.build_report(tmp_path, figures=False)
    speed = text[text.index("## 1. Calculation speed") : text.index("## 2.")]
    section = text[text.index(three_d.TITLE) :]
    assert "dense-3d" not in speed and "`dense`" in speed
    assert "on `dense-3d`" in section and "### Per robot" in section
    # the 3-D medians are the 2-D ones times 3: the apf centralized cell at M = 5
    apf = flat[(flat["controller"] == "apf") & (flat["mode"] == "centralized")]
    cell = apf[(apf["robots"] == 5) & (apf["unit"] == "step") & (apf["view"] == "replay")]
    three_x = 3.0 * float(cell["median_us"].iloc[0])
    assert f"| 5   | {three_x:,.0f}" in section or f"{three_x:.3g}" in section
    # the helix runs: 39 of 40 robots arrived (bold), the worst margins over the seeds
    assert "**39/40**" in section and "whole runs" in section
    squeezed = " ".join(section.split())
    assert "| helix-3d | apf | python | - | 2 | **39/40** | 0.05 | 0.105 | 0 |" in squeezed
    short = _helix_safety(synthetic_safety, [0, 0]).assign(t_max=1.0)
    assert "the first 1 s" in three_d.three_d_section(None, short, [])
    assert "helix-3d" in text[text.index("## 3.") : text.index("## 4.")]  # section 3 too


def test_no_section_without_3d_rows(synthetic_timing, tmp_path: Path) -> None:
    files.write_csv(tmp_path / "timing.csv", synthetic_timing(robots=(5, 50)))
    assert three_d.TITLE not in document.build_report(tmp_path, figures=False)
