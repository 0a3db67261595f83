"""Panel extents (l_r, l_l, r_r, r_l of section IV-C) and where DirL / DirR fail.

The paper leaves the extents open (section IV-E, problem (ii)); METHODS.md 4.2 gives the
reading. Each node's panel on each wall is [w - back t_w, w + front t_w]. ``front`` is
``FRONT`` r_s (the paper needs l_r, r_r > 0; a part ahead of the robot only pushes it
back). ``back`` is chosen per node and wall from ``BACK`` x (r_a + r_s) to make the
constraints DirL / DirR, -t_c(p_i)^T dphi/dp_i^T >= 0, hold for the robots that use the
panel: the one whose worst normalized margin t_c^T (-grad phi) / |grad phi| over
:func:`samples` is largest (the shorter on ties).

The samples are the places a robot using the node's panel can be: points on cross sections
within 1.25 r_a of the node's (``SAMPLE_S`` x ``SAMPLE_LAM`` grid), inside the tube with
their safety disc (boundary distance >= r_s) and within r_a of the node's section. Where
no choice satisfies DirL / DirR, :func:`check` reports it, together with the places where a
panel comes within r_s of such a robot (straight panels on the inner side of a bend enter
the tube by about kappa_w x^2 / 2 at x behind their wall point): there the barrier runs on
its linear continuation (``controllers.panel_barrier``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from controllers.panel_barrier import panel_push
from tube.panels import SIDES, PanelGrid

if TYPE_CHECKING:
    from tube import Tube

F64 = NDArray[np.float64]
BACK = (1.0, 2.0, 4.0, 8.0)  # candidate back extents / (r_a + r_s) [-]
FRONT = 0.1  # front extent / r_s [-]
SAMPLE_S, SAMPLE_LAM = 9, 11  # sample grid per node: sections x offsets
SAMPLE_SPAN = 1.25  # sections sampled within SAMPLE_SPAN r_a of the node [-]


@dataclass(frozen=True)
class Samples:
    """Robot places per node: points (N, S, 2) [m], their t_c (N, S, 2), and ``ok`` (N, S),
    True where the point is a place a robot using the node's panels can be."""

    points: F64
    tangent: F64
    ok: NDArray[np.bool_]


def samples(tube: Tube, grid: PanelGrid, r_s: float, r_a: float) -> Samples:
    """The places of robots that use each node's panels (module docstring)."""
    off = SAMPLE_SPAN * r_a * np.linspace(-1.0, 1.0, SAMPLE_S)
    s = np.clip(grid.s[:, None] + off, 0.0, tube.length)  # (N, S_s)
    frac = np.linspace(0.0, 1.0, SAMPLE_LAM)
    lo, hi, _, _ = tube.width.bounds(s.ravel())
    lam = lo[:, None] + (hi - lo)[:, None] * frac  # (N S_s, S_lam)
    c, t, n, _ = tube.curve.frame(np.repeat(s.ravel(), SAMPLE_LAM))
    pts = c + lam.reshape(-1, 1) * n
    nodes = np.repeat(np.arange(grid.n), SAMPLE_S * SAMPLE_LAM)
    near = grid.section_distance(pts[:, 0], pts[:, 1], nodes) < r_a
    ok = near & (tube.boundary_distance(pts) >= r_s)
    shape = (grid.n, SAMPLE_S * SAMPLE_LAM)
    return Samples(pts.reshape(*shape, 2), t.reshape(*shape, 2), ok.reshape(shape))


def dir_margin(
    grid: PanelGrid, side: str, smp: Samples, back: F64, front: float, r_s: float
) -> F64:
    """t_c^T (-grad phi) / |grad phi| at each sample of each node (N, S) [-], NaN off ``ok``.

    back: back extent per node (N,) [m]; front [m]. >= 0 is DirL (side "min") / DirR ("max").
    """
    w, tw, n_in = grid.walls[side]
    px, py = smp.points[..., 0], smp.points[..., 1]
    panel = (
        w[:, :1],
        w[:, 1:],
        tw[:, :1],
        tw[:, 1:],
        n_in[:, :1],
        n_in[:, 1:],
        back[:, None],
        front,
    )
    gx, gy = panel_push(px, py, panel, r_s, 0.0)
    norm = np.hypot(gx, gy)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = (smp.tangent[..., 0] * gx + smp.tangent[..., 1] * gy) / norm
    return np.where(smp.ok & (norm > 0), m, np.nan)


def panel_gap(grid: PanelGrid, side: str, smp: Samples, back: F64, front: float, r_s: float) -> F64:
    """Distance from each sample to the node's panel minus r_s [m] (N, S), NaN off ``ok``."""
    w, tw, _ = grid.walls[side]
    q = smp.points - w[:, None, :]
    x = np.clip(q[..., 0] * tw[:, None, 0] + q[..., 1] * tw[:, None, 1], -back[:, None], front)
    gap = np.hypot(q[..., 0] - x * tw[:, None, 0], q[..., 1] - x * tw[:, None, 1]) - r_s
    return np.where(smp.ok, gap, np.nan)


def _worst(m: F64) -> F64:
    """Per node min over the samples, +inf where no sample applies."""
    return np.where(
        np.isnan(m).all(axis=1), np.inf, np.nanmin(np.where(np.isnan(m), np.inf, m), axis=1)
    )


