"""Foot points of a three-dimensional tube and the frames built on them (METHODS.md 2.10).

Proposition 1 carries over: the cross section through p is the one at s with
(p - c(s))^T c'(s) = 0 and |p - c(s)| <= r_t(s); by Assumption 1 (discs of distinct s are
disjoint, ``tube.validate3d``) at most one section holds p. The search, vectorized over
M points (``tube.projection``'s steps, with a KD-tree seed in place of the plane grid):

1. Seed: the nearest curve sample (every SAMPLE_DS, on the curve and its extensions).
2. Newton on f(s) = (c(s) - p)^T c'(s) = 0 with ``tube.projection``'s safeguards
   (f' clipped below at FPRIME_MIN, a trust region STEP_MAX + |c - p|_1, stop below
   STEP_TOL), at most FAST_ITER steps.
3. The root is kept if it converged and p lies in its section (d_t >= 0): the unique one.
4. Else (outside the tube, or the nearest sample on another arc) Newton runs from the
   nearest sample of every arc of samples within reach of p (r_t max + SAMPLE_DS; the
   nearest sample if none), up to FALLBACK_ITER steps, and the root of largest d_t is
   kept, the lowest s on ties; all such points at once.

The frame at the foot point: t_c, the rotation-minimizing n1, n2 (``tube.rmf``), rho =
|p - c|, d_t = r_t(s) - rho, u = (p - c) / rho (0 on the centre line) and

    grad d_t = r_t'(s) grad s - u,   grad s = c' / f'(s),   f'(s) = |c'|^2 + (c - p)^T c''

(f' = 1 - (p - c)^T c'' for a unit-speed curve; clipped below at DENOM_MIN), because
grad |p - c(s(p))| = u - (u^T t_c) grad s = u (u is normal to t_c at a foot point). On the
centre line (rho = 0) -n1 takes the place of u, as 2-D takes sigma = +1 there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve3d import Curve3D, curvature
from tube.errors import TubeError
from tube.frame import Frame3D
from tube.projection import (
    DENOM_MIN,
    FALLBACK_ITER,
    FAST_ITER,
    FPRIME_MIN,
    SAMPLE_DS,
    STEP_MAX,
    STEP_TOL,
)
from tube.tables import frozen
from tube.tables3d import ProjectionTable3D
from tube.width import Width

FloatArray = NDArray[np.float64]


class Projector3D:
    """Foot points and frames of a space curve with circular sections (module docstring)."""

    def __init__(self, curve: Curve3D, width: Width) -> None:
        self.curve, self.width = curve, width
        self.reach = width.reach() + SAMPLE_DS  # radius of the fallback's candidate search [m]
        ext = 2.0 * self.reach + 1.0
        n = int(np.ceil((curve.length + 2 * ext) / SAMPLE_DS))
        self.sample_s = np.linspace(-ext, curve.length + ext, n + 1)
        self.samples = curve.point(self.sample_s)
        self.tree = cKDTree(self.samples)

    def table(self) -> ProjectionTable3D:
        """Steps 1-4 as data (``tube.tables3d``): the curve, the profile, the samples and
        Newton's settings. TubeError if the width profile has no table (``Width.table``)."""
        width = self.width.table()
        if width is None:
            raise TubeError(
                f"the {type(self.width).__name__} profile has no table (Width.table); those "
                "of ConstantWidth, CosineWidth and SampledWidth have"
            )
        return ProjectionTable3D(
            curve=self.curve.table(),
            width=width,
            samples=frozen(self.samples),
            sample_s=frozen(self.sample_s),
            reach=float(self.reach),
            step_tol=STEP_TOL,
            step_max=STEP_MAX,
            fprime_min=FPRIME_MIN,
            denom_min=DENOM_MIN,
            fast_iter=FAST_ITER,
            fallback_iter=FALLBACK_ITER,
        )

    def newton(self, p: FloatArray, s: FloatArray, iters: int) -> tuple[FloatArray, NDArray]:
        """Step 2 for points p (3, M) from seeds s (M,): the roots s and whether each
        converged (the last step below STEP_TOL, applied)."""
        s = s.copy()
        converged = np.zeros(len(s), dtype=bool)
        active = np.arange(len(s))
        for _ in range(iters):
            if not active.size:
                break
            _, c, d, dd, _ = self.curve.evaluate_t(s[active])
            e = c - p[:, active]
            fp = np.sum(d * d, axis=0) + np.sum(e * dd, axis=0)
            h = -np.sum(e * d, axis=0) / np.maximum(fp, FPRIME_MIN)
            bound = STEP_MAX + np.sum(np.abs(e), axis=0)
            h = np.maximum(np.minimum(h, bound), -bound)
            s[active] += h
            done = np.abs(h) < STEP_TOL
            converged[active[done]] = True
            active = active[~done]
        return s, converged

    def margin(self, p: FloatArray, s: FloatArray) -> FloatArray:
        """d_t = r_t(s) - |p - c(s)| of points p (3, M) at arc lengths s (M,) [m]."""
        e = p - self.curve.evaluate_t(s)[1]
        return self.width.section(s)[1] - np.sqrt(np.sum(e * e, axis=0))

    def foot_points(self, pts: FloatArray) -> FloatArray:
        """Arc lengths s(p) of checked points (M, 3) (steps 1-4)."""
        p = np.ascontiguousarray(pts.T)
        seed = self.sample_s[self.tree.query(pts)[1]]
        s, conv = self.newton(p, seed, FAST_ITER)
        rest = np.flatnonzero(~(conv & (self.margin(p, s) >= 0.0)))
        if rest.size:
            s[rest] = self._fallback(pts[rest])
        return s

    def _fallback(self, pts: FloatArray) -> FloatArray:
        """Step 4 for points (K, 3): the root of largest d_t over every arc within reach."""
        pairs = cKDTree(pts).sparse_distance_matrix(self.tree, self.reach, output_type="ndarray")
        i, j, dist = pairs["i"].astype(np.intp), pairs["j"].astype(np.intp), pairs["v"]
        none = np.setdiff1d(np.arange(len(pts)), i)
        if none.size:  # nothing within reach: the nearest sample
            i = np.concatenate([i, none])
            j = np.concatenate([j, self.tree.query(pts[none])[1].astype(np.intp)])
            dist = np.concatenate([dist, np.zeros(none.size)])
        order = np.lexsort((j, i))
        i, j, dist = i[order], j[order], dist[order]
        start = np.ones(len(i), dtype=bool)
        start[1:] = (i[1:] != i[:-1]) | (j[1:] - j[:-1] > 1)
        run = np.cumsum(start) - 1
        pick = np.lexsort((dist, run))
        first = pick[np.concatenate(([True], run[pick][1:] != run[pick][:-1]))]
        owner, seed = i[first], self.sample_s[j[first]]
        p = np.ascontiguousarray(pts[owner].T)
        s, _ = self.newton(p, seed, FALLBACK_ITER)
        d_t = self.margin(p, s)
        best = np.lexsort((s, -d_t, owner))
        keep = best[np.concatenate(([True], owner[best][1:] != owner[best][:-1]))]
        out = np.empty(len(pts))
        out[owner[keep]] = s[keep]
        return out

    def frames(self, pts: FloatArray) -> Frame3D:
        """Frames of M checked points (M, 3) (module docstring)."""
        return self.assemble(pts, self.foot_points(pts))

    def assemble(self, pts: FloatArray, s: FloatArray) -> Frame3D:
        """The Frame3D of points (M, 3) at their foot points s (M,)."""
        p = np.ascontiguousarray(pts.T)
        k, c, d, dd, w = self.curve.evaluate_t(s)
        t, n1, n2 = self.curve.frame_rows(k, d, w)
        e = p - c
        rho = np.sqrt(np.sum(e * e, axis=0))
        on_axis = rho == 0.0
        u = np.where(on_axis, 0.0, e / np.where(on_axis, 1.0, rho))
        _, r, _, dr = self.width.section(s)
        fp = np.sum(d * d, axis=0) - np.sum(e * dd, axis=0)
        grad = (dr / np.maximum(fp, DENOM_MIN)) * d - np.where(on_axis, n1, u)
        return Frame3D(
            s=s,
            t=t.T,
            n1=n1.T,
            n2=n2.T,
            offset=np.column_stack((np.sum(e * n1, axis=0), np.sum(e * n2, axis=0))),
            rho=rho,
            kappa=curvature(d, dd),
            c2=dd.T,
            r_t=r,
            m=c.T,
            d_t=r - rho,
            grad_d_t=grad.T,
            u=u.T,
        )
