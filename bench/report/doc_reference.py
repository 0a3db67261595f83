"""The reference folder the docs' figures are written from, read once (METHODS.md 9):
its tables, ``bench.json``, ``environment.json`` and the claims judged on them, as its
report judges them (``bench.report.inputs.load``); used by :mod:`.doc_blocks`."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

    from bench import claims
    from bench.report.inputs import Inputs


class DocFiguresError(Exception):
    """A reference folder or document the generator cannot use (one line: what and where)."""


@dataclass
class Reference:
    """The reference folder, read once: its inputs and the claims judged on them."""

    folder: Path
    _inputs: Any = field(default=None, repr=False)

    @property
    def inputs(self) -> Inputs:
        if self._inputs is None:
            from bench.report import inputs

            for name in ("timing.csv", "safety.csv", "bench.json", "environment.json"):
                if not (self.folder / name).is_file():
                    raise DocFiguresError(f"{self.folder / name}: no such file")
            loaded = inputs.load(self.folder)
            if loaded.errors:
                name, why = next(iter(loaded.errors.items()))
                raise DocFiguresError(f"{self.folder / name}: {why}")
            self._inputs = loaded
        return self._inputs

    @property
    def timing(self) -> pd.DataFrame:
        assert self.inputs.timing is not None
        return self.inputs.timing

    @property
    def safety(self) -> pd.DataFrame:
        assert self.inputs.safety is not None
        return self.inputs.safety

    @property
    def bench(self) -> dict[str, Any]:
        return self.inputs.bench or {}

    @property
    def env(self) -> dict[str, Any]:
        return self.inputs.env or {}

    def claim(self, key: str) -> claims.ClaimResult:
        return next(r for r in self.inputs.results if r.key == key)

    @property
    def machine(self) -> str:
        """'2-core AMD EPYC (family 26 model 2, 2.6 GHz, 1 thread per core), 2026-12-24': the
        CPU, its cores and the run's date."""
        from bench.environment import cpu_description  # numpy and scipy: not at parse time

        cpu = cpu_description(self.env) if self.env.get("cpu") else "?"
        day = str(self.env.get("timestamp", "?"))[:10]
        return f"{self.env.get('cores', '?')}-core {cpu}, {day}"

    def series(self, method: claims.Method, unit: str) -> dict[int, float]:
        """M -> median [us] of ``method``'s replay rows on the APF's states (passes pooled)."""
        from bench import claims

        s = self.inputs.data.series(method, unit, view=claims.VIEW, states_from="apf")
        return {int(m): float(v) for m, v in zip(s["robots"], s["median_us"], strict=True)}

    @cached_property
    def copy_changes(self) -> dict[str, Any]:
        """``tubebench compare`` of two copies of the folder's ``timing.csv`` (row figures
        only, no raw samples): the verdict counts and the inconclusive rows' modes/units."""
        import shutil
        import tempfile

        from bench.report import changes, comparison

        with tempfile.TemporaryDirectory() as tmp:
            a, b = Path(tmp) / "a", Path(tmp) / "b"
            for d in (a, b):
                d.mkdir()
                shutil.copy(self.folder / "timing.csv", d / "timing.csv")
            found = comparison.compare_folders(a, b, ["timing"]).changes
        unsure = [c for c in found if c.verdict == changes.INCONCLUSIVE]
        step = sum(c.row["mode"] == "distributed" and c.row["unit"] == "step" for c in unsure)
        return {"rows": len(found), "counts": changes.counts(found), "distributed_step": step}
