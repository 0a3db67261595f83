"""The main job of ``tubebench bench`` (``make bench``): :func:`run_bench`.

Phases, into ``out`` (``tubebench bench --out``, default ``results/latest``):

1. timing (``timing.csv``), serial, one cell at a time (parallel cells distort
   timings), on the ``dense`` family at density 1:
   - ``apf`` at every M of ``robots`` (5 ... 1000), both calls;
   - ``cbf-central`` and ``cbf-distributed`` at increasing M: always up to
     ``qp_min_robots`` (200), beyond that only while the next cell is predicted
     to fit its per-pass budget (the pass time of the last cell scaled by
     (M_next / M)^g, g the last log-log slope, at least 1) and the last one did
     not hit it;
   - density variation for claim (c): ``apf`` and ``cbf-distributed`` at M = 100
     with densities 0.5 and 2;
   - solver comparison at M = 20 and 100: every installed solver (but the
     ``cvxpy`` reference) for both QP controllers, warm and cold starts, replay
     view only.
2. simulation figures: one ``paper-sine`` run (seed 0, the preset start) per
   controller with its trajectory, drawn by ``bench.report.sim_figures`` into
   ``figures/sim/<controller>/``.
3. safety (``safety.csv``), all cores: ``paper-sine``, ``gazebo-waypoints`` and
   ``tello-lab`` for ``apf``, ``cbf-central`` and ``cbf-distributed`` with each
   one's default relaxation (``seeds`` seeds), plus the other relaxations
   (none / quadratic / l1) of the two CBFs with ``variant_seeds`` seeds; run in
   batches of two seeds (0-1, 2-3, ...), and a batch predicted to end after the
   deadline (``budget_min``, ``--budget-min``: default 10 min from the start,
   minus 15 s for the report) is left out (the first batch always runs).
4. the report (``bench.report.document.write_report``), and unless ``reference`` is None
   (``--no-reference``; and never for ``quick``) a copy of REPORT.md,
   timing.csv, safety.csv, environment.json, bench.json and the two timing
   figures into ``reference`` (default ``results/reference/``).

``bench.json`` records the plan, the wall time and load average of each phase,
where the QP scaling stopped and which safety seeds were left out; the report
shows it. Every sweep resumes: running the command again skips the cells already
in the CSV files (and figures already drawn), so a second run adds the seeds a
first one left out.

Budget plan (2 cores, ``make bench`` <= 10 min; the numbers are in ``DEFAULT``),
measured on the 2-core development machine (under a load average of 3-9 from
other work, so an idle machine is faster):

- timing ~3-4 min: ~63 cells; each timed pass (a replay mode or the closed-loop
  view) stops after ``budget_s`` = 4 s and is marked ``budget_hit``; a cell's
  fixed cost is its reference run and closed-loop view (1000 steps of 10 s each,
  1-4 s); the QP closed-loop view is timed up to M = ``closed_loop_max_robots``
  (50), beyond which one pass would cost ~1000 steps x M robot solves; the
  solver-comparison cells (36) time the replay only, with a 2 s budget;
- figures ~15-30 s: three paper-sine runs (~3400 steps, 2-3 ms each) on 2 cores;
- safety ~5 min: 126 closed-loop runs, paper-sine ~7-9 s each, gazebo-waypoints
  and tello-lab ~3 s each, on 2 cores; the deadline trims seeds 2-9 if the
  machine is slower;
- report ~5 s.

The CLI (options, help text) is :mod:`bench.commands.bench`; this module is the
orchestration: the plans, the phases and their cell lists, the QP scaling rule,
the safety deadline, ``bench.json`` and the reference copy.
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from bench import defaults
from controllers.defaults import RELAX_MODES

DEFAULT_BUDGET_MIN = 10.0
REPORT_RESERVE_S = 15.0  # kept back from the deadline for the report
QP_CONTROLLERS = defaults.QP_CONTROLLERS
CONTROLLERS = defaults.CONTROLLERS
RELAXATIONS = RELAX_MODES
SIM_SCENARIO = defaults.SIM_SCENARIO
REFERENCE_FILES = (
    "REPORT.md",
    "timing.csv",
    "safety.csv",
    "environment.json",
    "bench.json",
    "figures/timing.png",
    "figures/timing_breakdown.png",
)


@dataclass(frozen=True)
class Plan:
    """What the bench runs; ``DEFAULT`` and ``QUICK`` below."""

    robots: tuple[int, ...]  # apf, and the candidate M of the QP controllers
    qp_min_robots: int  # QP controllers are always timed up to this M
    states: int  # K recorded states per swarm
    budget_s: float  # wall-time budget of each timed pass [s]
    horizon_s: float | None  # reference run and closed-loop view [s] (None: timing's default)
    closed_loop_max_robots: int  # QP cells above this M skip the closed-loop view
    density_robots: int  # M of the density variation
    densities: tuple[float, ...]  # densities besides the main one (1)
    solver_robots: tuple[int, ...]  # M of the solver comparison
    solver_budget_s: float  # per-pass budget of a solver-comparison cell [s]
    scenarios: tuple[str, ...]  # safety scenarios
    seeds: int  # seeds of the default configurations
    variant_seeds: int  # seeds of the relaxation variants
    t_max: float | None  # safety horizon [s] (None: the scenario's)
    sim_t_max: float | None  # horizon of the figure runs [s] (None: the scenario's)
    solvers: tuple[str, ...] | None = None  # None: every installed one but cvxpy
    extra: dict[str, Any] = field(default_factory=dict)


DEFAULT = Plan(
    robots=(5, 10, 20, 50, 100, 200, 500, 1000),
    qp_min_robots=200,
    states=40,
    budget_s=4.0,
    horizon_s=None,
    closed_loop_max_robots=50,
    density_robots=100,
    densities=(0.5, 2.0),
    solver_robots=(20, 100),
    solver_budget_s=2.0,
    scenarios=("paper-sine", "gazebo-waypoints", "tello-lab"),
    seeds=10,
    variant_seeds=3,
    t_max=None,
    sim_t_max=None,
)

QUICK = Plan(
    robots=(5, 10, 20),
    qp_min_robots=10,
    states=5,
    budget_s=1.0,
    horizon_s=1.0,
    closed_loop_max_robots=10,
    density_robots=10,
    densities=(2.0,),
    solver_robots=(20,),
    solver_budget_s=0.5,
    scenarios=("paper-sine", "tello-lab"),
    seeds=2,
    variant_seeds=1,
    t_max=1.0,
    sim_t_max=1.0,
    solvers=("osqp", "daqp"),
    extra={"figure_jobs": 1},  # three 1 s runs: not worth starting worker processes
)


# -- timing ------------------------------------------------------------------------


def _solvers(plan: Plan) -> list[str]:
    if plan.solvers is not None:
        return list(plan.solvers)
    from controllers import solvers

    return [s for s in solvers.installed() if s != "cvxpy"]


def _cell_rows(df: Any, cell: Any) -> Any:
    from bench import schema, sweep

    text = sweep.key_strings([cell.key()], schema.TIMING)[0]
    keys = schema.key_strings(df, schema.TIMING.cell_key)
    return df[[k == text for k in keys]]


def replay_pass_s(rows: Any) -> float:
    """Wall time of a cell's replay passes [s]: mean x calls, per call mode."""
    total = 0.0
    for mode, unit in (("centralized", "step"), ("distributed", "robot")):
        r = rows[(rows["view"] == "replay") & (rows["mode"] == mode) & (rows["unit"] == unit)]
        for _, row in r.iterrows():
            if math.isfinite(row["mean_us"]):
                total += float(row["mean_us"]) * int(row["calls"]) * 1e-6
    return total


