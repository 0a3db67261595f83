"""The seed grid of ``tube.projection`` (step 1) in compiled code (numba), for long tubes.

``Projector._seed_model`` computes, per grid cell, the foot point's s by Newton from the
nearest coarse curve sample (a KD-tree query) and the linear model s ~ a + b_x x + b_y y
there, as numpy arrays (METHODS.md 2.8). :func:`seed_models` runs the same operations, in
the same order, one cell at a time, with the same bits:

- the nearest coarse sample: a bucket grid of the samples (side :data:`BUCKET` [m]); from
  the previous cell's nearest sample, a walk along the samples to a local minimum of the
  distance bounds the search, then every bucket within that distance is scanned. The
  squared distances are the KD-tree's (dx^2 + dy^2), so the minimum is the same sample;
  a cell with two samples at exactly the minimum is flagged, and its seed is left to the
  KD-tree (which breaks the tie its own way);
- Newton (``Projector._newton``'s iteration per point: the fused Horner table, f' clipped
  at FPRIME_MIN, the trust region, the stop below STEP_TOL with its last step applied, at
  most FALLBACK_ITER iterations), then the frame at the root (``Curve.frame``: hypot,
  pow(speed, 3)) and the model, each a scalar expression of the numpy one.

``tube.projection`` imports this module (and with it numba) only for a grid of at least
``projection.COMPILED_CELLS`` cells, and only if numba can be imported (else the numpy path
runs). The kernel is cached on disk (``cache=True``: numba's ``__pycache__`` beside this
file, keyed on this file, which calls nothing compiled elsewhere); ``python -m
tube.seed_grid`` compiles it (``make kernels``). tests/test_tube_kernels.py holds it to the
numpy path bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import njit, prange
from numba.core import config
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

BUCKET = 0.5  # side of the buckets of the nearest-sample search [m]


@njit(cache=True, error_model="numpy")  # IEEE division (inf, nan), as numpy
def _rows(
    r0: int,
    r1: int,
    gx: FloatArray,
    gy: FloatArray,
    seeded: NDArray[np.bool_],
    pts: FloatArray,
    pts_s: FloatArray,
    order: NDArray[np.int64],
    start: NDArray[np.int64],
    bx0: float,
    by0: float,
    inv_bucket: float,
    nbx: int,
    nby: int,
    knots: FloatArray,
    table: FloatArray,
    step_tol: float,
    step_max: float,
    fprime_min: float,
    iters: int,
    out: FloatArray,
    tie: NDArray[np.bool_],
) -> None:
    """The seeded cells of the rows r0 <= r < r1 (each cell's numbers depend on that cell
    alone); the others are left as they are."""
    nx, n = len(gx), len(pts)
    nk = len(knots)
    near = k = 0  # the first cell's walk starts from the first sample
    for r in range(r0, r1):
        y = gy[r]
        fresh = True  # the knot index is found by bisection at the next seeded cell
        for c in range(nx):
            if not seeded[r, c]:
                fresh = True
                continue
            x = gx[c]
            # -- the nearest sample: a local minimum along the samples bounds the scan
            ux = x - pts[near, 0]
            uy = y - pts[near, 1]
            best = ux * ux + uy * uy
            moved = True
            while moved:
                moved = False
                for j in (near - 1, near + 1):
                    if 0 <= j < n:
                        ux = x - pts[j, 0]
                        uy = y - pts[j, 1]
                        dj = ux * ux + uy * uy
                        if dj < best:
                            best, near, moved = dj, j, True
                            break
            reach = math.sqrt(best) * (1.0 + 1e-9) + 1e-12
            lo_x = max(int(math.floor((x - reach - bx0) * inv_bucket)), 0)
            hi_x = min(int(math.floor((x + reach - bx0) * inv_bucket)), nbx - 1)
            lo_y = max(int(math.floor((y - reach - by0) * inv_bucket)), 0)
            hi_y = min(int(math.floor((y + reach - by0) * inv_bucket)), nby - 1)
            best = math.inf
            count = 0
            if lo_x <= hi_x:
                for by in range(lo_y, hi_y + 1):
                    for q in range(start[by * nbx + lo_x], start[by * nbx + hi_x + 1]):
                        j = order[q]
                        ux = x - pts[j, 0]
                        uy = y - pts[j, 1]
                        dj = ux * ux + uy * uy
                        if dj < best:
                            best, near, count = dj, j, 1
                        elif dj == best:
                            count += 1
            tie[r, c] = count != 1
            # -- Newton from the sample's s (Projector._newton, one point)
            s = pts_s[near]
            if fresh:  # searchsorted(knots, s, "right"): by bisection, then by walks
                lo, hi = 0, nk
                while lo < hi:
                    mid = (lo + hi) // 2
                    if knots[mid] <= s:
                        lo = mid + 1
                    else:
                        hi = mid
                k, fresh = lo, False
            for it in range(iters):
                while k < nk and knots[k] <= s:  # searchsorted(knots, s, "right")
                    k += 1
                while k > 0 and knots[k - 1] > s:
                    k -= 1
                tau = s - table[k, 36]
                a0 = table[k, 0] * tau
                a1 = table[k, 1] * tau
                a2 = table[k, 2] * tau
                a3 = table[k, 3] * tau
                a4 = table[k, 4] * tau
                a5 = table[k, 5] * tau
                for level in range(1, 6):
                    b = 6 * level
                    a0 += table[k, b]
                    a1 += table[k, b + 1]
                    a2 += table[k, b + 2]
                    a3 += table[k, b + 3]
                    a4 += table[k, b + 4]
                    a5 += table[k, b + 5]
                    if level < 5:
                        a0 *= tau
                        a1 *= tau
                        a2 *= tau
                        a3 *= tau
                        a4 *= tau
                        a5 *= tau
                ex, ey = a0 - x, a1 - y
                fp = (a2 * a2 + a3 * a3) + (ex * a4 + ey * a5)
                h = -(ex * a2 + ey * a3) / max(fp, fprime_min)
                if abs(h) > step_max:
                    bound = (step_max + abs(ex)) + abs(ey)
                    h = max(min(h, bound), -bound)
                if abs(h) < step_tol or it + 1 == iters:
                    s = s + h
                    break
                s = s + h
            # -- the frame at the root (Curve.frame) and the model
            while k < nk and knots[k] <= s:
                k += 1
            while k > 0 and knots[k - 1] > s:
                k -= 1
            tau = s - table[k, 36]
            px = table[k, 0] * tau + table[k, 6]
            py = table[k, 1] * tau + table[k, 7]
            for level in range(2, 6):
                px = px * tau + table[k, 6 * level]
                py = py * tau + table[k, 6 * level + 1]
            dx = table[k, 8] * tau + table[k, 14]
            dy = table[k, 9] * tau + table[k, 15]
            for level in range(3, 6):
                dx = dx * tau + table[k, 6 * level + 2]
                dy = dy * tau + table[k, 6 * level + 3]
            ddx = table[k, 16] * tau + table[k, 22]
            ddy = table[k, 17] * tau + table[k, 23]
            for level in range(4, 6):
                ddx = ddx * tau + table[k, 6 * level + 4]
                ddy = ddy * tau + table[k, 6 * level + 5]
            speed = math.hypot(dx, dy)
            tx, ty = dx / speed, dy / speed
            kappa = (dx * ddy - dy * ddx) / math.pow(speed, 3.0)
            lam = (x - px) * -ty + (y - py) * tx
            den = 1.0 - kappa * lam
            if den > 0.2:
                gxc, gyc = tx / max(den, 0.2), ty / max(den, 0.2)
            else:
                gxc, gyc = 0.0, 0.0
            out[0, r + 1, c + 1] = s - (gxc * x + gyc * y)
            out[1, r + 1, c + 1] = gxc
            out[2, r + 1, c + 1] = gyc


@njit(cache=True, error_model="numpy")
def _kernel(*args: Any) -> None:
    """Every row, on this thread."""
    _rows(0, len(args[1]), *args)


@njit(cache=True, error_model="numpy", parallel=True)
def _kernel_threads(*args: Any) -> None:
    """The rows on numba's threads, a row a task (the same bits as :func:`_kernel`)."""
    for r in prange(len(args[1])):
        _rows(r, r + 1, *args)


