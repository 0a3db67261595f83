"""Panel geometry of the original controller (paper section IV-C, eqs. Vtli, Vtri).

The sums of eqs. Vtli and Vtri run over the curve points p in V_a,i, a continuum. Here
they are Riemann sums (METHODS.md 4.2): [0, L] is cut into N equal cells of length
h = L / N <= ds, and cell k is represented by its midpoint s_k = (k + 1/2) h, the *node*.
Each node carries its cross section C(c(s_k)) and, on each wall, the point
w = c + lam n_c (lam = lam_min or lam_max) and the wall's unit tangent
t_w ~ (1 - kappa lam) t_c + lam' n_c, with n_in the wall's unit normal pointing into the
tube; the panels lie along t_w through w.

V_a,i is the arc of the curve around the robot's foot point s_i whose cross sections
come within r_a of p_i (dist(p_i, C(x)) < r_a, section III-C); the distance is to the
section *segment*. Its ends s_- < s_i < s_+ are found on the nodes: the run of nodes
around s_i with distance < tau, cut between the last node in and the first node out by
linear interpolation of the distance (so the ends move continuously with p_i). A node's
weight is the length of its cell inside [s_-, s_+]: sum weight f(s_k) converges to the
integral of f over V_a,i as ds shrinks. tau = r_a + e_i, e_i = max(0, -d_t,i) the robot's
lateral distance outside its own cross section: outside the tube the paper's V_a,i would
be empty (Remark 6), this keeps the sections around the robot.

Both calls side by side: :meth:`PanelGrid.window` (numpy over robots) and
:meth:`PanelGrid.window_one` (plain floats), with the same operations.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from tube.errors import TubeError

if TYPE_CHECKING:
    from tube.tube import Tube

F64 = NDArray[np.float64]
SIDES = ("min", "max")  # the lam_min wall (right of t_c, the paper's "l") and the lam_max wall


class PanelGrid:
    """Nodes every h <= ds [m] along ``tube`` with their sections and wall frames."""

    def __init__(self, tube: Tube, ds: float) -> None:
        if not (isinstance(ds, int | float) and math.isfinite(ds) and ds > 0):
            raise TubeError(f"panel grid: ds must be a positive length [m], got {ds!r}")
        self.length = tube.length
        self.n = max(1, math.ceil(self.length / ds - 1e-9))
        self.h = self.length / self.n
        self.s = (np.arange(self.n) + 0.5) * self.h
        c, t, nrm, kappa = tube.curve.frame(self.s)
        lo, hi, dlo, dhi = tube.width.bounds(self.s)
        self.c, self.t, self.nrm, self.lo, self.hi = c, t, nrm, lo, hi
        self.walls: dict[str, tuple[F64, F64, F64]] = {}
        for side, lam, dlam, inward in (("min", lo, dlo, 1.0), ("max", hi, dhi, -1.0)):
            w = c + lam[:, None] * nrm
            dw = (1.0 - kappa * lam)[:, None] * t + dlam[:, None] * nrm
            tw = dw / np.hypot(dw[:, 0], dw[:, 1])[:, None]
            n_in = inward * np.column_stack((-tw[:, 1], tw[:, 0]))
            self.walls[side] = (w, tw, n_in)
        # The same as Python lists for the per-robot path: per node (cx, cy, tx, ty, nx, ny).
        self.sections_py: list[tuple[float, ...]] = np.column_stack((c, t, nrm)).tolist()
        self.bounds_py: list[tuple[float, float]] = np.column_stack((lo, hi)).tolist()

    # -- section distance -------------------------------------------------------------------
    def section_distance(self, px: F64, py: F64, k: NDArray[np.intp]) -> F64:
        """dist(p, C(c(s_k))) [m], the distance to the section segment of node k (broadcast)."""
        qx, qy = px - self.c[k, 0], py - self.c[k, 1]
        a = qx * self.t[k, 0] + qy * self.t[k, 1]
        b = qx * self.nrm[k, 0] + qy * self.nrm[k, 1]
        e = b - np.clip(b, self.lo[k], self.hi[k])
        return np.hypot(a, e)

    def _section_distance_one(self, px: float, py: float, k: int) -> float:
        cx, cy, tx, ty, nx, ny = self.sections_py[k]
        qx, qy = px - cx, py - cy
        a = qx * tx + qy * ty
        b = qx * nx + qy * ny
        lo, hi = self.bounds_py[k]
        e = b - min(max(b, lo), hi)
        return math.hypot(a, e)

    # -- V_a,i ------------------------------------------------------------------------------
    def window(self, points: F64, s: F64, tau: F64, reach: int) -> tuple[NDArray[np.intp], F64]:
        """Nodes (M, W) and their weights [m] (M, W) of V_a,i for points (M, 2) [m].

        s: foot-point arc lengths (M,) [m]; tau: the distance threshold per robot [m];
        reach: nodes scanned on each side of the foot node (widened when a run reaches it).
        Weights are 0 for nodes outside V_a,i; node indices are clipped into [0, N).
        """
        n, h = self.n, self.h
        k0 = np.clip(np.floor(s / h), 0, n - 1).astype(np.intp)
        while True:
            kk = k0[:, None] + np.arange(-reach, reach + 1)
            valid = (kk >= 0) & (kk < n)
            kc = np.clip(kk, 0, n - 1)
            dist = self.section_distance(points[:, :1], points[:, 1:], kc)
            inside = valid & (dist < tau[:, None])
            right = np.cumprod(inside[:, reach:], axis=1).sum(axis=1)
            left = np.cumprod(inside[:, reach::-1], axis=1).sum(axis=1)
            open_end = ((right == reach + 1) & valid[:, -1]) | ((left == reach + 1) & valid[:, 0])
            if not open_end.any():
                break
            reach *= 2
        rows = np.arange(len(points))
        hi = self._cut(rows, reach + right, reach + right - 1, kk, valid, dist, tau, n * h)
        lo = self._cut(rows, reach - left, reach - left + 1, kk, valid, dist, tau, 0.0)
        empty = right == 0
        lo, hi = np.where(empty, s, lo), np.where(empty, s, hi)
        cell_lo, cell_hi = kk * h, (kk + 1) * h
        w = np.minimum(cell_hi, hi[:, None]) - np.maximum(cell_lo, lo[:, None])
        return kc, np.where(valid, np.maximum(w, 0.0), 0.0)

    def _cut(
        self,
        rows: NDArray[np.intp],
        out: NDArray[np.intp],
        last_in: NDArray[np.intp],
        kk: NDArray[np.intp],
        valid: NDArray[np.bool_],
        dist: F64,
        tau: F64,
        end: float,
    ) -> F64:
        """Arc length where the distance crosses tau between nodes last_in and out [m];
        ``end`` (0 or L) where the run reaches the end of the curve."""
        width = kk.shape[1]
        o = np.clip(out, 0, width - 1)
        i = np.clip(last_in, 0, width - 1)
        d_in, d_out = dist[rows, i], dist[rows, o]
        s_in = (kk[rows, i] + 0.5) * self.h
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = (tau - d_in) / (d_out - d_in)
        cut = s_in + (kk[rows, o] - kk[rows, i]) * self.h * frac
        return np.where(valid[rows, o] & (out >= 0) & (out < width), cut, end)

    def window_one(self, x: float, y: float, s: float, tau: float) -> list[tuple[int, float]]:
        """:meth:`window` for one robot: (node, weight [m]) of the nodes with weight > 0."""
        n, h = self.n, self.h
        k0 = min(max(math.floor(s / h), 0), n - 1)
        d0 = self._section_distance_one(x, y, k0)
        if not d0 < tau:
            return []
        ends = []
        for step, end in ((1, n * h), (-1, 0.0)):
            k, d_in = k0, d0
            while True:
                nxt = k + step
                if not 0 <= nxt < n:
                    ends.append(end)
                    break
                d_out = self._section_distance_one(x, y, nxt)
                if not d_out < tau:
                    frac = (tau - d_in) / (d_out - d_in)
                    ends.append((k + 0.5) * h + (nxt - k) * h * frac)
                    break
                k, d_in = nxt, d_out
        hi, lo = ends
        out = []
        for k in range(max(0, math.floor(lo / h) - 1), min(n, math.floor(hi / h) + 2)):
            w = min((k + 1) * h, hi) - max(k * h, lo)
            if w > 0.0:
                out.append((k, w))
        return out
