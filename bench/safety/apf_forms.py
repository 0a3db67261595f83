"""The paper's two APF forms over seeds, and ``apf-panel`` over its open choices (METHODS.md 4.2).

``apf-panel`` (eq. control_highway_dis, the controller the theorems are proved for) against
``apf`` (eq. modifiedcontroller, the simplification of section IV-E) on the paper's
scenarios, each run from a seeded start (``cells.seed_scenario``: seed 0 the preset's own),
and ``apf-panel`` on a grid of the two choices the paper leaves open: the cap on its panels'
back extent (``back_cap``, ``controllers.panel_extents.back_candidates``) and the gain k3.
The closed loop is chaotic, so one run's violation count is not a property of the
controller (it moves with the last bits of the arithmetic: between CPUs, and between the
python and compiled impls); the report reads these rows over seeds.

Per run (:func:`measure`): arrivals, safety margins, violation steps, chatter
(``bench.sim.metrics``), the time per centralized call in the closed loop (median over
steps), the share of panel nodes where DirL / DirR fail for that cap
(``panel_extents.check``; NaN for ``apf``), and for the runs that ask it
(``FormRun.time_distributed``) the python distributed call (whatever impl ran the loop:
a compiled call timed from Python would time the call's wrapper) timed afterwards on
``REPLAY_STATES`` states of the run evenly spaced in time, each active robot from its own
position and its neighbours' (median over robot calls). :func:`run_all` runs what a
folder's ``apf_forms.csv`` lacks, on all cores, and writes the file after every run, so a
stopped run keeps what it did and a new one adds the rest.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from time import perf_counter_ns
from typing import Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench import defaults

FORMS = defaults.APF_FORMS
REPLAY_STATES = 20
KEY = ("scenario", "controller", "impl", "seed", "back_cap", "k3")  # a row's run
METRICS = (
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
    "loop",
)


@dataclass(frozen=True)
class FormRun:
    """One closed-loop run: scenario, controller (an APF form), seed, impl, and for
    ``apf-panel`` its ``back_cap`` [m] and ``k3`` [1/s] (None: the controller's default);
    time_distributed: also time the distributed call on the run's states."""

    scenario: str
    controller: str
    seed: int = 0
    impl: str = "python"
    back_cap: float | None = None
    k3: float | None = None
    time_distributed: bool = False

    def params(self) -> dict[str, Any]:
        """The controller parameters the run sets."""
        out: dict[str, Any] = {"impl": self.impl}
        if self.back_cap is not None:
            out["back_cap"] = self.back_cap
        if self.k3 is not None:
            out["k3"] = self.k3
        return out

    def key(self) -> tuple[str, ...]:
        """The run's identity as text, the ``KEY`` columns of its row."""
        return key_of(asdict(self))


def key_of(row: dict[str, Any]) -> tuple[str, ...]:
    """``KEY`` of a run or a row as text (a missing or NaN cap / k3 reads ``-``)."""

    def text(v: Any) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "-"
        return repr(float(v)) if isinstance(v, float | np.floating) else str(v)

    return tuple(text(row.get(k)) for k in KEY)


def planned_runs(
    scenarios: Sequence[str],
    seeds: int,
    impl: str,
    caps: Sequence[float] = (),
    gains: Sequence[float] = (),
    grid_seeds: int = 0,
) -> list[FormRun]:
    """Both forms on every scenario, seeds 0..seeds-1 (seed 0 timing its distributed call),
    then ``apf-panel`` on every (cap, k3) of ``caps`` x ``gains`` for ``grid_seeds`` seeds."""
    runs = [
        FormRun(sc, form, seed, impl, time_distributed=seed == 0)
        for sc in scenarios
        for form in FORMS
        for seed in range(int(seeds))
    ]
    runs += [
        FormRun(sc, "apf-panel", seed, impl, float(cap), float(k3))
        for sc in scenarios
        for cap in caps
        for k3 in gains
        for seed in range(int(grid_seeds))
    ]
    return runs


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


def measure(run: FormRun, t_max: float | None = None) -> dict[str, Any]:
    """One closed-loop run (module docstring): its ``apf_forms.csv`` row. t_max: horizon [s]
    (None: the scenario's)."""
    from bench.safety.cells import seed_scenario
    from bench.sim import runner, trajectories

    sc = seed_scenario(run.scenario, run.seed)
    ctrl = sc.controller(run.controller, **run.params())
    res = runner.run(sc, ctrl, t_max=t_max, record_trajectory=run.time_distributed)
    row: dict[str, Any] = {k: v for k, v in asdict(run).items() if k != "time_distributed"}
    for name in ("back_cap", "k3"):  # NaN: the controller's default (the run's key)
        row[name] = math.nan if row[name] is None else float(row[name])
    row.update({key: res.metrics[key] for key in METRICS})
    row["dirl_fail"], row["dirr_fail"] = dir_failures(ctrl)
    row["distributed_call_us"] = math.nan
    if run.time_distributed:  # the python calls of both forms: like with like, whatever impl ran
        positions = trajectories.track(res, run.controller).positions
        python = sc.controller(run.controller, **{**run.params(), "impl": "python"})
        row["distributed_call_us"] = distributed_call_us(python, positions, sc.v_max)
    row["promise"] = bool(res.metrics["arrived"] == res.metrics["robots"]) and (
        res.metrics["violation_steps"] == 0
    )
    return row


def dir_failures(ctrl: controllers.Controller) -> tuple[float, float]:
    """Shares of panel nodes where DirL (lam_min wall) and DirR (lam_max wall) fail for the
    extents ``ctrl`` (an ``apf-panel``) uses; NaN for another controller."""
    if ctrl.name != "apf-panel":
        return math.nan, math.nan
    from controllers import panel_extents

    cap = getattr(ctrl, "back_cap", None)
    chk = panel_extents.check(
        ctrl.tube,  # type: ignore[arg-type]
        ctrl.r_s,
        ctrl.r_a,
        float(ctrl.ds),  # type: ignore[attr-defined]
        math.inf if cap is None else float(cap),
    )
    return float(np.mean(chk.margin["min"] < 0)), float(np.mean(chk.margin["max"] < 0))


def cost_order(runs: Sequence[FormRun]) -> list[FormRun]:
    """The costliest runs first (``apf-panel``, then the longer scenarios), so the last
    runs on a core are short ones."""
    scen = {name: i for i, name in enumerate(defaults.SAFETY_SCENARIOS)}
    return sorted(runs, key=lambda r: (r.controller != "apf-panel", scen.get(r.scenario, 99)))


def run_all(
    runs: Sequence[FormRun],
    out_csv: Path,
    t_max: float | None = None,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """:func:`measure` every run whose row ``out_csv`` lacks, in ``jobs`` processes (each run
    on a core of its own; 1: in this one), writing the file after every run. Returns what
    ``bench.json`` records: runs made, rows kept, failures."""
    import pandas as pd

    from bench import files

    rows: list[dict[str, Any]] = []
    if out_csv.exists():
        frame = pd.read_csv(out_csv)
        if set(KEY) <= set(frame.columns):
            rows = frame.to_dict("records")
        else:  # a file of the one-run-per-form format: its rows name no seed or impl
            aside = out_csv.with_name(f"{out_csv.name}.bak-{files.file_stamp()}")
            out_csv.rename(aside)
            print(
                f"tubebench: {out_csv} has no seed and impl columns: moved to {aside}",
                file=sys.stderr,
            )
    done = {key_of(r) for r in rows}
    todo = cost_order([r for r in runs if r.key() not in done])
    failed: list[str] = []
    kept = len(rows)
    place = {run.key(): i for i, run in enumerate(runs)}  # the file keeps the plan's order

    def take(result: dict[str, Any] | str, run: FormRun) -> None:
        if isinstance(result, str):
            failed.append(f"apf forms {run.scenario} {run.controller} seed {run.seed}: {result}")
        else:
            rows.append(result)
            rows.sort(key=lambda r: place.get(key_of(r), len(place)))
            files.write_csv(out_csv, pd.DataFrame(rows))
        if progress is not None:
            progress(len(rows) - kept + len(failed), len(todo))

    if jobs <= 1 or len(todo) <= 1:
        for run in todo:
            take(_guarded_measure(run, t_max), run)
    else:
        from joblib import Parallel, delayed

        par = Parallel(n_jobs=min(jobs, len(todo)), backend="loky", return_as="generator_unordered")
        for run, result in par(delayed(_pinned_measure)(r, t_max) for r in todo):
            take(result, run)
    return {"runs": len(rows) - kept, "kept": kept, "failed": failed}


def _guarded_measure(run: FormRun, t_max: float | None) -> dict[str, Any] | str:
    """:func:`measure`, or the error's one line (the other runs go on)."""
    try:
        return measure(run, t_max)
    except Exception as exc:  # reported in bench.json, and the phase goes on
        return f"{type(exc).__name__}: {exc}"


def _pinned_measure(run: FormRun, t_max: float | None) -> tuple[FormRun, dict[str, Any] | str]:
    """The run and :func:`_guarded_measure` in a worker process, its BLAS threads pinned
    to 1 (METHODS.md 5)."""
    from bench import environment

    environment.pin_threads()
    return run, _guarded_measure(run, t_max)
