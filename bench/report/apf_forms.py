"""The paper's two APF forms compared (METHODS.md 4.2): ``apf-panel`` (eq.
control_highway_dis, the controller the theorems are proved for) against ``apf`` (eq.
modifiedcontroller, the simplification of section IV-E) on the paper's three scenarios.

Per run: arrivals, safety margins, violation steps, chatter (``bench.sim.metrics``) and the
time per call of both calls: the centralized call timed in the closed loop (median over
steps), the distributed call timed afterwards on ``REPLAY_STATES`` states of the same run
evenly spaced in time, each active robot from its own position and its neighbours'
(median over robot calls). Lemma 2 and Theorem 1 promise, for eq. control_highway_dis,
that every robot arrives with no collision and stays inside: the ``promise`` column
says whether the run shows it (all arrived and no violation step).
"""

from __future__ import annotations

from collections.abc import Sequence
from time import perf_counter_ns
from typing import Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench import defaults
from bench.report.markdown import fmt, md_table
from bench.sim import runner, scenarios, trajectories

PAPER_SCENARIOS = defaults.SAFETY_SCENARIOS
FORMS = defaults.APF_FORMS
REPLAY_STATES = 20


def distributed_call_us(
    ctrl: controllers.Controller,
    trajectory: NDArray[np.float64],
    v_max: NDArray[np.float64],
    states: int = REPLAY_STATES,
) -> float:
    """Median time of one robot's ``velocity_one`` [us] over ``states`` recorded states."""
    times = []
    rows = np.unique(np.linspace(0, len(trajectory) - 2, states).round().astype(int))
    for k in rows:
        here = np.flatnonzero(~np.isnan(trajectory[k, :, 0]))
        pos = trajectory[k, here]
        nb = controllers.find_neighbours(pos, ctrl.sense_radius)
        for i in range(len(pos)):
            ids = nb.of(i)
            nbr = pos[ids]
            t0 = perf_counter_ns()
            ctrl.velocity_one(pos[i], float(v_max[here[i]]), nbr, index=i, neighbour_indices=ids)
            times.append(perf_counter_ns() - t0)
    return float(np.median(times)) / 1e3 if times else float("nan")


def measure(scenario_name: str, controller: str, t_max: float | None = None) -> dict[str, Any]:
    """One closed-loop run of ``controller`` on the scenario, and its timing (module doc).

    t_max: horizon [s] (None: the scenario's).
    """
    sc = scenarios.get(scenario_name)
    ctrl = sc.controller(controller)
    res = runner.run(sc, ctrl, t_max=t_max, record_trajectory=True)
    m = res.metrics
    positions = trajectories.track(res, controller).positions
    row = {
        key: m[key]
        for key in (
            "scenario",
            "controller",
            "robots",
            "arrived",
            "status",
            "first_arrival_s",
            "mean_arrival_s",
            "last_arrival_s",
            "min_pair_margin_m",
            "min_boundary_margin_m",
            "violation_steps",
            "max_penetration_m",
            "chatter_mps2",
            "call_median_us",
        )
    }
    row["distributed_call_us"] = distributed_call_us(ctrl, positions, sc.v_max)
    row["promise"] = bool(m["arrived"] == m["robots"] and m["violation_steps"] == 0)
    return row


def compare(
    scenario_names: Sequence[str] = PAPER_SCENARIOS,
    forms: Sequence[str] = FORMS,
    t_max: float | None = None,
    jobs: int = 1,
) -> list[dict[str, Any]]:
    """:func:`measure` for every scenario and form, in that order (horizon ``t_max`` [s]),
    in ``jobs`` processes (each run on a core of its own; 1: in this one)."""
    runs = [(s, c) for s in scenario_names for c in forms]
    if jobs <= 1 or len(runs) <= 1:
        return [measure(s, c, t_max) for s, c in runs]
    from joblib import Parallel, delayed

    par = Parallel(n_jobs=min(jobs, len(runs)), backend="loky")
    return list(par(delayed(_pinned_measure)(s, c, t_max) for s, c in runs))


def _pinned_measure(scenario_name: str, controller: str, t_max: float | None) -> dict[str, Any]:
    """:func:`measure` in a worker process, its BLAS threads pinned to 1 (METHODS.md 5)."""
    from bench import environment

    environment.pin_threads()
    return measure(scenario_name, controller, t_max)


HEADERS = (
    "scenario",
    "controller",
    "arrived",
    "first / mean / last arrival [s]",
    "min pair margin [m]",
    "min boundary margin [m]",
    "violation steps (deepest [m])",
    "chatter [m/s²]",
    "centralized call [us]",
    "distributed call [us/robot]",
    "all arrive, no violation",
)


def table(rows: Sequence[dict[str, Any]]) -> str:
    """The comparison as a markdown table (one row per run, in the given order)."""
    body = []
    for r in rows:
        arrivals = " / ".join(
            fmt(r[k]) for k in ("first_arrival_s", "mean_arrival_s", "last_arrival_s")
        )
        body.append(
            (
                r["scenario"],
                r["controller"],
                f"{r['arrived']}/{r['robots']}",
                arrivals,
                fmt(r["min_pair_margin_m"]),
                fmt(r["min_boundary_margin_m"]),
                f"{r['violation_steps']} ({fmt(r['max_penetration_m'])})",
                fmt(r.get("chatter_mps2")),  # absent in a file written before it
                fmt(r["call_median_us"]),
                fmt(r["distributed_call_us"]),
                "yes" if r["promise"] else "no",
            )
        )
    return md_table(HEADERS, body, align="ll" + "r" * (len(HEADERS) - 2))