def should_continue(
    history: list[tuple[int, float, bool]], next_m: int, plan: Plan
) -> tuple[bool, str]:
    """Whether a QP controller goes on to ``next_m`` given its (M, pass time, budget hit).

    Always up to ``plan.qp_min_robots``; beyond, not after a budget hit, and only if
    the pass time extrapolated with the last log-log slope (at least 1) fits the budget.
    """
    if next_m <= plan.qp_min_robots:
        return True, ""
    m, t, hit = history[-1]
    if hit:
        return False, f"the cell at M = {m} hit its {plan.budget_s:g} s budget"
    g = 1.0
    if len(history) >= 2:
        m0, t0, _ = history[-2]
        if t0 > 0 and t > 0 and m > m0:
            g = max(1.0, math.log(t / t0) / math.log(m / m0))
    predicted = t * (next_m / m) ** g
    if predicted > plan.budget_s:
        return False, (
            f"a pass at M = {next_m} is predicted to take {predicted:.1f} s "
            f"(> the {plan.budget_s:g} s budget; M = {m} took {t:.2f} s, slope {g:.2f})"
        )
    return True, ""


def run_timing(plan: Plan, out: Path, progress: bool) -> dict[str, Any]:
    """Phase 1; returns what ``bench.json`` records of it."""
    from tqdm import tqdm

    from bench import schema, sweep
    from bench.timing import cells as timing_cells

    csv = out / "timing.csv"
    common: dict[str, Any] = dict(
        states=plan.states,
        budget_s=plan.budget_s,
        horizon_s=plan.horizon_s,
        closed_loop_max_robots=plan.closed_loop_max_robots,
        states_dir=str(out / "states"),
    )
    apf = timing_cells.timing_cells(robots=list(plan.robots), controllers_=["apf"], **common)
    qp = {
        c: [
            timing_cells.timing_cells(robots=[m], controllers_=[c], **common)[0]
            for m in plan.robots
        ]
        for c in QP_CONTROLLERS
    }
    dens = timing_cells.timing_cells(
        robots=[plan.density_robots],
        controllers_=["apf", "cbf-distributed"],
        densities=list(plan.densities),
        **common,
    )
    solver_names = _solvers(plan)
    solver_cells = timing_cells.timing_cells(
        robots=list(plan.solver_robots),
        controllers_=list(QP_CONTROLLERS),
        solvers=solver_names,
        cold=True,
        **{**common, "budget_s": plan.solver_budget_s},
        closed_loop=False,
    )
    planned = len(apf) + sum(len(v) for v in qp.values()) + len(dens) + len(solver_cells)
    bar = tqdm(total=planned, desc="timing", unit="cell", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)  # fmt: skip
    failed: list[str] = []
    done = skipped = 0

    def go(cells: list[Any], label: str) -> None:
        nonlocal done, skipped
        bar.set_postfix_str(label)
        res = sweep.run_sweep(cells, schema.TIMING, csv, jobs=1, progress=False)
        failed.extend(f"{f.key}: {f.error}" for f in res.failed)
        for f in res.failed:
            bar.write(f"timing cell failed: {f.error}", file=sys.stderr)
        done += res.done
        skipped += res.skipped
        bar.update(len(cells))

    stops: dict[str, dict[str, Any]] = {}
    try:
        for cell in apf:
            go([cell], f"apf M={cell.robots}")
        for ctrl, cells in qp.items():
            history: list[tuple[int, float, bool]] = []
            reason = ""
            for i, cell in enumerate(cells):
                m = int(cell.key()["robots"])
                if history:
                    ok, reason = should_continue(history, m, plan)
                    if not ok:
                        bar.total -= len(cells) - i
                        bar.refresh()
                        break
                go([cell], f"{ctrl} M={m}")
                rows = _cell_rows(schema.read(csv, schema.TIMING), cell) if csv.exists() else None
                if rows is None or rows.empty:
                    reason = f"the cell at M = {m} failed"
                    bar.total -= len(cells) - i - 1
                    bar.refresh()
                    break
                hit = bool(rows[rows["view"] == "replay"]["budget_hit"].any())
                history.append((m, replay_pass_s(rows), hit))
            stops[ctrl] = {
                "max_robots": history[-1][0] if history else None,
                "reason": reason or "every planned M was timed",
                "passes_s": {str(m): round(t, 3) for m, t, _ in history},
            }
        go(dens, "density")
        go(solver_cells, "solvers")
    finally:
        bar.close()
    return {
        "cells_run": done,
        "cells_skipped": skipped,
        "failed": failed,
        "qp_scaling": stops,
        "solvers": solver_names,
    }