@njit(cache=True, error_model="numpy")
def _block_runs(
    cx: FloatArray,
    cy: FloatArray,
    radius: float,
    pts: FloatArray,
    order: NDArray[np.int64],
    start: NDArray[np.int64],
    bx0: float,
    by0: float,
    inv_bucket: float,
    nbx: int,
    nby: int,
    count: NDArray[np.int64],
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    unsure: NDArray[np.bool_],
) -> None:
    r2 = radius * radius
    inside, outside = r2 * (1.0 - 1e-9), r2 * (1.0 + 1e-9)
    reach = radius * (1.0 + 1e-8)
    for r in range(len(cy)):
        y = cy[r]
        lo_y = max(int(math.floor((y - reach - by0) * inv_bucket)), 0)
        hi_y = min(int(math.floor((y + reach - by0) * inv_bucket)), nby - 1)
        for c in range(len(cx)):
            x = cx[c]
            b = r * len(cx) + c
            lo_x = max(int(math.floor((x - reach - bx0) * inv_bucket)), 0)
            hi_x = min(int(math.floor((x + reach - bx0) * inv_bucket)), nbx - 1)
            if lo_x > hi_x:
                continue
            for row in range(lo_y, hi_y + 1):
                for q in range(start[row * nbx + lo_x], start[row * nbx + hi_x + 1]):
                    j = order[q]
                    ux = x - pts[j, 0]
                    uy = y - pts[j, 1]
                    d2 = ux * ux + uy * uy
                    if d2 < inside:
                        count[b] += 1
                        lo[b] = min(lo[b], j)
                        hi[b] = max(hi[b], j)
                    elif d2 <= outside:
                        unsure[b] = True


