"""The snapshots figure of a run on a three-dimensional tube (METHODS.md 2.10, 6).

Four 3-D views (matplotlib's mplot3d) at the times of ``sim_figures.snapshot_times``: the
tube surface as rings of its cross sections (``Tube3D.surface``) and its centre line, the
robots as points coloured by v_m,i with faint trails. Drawn by ``sim_figures.save_figures``
when the trajectory has three coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib import colors
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from bench.report.style import LINE_COLOR, SPEED_CMAP, new_figure, styled

if TYPE_CHECKING:
    from bench.sim.runner import RunResult
    from bench.sim.scenarios import Scenario

RING_DS_M = 0.5  # cross-section rings every 0.5 m of arc length
RING_SIDES = 24


@styled
def snapshots_figure_3d(result: RunResult, scenario: Scenario, times: Sequence[float]) -> Figure:
    """The swarm at ``times`` [s] in 3-D views of the tube; needs the trajectory."""
    traj = result.trajectory
    if traj is None:
        raise ValueError("snapshots need the trajectory: run with record_trajectory=True")
    tube: Any = scenario.tube
    surf = tube.surface(ds=RING_DS_M, sides=RING_SIDES)
    wall = surf["wall"]
    lo, hi = wall.reshape(-1, 3).min(axis=0), wall.reshape(-1, 3).max(axis=0)
    fig = new_figure(10.0, 9.0)
    speeds = np.unique(scenario.v_max)
    norm = colors.Normalize(float(speeds[0]), float(speeds[-1]))
    axes = []
    for n, t in enumerate(times):
        ax = fig.add_subplot(2, 2, n + 1, projection="3d")
        axes.append(ax)
        k = int(np.clip(np.searchsorted(result.times_s, t - 1e-9), 0, len(result.times_s) - 1))
        for ring in wall:
            closed = np.vstack([ring, ring[:1]])
            ax.plot(closed[:, 0], closed[:, 1], closed[:, 2], color="0.75", lw=0.4)
        c = surf["center"]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color="0.45", lw=0.9, ls="-.")
        here = np.flatnonzero(~np.isnan(traj[k, :, 0]))
        for i in here:
            path = traj[: k + 1, i][~np.isnan(traj[: k + 1, i, 0])]
            ax.plot(path[:, 0], path[:, 1], path[:, 2], color="0.55", lw=0.5, alpha=0.6)
        p = traj[k, here]
        ax.scatter(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            c=scenario.v_max[here],
            cmap=SPEED_CMAP,
            norm=norm,
            s=18,
            edgecolors=LINE_COLOR,
            linewidths=0.4,
            depthshade=False,
        )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-9)))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        here_text = f"{len(here)} robot" + ("" if len(here) == 1 else "s")
        ax.set_title(f"t = {result.times_s[k]:.1f} s, {here_text} in the tube", loc="left")
    if len(speeds) > 1:
        bar = fig.colorbar(ScalarMappable(norm=norm, cmap=SPEED_CMAP), ax=axes, shrink=0.5)
        bar.set_label("maximum speed $v_{m,i}$ [m/s]")
        bar.set_ticks(speeds.tolist())
    fig.suptitle(
        f"{scenario.name} with {result.metrics.get('controller', '?')}: robots (points) in "
        f"the tube (cross-section rings), r_s = {scenario.r_s:g} m"
    )
    return fig
