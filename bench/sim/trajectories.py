"""Saved trajectories (``trajectory.npz``): written by ``tubebench simulate --save-trajectory``,
read back to animate a run without simulating it again (METHODS.md 6).

A file holds ``times_s`` (T+1,) [s], ``positions`` (T+1, M, 2) [m] (NaN after a robot
arrived), ``arrival_s`` (M,) [s], ``v_max`` (M,) [m/s] and the names ``scenario`` and
``controller``, and ``seed`` (-1 for the nominal start).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from bench import files
from bench.errors import UsageError

if TYPE_CHECKING:
    from bench.sim.runner import RunResult
    from bench.sim.scenarios import Scenario

FILE = "trajectory.npz"
START_TOL_M = 1e-9  # a saved start must equal the scenario's to this [m]


@dataclass(frozen=True)
class Track:
    """One run to draw: its label, times_s (T+1,) [s] and positions (T+1, M, 2) [m]
    ((T+1, M, 3) on a 3-D tube)."""

    label: str
    times_s: NDArray[np.float64]
    positions: NDArray[np.float64]


def run_folder(runs: Path, scenario: Scenario, controller: str) -> Path:
    """``runs/<scenario>-<controller>``, the default output folder of ``tubebench simulate``."""
    return Path(runs) / f"{scenario.name}-{controller}"


def save(path: Path, result: RunResult, scenario: Scenario, controller: str) -> Path:
    """Write ``result``'s trajectory (it must have been recorded) to ``path``."""
    if result.trajectory is None:
        raise UsageError("the run kept no trajectory (runner.run(..., record_trajectory=True))")
    return files.write_npz(
        path,
        times_s=result.times_s,
        positions=result.trajectory,
        arrival_s=result.arrival_s,
        v_max=scenario.v_max,
        scenario=np.array(scenario.name),
        controller=np.array(controller),
        seed=np.array(-1 if scenario.seed is None else scenario.seed),
    )


def load(path: Path, scenario: Scenario, label: str | None = None) -> Track:
    """The trajectory in ``path``, checked against ``scenario`` (same robots and start)."""
    try:
        with np.load(path) as z:
            times, pos = np.asarray(z["times_s"], float), np.asarray(z["positions"], float)
            name = str(z["controller"]) if "controller" in z else Path(path).parent.name
    except (OSError, KeyError, ValueError) as exc:
        raise UsageError(f"cannot read a trajectory from {path}: {exc}") from exc
    if pos.ndim != 3 or pos.shape[0] != len(times) or pos.shape[2] != 2:
        raise UsageError(f"{path}: positions {pos.shape} do not match times_s ({len(times)},)")
    if pos.shape[1] != scenario.robots:
        raise UsageError(
            f"{path} holds {pos.shape[1]} robots, scenario {scenario.name!r} has {scenario.robots}"
        )
    off = float(np.abs(pos[0] - scenario.positions).max())
    if not off <= START_TOL_M:
        raise UsageError(
            f"{path} was recorded from another start than scenario {scenario.name!r} "
            f"(up to {off:.3g} m apart; another --seed?)"
        )
    return Track(label or name, times, pos)


def track(result: RunResult, label: str) -> Track:
    """The recorded trajectory of ``result`` as a Track (the run must have kept it)."""
    if result.trajectory is None:
        raise UsageError("the run kept no trajectory (runner.run(..., record_trajectory=True))")
    return Track(label, result.times_s, result.trajectory)


def collect(
    scenario: Scenario,
    controllers: list[str],
    runs: Path,
    *,
    simulate_missing: bool = True,
    progress: bool = False,
) -> list[Track]:
    """One Track per controller from ``runs/<scenario>-<controller>/trajectory.npz``.

    A missing file is simulated (``runner.run`` with the scenario's parameters) and saved
    there with its ``metrics.json``, unless ``simulate_missing`` is False (then UsageError
    names the ``tubebench simulate`` command that writes it).
    """
    from bench.sim import runner

    out = []
    for name in controllers:
        path = run_folder(runs, scenario, name) / FILE
        if not path.exists():
            if not simulate_missing:
                raise UsageError(
                    f"no saved trajectory {path}; write it with `tubebench simulate --scenario "
                    f"{scenario.name} --controller {name} --save-trajectory --out {path.parent}`"
                )
            result = runner.run(scenario, name, record_trajectory=True, progress=progress)
            save(path, result, scenario, name)
            files.write_json(path.parent / "metrics.json", result.metrics)
        out.append(load(path, scenario, label=name))
    return out
