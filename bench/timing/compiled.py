"""Timing compiled distributed calls with a clock read inside compiled code (METHODS.md 5).

A compiled per-robot call takes well under a microsecond, while one Python call with
two ``time.perf_counter_ns`` reads around it costs about 0.4 us: timed from Python, the
figure would be mostly the harness. So for a controller built with ``impl="compiled"``
the replay's distributed pass calls the controller's compiled loop over one state's
robots (``controller.compiled.timed_distributed``), which gathers each robot's
neighbours' positions (its sensed input, untimed, as the python pass does) and reads
``clock_gettime(CLOCK_MONOTONIC)`` (the clock of ``perf_counter_ns``) from compiled code
before the robot's call, after its projection and at its end. Each robot's call is one
sample, as in the python pass, so the per-robot median and p95 and the per-step maximum
keep their meaning; a sample includes about one clock read (~20 ns here, see
:func:`clock_read_ns`).

:func:`robot_timer` is the hook ``bench.timing.protocol.time_replay`` asks; it is None
for every other controller, whose calls are timed from Python as before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from bench.timing.samples import CALL_INFO_FIELDS

RobotTimer = Callable[[Any, Any, Any], Any]


def robot_timer(controller: Any) -> RobotTimer | None:
    """The controller's compiled timed loop over one state's robots, or None."""
    compiled = getattr(controller, "compiled", None)
    return getattr(compiled, "timed_distributed", None) if compiled is not None else None


def time_state(
    acc: Any, timer: RobotTimer, state: Any, neighbours: Any, step: int, robots: Any = None
) -> None:
    """Time every robot's call at ``state`` in compiled code; one sample per robot into
    ``acc`` (the protocol's ``SampleRecorder``), with its geometry / build / solve split.
    robots: the indices whose samples are kept (the protocol's robot sample; None: all)."""
    _, t = timer(state.positions, state.v_max, neighbours)
    pick = slice(None) if robots is None else np.asarray(robots)
    m = len(t.total_ns[pick])
    c = acc.calls
    for name in CALL_INFO_FIELDS:
        if name != "setup":
            c[name].extend(getattr(t, name)[pick].tolist())
    c["total_ns"].extend(t.total_ns[pick].tolist())
    c["setup"].extend((bool(t.setup) & (t.free[pick] == 0)).tolist())  # a free robot: no solve
    c["robots"].extend([state.robots] * m)
    c["step"].extend([step] * m)


def clock_read_ns(reads: int = 100_000) -> float:
    """Median cost of one in-kernel clock read [ns] (consecutive reads, compiled)."""
    from controllers.compiled.native import clock_reads

    t = clock_reads(reads)
    return float(np.median(np.diff(t)))