# -- safety ------------------------------------------------------------------------

# Rough relative cost of a closed-loop run, to start the longest first (better packing).
_COST = {"apf": 1.0, "cbf-central": 4.0, "cbf-distributed": 6.0}
_SCENARIO_COST = {"paper-sine": 3.0, "gazebo-waypoints": 1.0, "tello-lab": 1.5}


def safety_plan_cells(plan: Plan) -> list[Any]:
    """The safety cells: defaults x seeds, and the other relaxations of the CBFs."""
    from bench import safety

    scen = list(plan.scenarios)
    cells = safety.safety_cells(
        scenarios_=scen, controllers_=list(CONTROLLERS), seeds=plan.seeds, t_max=plan.t_max
    )
    for ctrl in QP_CONTROLLERS:
        cells += safety.safety_cells(
            scenarios_=scen,
            controllers_=[ctrl],
            seeds=plan.variant_seeds,
            relax=list(RELAXATIONS),
            t_max=plan.t_max,
        )

    def cost(c: Any) -> float:
        relax_cost = 2.0 if c.relax == "none" else 1.0  # hard QPs may stall to the horizon
        return _COST.get(c.controller, 2.0) * _SCENARIO_COST.get(c.scenario, 2.0) * relax_cost

    return sorted(cells, key=cost, reverse=True)


