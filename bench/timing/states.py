"""Recorded swarm states: what every controller of a swarm size is timed on (METHODS.md 5).

:func:`record_states` runs a reference controller in closed loop on the scenario and
keeps K states evenly spaced over the run, so the easy early steps, when the swarm
has not met yet, do not dominate. The reference controller names the *state family*
(``states_from``): the APF's own run (``bench.defaults.REFERENCE_CONTROLLER``, wide
margins, few binding CBF rows) or cbf-central's (robots riding their limits, the
states a CBF meets in its own run); ``bench.defaults.STATE_FAMILIES`` lists those a
bench times. A :class:`State` is the active robots at one step. :func:`save_states`
and :func:`load_states` keep them in an ``.npz`` file, so that every controller and a
resumed sweep share them.
"""

from __future__ import annotations

import hashlib
import json
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from bench import defaults, files
from bench.sim import state_sampler
from bench.sim.scenario_checks import run_steps

if TYPE_CHECKING:
    from bench.sim.runner import RunResult
    from bench.sim.scenarios import Scenario

REFERENCE_CONTROLLER = defaults.REFERENCE_CONTROLLER
DEFAULT_STATES = defaults.STATES


@dataclass
class State:
    """One recorded swarm state: the active robots at a step of the reference run.

    positions: (m, 2) [m]; v_max: (m,) [m/s]; step: index of the controller call in
    the reference run (0 = the start); time_s: its time [s]; velocities: (m, 2) [m/s], the
    robots' velocity state where the reference run's robot model has one (METHODS.md 3.1),
    else None.
    """

    positions: NDArray[np.float64]
    v_max: NDArray[np.float64]
    step: int
    time_s: float
    velocities: NDArray[np.float64] | None = None

    @property
    def robots(self) -> int:
        return len(self.positions)


def _pick_even(n: int, k: int) -> NDArray[np.intp]:
    """k indices evenly spaced over range(n), first and last included (all if n <= k)."""
    if n <= k:
        return np.arange(n, dtype=np.intp)
    if k == 1:
        return np.array([0], dtype=np.intp)
    idx = np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.intp))
    return idx


def recording_impl(states_from: str, scenario: Scenario) -> str | None:
    """The impl the reference run of ``states_from`` on ``scenario`` uses: "compiled" for
    the APF family wherever the compiled APF runs that tube (numba installed, a tube with
    tables: ``controllers.CompiledTubeLike``), else None (the controller's default,
    python). METHODS.md 5: the compiled APF is the same controller, but the run is
    chaotic, so its states are another sample of the same family."""
    from controllers import ControllerError
    from tube import TubeError

    tables = getattr(scenario.tube, "tables", None)
    if states_from != REFERENCE_CONTROLLER or tables is None:
        return None
    if scenario in _COMPILED_APF_RUNS:  # a compiled APF was built for it before (or not)
        return "compiled" if _COMPILED_APF_RUNS[scenario] else None
    try:
        tables()
        scenario.controller(states_from, impl="compiled")
        runs = True
    except (ControllerError, TubeError):
        runs = False
    _COMPILED_APF_RUNS[scenario] = runs
    return "compiled" if runs else None


# whether the compiled APF runs a scenario, per scenario object (a sweep asks for each of
# its cells, and building the controller to find out takes milliseconds)
_COMPILED_APF_RUNS: weakref.WeakKeyDictionary[Any, bool] = weakref.WeakKeyDictionary()


def record_states(
    scenario: Scenario,
    k: int = DEFAULT_STATES,
    horizon_s: float | None = None,
    states_from: str = REFERENCE_CONTROLLER,
    buffer_bytes: float = state_sampler.BUFFER_BYTES,
    impl: str | None = None,
    robot: Any = None,
) -> list[State]:
    """K states evenly spaced over a closed-loop run of ``states_from`` on ``scenario``.

    states_from: the reference controller (its default configuration; ``impl``, when
    given, its implementation: :func:`recording_impl` is the bench's rule). The run lasts
    t_max = min(scenario.t_max, horizon_s) [s] (or until every robot has arrived). A
    state is a step at which the controller was called, with the robots active then
    (arrived ones removed). Steps with fewer than two robots are skipped unless no
    step has two. Deterministic: the runner is.

    The run keeps no trajectory (METHODS.md 5): a ``StateSampler`` keeps the rows of the
    K steps a run over the whole horizon picks, and every row while they take at most
    ``buffer_bytes``. A run that ends early (or drops below two robots) and outgrew the
    buffer is run again, keeping the steps then known. The states are those of the
    whole trajectory bit for bit. robot: the reference run's robot model
    (``bench.sim.robots.RobotModel``; None: the ideal robot); a model with a velocity state
    gives the states their velocities.
    """
    if k < 1:
        raise ValueError(f"the number of states must be at least 1, got {k}")
    t_max = scenario.t_max if horizon_s is None else min(scenario.t_max, float(horizon_s))
    planned = _pick_even(run_steps(scenario, None, t_max).steps, k)
    res, sampler = _reference_run(scenario, states_from, t_max, planned, buffer_bytes, impl, robot)
    dt = float(res.times_s[1] - res.times_s[0]) if len(res.times_s) > 1 else scenario.dt
    calls = len(res.call_ns)
    # robot j is active at call c (state trajectory[c]) iff it arrived after step c
    arrived_step = np.where(
        np.isnan(res.arrival_s), np.inf, np.round(np.nan_to_num(res.arrival_s) / dt)
    )
    done_sorted = np.sort(arrived_step)
    counts = len(done_sorted) - np.searchsorted(done_sorted, np.arange(calls), side="right")
    candidates = np.flatnonzero(counts >= 2)
    if candidates.size == 0:
        candidates = np.arange(calls)
    chosen = candidates[_pick_even(len(candidates), k)]
    if not sampler.has(chosen):  # not the planned steps, and past the buffer: again
        res, sampler = _reference_run(scenario, states_from, t_max, chosen, 0.0, impl, robot)
        if len(res.call_ns) != calls or not sampler.has(chosen):
            raise RuntimeError(f"the reference run of {states_from!r} did not repeat itself")
    v_all = np.asarray(scenario.v_max, dtype=float)
    states = []
    for c in chosen:
        mask = arrived_step > c
        states.append(
            State(
                positions=np.ascontiguousarray(sampler.rows[int(c)][mask], dtype=float),
                v_max=np.ascontiguousarray(v_all[mask]),
                step=int(c),
                time_s=float(res.times_s[c]),
                velocities=(
                    np.ascontiguousarray(sampler.velocity_rows[int(c)][mask], dtype=float)
                    if int(c) in sampler.velocity_rows
                    else None
                ),
            )
        )
    return states


