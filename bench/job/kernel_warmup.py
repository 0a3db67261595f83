"""Compile the numba kernels in a second process while the timing phase records its states.

Recording states is serial and untimed, so the machine's other core is idle then; a
cold numba cache (a fresh clone, or a kernel source changed) costs about 20 s of
compilation, which the first compiled cell would otherwise pay inside the timing
phase. ``python -m controllers.compiled`` fills numba's disk cache, and the timing
process then loads the kernels from it before its first cell (or compiles them itself
if the child failed). Compilation never enters a sample (the warm-up states would absorb
it, METHODS.md 5.1), but inside a cell it would count against the cell's pass budget
and cut its pass short; this keeps it outside every cell and off the critical path.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

WAIT_S = 600.0  # the longest we wait for the compiler after the states are recorded [s]
# prints "NAME: SECONDS s ..." lines; the closed-loop kernels too: the bench runs compiled
# closed loops (the largest swarms' states, the safety and robustness sets: METHODS.md 4.6),
# though its timing's closed-loop view is the python loop (METHODS.md 3.3)
COMMAND = (sys.executable, "-m", "controllers.compiled")


@dataclass
class Warmup:
    """What ``bench.json`` records: how the child ended, its own compile (or load) time
    [s], and what the timing phase spent after its states [s]: waiting for the child,
    then loading the kernels into its own process."""

    outcome: str = "not needed"
    seconds: float = 0.0
    waited_s: float = 0.0
    load_s: float = 0.0

    def record(self) -> dict[str, object]:
        return {
            "outcome": self.outcome,
            "seconds": round(self.seconds, 1),
            "waited_s": round(self.waited_s, 1),
            "load_s": round(self.load_s, 1),
        }


@contextlib.contextmanager
def kernels_in_background(needed: bool, load: bool = True) -> Iterator[Warmup]:
    """Compile (or load) every kernel in a child process for the duration of the block,
    wait for it (``WAIT_S`` at most), then load the kernels here (``load``; compiling
    them if the child failed, which is recorded, not raised)."""
    warm = Warmup()
    if not needed:
        yield warm
        return
    child = subprocess.Popen(
        list(COMMAND),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield warm
    finally:
        t0 = time.perf_counter()
        try:
            out, err = child.communicate(timeout=WAIT_S)
            last = (err or "").strip().splitlines()[-1:] or [""]
            warm.outcome = "ok" if child.returncode == 0 else f"failed: {last[0]}"
            warm.seconds = sum(_seconds(line) for line in (out or "").splitlines())
        except subprocess.TimeoutExpired:
            child.kill()
            child.communicate()
            warm.outcome = f"stopped after {WAIT_S:g} s"
        warm.waited_s = time.perf_counter() - t0
        if load:
            from controllers.compiled import warm_up

            t1 = time.perf_counter()
            warm_up()
            warm.load_s = time.perf_counter() - t1


def _seconds(line: str) -> float:
    """The seconds of one line ``NAME: 12.34 s (...)`` of ``python -m controllers.compiled``."""
    try:
        return float(line.split(":", 1)[1].split()[0])
    except (IndexError, ValueError):
        return 0.0
