"""How a run's steps are driven (``bench.sim.runner.run``): the python loop's steps, until
no robot is active, the run stalls or the caller's ``stop`` ends it, and the simulated-time
progress bar that the python and the compiled loop both update."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def python_steps(
    loop: Any,
    n_max: int,
    dt: float,
    t_max: float,
    bar: Any,
    stop: Callable[[int, float], bool] | None = None,
) -> tuple[int, bool]:
    """Steps 1..n_max of the python loop (the runner's ``_ClosedLoop``) until no robot is
    active, it stalls or ``stop`` says so; (the last step, stalled)."""
    k = 0
    wall0 = time.perf_counter()
    for k in range(1, n_max + 1):
        loop.step(k, dt)
        t = k * dt
        if bar is not None and (k % 50 == 0 or not loop.idx.size):
            bar.set_postfix_str(f"active={loop.idx.size}", refresh=False)  # not 1e+5
            bar.update(min(t, t_max) - bar.n)
        if not loop.idx.size:
            break
        if loop.stalled(t):
            return k, True
        if stop is not None and stop(k, time.perf_counter() - wall0):
            break
    return k, False


def progress_bar(t_max: float) -> Any:
    """The run's simulated-time bar (both loops update it)."""
    from tqdm import tqdm

    return tqdm(
        total=t_max,
        unit="s",
        desc="simulated",
        leave=False,
        bar_format="{desc}: {n:.1f}/{total:.1f} s |{bar}| {elapsed} {postfix}",
    )