def _reference_run(
    scenario: Scenario,
    states_from: str,
    t_max: float,
    steps: NDArray[np.intp],
    buffer_bytes: float,
    impl: str | None,
    robot: Any = None,
) -> tuple[RunResult, state_sampler.StateSampler]:
    """The reference run over t_max [s], keeping the rows of ``steps`` (and the buffer)."""
    from bench.sim import runner

    sampler = state_sampler.StateSampler(steps.tolist(), buffer_bytes)
    ctrl = scenario.controller(states_from, **({} if impl is None else {"impl": impl}))
    return runner.run(scenario, ctrl, t_max=t_max, sampler=sampler, robot=robot), sampler


def save_states(path: str | Path, states: list[State], meta: dict[str, Any]) -> Path:
    """Write states to an ``.npz`` atomically (positions concatenated, with offsets)."""
    offsets = np.cumsum([0] + [s.robots for s in states]).astype(np.int64)
    extra = {}
    if states and all(s.velocities is not None for s in states):  # METHODS.md 3.1
        extra["velocities"] = np.concatenate([s.velocities for s in states])
    return files.write_npz(
        path,
        **extra,
        positions=np.concatenate([s.positions for s in states]) if states else np.empty((0, 2)),
        v_max=np.concatenate([s.v_max for s in states]) if states else np.empty(0),
        offsets=offsets,
        step=np.asarray([s.step for s in states], dtype=np.int64),
        time_s=np.asarray([s.time_s for s in states], dtype=float),
        meta=np.asarray(json.dumps(meta, sort_keys=True)),
    )


def load_states(path: str | Path) -> tuple[list[State], dict[str, Any]]:
    """States and metadata written by :func:`save_states`."""
    with np.load(path, allow_pickle=False) as z:
        off = z["offsets"]
        vel = z["velocities"] if "velocities" in z.files else None
        states = [
            State(
                positions=np.ascontiguousarray(z["positions"][off[i] : off[i + 1]]),
                v_max=np.ascontiguousarray(z["v_max"][off[i] : off[i + 1]]),
                step=int(z["step"][i]),
                time_s=float(z["time_s"][i]),
                velocities=None if vel is None else np.ascontiguousarray(vel[off[i] : off[i + 1]]),
            )
            for i in range(len(off) - 1)
        ]
        meta = json.loads(str(z["meta"]))
    return states, meta


_CACHE: dict[str, list[State]] = {}


def cached_states(
    sc: Scenario,
    scenario_name: str,
    k: int,
    horizon_s: float | None,
    states_from: str,
    folder: str | None,
) -> list[State]:
    """:func:`record_states` once per swarm, state family, K and horizon: from this
    process's cache, an ``.npz`` in ``folder`` (metadata checked), or a new run (then
    saved to both). The reference run's impl is :func:`recording_impl`'s; the metadata
    names it when it is not the default (so the python recordings keep their names)."""
    impl = recording_impl(states_from, sc)
    meta = {
        "scenario": scenario_name,
        "robots": sc.robots,
        "density": sc.options.get("density"),
        "states": int(k),
        "horizon_s": horizon_s,
        "dt": sc.dt,
        "reference": states_from,
        **({} if impl is None else {"impl": impl}),
    }
    text = json.dumps(meta, sort_keys=True)
    if text in _CACHE:
        return _CACHE[text]
    path = None
    if folder:
        digest = hashlib.sha1(text.encode()).hexdigest()[:12]
        stem = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in scenario_name)[-40:]
        path = Path(folder) / f"{stem}-M{sc.robots}-K{k}-{states_from}-{digest}.npz"
        if path.exists():
            try:
                states, saved = load_states(path)
                if json.dumps(saved, sort_keys=True) == text:
                    _CACHE[text] = states
                    return states
            except (OSError, ValueError, KeyError):
                pass  # unreadable: record anew
    states = record_states(sc, k, horizon_s, states_from, impl=impl)
    if path is not None:
        save_states(path, states, meta)
    _CACHE[text] = states
    return states
