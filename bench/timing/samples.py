"""The timed calls of one pass, in nanoseconds: :class:`Samples` and its recorder.

A pass is one call mode (centralized or distributed) of one view (replay of the
recorded states, or the controller's own closed loop) of the timing protocol
(METHODS.md 5, :mod:`bench.timing.protocol`). Per call the samples keep the wall time
and the controller's own split (``CallInfo``: geometry, build, solve, iterations,
setup, infeasible, failed); per state the neighbour search (sensing), timed apart.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

import controllers

# The per-call arrays (one entry per timed call), and the controller's CallInfo fields among them.
CALL_FIELDS = (
    "total_ns",
    "geometry_ns",
    "build_ns",
    "solve_ns",
    "iterations",
    "setup",
    "infeasible",
    "failed",
    "free",
    "robots",
    "step",
)
STATE_FIELDS = ("sense_ns", "state_robots", "state_pairs")  # one entry per state
CALL_INFO_FIELDS = tuple(f for f in CALL_FIELDS if f not in ("total_ns", "robots", "step"))


def _i64(values: Any) -> NDArray[np.int64]:
    return np.asarray(values, dtype=np.int64).reshape(-1)


def _array(name: str, values: Any) -> NDArray[Any]:
    """A per-call or per-state column as a flat array: ``setup`` bool, the others int64."""
    if name == "setup":
        return np.asarray(values, dtype=bool).reshape(-1)
    return _i64(values)


NARROW_TYPES = (np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32)


def narrowest(values: NDArray[Any]) -> NDArray[Any]:
    """An int64 array in the first of ``NARROW_TYPES`` that holds every value (itself if
    none does, or if it is not int64): the same numbers in fewer bytes."""
    if values.dtype != np.int64 or values.size == 0:
        return values
    lo, hi = int(values.min()), int(values.max())
    for kind in NARROW_TYPES:
        info = np.iinfo(kind)
        if info.min <= lo and hi <= info.max:
            return values.astype(kind)
    return values


@dataclass
class Samples:
    """The timed calls of one pass (one mode of one view), in nanoseconds.

    per: ``"step"`` when each sample is one call for all robots (centralized
    calls, and the runner's all-robots call of a distributed controller) or
    ``"robot"`` when each is one robot's distributed call. Per call
    (:data:`CALL_FIELDS`): total_ns, geometry_ns, build_ns, solve_ns, iterations,
    setup, infeasible, failed, free (answered without a solve, ``CallInfo.free``),
    robots (robots in the swarm at that state), step (index of
    the state / step the call belongs to, 0-based in the pass). Per state / step:
    sense_ns (the neighbour search) and state_robots. budget_hit: the pass stopped
    early or was skipped to keep within its budget; note says why a pass was cut or
    skipped.
    """

    mode: str
    per: str
    view: str = "replay"
    total_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    geometry_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    build_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    solve_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    iterations: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    setup: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    infeasible: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    failed: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    free: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    robots: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    step: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    sense_ns: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    state_robots: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    state_pairs: NDArray[np.int64] = field(default_factory=lambda: _i64([]))
    budget_hit: bool = False
    note: str = ""
    split: bool = True

    def __post_init__(self) -> None:
        if self.per not in ("step", "robot"):
            raise ValueError(f"per must be 'step' or 'robot', got {self.per!r}")
        for name in (*CALL_FIELDS, *STATE_FIELDS):
            setattr(self, name, _array(name, getattr(self, name)))
        if len(self.state_pairs) == 0 and len(self.sense_ns):
            self.state_pairs = np.full(len(self.sense_ns), -1, dtype=np.int64)
        n = len(self.total_ns)
        if len(self.free) == 0:  # a pass of a controller without the free check: none
            self.free = np.zeros(n, dtype=np.int64)
        for name in CALL_FIELDS:
            if len(getattr(self, name)) != n:
                raise ValueError(f"Samples.{name} has {len(getattr(self, name))} entries, not {n}")
        for name in STATE_FIELDS[1:]:
            if len(getattr(self, name)) != len(self.sense_ns):
                raise ValueError(f"Samples.{name} must have one entry per sense_ns entry")

    @property
    def calls(self) -> int:
        return len(self.total_ns)

    @property
    def overhead_ns(self) -> NDArray[np.int64]:
        """total - geometry - build - solve per call [ns]."""
        return self.total_ns - self.geometry_ns - self.build_ns - self.solve_ns

    def per_step(self) -> Samples:
        """One sample per step. For per-robot calls: the slowest robot's call at each step.

        The slowest robot's split (geometry, build, solve) is kept with its total so
        that the parts still add up; iterations, setup, infeasible and failed are those of the
        same call.
        """
        if self.per == "step":
            return self
        if self.calls == 0:
            return replace(self, per="step")
        order = np.lexsort((-self.total_ns, self.step))  # by step, slowest first
        first = np.ones(len(order), dtype=bool)
        first[1:] = self.step[order][1:] != self.step[order][:-1]
        pick = order[first]
        return replace(self, per="step", **{f: getattr(self, f)[pick] for f in CALL_FIELDS})

    @property
    def step_total_ns(self) -> NDArray[np.int64]:
        """Per-step time [ns]: the call (centralized) or the max over robots (distributed)."""
        return self.per_step().total_ns

    def to_arrays(self, prefix: str) -> dict[str, Any]:
        """The pass as ``prefix + name`` arrays, for an ``.npz`` (:meth:`from_arrays`); each
        integer column in the narrowest integer type that holds its values (lossless:
        :meth:`from_arrays` reads them back as int64)."""
        out: dict[str, Any] = {
            f"{prefix}{name}": narrowest(getattr(self, name))
            for name in (*CALL_FIELDS, *STATE_FIELDS)
        }
        meta = {
            "mode": self.mode,
            "per": self.per,
            "view": self.view,
            "budget_hit": self.budget_hit,
            "note": self.note,
            "split": self.split,
        }
        out[f"{prefix}meta"] = np.asarray(json.dumps(meta, sort_keys=True))
        return out

    @classmethod
    def from_arrays(cls, arrays: Any, prefix: str) -> Samples:
        """A pass written by :meth:`to_arrays` (``arrays``: a mapping such as an open npz)."""
        meta = json.loads(str(arrays[f"{prefix}meta"]))
        names = set(getattr(arrays, "files", arrays))
        total = arrays[f"{prefix}total_ns"]
        fields: dict[str, Any] = {
            name: arrays[key] if key in names else np.zeros(len(total), dtype=np.int64)
            for name in (*CALL_FIELDS, *STATE_FIELDS)
            if (key := f"{prefix}{name}") in names or name in CALL_FIELDS
        }  # a count written before it existed (failed, free) reads as 0
        return cls(**fields, **meta)


class SampleRecorder:
    """Collects the calls and states of a pass as they are timed; :meth:`samples` ends it."""

    def __init__(self) -> None:
        self.calls: dict[str, list[Any]] = {k: [] for k in CALL_FIELDS}
        self.sense_ns: list[int] = []
        self.state_robots: list[int] = []
        self.state_pairs: list[int] = []

    def call(self, total: int, info: controllers.CallInfo | None, robots: int, step: int) -> None:
        """One timed call: its wall time [ns], the controller's ``last`` and where it was.

        info None: a call whose split is not known (zeros recorded; see ``Samples.split``).
        """
        c = self.calls
        c["total_ns"].append(total)
        for name in CALL_INFO_FIELDS:
            c[name].append(getattr(info, name) if info is not None else 0)
        c["robots"].append(robots)
        c["step"].append(step)

    def state(self, sense_ns: int, robots: int, pairs: int = -1) -> None:
        """One state (step): its neighbour search [ns], its robots and neighbour pairs."""
        self.sense_ns.append(sense_ns)
        self.state_robots.append(robots)
        self.state_pairs.append(pairs)

    def samples(
        self, mode: str, per: str, view: str, budget_hit: bool, note: str, split: bool = True
    ) -> Samples:
        return Samples(
            mode=mode,
            per=per,
            view=view,
            **{k: _array(k, v) for k, v in self.calls.items()},
            sense_ns=_i64(self.sense_ns),
            state_robots=_i64(self.state_robots),
            state_pairs=_i64(self.state_pairs),
            budget_hit=budget_hit,
            note=note,
            split=split,
        )
