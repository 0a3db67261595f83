"""The reference copy of ``tubebench bench``: the report, tables and timing figures of a
default run, copied into ``results/reference/`` (committed), :func:`copy_reference`."""

from __future__ import annotations

import re
from pathlib import Path

REFERENCE_FILES = (
    "REPORT.md",
    "timing.csv",
    "safety.csv",
    "robustness.csv",
    "environment.json",
    "bench.json",
    "apf_forms.csv",
    "figures/timing.png",
    "figures/timing_breakdown.png",
    "figures/robustness.png",
)


def copy_reference(out: Path, reference: Path) -> list[Path]:
    """Copy the report, tables and timing figures into ``reference``.

    Images and files the report links to that are not copied (the simulation figures,
    the animation) become a pointer to the full results folder, so the copy has no
    broken links.
    """
    from bench import files

    copied = []
    for name in REFERENCE_FILES:
        src = out / name
        if src.exists():
            files.write_bytes(reference / name, src.read_bytes())
            copied.append(reference / name)
    report = reference / "REPORT.md"
    if report.exists():
        text = report.read_text(encoding="utf-8")

        def relink(m: re.Match[str]) -> str:
            target = m.group(3)
            if "://" in target or (reference / target).exists():
                return m.group(0)
            if m.group(1):
                return f"_Figure `{target}`: in the full results folder (`{out}`)._"
            return f"`{target}` (in the full results folder, `{out}`)"

        files.write_text(report, re.sub(r"(!?)\[([^\]]*)\]\(([^)]+)\)", relink, text))
    return copied
