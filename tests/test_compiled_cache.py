"""controllers.compiled.cache: the kernel cache check is an explicit step, never an import.

Importing any module (the python ``apf`` included, which imports ``controllers.compiled``)
reads, writes and deletes nothing of numba's cache; the first use of what a kernel
needs (its tables, DAQP's entry point, the clock) runs the check first, and a stale
cache is gone by then.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from controllers.compiled import cache

ROOT = Path(__file__).resolve().parents[1]

# The modules of every command that loads kernels, and the kernels' own.
MODULES = [
    "controllers",
    "controllers.apf",
    "controllers.cbf_distributed",
    "controllers.compiled",
    "controllers.compiled.cache",
    "controllers.compiled.native",
    "controllers.compiled.geometry",
    "controllers.compiled.walls",
    "controllers.compiled.apf_kernel",
    "controllers.compiled.cbf_kernel",
    "bench.cli",
    "bench.runner",
    "bench.job.kernel_warmup",
    "bench.timing.compiled",
]

PROBE = """
import importlib, sys
touched = []  # the stamp opened, or a cached kernel deleted

def hook(event, args):
    path = str(args[0]) if args else ""
    if event == "open" and path.endswith("kernels.sha256"):
        touched.append(path)
    elif event == "os.remove" and path.endswith((".nbi", ".nbc")):
        touched.append(path)

sys.addaudithook(hook)
for name in sys.argv[1:]:
    importlib.import_module(name)
from controllers.compiled import cache
print(len(touched), cache.checked())
import controllers
from tube import presets
controllers.create("apf", tube=presets.get("tello-lab"), r_s=0.2, r_a=0.4, impl="compiled")
print(len(touched) > 0, cache.checked())
"""


def test_importing_touches_no_cache_and_the_first_load_checks_it(kernels_ready: None) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE, *MODULES],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert out == ["0", "False", "True", "True"]


def stale_folder(folder: Path) -> Path:
    """A cache folder whose kernels were made from other sources; the stale kernel's index."""
    (folder / cache.STAMP).write_text("the sources of another version")
    (folder / "apf_kernel.velocities-1.py311.1.nbc").write_text("old")
    stale = folder / "apf_kernel.velocities-1.py311.nbi"
    stale.write_text("old")
    return stale


def load_tube_tables() -> None:
    from controllers.compiled import geometry
    from tube import presets

    geometry.tube_tables(presets.get("tello-lab"))


def load_wall_tables() -> None:
    from controllers.compiled import walls
    from tube import presets

    walls.wall_tables(presets.get("tello-lab"))


def load_daqp() -> None:
    from controllers.compiled.native import DAQP

    DAQP.load(1e-9)


def read_clock() -> None:
    from controllers.compiled.native import clock_reads

    assert len(clock_reads(10)) == 10


def build_controller() -> None:
    import controllers
    from tube import presets

    tube = presets.get("tello-lab")
    controllers.create("cbf-distributed", tube=tube, r_s=0.2, r_a=0.4, impl="compiled")


@pytest.mark.parametrize(
    "load", [load_tube_tables, load_wall_tables, load_daqp, read_clock, build_controller]
)
def test_a_stale_cache_is_dropped_before_a_kernel_loads(
    load: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(cache, "FOLDER", tmp_path)  # not yet checked by this process
    stale = stale_folder(tmp_path)
    assert not cache.checked()
    load()
    assert cache.checked() and not stale.exists()
    assert [p.name for p in tmp_path.iterdir()] == [cache.STAMP]
    assert (tmp_path / cache.STAMP).read_text() == cache.sources_digest()


def test_checked_once_per_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(cache, "FOLDER", tmp_path)
    stale_folder(tmp_path)
    assert cache.check_cache()
    stale = stale_folder(tmp_path)  # sources edited while the process runs: its kernels
    assert not cache.check_cache()  # are already loaded, so the check is not repeated
    assert stale.exists()


def test_a_cache_under_numba_cache_dir_is_left_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    monkeypatch.setattr(cache, "FOLDER", tmp_path)
    stale = stale_folder(tmp_path)
    assert not cache.check_cache()
    assert cache.checked() and stale.exists()