def block_runs(
    cx: FloatArray, cy: FloatArray, radius: float, pts: FloatArray
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """Per block centre (cx (bx,) x cy (by,), row-major): how many of the samples pts (n, 2)
    lie within ``radius`` [m], and their lowest and highest index (``Projector._single_blocks``
    from KD-tree pairs; -1 and the largest intp if none), and whether a sample lies within
    a relative 1e-9 of the radius (there the KD-tree decides: the caller recomputes)."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    b = Buckets(pts)
    n = len(cx) * len(cy)
    count = np.zeros(n, dtype=np.int64)
    lo = np.full(n, np.iinfo(np.intp).max, dtype=np.int64)
    hi = np.full(n, -1, dtype=np.int64)
    unsure = np.zeros(n, dtype=np.bool_)
    _block_runs(
        np.ascontiguousarray(cx, dtype=np.float64),
        np.ascontiguousarray(cy, dtype=np.float64),
        float(radius),
        pts,
        b.order,
        b.start,
        b.x0,
        b.y0,
        b.inv,
        b.nbx,
        b.nby,
        count,
        lo,
        hi,
        unsure,
    )
    return count.astype(np.intp), lo.astype(np.intp), hi.astype(np.intp), unsure


class Buckets:
    """The samples (n, 2) [m] sorted into square buckets of side BUCKET: per bucket
    (row-major over the samples' bounding box) a run of ``order``; ``start`` (nbx nby + 1)."""

    def __init__(self, pts: FloatArray) -> None:
        self.x0, self.y0 = (float(v) for v in pts.min(axis=0))
        self.inv = 1.0 / BUCKET
        span = pts.max(axis=0) - pts.min(axis=0)
        self.nbx, self.nby = (int(v) + 1 for v in np.floor(span * self.inv))
        ix = np.floor((pts[:, 0] - self.x0) * self.inv).astype(np.int64)
        iy = np.floor((pts[:, 1] - self.y0) * self.inv).astype(np.int64)
        ix, iy = np.minimum(ix, self.nbx - 1), np.minimum(iy, self.nby - 1)
        key = iy * self.nbx + ix
        self.order = np.argsort(key, kind="stable").astype(np.int64)
        counts = np.bincount(key, minlength=self.nbx * self.nby)
        self.start = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)


def seed_models(
    gx: FloatArray,
    gy: FloatArray,
    seeded: NDArray[np.bool_],
    pts: FloatArray,
    pts_s: FloatArray,
    knots: FloatArray,
    table: FloatArray,
    settings: tuple[float, float, float, int],
    out: FloatArray,
) -> NDArray[np.bool_]:
    """The models a, b_x, b_y of the ``seeded`` cells (ny, nx) of the cells with centres
    gx (nx,) x gy (ny,), written to ``out[0:3, 1 + row, 1 + column]`` (out: (>= 3, ny + 2,
    nx + 2), C order; the other cells left as they are), seeded from
    the nearest of the samples pts (n, 2) at arc lengths pts_s (n,) [m], with Newton on the
    fused Horner table (37, N + 2) of the pieces after ``knots``. Returns the cells (ny, nx)
    whose nearest sample is tied: their models are for the caller to compute.
    settings: STEP_TOL, STEP_MAX, FPRIME_MIN, the iterations."""
    if out.ndim != 3 or out.shape[0] < 3 or out.shape[1:] != (len(gy) + 2, len(gx) + 2):
        raise ValueError(f"seed_models: out has shape {out.shape}, not (3+, ny + 2, nx + 2)")
    if not out.flags.c_contiguous:
        raise ValueError("seed_models: out must be C-contiguous")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    b = Buckets(pts)
    tie = np.zeros((len(gy), len(gx)), dtype=np.bool_)
    step_tol, step_max, fprime_min, iters = settings
    _launch(
        np.ascontiguousarray(gx, dtype=np.float64),
        np.ascontiguousarray(gy, dtype=np.float64),
        np.ascontiguousarray(seeded, dtype=np.bool_),
        pts,
        np.ascontiguousarray(pts_s, dtype=np.float64),
        b.order,
        b.start,
        b.x0,
        b.y0,
        b.inv,
        b.nbx,
        b.nby,
        np.ascontiguousarray(knots, dtype=np.float64),
        np.ascontiguousarray(table.T, dtype=np.float64),
        float(step_tol),
        float(step_max),
        float(fprime_min),
        int(iters),
        out,
        tie,
    )
    return tie


def _launch(*args: Any) -> None:
    """:func:`_kernel_threads` where numba has more than one thread and a threading layer
    that several Python threads may enter at once (tbb or omp; numba's own fallback, the
    workqueue, may not: a Dask worker's threads), else :func:`_kernel`."""
    if _threads_usable():  # before numba's first launch of its threads, which picks the layer
        try:
            if numba.get_num_threads() > 1:
                _kernel_threads(*args)
                return
        except ValueError:  # neither tbb nor omp could be loaded: one thread from now on
            _THREADS_OK[:] = [False]
    _kernel(*args)


_THREADS_OK: list[bool] = []  # whether the threaded kernel may run, once decided


def _threads_usable() -> bool:
    """Decided at the first call: numba's layer if its threads run already, else its choice
    narrowed to the threadsafe layers (tbb, omp) unless the user chose one
    (NUMBA_THREADING_LAYER): the threaded kernel runs on tbb or omp only."""
    if not _THREADS_OK:
        try:
            layer = numba.threading_layer()  # launched already (by other code): the one it has
        except ValueError:  # not launched yet
            if config.THREADING_LAYER == "default":  # type: ignore[attr-defined]
                config.THREADING_LAYER = "threadsafe"  # type: ignore[attr-defined]
            layer = config.THREADING_LAYER  # type: ignore[attr-defined]
        _THREADS_OK.append(layer in ("threadsafe", "safe", "tbb", "omp"))
    return _THREADS_OK[0]


if __name__ == "__main__":  # compile (or load) the kernel: `make kernels`
    line = np.linspace(0.0, 1.0, 11)
    flat = np.zeros((37, 3))
    grid = np.zeros((3, 13, 13))
    everywhere = np.ones((11, 11), np.bool_)
    seed_models(line, line, everywhere, np.column_stack([line, line]), line, np.array([0.0]),
                flat, (1e-7, 0.5, 0.05, 8), grid)  # fmt: skip
    block_runs(line, line, 0.3, np.column_stack([line, line]))
    args = (line, line, everywhere, np.column_stack([line, line]), line, np.zeros(1, np.int64),
            np.zeros(2, np.int64), 0.0, 0.0, 1.0, 1, 1, np.array([0.0]), flat.T.copy(),
            1e-7, 0.5, 0.05, 8, grid, np.zeros((11, 11), np.bool_))  # fmt: skip
    _kernel(*args)  # both kernels, whichever seed_models picks here
    _kernel_threads(*args)
