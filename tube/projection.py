"""Foot points of Proposition 1 and the frames built on them (``Frame``, ``FramePoint``).

One algorithm, written twice side by side: ``frames`` (numpy, M points) and ``frame_one``
(plain floats and ``math``, the per-robot path). They agree bit for bit (the same operations
in the same order; tests hold them to 1e-12). ``frames`` is written for a small fixed cost:
one gather of a fused Horner table per Newton step, (2, M) arrays, few numpy calls.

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
u = 0. d_t is r_t - |lam - mu| (= r_t - |p - m|, eq. Vti) and its gradient (METHODS.md 2)
grad d_t = (r_t' + sigma mu') / (1 - kappa lam) t_c - sigma n_c, with 1 - kappa lam
clipped below at DENOM_MIN (reached only far outside the tube, past a centre of curvature).
"""

from __future__ import annotations

import functools
import math
from array import array
from bisect import bisect_right
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube import blocks
from tube.curve import Curve
from tube.errors import TubeError
from tube.frame import Frame, FramePoint
from tube.tables import ProjectionTable, frozen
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
SEED_CHUNK = 1 << 16  # cell centres per Newton batch of the grid build
CELL_MIN, CELL_MAX, MAX_CELLS = 0.05, 0.25, 1 << 16  # seed-grid cell size [m] and count
BLOCK = 1.0  # size of the blocks over which cells are flagged single [m]
SPLIT_MIN = 64  # from this many points on, Newton's few stragglers go on on their own
_ROTATE = np.array([[-1.0], [1.0]])  # (t_y, t_x) -> n_c = (-t_y, t_x)
COMPILED_CELLS = 1 << 18  # from this many cells on, the seed grid is compiled (if numba is)


@functools.cache
def _compiled_seed_grid() -> Any:
    """``tube.seed_grid`` if numba can be imported, else None (the numpy path then)."""
    try:
        from tube import seed_grid
    except ImportError:  # no numba
        return None
    return seed_grid


def _horner_table(curve: Curve) -> FloatArray:
    """(37, N + 2): per curve piece, 6 Horner levels x (c_x, c_y, c'_x, c'_y, c''_x, c''_y)
    (tau^5 first; zeros above each degree), then the piece's origin s_k [m].

    Horner over a zero leading coefficient is exact, so this evaluates bit for bit as the
    scalar rows (``Curve.rows_py``).
    """
    cols = curve.columns(np.arange(len(curve.origin)))  # (30, N + 2), ``_quintic_rows`` order
    table = np.zeros((6, 6, cols.shape[1]))
    table[:, 0:2] = cols[0:12].reshape(6, 2, -1)  # c: tau^5 .. tau^0
    table[1:, 2:4] = cols[12:22].reshape(5, 2, -1)  # c': tau^4 .. tau^0
    table[2:, 4:6] = cols[22:30].reshape(4, 2, -1)  # c'': tau^3 .. tau^0
    return np.vstack([table.reshape(36, -1), curve.origin[None, :]])


Newton = tuple[
    NDArray[np.bool_], FloatArray, FloatArray, FloatArray, FloatArray
]  # conv, s, e, d, dd