def back_candidates(r_s: float, r_a: float, back_cap: float = math.inf) -> tuple[float, ...]:
    """The back extents a node may take [m]: ``BACK`` x (r_a + r_s) up to ``back_cap`` [m]
    (the apf-panel parameter, METHODS.md 4.2), or the cap itself when it is below them all."""
    unit = r_a + r_s
    out = tuple(factor * unit for factor in BACK if factor * unit <= back_cap * (1.0 + 1e-12))
    return out or (float(back_cap),)


@lru_cache(maxsize=64)
def choose(
    tube: Tube, r_s: float, r_a: float, ds: float, back_cap: float = math.inf
) -> dict[str, tuple[F64, float]]:
    """Per wall side: (back extent per node (N,) [m], front extent [m]), each node's back
    from :func:`back_candidates`; cached per tube and cap."""
    grid = panel_grid(tube, ds)
    smp = node_samples(tube, r_s, r_a, ds)
    front = FRONT * r_s
    out = {}
    for side in SIDES:
        best_m = np.full(grid.n, -np.inf)
        best_b = np.zeros(grid.n)
        for length in back_candidates(r_s, r_a, back_cap):  # ascending: longer must do better
            back = np.full(grid.n, length)
            m = _worst(dir_margin(grid, side, smp, back, front, r_s))
            better = m > best_m + 1e-12
            best_m, best_b = np.where(better, m, best_m), np.where(better, back, best_b)
        out[side] = (best_b, front)
    return out


@lru_cache(maxsize=16)
def node_samples(tube: Tube, r_s: float, r_a: float, ds: float) -> Samples:
    """:func:`samples` of the node grid at spacing ds [m], cached (``choose`` and ``check``
    read the same)."""
    return samples(tube, panel_grid(tube, ds), r_s, r_a)


@lru_cache(maxsize=16)
def panel_grid(tube: Tube, ds: float) -> PanelGrid:
    """The node grid of ``tube`` at spacing ds [m], cached."""
    return PanelGrid(tube, ds)


@dataclass(frozen=True)
class Check:
    """Where DirL / DirR and the panel's clearance fail, per wall side.

    s: node arc lengths (N,) [m]; margin[side]: worst normalized DirL / DirR margin per
    node (< 0: fails; +inf: no robot uses the panel); gap[side]: smallest panel distance
    minus r_s over those robots [m] (< 0: the panel is within r_s of a robot inside the
    tube); back[side]: the chosen back extents [m].
    """

    s: F64
    margin: dict[str, F64]
    gap: dict[str, F64]
    back: dict[str, F64]

    def intervals(self, values: F64, tol: float = 0.0) -> list[tuple[float, float, float]]:
        """(s_from, s_to, worst value) of the runs of nodes where values < -tol."""
        bad = values < -tol
        out = []
        k = 0
        while k < len(bad):
            if bad[k]:
                j = k
                while j + 1 < len(bad) and bad[j + 1]:
                    j += 1
                out.append((float(self.s[k]), float(self.s[j]), float(values[k : j + 1].min())))
                k = j + 1
            else:
                k += 1
        return out

    def summary(self, tube_name: str) -> str:
        """One paragraph per side: fraction of nodes and the s-intervals where DirL / DirR
        and the clearance fail."""
        lines = []
        for side, label in (("min", "DirL (lam_min wall)"), ("max", "DirR (lam_max wall)")):
            m, g = self.margin[side], self.gap[side]
            runs = self.intervals(m)
            frac = float(np.mean(m < 0))
            where = ", ".join(f"s {a:.2f}-{b:.2f} m (worst {v:.3g})" for a, b, v in runs[:8])
            lines.append(
                f"{tube_name} {label}: fails at {frac:.1%} of nodes"
                + (f": {where}" if runs else "")
            )
            gaps = self.intervals(g)
            if gaps:
                worst = min(v for _, _, v in gaps)
                where = ", ".join(f"s {a:.2f}-{b:.2f} m" for a, b, _ in gaps[:8])
                lines.append(
                    f"  panel within r_s of a robot inside: {where} (deepest {-worst:.3g} m)"
                )
        return "\n".join(lines)


@lru_cache(maxsize=64)
def check(tube: Tube, r_s: float, r_a: float, ds: float, back_cap: float = math.inf) -> Check:
    """DirL / DirR margins and panel clearance of the chosen extents on ``tube`` (the back
    extents capped at ``back_cap`` [m]); cached per tube and cap (read only)."""
    grid = panel_grid(tube, ds)
    smp = node_samples(tube, r_s, r_a, ds)
    chosen = choose(tube, r_s, r_a, ds, back_cap)
    margin, gap, back = {}, {}, {}
    for side in SIDES:
        b, front = chosen[side]
        margin[side] = _worst(dir_margin(grid, side, smp, b, front, r_s))
        gap[side] = _worst(panel_gap(grid, side, smp, b, front, r_s))
        back[side] = b
    return Check(np.asarray(grid.s, dtype=float), margin, gap, back)


def log_bound(tube: Tube, r_s: float, r_a: float, back_max: float) -> float:
    """ln D: D bounds rho - r_s for a robot within r_a of a section and its panels [m]."""
    lo, hi, _, _ = tube.width.bounds(np.linspace(0.0, tube.length, 2001))
    return math.log(float((hi - lo).max()) + r_a + back_max + 1.0)
