"""The controller test doubles every test uses (imported by tests/conftest.py).

Each is a ``controllers.Controller`` with the least behaviour a test needs:

- :class:`Forward`: v_i = v_m,i along +x, both calls, recording what each call was given;
  :class:`ForwardCentral` the same without a distributed call;
- :class:`Still`: v = 0, keeping the parameters it was built with;
- :class:`NamedParams`: a plug-in whose ``__init__`` names its one parameter (no
  ``**params``), so that its signature says what it accepts;
- :class:`Timed`: both calls with a known ``CallInfo`` split, optional waits and a log, for
  the timing protocol; :class:`TimedDistributed` the distributed kind, whose all-robots call
  reports each robot's time as cbf-distributed does.

A test that needs one more behaviour subclasses one of these in place. Tests that look a
double up by name register it with the ``register_double`` fixture of tests/conftest.py.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import controllers
from controllers import CENTRALIZED, DISTRIBUTED, CallInfo


class Forward(controllers.Controller):
    """v_i = v_m,i along +x: straight to the finishing line of the test channel, both calls.

    Records every call: ``calls`` and ``pairs`` the positions and neighbour pairs of each
    all-robots call (which reports ``CallInfo(solves=M)``), ``seen`` the (id, neighbour
    positions, neighbour ids) of each robot's own call given ids.
    """

    name = "test-forward"
    modes: tuple[str, ...] = (CENTRALIZED, DISTRIBUTED)

    def __init__(self, tube: Any, r_s: float, r_a: float) -> None:
        super().__init__(tube, r_s, r_a)
        self.calls: list[np.ndarray] = []
        self.pairs: list[np.ndarray] = []
        self.seen: list[tuple[int, np.ndarray, np.ndarray]] = []

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        self.calls.append(positions.copy())
        self.pairs.append(neighbours.pairs.copy())
        self.last = CallInfo(solves=len(positions))
        return np.column_stack([v_max, np.zeros_like(v_max)])

    def _velocity_one(self, position: Any, v_max: float, neighbour_positions: Any) -> Any:
        return np.array([v_max, 0.0])

    def _velocity_one_ids(
        self,
        position: Any,
        v_max: float,
        neighbour_positions: Any,
        index: int,
        neighbour_indices: Any,
    ) -> Any:
        self.seen.append((index, neighbour_positions.copy(), np.array(neighbour_indices)))
        return self._velocity_one(position, v_max, neighbour_positions)


class ForwardCentral(Forward):
    """:class:`Forward` with the centralized call only (one view of the swarm)."""

    name = "test-forward-central"
    modes = (CENTRALIZED,)


class Still(controllers.Controller):
    """v = 0: every robot stands still. ``params``: the parameters it was built with."""

    name = "test-still"
    modes: tuple[str, ...] = (CENTRALIZED,)

    def __init__(self, tube: Any, r_s: float, r_a: float, **params: Any) -> None:
        super().__init__(tube, r_s, r_a)
        self.params = params

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        return np.zeros_like(positions)


class NamedParams(controllers.Controller):
    """A plug-in whose ``__init__`` names its parameter ``gain`` (no ``**params``):
    v_i = v_m,i / 2 along +x, whatever the gain; ``describe`` reports the gain."""

    name = "test-named-params"
    modes = (CENTRALIZED,)

    def __init__(self, tube: Any, r_s: float, r_a: float, gain: float = 1.0) -> None:
        super().__init__(tube, r_s, r_a)
        self.gain = gain

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        self.last = CallInfo()
        v = np.zeros_like(positions)
        v[:, 0] = 0.5 * v_max
        return v

    def describe(self) -> dict[str, Any]:
        return {"controller": self.name, "gain": self.gain}


def busy(seconds: float) -> None:
    """Wait ``seconds`` on the CPU (a sleep would leave it idle)."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


class Timed(controllers.Controller):
    """Both calls, v = 0, for the timing protocol: a ``CallInfo`` split proportional to the
    robots in the call (geometry 100, build 200, solve 300 ns per robot; ``setup`` on the
    first call after a reset); each all-robots call waits ``delay_s`` [s], the robot at
    y = 10 ``slow_robot`` m waits ``slow_s`` [s] in its own call. ``log``: (call, robots or
    neighbours, x of the first robot) since the last reset; ``total_calls`` and ``resets``
    count all."""

    name = "test-timed"
    modes: tuple[str, ...] = (CENTRALIZED, DISTRIBUTED)

    def __init__(
        self,
        tube: Any,
        r_s: float,
        r_a: float,
        delay_s: float = 0.0,
        slow_robot: int = -1,
        slow_s: float = 0.0,
    ) -> None:
        super().__init__(tube, r_s, r_a)
        self.delay_s, self.slow_robot, self.slow_s = delay_s, slow_robot, slow_s
        self.fresh = True
        self.log: list[tuple[str, int, float]] = []  # since the last reset
        self.total_calls = 0
        self.resets = 0

    def reset(self) -> None:
        super().reset()
        self.fresh = True
        self.log = []
        self.resets += 1

    def _info(self, n: int) -> CallInfo:
        info = CallInfo(
            geometry_ns=100 * n, build_ns=200 * n, solve_ns=300 * n, iterations=n, setup=self.fresh
        )
        self.fresh = False
        self.total_calls += 1
        return info

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        busy(self.delay_s)
        self.log.append(("c", len(positions), float(positions[0, 0])))
        self.last = self._info(len(positions))
        return np.zeros((len(positions), 2))

    def _velocity_one(self, position: Any, v_max: float, neighbour_positions: Any) -> Any:
        index = int(round(position[1] / 10.0))  # the timing tests put robot i at y = 10 i
        if index == self.slow_robot:
            busy(self.slow_s)
        self.log.append(("d", len(neighbour_positions), float(position[0])))
        self.last = self._info(1)
        return np.zeros(2)


class TimedDistributed(Timed):
    """Distributed only: its all-robots call reports each robot's wall time, as
    cbf-distributed does (``extra["robot_ns"]``: 1, 2, ... us), and one infeasible solve."""

    name = "test-timed-distributed"
    modes = (DISTRIBUTED,)

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        total = CallInfo(infeasible=1)
        robot_ns = np.array([1000 * (i + 1) for i in range(len(positions))], dtype=np.int64)
        total.extra["robot_ns"] = robot_ns
        self.last = total
        return np.zeros((len(positions), 2))


DOUBLES = (Forward, ForwardCentral, Still, NamedParams, Timed, TimedDistributed)