def seed_batches(cells: list[Any], size: int = 2) -> list[list[Any]]:
    """Cells grouped by seed: seeds 0-1, 2-3, ... (each batch keeps the cost order)."""
    batches: dict[int, list[Any]] = {}
    for c in cells:
        batches.setdefault(int(c.seed) // size, []).append(c)
    return [batches[k] for k in sorted(batches)]


def run_safety(
    plan: Plan, out: Path, jobs: int, progress: bool, deadline: float | None = None
) -> dict[str, Any]:
    """Phase 2, in batches of two seeds; a batch that would end after ``deadline``
    (``time.perf_counter()`` value) is not started, except the first (seeds 0-1).

    A batch's duration is predicted from the previous one's, scaled by the number of
    cells; running the command again resumes and adds the seeds left out.
    """
    from bench import schema, sweep

    csv = out / "safety.csv"
    batches = seed_batches(safety_plan_cells(plan))
    total = len(set(sweep.key_strings([c.key() for b in batches for c in b], schema.SAFETY)))
    done = skipped = 0
    failed: list[str] = []
    left_out: list[str] = []
    per_cell_s: float | None = None
    for i, batch in enumerate(batches):
        seeds = sorted({int(c.seed) for c in batch})
        label = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
        if i > 0 and deadline is not None and per_cell_s is not None:
            todo = len(batch) - len(sweep.done_keys(csv, schema.SAFETY) & set(
                sweep.key_strings([c.key() for c in batch], schema.SAFETY)))  # fmt: skip
            predicted = todo * per_cell_s
            if time.perf_counter() + predicted > deadline:
                left_out.append(f"{label} ({len(batch)} runs, ~{predicted:.0f} s predicted)")
                continue
        t0 = time.perf_counter()
        res = sweep.run_sweep(
            batch, schema.SAFETY, csv, jobs=jobs, progress=progress, desc=f"safety {label}"
        )
        if res.done:
            per_cell_s = (time.perf_counter() - t0) / res.done
        done += res.done
        skipped += res.skipped
        failed += [f"{f.key}: {f.error}" for f in res.failed]
    seeds_done: dict[str, int] = {}
    if csv.exists():
        df = schema.read(csv, schema.SAFETY)
        for (ctrl, relax), grp in df.groupby(["controller", "relax"], sort=True):
            seeds_done[f"{ctrl} {relax}"] = int(grp["seed"].nunique())
    return {
        "cells": total,
        "cells_run": done,
        "cells_skipped": skipped,
        "left_out": left_out,
        "seeds": seeds_done,
        "failed": failed,
    }


# -- simulation figures ------------------------------------------------------------


def sim_figure(controller: str, folder: str, t_max: float | None) -> list[str]:
    """One paper-sine run of ``controller`` (seed 0) and its figures in ``folder``."""
    from bench import environment, runner, scenarios
    from bench.report import sim_figures

    environment.pin_threads()
    sc = scenarios.get(SIM_SCENARIO)
    res = runner.run(sc, sc.controller(controller), t_max=t_max, record_trajectory=True)
    return [str(p) for p in sim_figures.save_figures(res, sc, folder)]


def run_sim_figures(plan: Plan, out: Path, jobs: int, progress: bool) -> dict[str, Any]:
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from bench.environment import cores_available
    from bench.report.document import SIM_FOLDER

    todo = []
    for ctrl in CONTROLLERS:
        folder = out / "figures" / SIM_FOLDER / ctrl
        if not ((folder / "distances.png").exists() and (folder / "snapshots.png").exists()):
            todo.append((ctrl, str(folder)))
    failed: list[str] = []
    n = min(len(todo), int(plan.extra.get("figure_jobs", jobs)) or cores_available()) or 1
    bar = tqdm(total=len(CONTROLLERS), initial=len(CONTROLLERS) - len(todo), desc="figures",
               unit="run", disable=not progress, file=sys.stderr, dynamic_ncols=True)  # fmt: skip
    try:
        par = Parallel(n_jobs=n, backend="loky", return_as="generator_unordered")
        for ctrl, err in par(delayed(_guarded_sim)(c, f, plan.sim_t_max) for c, f in todo):
            if err:
                failed.append(f"{ctrl}: {err}")
                bar.write(f"figure run failed: {ctrl}: {err}", file=sys.stderr)
            bar.update(1)
    finally:
        bar.close()
    return {"runs": len(todo), "failed": failed}


def _guarded_sim(controller: str, folder: str, t_max: float | None) -> tuple[str, str]:
    try:
        sim_figure(controller, folder, t_max)
    except Exception as exc:  # reported, and the bench goes on to the report
        return controller, f"{type(exc).__name__}: {exc}"
    return controller, ""


# -- reference copy ----------------------------------------------------------------


def copy_reference(out: Path, reference: Path) -> list[Path]:
    """Copy the report, tables and timing figures into ``reference``.

    Images the report embeds that are not copied (the simulation figures) become
    a pointer to the full results folder, so the copy has no broken links.
    """
    from bench import io

    copied = []
    for name in REFERENCE_FILES:
        src = out / name
        if src.exists():
            io.write_bytes(reference / name, src.read_bytes())
            copied.append(reference / name)
    report = reference / "REPORT.md"
    if report.exists():
        text = report.read_text(encoding="utf-8")

        def relink(m: re.Match[str]) -> str:
            if (reference / m.group(2)).exists():
                return m.group(0)
            return f"_Figure `{m.group(2)}`: in the full results folder (`{out}`)._"

        io.write_text(report, re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", relink, text))
    return copied


# -- the job ----------------------------------------------------------------------


def _load() -> float | None:
    """1-minute load average (other processes distort timings; recorded per phase)."""
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def run_bench(
    out: Path,
    quick: bool = False,
    jobs: int = 0,
    reference: Path | None = None,
    budget_min: float | None = None,
    progress: bool = True,
) -> int:
    """Run the whole benchmark into ``out`` and write its report; the exit code.

    out: the results folder (created; a run already there is resumed, and the
    earlier invocations are kept in ``bench.json``'s history). quick: the
    ``QUICK`` plan instead of ``DEFAULT`` (never copied to the reference
    folder). jobs: processes for the figure and safety runs, 0 = all cores (the
    timing sweep is always serial). reference: folder for the reference copy of
    the report, tables and timing figures (None: no copy). budget_min: wall-time
    target of the whole run [min] (None: ``DEFAULT_BUDGET_MIN``, or none with
    ``quick``); safety batches predicted to end after it, minus
    ``REPORT_RESERVE_S``, are left out. progress: progress bars on stderr.

    Prints the report path, the reference copy and the phase times; returns 1 if
    any timing, figure or safety cell failed (see ``*.errors.json``), else 0.
    """
    from bench import environment, io
    from bench.report.document import write_report

    plan = QUICK if quick else DEFAULT
    out.mkdir(parents=True, exist_ok=True)
    environment.pin_threads()
    io.write_json(out / "environment.json", environment.fingerprint())
    history: list[dict[str, Any]] = []
    previous = out / "bench.json"
    if previous.exists():  # a resumed run: keep what the earlier invocations did
        try:
            old = io.read_json(previous)
            history = list(old.get("history", [])) + [
                {k: old.get(k) for k in ("started", "phases_s", "total_s", "load")}
            ]
        except (OSError, ValueError, AttributeError):
            history = []
    record: dict[str, Any] = {
        "history": history,
        "quick": bool(quick),
        "plan": asdict(replace(plan, extra={})),
        "started": environment.utc_timestamp(),
        "phases_s": {},
    }
    start = time.perf_counter()

    record["load"] = {}

    def phase(name: str, fn: Any, *fargs: Any) -> None:
        t0 = time.perf_counter()
        load0 = _load()
        record[name] = fn(*fargs)
        record["phases_s"][name] = round(time.perf_counter() - t0, 1)
        record["load"][name] = [load0, _load()]
        io.write_json(out / "bench.json", record)
        print(f"{name}: {record['phases_s'][name]:.0f} s", file=sys.stderr)

    if budget_min is None and not quick:
        budget_min = DEFAULT_BUDGET_MIN
    deadline = None if budget_min is None else start + 60.0 * budget_min - REPORT_RESERVE_S
    record["budget_min"] = budget_min
    phase("timing", run_timing, plan, out, progress)
    phase("figures", run_sim_figures, plan, out, jobs, progress)
    phase("safety", run_safety, plan, out, jobs, progress, deadline)
    record["total_s"] = round(time.perf_counter() - start, 1)  # before the report
    record["finished"] = environment.utc_timestamp()
    io.write_json(out / "bench.json", record)
    t0 = time.perf_counter()
    path = write_report(out)
    record["phases_s"]["report"] = round(time.perf_counter() - t0, 1)
    record["total_s"] = round(time.perf_counter() - start, 1)
    io.write_json(out / "bench.json", record)
    print(path)
    if quick or reference is None:
        if quick and reference is not None:
            print("--quick: not copied to the reference folder", file=sys.stderr)
    else:
        copied = copy_reference(out, reference)
        print(f"copied {len(copied)} files to {reference}/")
    failures = [
        *record["timing"]["failed"],
        *record["safety"]["failed"],
        *record["figures"]["failed"],
    ]
    print(f"bench: {record['total_s']:.0f} s in total; " + ", ".join(
        f"{k} {v:.0f} s" for k, v in record["phases_s"].items()))  # fmt: skip
    if failures:
        print(f"bench: {len(failures)} cell(s) failed (see *.errors.json)", file=sys.stderr)
        return 1
    return 0
