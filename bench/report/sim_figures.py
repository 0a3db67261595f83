"""Figures of one closed-loop run (METHODS.md section 6).

- :func:`distances_figure`: minimum distance between robots and minimum distance
  to the tube boundary over time, with the 2 r_s and r_s limits (the paper's Fig.
  simulation_diff2).
- :func:`snapshots_figure`: the swarm in the tube at a few times, safety discs of
  radius r_s to scale coloured by v_m (Fig. simulation_diff1).

Styles, fonts and resolution: :mod:`bench.report.style`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colors
from matplotlib.cm import ScalarMappable
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from numpy.typing import NDArray

from bench import files
from bench.report.style import (
    LIMIT_COLOR,
    LINE_COLOR,
    SPEED_CMAP,
    new_figure,
    styled,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from bench.sim.runner import RunResult
    from bench.sim.scenarios import Scenario


@styled
def distances_figure(result: RunResult, scenario: Scenario) -> Figure:
    """Two panels over time [s]: min pair distance (limit 2 r_s), min boundary distance (r_s)."""
    steps = result.steps
    fig = new_figure(8.0, 5.6)
    ax_pair, ax_wall = fig.subplots(2, 1, sharex=True)
    panels = (
        (ax_pair, "min_pair_distance_m", 2 * scenario.r_s, "$2r_s$", "(a) between robots"),
        (ax_wall, "min_boundary_distance_m", scenario.r_s, "$r_s$", "(b) to the tube boundary"),
    )
    for ax, column, limit, label, title in panels:
        with np.errstate(invalid="ignore"):
            ax.plot(
                steps["time_s"],
                steps[column],
                color=LINE_COLOR,
                lw=1.4,
                label="minimum over robots",
            )
        ax.axhline(limit, color=LIMIT_COLOR, ls="--", lw=1.2, label=f"{label} = {limit:g} m")
        ax.set_ylabel("distance [m]")
        ax.set_title(f"{title}", loc="left")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, frameon=False)
        top = np.nanmax(steps[column].to_numpy()) if steps[column].notna().any() else limit
        ax.set_ylim(0, max(top, limit) * 1.08)
    ax_wall.set_xlabel("time [s]")
    ax_wall.set_xlim(0, float(steps["time_s"].iloc[-1]) or 1.0)
    fig.suptitle(f"{scenario.name} with {result.metrics.get('controller', '?')}: minimum distances")
    return fig


def snapshot_times(result: RunResult, count: int = 4) -> list[float]:
    """``count`` times [s] from the start to 3/4 of the last arrival (or of the run)."""
    end = result.metrics.get("last_arrival_s")
    end = float(result.times_s[-1]) if end is None or not np.isfinite(end) else float(end)
    return [float(t) for t in np.linspace(0.0, 0.75 * end, count)]


def _robots(n: int) -> str:
    return f"{n} robot" if n == 1 else f"{n} robots"


def _draw_tube(ax: Axes, out: dict[str, NDArray[np.float64]]) -> None:
    """Walls, centre line, entrance and finishing line from ``Tube.outline()``."""
    for key in ("wall_min", "wall_max"):
        ax.plot(out[key][:, 0], out[key][:, 1], color="0.15", lw=1.6)
    ax.plot(out["center"][:, 0], out["center"][:, 1], color="0.45", lw=0.9, ls="-.")
    for end in (0, -1):
        ends = np.array([out["wall_min"][end], out["wall_max"][end]])
        ax.plot(ends[:, 0], ends[:, 1], color="0.15", lw=1.0, ls=":")


@styled
def snapshots_figure(
    result: RunResult, scenario: Scenario, times: Sequence[float] | None = None
) -> Figure:
    """The swarm at ``times`` [s] (default :func:`snapshot_times`); needs the trajectory.

    Safety discs of radius r_s to scale, filled by v_m,i, with faint trails of the
    path so far. Long tubes (aspect > 2.8) get one column of panels, others a 2 x 2 grid.
    """
    traj = result.trajectory
    if traj is None:
        raise ValueError("snapshots need the trajectory: run with record_trajectory=True")
    times = list(snapshot_times(result) if times is None else times)
    out = scenario.tube.outline()
    pts = np.concatenate([out["wall_min"], out["wall_max"]])
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    aspect = (hi[0] - lo[0]) / max(hi[1] - lo[1], 1e-9)
    ncol = 1 if aspect > 2.8 else 2
    nrow = -(-len(times) // ncol)
    width = 10.0
    panel_h = ((width - 1.2) / ncol - 0.7) / aspect + 0.6
    fig = new_figure(width, nrow * panel_h + 0.9)
    axes = fig.subplots(nrow, ncol, squeeze=False, sharex=True, sharey=True).ravel()
    speeds = np.unique(scenario.v_max)
    norm = colors.Normalize(float(speeds[0]), float(speeds[-1]))
    single = len(speeds) == 1
    for ax, t in zip(axes, times, strict=False):
        k = int(np.clip(np.searchsorted(result.times_s, t - 1e-9), 0, len(result.times_s) - 1))
        _draw_tube(ax, out)
        here = np.flatnonzero(~np.isnan(traj[k, :, 0]))
        trails = [traj[: k + 1, i][~np.isnan(traj[: k + 1, i, 0])] for i in here]
        ax.add_collection(LineCollection(trails, colors="0.55", linewidths=0.5, alpha=0.6))
        discs = EllipseCollection(
            widths=2 * scenario.r_s,
            heights=2 * scenario.r_s,
            angles=0.0,
            units="xy",
            offsets=traj[k, here],
            offset_transform=ax.transData,
            edgecolors=LIMIT_COLOR,
            linewidths=0.9,
            alpha=0.9,
        )
        if single:
            discs.set_facecolor(LINE_COLOR)
        else:
            discs.set_cmap(SPEED_CMAP)
            discs.set_norm(norm)
            discs.set_array(scenario.v_max[here])
        ax.add_collection(discs)
        title = f"t = {result.times_s[k]:.1f} s, {_robots(len(here))} in the tube"
        ax.set_title(title, loc="left")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.2)
        ax.label_outer()
    for ax in axes[len(times) :]:
        ax.set_visible(False)
    speed_text = f", all $v_m$ = {speeds[0]:g} m/s" if single else ""
    if not single:
        mappable = ScalarMappable(norm=norm, cmap=SPEED_CMAP)
        bar = fig.colorbar(mappable, ax=list(axes[: len(times)]), shrink=0.6, pad=0.02)
        bar.set_label("maximum speed $v_{m,i}$ [m/s]")
        bar.set_ticks(speeds.tolist())
    fig.suptitle(
        f"{scenario.name} with {result.metrics.get('controller', '?')}: safety discs "
        f"($r_s$ = {scenario.r_s:g} m) to scale{speed_text}"
    )
    return fig


def save_figures(result: RunResult, scenario: Scenario, folder: str | Path) -> list[Path]:
    """Write ``distances.png`` and (with a trajectory) ``snapshots.png`` into ``folder``."""
    folder = Path(folder)
    paths = [files.savefig(distances_figure(result, scenario), folder / "distances.png")]
    if result.trajectory is not None and result.trajectory.shape[2] == 3:
        from bench.report.sim_figures3d import snapshots_figure_3d

        fig = snapshots_figure_3d(result, scenario, snapshot_times(result))
        paths.append(files.savefig(fig, folder / "snapshots.png"))
    elif result.trajectory is not None:
        paths.append(files.savefig(snapshots_figure(result, scenario), folder / "snapshots.png"))
    return paths
