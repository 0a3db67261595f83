"""The perf check's closed-loop metrics (METHODS.md 7): the runner's whole step.

The timing metrics of ``bench.perf.check`` time controller calls on recorded states;
what the runner does around them (sensing, the projection of every robot, the wall
distances, the closest pair, the logs) is timed nowhere else, and a slowdown there
leaves every call metric unchanged. A metric of mode ``loop-python`` or
``loop-compiled`` runs the scenario's first ``LOOP_STEPS`` steps in that closed loop
(``runner.run(..., closed_loop=)``) and takes its loop time per step (``wall_s``: the
steps only, without the start-up); every round repeats the same steps from the same
start, so the work is the same each time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario
    from controllers import Controller

LOOP_MODES = {"loop-python": "python", "loop-compiled": "compiled"}  # mode -> closed_loop
LOOP_STEPS = 20  # steps per measurement


def step_us(sc: Scenario, ctrl: Controller, mode: str, steps: int = LOOP_STEPS) -> float:
    """Mean time of the first ``steps`` steps of ``sc`` under ``ctrl`` in the closed loop
    of ``mode`` [us]."""
    from bench.sim import runner

    res = runner.run(sc, ctrl, t_max=steps * sc.dt, closed_loop=LOOP_MODES[mode])
    done = int(res.metrics["steps"])
    if done < 1:
        raise RuntimeError(f"the {mode} run of {sc.name!r} took no step")
    return float(res.metrics["wall_s"]) * 1e6 / done
