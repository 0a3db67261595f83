"""Foot points of Proposition 1 and the frames built on them (``Frame``, ``FramePoint``).

One algorithm, written twice side by side: ``frames`` (numpy, M points) and ``frame_one``
(plain floats and ``math``, the per-robot path). Tests hold them together to 1e-12.

1. Seed: a uniform grid over the tube's bounding box (plus a margin) stores per cell a linear
   model s ~ a + b_x x + b_y y of the foot-point arc length (grad s = t_c / (1 - kappa lam) at
   the cell centre) and whether the cell is *single*: the curve within reach of the cell is
   one arc on which f below is monotone (max |kappa| reach < 1).
2. Newton on f(s) = (c(s) - p)^T c'(s) = 0 (Proposition 1), safeguarded: f' >= FPRIME_MIN,
   |step| <= STEP_MAX + |c(s) - p|_1 (a trust region); it stops when |step| < STEP_TOL and
   applies that last step by a Taylor update of c, c' (the error left in s is
   ~ step^2 kappa < 1e-14 m).
3. The root is kept if p lies in its cross section (d_t >= 0; by Assumption 1 that root is
   unique) or if the cell is single and |lam| <= reach (then it is the only candidate).
4. Else (off the grid, near two arcs of the curve, no convergence) the fallback runs Newton
   from the nearest sample of every arc of curve samples within reach of p (KD-tree; the
   nearest sample if none) and keeps the root of largest d_t, the lowest s on ties.

Beyond [0, L] the curve is straight (``tube.curve``) and the widths are held, so s < 0 or
s > L is returned there with kappa = 0. sigma = sign(lam - mu) is +1 at lam = mu, where
u = 0. d_t is r_t - |lam - mu| (= r_t - |p - m|, eq. Vti) and its gradient (SPEC 2)
grad d_t = (r_t' + sigma mu') / (1 - kappa lam) t_c - sigma n_c, with 1 - kappa lam
clipped below at DENOM_MIN (reached only far outside the tube, past a centre of curvature).
"""

from __future__ import annotations

import math
from array import array
from bisect import bisect_right

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve import Curve, horner
from tube.frame import Frame, FramePoint
from tube.width import Width

FloatArray = NDArray[np.float64]

STEP_TOL = 1e-7  # Newton stops below this step [m]
STEP_MAX = 0.5  # largest Newton step is STEP_MAX + |c - p|_1 [m]
FPRIME_MIN = 0.05  # lower clip of f'(s) = |c'|^2 + (c - p)^T c'' [-]
DENOM_MIN = 1e-9  # lower clip of 1 - kappa lam in grad d_t [-]
FAST_ITER, FALLBACK_ITER = 8, 60
_new_tuple = tuple.__new__  # FramePoint without NamedTuple's Python-level __new__
SAMPLE_DS = 0.05  # spacing of the curve samples of the fallback KD-tree [m]
SEED_STRIDE = 5  # the grid build seeds from every 5th sample
CELL_MIN, CELL_MAX, MAX_CELLS = 0.05, 0.25, 1 << 16  # seed-grid cell size [m] and count
BLOCK = 1.0  # size of the blocks over which cells are flagged single [m]


