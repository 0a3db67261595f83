"""``REPORT.md`` section 10: three-dimensional tubes (METHODS.md 2.10, 4.7 and 5).

The timing rows of the three-dimensional scaling family (``dense-3d``, the bench's
``timing_3d`` phase) in the units of section 1, with ``figures/timing3d.png``, and the
closed loops of the three-dimensional safety scenarios (``helix-3d``) read against the
safety limits: every robot arrived, the smallest pair distance against 2 r_s and the
smallest wall distance against r_s (their margins, as section 3 has them).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from bench import claims, files
from bench.report.markdown import fmt, md_table
from bench.report.speed import UNIT_TEXT, distributed_factor_table, speed_table

TITLE = "## 10. Three-dimensional tubes\n"
FIGURE = "timing3d.png"


def is_three_d(names: pd.Series) -> pd.Series:
    """Which scenario names of a table column are on three-dimensional tubes: the 3-D
    presets, and ``.toml`` paths whose ``[tube]`` has 3-D points (``scenarios.is_3d``: the
    file read where the report is built; one that cannot be read counts as plane)."""
    from bench.sim import scenarios

    known = {name: scenarios.is_3d(str(name)) for name in names.unique()}
    return names.map(known).astype(bool)


def split(table: pd.DataFrame | None) -> tuple[pd.DataFrame | None, pd.DataFrame | None]:
    """``table`` as its rows on two-dimensional tubes and those on three-dimensional ones
    (None where there are none)."""
    if table is None or table.empty:
        return table, None
    three = is_three_d(table["scenario"])
    flat = table[~three].reset_index(drop=True)
    if not three.any():
        return flat, None
    return (flat if len(flat) else None), table[three].reset_index(drop=True)


def write_figure(timing3d: pd.DataFrame | None, folder: Path, env: dict[str, Any] | None) -> str:
    """``timing3d.png`` in ``folder`` from the three-dimensional timing rows; its name, or ""
    without rows."""
    from bench.report.figures import timing_figure

    if timing3d is None or timing3d.empty:
        return ""
    data = claims.TimingData(timing3d)
    scenario = claims.main_scenario(timing3d)
    title = f"Calculation speed, {scenario} (three-dimensional tube), the APF's states (replay)"
    files.savefig(timing_figure(data, env, title=title), folder / FIGURE)
    return FIGURE


def _safety_rows(safety: pd.DataFrame) -> list[list[str]]:
    rows = []
    keys = ["scenario", "controller", "impl", "relax"]
    for key, g in safety.groupby(keys, sort=True, dropna=False):
        scen, ctrl, impl, relax = (str(v) for v in key)
        arrived = f"{int(g['arrived'].sum())}/{int(g['total'].sum())}"
        worst_pair = float(g["min_pair_margin_m"].min())
        worst_wall = float(g["min_boundary_margin_m"].min())
        rows.append(
            [
                scen,
                ctrl,
                impl,
                relax,
                str(g["seed"].nunique()),
                arrived if g["arrived"].sum() == g["total"].sum() else f"**{arrived}**",
                fmt(worst_pair),
                fmt(worst_wall),
                str(int(g["violation_steps"].sum())),
            ]
        )
    return rows


def _span(safety: pd.DataFrame) -> str:
    """'whole runs', or 'the first T s' where a run's horizon is shorter than its scenario's."""
    from bench.sim import scenarios

    cut = set()
    for (name, t_max), _ in safety.groupby(["scenario", "t_max"], dropna=False):
        if t_max == t_max and float(t_max) < scenarios.get(str(name)).t_max - 1e-9:
            cut.add(float(t_max))
    return f"the first {', '.join(fmt(t) for t in sorted(cut))} s" if cut else "whole runs"


def three_d_section(
    timing3d: pd.DataFrame | None, safety3d: pd.DataFrame | None, figures: Sequence[str]
) -> str:
    """Section 10; empty when the folder has no three-dimensional rows."""
    if (timing3d is None or timing3d.empty) and (safety3d is None or safety3d.empty):
        return ""
    out = [TITLE]
    out.append(
        "Multicopter swarms fly three-dimensional tubes (METHODS.md 2.10): a space curve with "
        "circular cross sections. The CBFs keep three velocity variables per robot and the "
        "speed limit as a polytope inside the ball (METHODS.md 4.7); `apf-panel` is 2-D only."
    )
    if timing3d is not None and not timing3d.empty:
        data = claims.TimingData(timing3d)
        scen = claims.main_scenario(timing3d)
        k = int(timing3d["states"].max())
        out.append(
            f"\n**Calculation speed** on `{scen}`: every controller timed on the same {k} "
            "recorded states of the APF's closed loop (replay view, one pass), the units of "
            "section 1; median (p95) in microseconds."
        )
        for unit in ("step", "robot"):
            out.append(f"\n### {UNIT_TEXT[unit]}, {scen}\n")
            out.append(speed_table(data, unit))
        factor = distributed_factor_table(data)
        if factor:
            out.append(f"\n### The distributed factor (CBF / APF per robot call), {scen}\n")
            out.append(factor)
        if FIGURE in figures:
            out.append(f"\n![timing, three-dimensional](figures/{FIGURE})\n")
    if safety3d is not None and not safety3d.empty:
        span = _span(safety3d)
        out.append(
            "\n**Closed loops** on the three-dimensional safety scenarios (each run from its "
            f"seed's start, {span}): robots arrived of those started, and the smallest "
            "margins over every seed (pair: distance - 2 r_s; wall: distance - r_s; negative "
            "is a violation). Section 3 has every figure of these runs.\n"
        )
        headers = [
            "scenario",
            "controller",
            "impl",
            "relax",
            "seeds",
            "arrived",
            "min pair margin [m]",
            "min wall margin [m]",
            "violation steps",
        ]
        out.append(md_table(headers, _safety_rows(safety3d), align="lllllrrrr") + "\n")
    return "\n".join(out)