def _taylor(
    done: NDArray[np.bool_], s: FloatArray, h: FloatArray,
    e: FloatArray, d: FloatArray, dd: FloatArray,
) -> Newton:  # fmt: skip
    """Newton's result after its last step h from s: c - p and c' updated by Taylor."""
    half = 0.5 * h
    return done.copy(), s + h, e + (d + half * dd) * h, d + dd * h, dd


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
        self._breaks = curve.breaks_py
        self._section_one = width.section_one
        self._knots = curve.knots()  # piece k + 1 holds s_k <= s < s_(k+1) (searchsorted)
        self._table = _horner_table(curve)
        self._coarse_tree: cKDTree | None = None  # every SEED_STRIDE-th sample, for the grid
        self._build_grid()
        self._coarse_tree = None

    def table(self) -> ProjectionTable:
        """Steps 1-4 as data (``tube.tables``): the seed grid, the samples, Newton's settings.

        TubeError if the width profile has no table (``Width.table``)."""
        width = self.width.table()
        if width is None:
            raise TubeError(
                f"the {type(self.width).__name__} profile has no table (Width.table); those "
                "of ConstantWidth, CosineWidth and SampledWidth have"
            )
        x0, y0, inv, nx, ny = self._grid
        return ProjectionTable(
            curve=self.curve.table(),
            width=width,
            x0=float(x0),
            y0=float(y0),
            inv_cell=float(inv),
            nx=int(nx),
            ny=int(ny),
            seeds=frozen(self._seeds().reshape(3, -1).T),
            single=frozen(np.frombuffer(self._single_py, dtype=np.uint8), np.bool_),
            samples=frozen(self._samples),
            sample_s=frozen(self._sample_s),
            reach=float(self.reach),
            step_tol=STEP_TOL,
            step_max=STEP_MAX,
            fprime_min=FPRIME_MIN,
            denom_min=DENOM_MIN,
            fast_iter=FAST_ITER,
            fallback_iter=FALLBACK_ITER,
        )

    @functools.cached_property
    def _tree(self) -> cKDTree:
        """KD-tree of the curve samples (step 4's candidates), built on first use."""
        return cKDTree(self._samples)

    def _seeds(self) -> FloatArray:
        """(3, ny, nx): the grid's a, b_x, b_y, without the ring (a view)."""
        return self._seed_table.reshape(5, self._grid[4] + 2, -1)[:3, 1:-1, 1:-1]

    @functools.cached_property
    def _seed_py(self) -> tuple[array[float], ...]:
        """``_seeds`` for the scalar path (``array("d", values.tolist())`` without the list),
        built at its first call (millions of cells)."""
        return tuple(array("d", np.ascontiguousarray(v).tobytes()) for v in self._seeds())

    @functools.cached_property
    def _rows(self) -> list[tuple[float, ...]]:
        """``Curve.rows_py``, read on the scalar path's first call (then a plain attribute)."""
        return self.curve.rows_py

    # -- seed grid -----------------------------------------------------------------------
    def _build_grid(self) -> None:
        c = self.curve
        s = np.linspace(0.0, c.length, int(c.length / SAMPLE_DS) + 2)
        p, _, n, _ = c.frame(s)
        lo, hi, _, _ = self.width.bounds(s)
        pts = np.vstack([p, p + lo[:, None] * n, p + hi[:, None] * n])
        margin = self.reach + 0.5
        (x0, y0), (x1, y1) = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        cell = min(max(math.sqrt((x1 - x0) * (y1 - y0) / MAX_CELLS), CELL_MIN), CELL_MAX)
        block = max(1, round(BLOCK / cell))
        nx = block * int(math.ceil((x1 - x0) / (cell * block)))
        ny = block * int(math.ceil((y1 - y0) / (cell * block)))
        self._grid = (float(x0), float(y0), 1.0 / cell, nx, ny)
        gx = x0 + (np.arange(nx) + 0.5) * cell
        gy = y0 + (np.arange(ny) + 0.5) * cell
        # The cells for the vectorized path, framed by a ring of off-grid cells (seed 0, never
        # kept): rows a, b_x, b_y, and the step-3 limits d_t >= d_min, |lam| <= lam_max. The
        # seed models are written chunk by chunk; a seedless block's cells keep seed 0.
        table = np.zeros((5, ny + 2, nx + 2))
        table[3], table[4] = np.inf, -1.0
        flags = self._block_flags((x0, y0, cell * block, nx // block, ny // block))
        seeded = ~blocks.per_cell(flags.seedless, block)
        if nx * ny >= COMPILED_CELLS and _compiled_seed_grid() is not None:
            self._seed_grid_compiled(gx, gy, seeded, table)
        else:
            rows_per_chunk = max(1, SEED_CHUNK // nx)
            for r0 in range(0, ny, rows_per_chunk):  # the seeded cells row by row, in chunks
                rows, cols = np.nonzero(seeded[r0 : r0 + rows_per_chunk])
                model = self._seed_model(np.column_stack([gx[cols], gy[r0 + rows]]))
                for k, values in enumerate(model):
                    table[k, 1 + r0 + rows, 1 + cols] = values
        cells = blocks.per_cell(flags.single, block)
        self._single_py = bytes(cells.astype(np.uint8).ravel())
        table[3, 1:-1, 1:-1] = 0.0
        table[4, 1:-1, 1:-1] = np.where(cells, self.reach, -1.0)
        self._seed_table = table.reshape(5, -1)
        self._grid_origin = np.array([[x0], [y0]])
        self._grid_last = np.array([[nx], [ny]], dtype=float)  # floor(g) clipped to [-1, n]

    def _seed_grid_compiled(
        self, gx: FloatArray, gy: FloatArray, seeded: NDArray[np.bool_], table: FloatArray
    ) -> None:
        """The seed models of the ``seeded`` cells (ny, nx) of gx x gy into ``table`` by
        ``tube.seed_grid`` (``_seed_model``'s bits; it takes the cells of a tied sample)."""
        settings = (STEP_TOL, STEP_MAX, FPRIME_MIN, FALLBACK_ITER)
        samples, sample_s = self._samples[::SEED_STRIDE], self._sample_s[::SEED_STRIDE]
        tie = _compiled_seed_grid().seed_models(
            gx, gy, seeded, samples, sample_s, self._knots, self._table, settings, table
        )
        rows, cols = np.nonzero(tie)
        if rows.size:
            model = self._seed_model(np.column_stack([gx[cols], gy[rows]]))
            for k, values in enumerate(model):
                table[k, 1 + rows, 1 + cols] = values

    def _block_flags(self, grid: tuple[float, float, float, int, int]) -> blocks.BlockFlags:
        """``tube.blocks``' flags of the blocks of grid (x0, y0, size, bx, by) [m]."""
        kernel = _compiled_seed_grid() if self._grid[3] * self._grid[4] >= COMPILED_CELLS else None
        radius = self.reach + SAMPLE_DS + grid[2] * math.sqrt(0.5)
        kappa = np.abs(self.curve.kappa(self._sample_s))
        return blocks.single_blocks(
            grid, radius, self.reach, self._samples, kappa, self._tree, kernel
        )

    def _seed_model(self, centres: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The linear model s ~ a + b_x x + b_y y of cells with these centres (M, 2): the
        foot point's s by Newton from the nearest coarse sample, b = t_c / (1 - kappa lam)
        there (0 where 1 - kappa lam <= 0.2).

        Called on chunks of about SEED_CHUNK cells (each cell's numbers depend on that cell
        alone, so the grid is the same), which bounds the memory of a long tube's grid.
        """
        if self._coarse_tree is None:
            self._coarse_tree = cKDTree(self._samples[::SEED_STRIDE])
        seed = self._sample_s[::SEED_STRIDE][self._coarse_tree.query(centres)[1]]
        xy = np.ascontiguousarray(centres.T)
        s_c = self._newton(xy, seed, FALLBACK_ITER)[1]
        q, t, nrm, kappa = self.curve.frame(s_c)
        lam = np.sum((centres - q) * nrm, axis=1)
        den = 1.0 - kappa * lam
        grad = np.where((den > 0.2)[:, None], t / np.maximum(den, 0.2)[:, None], 0.0)
        return s_c - np.sum(grad * centres, axis=1), grad[:, 0], grad[:, 1]

    # -- vectorized path -----------------------------------------------------------------
    def _newton(self, xy: FloatArray, s: FloatArray, iters: int) -> Newton:
        """Step 2 for points xy (2, M) from seeds s (M,): converged, s, and c - p, c', c''
        at the root ((2, M) each), bit for bit as ``_solve_one``.

        A point that stops keeps its last iterate and step h (so it is re-evaluated to the
        same values) and gets the scalar path's Taylor update at the end; when few points
        are left in a large set, they go on on their own.
        """
        knots, table = self._knots, self._table
        m = len(s)
        held: tuple[NDArray[np.bool_], FloatArray] | None = None  # stopped earlier; their h
        rows: NDArray[np.intp] | None = None  # the pieces whose columns c holds
        for it in range(iters):
            k = np.searchsorted(knots, s, "right")
            if rows is None:
                c = np.take(table, k, axis=1)
            else:  # the same columns, gathered again only where the piece changed
                moved = np.flatnonzero(k != rows)
                if 2 * moved.size > m:
                    c = np.take(table, k, axis=1)
                elif moved.size:
                    c[:, moved] = np.take(table, k[moved], axis=1)
            rows = k
            tau = s - c[36]
            coef = c[:36].reshape(6, 6, m)  # Horner levels x (c_x, c_y, c'_x, c'_y, c''_x, c''_y)
            acc = coef[0] * tau
            for level in range(1, 6):
                acc += coef[level]
                if level < 5:
                    acc *= tau
            e, d, dd = acc[0:2] - xy, acc[2:4], acc[4:6]
            d2, edd, ed = d * d, e * dd, e * d
            fp = (d2[0] + d2[1]) + (edd[0] + edd[1])
            h = -(ed[0] + ed[1]) / np.maximum(fp, FPRIME_MIN)
            size = np.abs(h)
            if size.max(initial=0.0) > STEP_MAX:  # the trust region, >= STEP_MAX
                ae = np.abs(e)
                bound = (STEP_MAX + ae[0]) + ae[1]
                h = np.maximum(np.minimum(h, bound), -bound)
                size = np.abs(h)
            if held is not None:
                h = np.where(held[0], held[1], h)
                size = np.abs(h)
            done = size < STEP_TOL
            if it + 1 == iters or done.all():
                break
            if held is None and not done.any():
                s = s + h
                continue
            n_active = m - int(np.count_nonzero(done))
            if m >= SPLIT_MIN and 4 * n_active <= m:  # a few stragglers: go on without the rest
                idx = np.flatnonzero(~done)
                conv, s_out, e_out, d_out, dd_out = _taylor(done, s, h, e, d, dd)
                conv[idx], s_out[idx], e_out[:, idx], d_out[:, idx], dd_out[:, idx] = self._newton(
                    xy[:, idx], s[idx] + h[idx], iters - it - 1
                )
                return conv, s_out, e_out, d_out, dd_out
            held = done, h
            s = s + np.where(done, 0.0, h)
        return _taylor(done, s, h, e, d, dd)

    def frames(self, pts: FloatArray) -> Frame:
        """Frames of M checked points (M, 2) (steps 1-4 of the module docstring)."""
        xy = np.ascontiguousarray(pts.T)
        x0, y0, inv, nx, ny = self._grid
        g = np.floor((xy - self._grid_origin) * inv)
        g = np.minimum(np.maximum(g, -1.0), self._grid_last)
        cell = (g[1] * (nx + 2) + g[0] + (nx + 3)).astype(np.intp)
        a, bx, by, d_min, lam_max = np.take(self._seed_table, cell, axis=1)
        seed = (a + bx * xy[0]) + by * xy[1]
        conv, s, e, d, dd = self._newton(xy, seed, FAST_ITER)
        f = self._assemble(xy, s, e, d, dd)
        ok = conv & ((f.d_t >= d_min) | (np.abs(f.lam) <= lam_max))
        for i in np.flatnonzero(~ok).tolist():  # step 4, by the scalar code itself
            fp = self.fallback_one(float(xy[0, i]), float(xy[1, i]))
            f.s[i], f.lam[i], f.kappa[i], f.r_t[i], f.mu[i], f.d_t[i] = fp[0], *fp[5:9], fp[11]
            f.t[i], f.n[i], f.m[i] = fp[1:3], fp[3:5], fp[9:11]
            f.grad_d_t[i], f.u[i] = fp[12:14], fp[14:16]
        return f

    def _assemble(
        self, xy: FloatArray, s: FloatArray, e: FloatArray, d: FloatArray, dd: FloatArray
    ) -> Frame:
        """The Frame from the foot points s and c - p, c', c'' there ((2, M) each)."""
        d2 = d * d
        sp = np.sqrt(d2[0] + d2[1])
        t = d / sp
        tx, ty = t
        n = t[::-1] * _ROTATE  # (-t_y, t_x)
        lam = e[0] * ty - e[1] * tx
        kappa = (d[0] * dd[1] - d[1] * dd[0]) / (sp * sp * sp)
        mu, r, dmu, dr = self.width.section(s)
        off = lam - mu
        sig = np.where(off >= 0.0, 1.0, -1.0)
        w = (dr + sig * dmu) / np.maximum(1.0 - kappa * lam, DENOM_MIN)
        return Frame(
            s=s,
            t=t.T,
            n=n.T,
            lam=lam,
            kappa=kappa,
            r_t=r,
            mu=mu,
            m=((xy + e) + mu * n).T,
            d_t=r - np.abs(off),
            grad_d_t=(w * t - sig * n).T,
            u=(np.where(off == 0.0, 0.0, sig) * n).T,
        )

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
            if not lo <= s < hi:  # another piece: fetch its coefficients (Curve.rows_py)
                # One unpacking of the 33 fields, packed as a table: formatted one name a
                # line it takes 35; slicing it into shorter statements costs ~0.14 us a call.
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
        nx, ny = -ty, tx
        mx, my = (x + ex) + mu * nx, (y + ey) + mu * ny
        gx, gy = w * tx - sig * nx, w * ty - sig * ny
        row = (s, tx, ty, nx, ny, lam, kappa, r, mu, mx, my, r - abs(off), gx, gy, us * nx, us * ny)
        return converged, _new_tuple(FramePoint, row)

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