class Projector:
    """Foot points and frames of a curve with a width profile (see the module docstring)."""

    def __init__(self, curve: Curve, width: Width) -> None:
        self.curve, self.width = curve, width
        self.reach = width.reach() + SAMPLE_DS  # radius of the fallback's candidate search [m]
        length = curve.length
        ext = 2.0 * self.reach + 1.0
        n = int(math.ceil((length + 2 * ext) / SAMPLE_DS))
        self._sample_s = np.linspace(-ext, length + ext, n + 1)
        self._samples = curve.point(self._sample_s)
        self._tree = cKDTree(self._samples)
        self._rows, self._breaks = curve.rows_py, curve.breaks_py
        self._section_one = width.section_one
        self._build_grid()

    # -- seed grid -----------------------------------------------------------------------
    def _build_grid(self) -> None:
        c = self.curve
        s = np.linspace(0.0, c.length, int(c.length / SAMPLE_DS) + 2)
        p, _, n, _ = c.frame(s)
        lo, hi, _, _ = self.width.bounds(s)
        pts = np.vstack([p, p + lo[:, None] * n, p + hi[:, None] * n])
        margin = self.reach + 0.5
        x0, y0 = pts.min(axis=0) - margin
        x1, y1 = pts.max(axis=0) + margin
        cell = min(max(math.sqrt((x1 - x0) * (y1 - y0) / MAX_CELLS), CELL_MIN), CELL_MAX)
        block = max(1, round(BLOCK / cell))
        nx = block * int(math.ceil((x1 - x0) / (cell * block)))
        ny = block * int(math.ceil((y1 - y0) / (cell * block)))
        self._grid = (float(x0), float(y0), 1.0 / cell, nx, ny)
        gx = x0 + (np.arange(nx) + 0.5) * cell
        gy = y0 + (np.arange(ny) + 0.5) * cell
        centres = np.column_stack([np.tile(gx, ny), np.repeat(gy, nx)])
        s_c = self._seed_centres(centres)
        q, t, nrm, kappa = c.frame(s_c)
        lam = np.sum((centres - q) * nrm, axis=1)
        den = 1.0 - kappa * lam
        grad = np.where((den > 0.2)[:, None], t / np.maximum(den, 0.2)[:, None], 0.0)
        a = s_c - np.sum(grad * centres, axis=1)
        self._seed_np = (a, grad[:, 0].copy(), grad[:, 1].copy())
        self._seed_py = tuple(array("d", v.tolist()) for v in self._seed_np)
        single = self._single_blocks(x0, y0, cell * block, nx // block, ny // block)
        cells = np.repeat(np.repeat(single, block, axis=0), block, axis=1)
        self._single_np = cells.ravel()
        self._single_py = bytes(self._single_np.astype(np.uint8))

    def _single_blocks(self, x0: float, y0: float, size: float, bx: int, by: int) -> NDArray:
        """(by, bx) bool: the samples near each block form one run with max|kappa| reach < 1."""
        centres = np.column_stack(
            [
                np.tile(x0 + (np.arange(bx) + 0.5) * size, by),
                np.repeat(y0 + (np.arange(by) + 0.5) * size, bx),
            ]
        )
        radius = self.reach + SAMPLE_DS + size * math.sqrt(0.5)
        kappa = np.abs(self.curve.kappa(self._sample_s))
        curvy = float(kappa.max()) * self.reach >= 1.0
        out = np.ones(len(centres), dtype=bool)
        for i, idx in enumerate(self._tree.query_ball_point(centres, radius)):
            if idx:
                lo, hi = min(idx), max(idx)
                if hi - lo + 1 != len(idx) or (
                    curvy and float(kappa[lo : hi + 1].max()) * self.reach >= 1.0
                ):
                    out[i] = False
        return out.reshape(by, bx)

    def _seed_centres(self, pts: FloatArray) -> FloatArray:
        """Foot-point s of the grid's cell centres: Newton from the nearest coarse sample."""
        coarse = slice(None, None, SEED_STRIDE)
        seed = self._sample_s[coarse][cKDTree(self._samples[coarse]).query(pts)[1]]
        return self._newton(pts[:, 0], pts[:, 1], seed, FALLBACK_ITER)[1]

    # -- vectorized path -----------------------------------------------------------------
    def _newton(
        self, x: FloatArray, y: FloatArray, s: FloatArray, iters: int
    ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray, FloatArray, FloatArray]:
        """Step 2 over arrays: converged, s, and c - p, c', c'' at the root ((2, M) each).

        A point stops (its s frozen, its values kept) at the step where the scalar path
        stops; the others go on, by masks, then on their own once few are left.
        """
        curve = self.curve
        xy = np.vstack((x, y))
        active = np.ones(len(s), dtype=bool)
        rows = curve.rows(s)
        cols = curve.columns(rows)
        e_out = d_out = dd_out = xy  # replaced at the first step
        for it in range(iters):
            if it:
                new_rows = curve.rows(s)
                if not np.array_equal(new_rows, rows):  # the same pieces: reuse the columns
                    rows, cols = new_rows, curve.columns(new_rows)
            p, d, dd = horner(cols, s - curve.origin[rows])
            e = p - xy
            fp = d[0] * d[0] + d[1] * d[1] + (e[0] * dd[0] + e[1] * dd[1])
            step = -(e[0] * d[0] + e[1] * d[1]) / np.maximum(fp, FPRIME_MIN)
            bound = STEP_MAX + np.abs(e[0]) + np.abs(e[1])
            step = np.maximum(np.minimum(step, bound), -bound)
            if it:
                step[~active] = 0.0
            s = s + step
            e_new, d_new = e + (d + 0.5 * step * dd) * step, d + dd * step  # Taylor, as scalar
            done = np.abs(step) < STEP_TOL
            if it == 0:
                e_out, d_out, dd_out = e_new, d_new, dd
            else:
                newly = active & done
                e_out = np.where(newly, e_new, e_out)
                d_out = np.where(newly, d_new, d_out)
                dd_out = np.where(newly, dd, dd_out)
            active &= ~done
            n_active = int(np.count_nonzero(active))
            if not n_active:
                break
            if 4 * n_active <= len(s) and it + 1 < iters:  # a few stragglers: go on without
                idx = np.flatnonzero(active)  # the rest, the same steps on a smaller set
                conv, s[idx], e_out[:, idx], d_out[:, idx], dd_out[:, idx] = self._newton(
                    x[idx], y[idx], s[idx], iters - it - 1
                )
                active[idx] = ~conv
                break
        return ~active, s, e_out, d_out, dd_out

    def frames(self, pts: FloatArray) -> Frame:
        """Frames of M checked points (M, 2) (steps 1-4 of the module docstring)."""
        x, y = pts[:, 0], pts[:, 1]
        x0, y0, inv, nx, ny = self._grid
        gu, gv = (x - x0) * inv, (y - y0) * inv
        on = (gu >= 0) & (gu < nx) & (gv >= 0) & (gv < ny)
        cell = np.where(on, np.floor(gv) * nx + np.floor(gu), 0).astype(np.intp)
        a, bx, by = self._seed_np
        seed = np.where(on, a[cell] + bx[cell] * x + by[cell] * y, 0.0)
        conv, s, e, d, dd = self._newton(x, y, seed, FAST_ITER)
        f = self._assemble(x, y, s, e, d, dd)
        ok = on & conv & ((f.d_t >= 0) | (self._single_np[cell] & (np.abs(f.lam) <= self.reach)))
        for i in np.flatnonzero(~ok).tolist():  # step 4, by the scalar code itself
            fp = self.fallback_one(float(x[i]), float(y[i]))
            f.s[i], f.lam[i], f.kappa[i], f.r_t[i], f.mu[i], f.d_t[i] = fp[0], *fp[5:9], fp[11]
            f.t[i], f.n[i], f.m[i] = fp[1:3], fp[3:5], fp[9:11]
            f.grad_d_t[i], f.u[i] = fp[12:14], fp[14:16]
        return f

    def _assemble(
        self, x: FloatArray, y: FloatArray, s: FloatArray, e: FloatArray, d: FloatArray,
        dd: FloatArray,
    ) -> Frame:  # fmt: skip
        """The Frame from the foot points s and c - p, c', c'' there ((2, M) each)."""
        dx, dy = d
        sp = np.sqrt(dx * dx + dy * dy)
        t = d / sp
        tx, ty = t
        n = np.stack((-ty, tx))
        lam = e[0] * ty - e[1] * tx
        kappa = (dx * dd[1] - dy * dd[0]) / (sp * sp * sp)
        mu, r, dmu, dr = self.width.section(s)
        off = lam - mu
        sig = np.where(off >= 0.0, 1.0, -1.0)
        w = (dr + sig * dmu) / np.maximum(1.0 - kappa * lam, DENOM_MIN)
        c = np.stack((x, y)) + e
        return Frame(
            s=s, t=t.T, n=n.T, lam=lam, kappa=kappa, r_t=r, mu=mu, m=(c + mu * n).T,
            d_t=r - np.abs(off), grad_d_t=(w * t - sig * n).T,
            u=(np.where(off == 0.0, 0.0, sig) * n).T,
        )  # fmt: skip

    # -- scalar path (the same steps in plain floats) ----------------------------------------
    def frame_one(self, x: float, y: float) -> FramePoint:
        """Frame of one checked point (x, y) [m]."""
        x0, y0, inv, nx, ny = self._grid
        gu, gv = (x - x0) * inv, (y - y0) * inv
        if 0.0 <= gu < nx and 0.0 <= gv < ny:
            cell = int(gv) * nx + int(gu)
            a, bx, by = self._seed_py
            conv, fp = self._solve_one(x, y, a[cell] + bx[cell] * x + by[cell] * y, FAST_ITER)
            if conv and (fp[11] >= 0.0 or (self._single_py[cell] and abs(fp[5]) <= self.reach)):
                return fp
        return self.fallback_one(x, y)

    def _solve_one(self, x: float, y: float, s: float, iters: int) -> tuple[bool, FramePoint]:
        """Steps 2 and the frame for one point from seed s: (converged, frame)."""
        rows, breaks = self._rows, self._breaks
        lo = hi = 0.0
        for _ in range(iters):
            if not lo <= s < hi:  # another piece: fetch its coefficients
                (lo, hi, o, x5, y5, x4, y4, x3, y3, x2, y2, x1, y1, x0, y0, dx4, dy4, dx3, dy3,
                 dx2, dy2, dx1, dy1, dx0, dy0, ddx3, ddy3, ddx2, ddy2, ddx1, ddy1, ddx0,
                 ddy0) = rows[bisect_right(breaks, s)]  # fmt: skip
            t = s - o
            ex = ((((x5 * t + x4) * t + x3) * t + x2) * t + x1) * t + x0 - x
            ey = ((((y5 * t + y4) * t + y3) * t + y2) * t + y1) * t + y0 - y
            dx = (((dx4 * t + dx3) * t + dx2) * t + dx1) * t + dx0
            dy = (((dy4 * t + dy3) * t + dy2) * t + dy1) * t + dy0
            ddx = ((ddx3 * t + ddx2) * t + ddx1) * t + ddx0
            ddy = ((ddy3 * t + ddy2) * t + ddy1) * t + ddy0
            fp = dx * dx + dy * dy + (ex * ddx + ey * ddy)
            step = -(ex * dx + ey * dy) / (fp if fp > FPRIME_MIN else FPRIME_MIN)
            bound = STEP_MAX + abs(ex) + abs(ey)
            step = bound if step > bound else (-bound if step < -bound else step)
            s += step
            if -STEP_TOL < step < STEP_TOL:  # converged: apply the last step by Taylor
                half = 0.5 * step
                ex += (dx + half * ddx) * step
                ey += (dy + half * ddy) * step
                dx += ddx * step
                dy += ddy * step
                converged = True
                break
        else:  # not converged: the frame at the last iterate
            px, py, dx, dy, ddx, ddy = self.curve.eval_one(s)
            ex, ey, converged = px - x, py - y, False
        sp = math.sqrt(dx * dx + dy * dy)
        tx, ty = dx / sp, dy / sp
        lam = ex * ty - ey * tx
        kappa = (dx * ddy - dy * ddx) / (sp * sp * sp)
        mu, r, dmu, dr = self._section_one(s)
        off = lam - mu
        sig = 1.0 if off >= 0.0 else -1.0
        den = 1.0 - kappa * lam
        w = (dr + sig * dmu) / (den if den > DENOM_MIN else DENOM_MIN)
        us = 0.0 if off == 0.0 else sig
        return converged, _new_tuple(
            FramePoint,
            (s, tx, ty, -ty, tx, lam, kappa, r, mu, (x + ex) + mu * -ty, (y + ey) + mu * tx,
             r - abs(off), w * tx - sig * -ty, w * ty - sig * tx, us * -ty, us * tx),
        )  # fmt: skip

    def fallback_one(self, x: float, y: float) -> FramePoint:
        """Step 4: Newton from every arc of samples within reach; the largest d_t wins."""
        idx = np.asarray(self._tree.query_ball_point((x, y), self.reach), dtype=np.intp)
        if idx.size:
            idx.sort()
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            near = [
                r[int(np.argmin(np.sum((self._samples[r] - (x, y)) ** 2, axis=1)))] for r in runs
            ]
        else:
            near = [int(self._tree.query((x, y))[1])]
        best: FramePoint | None = None
        for seed in self._sample_s[near].tolist():
            fp = self._solve_one(x, y, seed, FALLBACK_ITER)[1]
            if best is None or fp.d_t > best.d_t or (fp.d_t == best.d_t and fp.s < best.s):
                best = fp
        assert best is not None
        return best
