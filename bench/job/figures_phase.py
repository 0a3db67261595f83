"""Phase 2 of ``tubebench bench``: the simulation figures, :func:`run_sim_figures`.

One run of ``bench.defaults.SIM_SCENARIO`` (seed 0, the preset start) per controller
of ``bench.defaults.CONTROLLERS`` with its trajectory, drawn by
``bench.report.sim_figures`` into ``figures/sim/<controller>/``; in parallel, and
figures already drawn are kept (a resumed run skips them).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan


def sim_figure(controller: str, folder: str, t_max: float | None) -> list[str]:
    """One run of ``controller`` on the simulation scenario and its figures in ``folder``."""
    from bench import environment, runner, scenarios
    from bench.report import sim_figures

    environment.pin_threads()
    sc = scenarios.get(defaults.SIM_SCENARIO)
    res = runner.run(sc, sc.controller(controller), t_max=t_max, record_trajectory=True)
    return [str(p) for p in sim_figures.save_figures(res, sc, folder)]


def _guarded_sim(controller: str, folder: str, t_max: float | None) -> tuple[str, str]:
    try:
        sim_figure(controller, folder, t_max)
    except Exception as exc:  # reported, and the bench goes on to the report
        return controller, f"{type(exc).__name__}: {exc}"
    return controller, ""


def figures_to_draw(out: Path) -> list[tuple[str, str]]:
    """(controller, folder) of every controller whose figures are not all there yet."""
    from bench.report.document import SIM_FOLDER

    todo = []
    for ctrl in defaults.CONTROLLERS:
        folder = out / "figures" / SIM_FOLDER / ctrl
        if not ((folder / "distances.png").exists() and (folder / "snapshots.png").exists()):
            todo.append((ctrl, str(folder)))
    return todo


def run_sim_figures(plan: BenchPlan, out: Path, jobs: int, progress: bool) -> dict[str, Any]:
    """Phase 2; returns what ``bench.json`` records of it."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from bench.environment import cores_available

    todo = figures_to_draw(out)
    failed: list[str] = []
    n = min(len(todo), int(plan.extra.get("figure_jobs", jobs)) or cores_available()) or 1
    bar = tqdm(
        total=len(defaults.CONTROLLERS),
        initial=len(defaults.CONTROLLERS) - len(todo),
        desc="figures",
        unit="run",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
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
