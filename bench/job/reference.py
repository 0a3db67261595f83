"""The reference copy of ``tubebench bench``: the report, tables, timing figures and raw
timing samples of a default run, copied into ``results/reference/`` (committed),
:func:`copy_reference`."""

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


def samples_of(folder: Path) -> list[Path]:
    """The raw timing samples of a results folder (``bench.timing.store``)."""
    from bench.timing.store import SAMPLES_DIR  # numpy: not at import (the CLI's parser)

    return sorted((folder / SAMPLES_DIR).glob("*.npz"))


def copy_reference(out: Path, reference: Path) -> list[Path]:
    """Copy the report, tables, timing figures and raw timing samples into ``reference``
    (the samples so that ``tubebench report`` on a copy rebuilds the claims exactly; an
    earlier reference's samples and files not in ``out`` are removed: a report must not
    read a table of another run).

    Images and files the report links to that are not copied (the simulation figures,
    the animation) become a pointer to the full results folder, so the copy has no
    broken links.
    """
    from bench import files
    from bench.timing.store import SAMPLES_DIR

    copied = []
    names = [*REFERENCE_FILES, *sorted(f"{SAMPLES_DIR}/{p.name}" for p in samples_of(out))]
    stale = {p.name for p in samples_of(reference)} - {p.name for p in samples_of(out)}
    for name in stale:  # an earlier reference's samples: the report must not read them
        (reference / SAMPLES_DIR / name).unlink()
    for name in names:
        src = out / name
        if src.exists():
            files.write_bytes(reference / name, src.read_bytes())
            copied.append(reference / name)
        else:  # an earlier reference's file the run has not (a phase its plan leaves out)
            (reference / name).unlink(missing_ok=True)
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
