"""Phase 2 of ``tubebench bench``: the simulation figures, :func:`run_sim_figures`.

One run of ``bench.defaults.SIM_SCENARIO`` (seed 0, the preset start) per controller
of ``bench.defaults.FIGURE_CONTROLLERS``, each in the plan's ``loop_impl`` where it has it
(the safety set's, METHODS.md 4.6), with its trajectory (``trajectory.npz``), drawn by
``bench.report.sim_figures`` into ``figures/sim/<controller>/``, in parallel; then the
runs side by side in one animation (``figures/animation.mp4``, ``bench.report.animation``).
Figures already drawn are kept (a resumed run skips them).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.plan import BenchPlan, loop_impl_of
from bench.report.paths import SIM_FOLDER, animation_path

TRAJECTORY = "trajectory.npz"  # each figure run's trajectory, beside its figures


def sim_figure(
    controller: str, folder: str, t_max: float | None, impl: str | None = None
) -> list[str]:
    """One run of ``controller`` (in ``impl`` if it has it; None: its default) on the
    simulation scenario and its figures in ``folder``."""
    from bench import environment
    from bench.report import sim_figures
    from bench.sim import runner, scenarios, trajectories

    environment.pin_threads()
    sc = scenarios.get(defaults.SIM_SCENARIO)
    own = loop_impl_of(controller, impl)
    ctrl = sc.controller(controller, **({"impl": own} if own else {}))
    res = runner.run(sc, ctrl, t_max=t_max, record_trajectory=True)
    trajectories.save(Path(folder) / TRAJECTORY, res, sc, controller)
    return [str(p) for p in sim_figures.save_figures(res, sc, folder)]


def _guarded_sim(
    controller: str, folder: str, t_max: float | None, impl: str | None
) -> tuple[str, str]:
    try:
        sim_figure(controller, folder, t_max, impl)
    except Exception as exc:  # reported, and the bench goes on to the report
        return controller, f"{type(exc).__name__}: {exc}"
    return controller, ""


def figures_to_draw(out: Path) -> list[tuple[str, str]]:
    """(controller, folder) of every controller whose figures are not all there yet."""
    todo = []
    for ctrl in defaults.FIGURE_CONTROLLERS:
        folder = out / "figures" / SIM_FOLDER / ctrl
        names = ("distances.png", "snapshots.png", TRAJECTORY)
        if not all((folder / name).exists() for name in names):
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
        total=len(defaults.FIGURE_CONTROLLERS),
        initial=len(defaults.FIGURE_CONTROLLERS) - len(todo),
        desc="figures",
        unit="run",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    try:
        par = Parallel(n_jobs=n, backend="loky", return_as="generator_unordered")
        runs = (delayed(_guarded_sim)(c, f, plan.sim_t_max, plan.loop_impl) for c, f in todo)
        for ctrl, err in par(runs):
            if err:
                failed.append(f"{ctrl}: {err}")
                bar.write(f"figure run failed: {ctrl}: {err}", file=sys.stderr)
            bar.update(1)
    finally:
        bar.close()
    record: dict[str, Any] = {"runs": len(todo), "failed": failed}
    if not failed:
        try:
            record["animation"] = render_animation(out, redraw=bool(todo))
        except Exception as exc:  # reported, and the bench goes on to the report
            failed.append(f"animation: {type(exc).__name__}: {exc}")
    return record


def render_animation(out: Path, redraw: bool) -> dict[str, Any]:
    """The figure runs of every controller side by side, one clock (``bench.report.animation``).

    Kept when already there, unless ``redraw`` (a figure run was redone); returns what
    ``bench.json`` records: the file, its frames and the render time [s].
    """
    from bench.report import animation
    from bench.sim import scenarios, trajectories

    existing = animation_path(out)
    if existing is not None and not redraw:
        return {"path": existing.name, "kept": True}
    sc = scenarios.get(defaults.SIM_SCENARIO)
    folder = out / "figures" / SIM_FOLDER
    tracks = [
        trajectories.load(folder / c / TRAJECTORY, sc, label=c) for c in defaults.FIGURE_CONTROLLERS
    ]
    anim = animation.render(sc, tracks, out / "figures" / defaults.ANIMATION)
    return {"path": anim.path.name, "frames": anim.frames, "render_s": round(anim.render_s, 1)}
