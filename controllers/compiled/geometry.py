"""Compiled foot points: ``Tube.project_one`` (tube/projection.py) in numba, step for step.

The tube's own scalar tables go in unchanged (``Tube.tables()``, packed by
:func:`tube_tables`): the curve's rows (per piece: lo, hi, origin and the 30 Horner
coefficients of c, c', c''), its O(1) piece lookup, the seed grid (a linear model of s
per cell and the *single* flags), the fallback's curve samples, and the cross-section
profile (its ``tube.WidthKind`` and parameters). :func:`frame_one` then runs
the same floating-point operations in the same order as ``Projector.frame_one``: the
grid seed, safeguarded Newton on f(s) = (c(s) - p)^T c'(s) (Proposition 1) with its
last step applied by Taylor, the acceptance test, and else the fallback from the
nearest sample of every arc of samples within reach of p, the root of largest d_t kept
(METHODS.md 2). The fallback's ball query is a scan of the samples in index order (the
python path asks a KD-tree for the same set); it runs for few points (off the seed
grid, near two arcs of the curve, or when the seeded Newton did not converge).

Layout. All tables are one float64 array ``F`` and a NamedTuple of scalars ``T``
(offsets into F, sizes and constants): a tuple of arrays passed between numba functions
costs a reference-count update per array and call (~0.2 us here), one array does not.
Newton's tolerances travel in ``T`` rather than as compiled-in globals, so a cached
compilation cannot go stale. A frame is a 16-tuple in ``tube.FramePoint`` order (the
``S`` ... ``UY`` indices). Small functions are ``inline="always"`` with a single exit
(numba prunes their reference counting then).
"""

from __future__ import annotations

import math
import weakref
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.base import ControllerError
from controllers.compiled.cache import check_cache
from controllers.compiled.native import prefetch
from tube import Frame, TubeError, TubeTables, WidthKind

FloatArray = NDArray[np.float64]

# FramePoint fields, in order
S, TX, TY, NX, NY, LAM, KAPPA, RT, MU, MX, MY, DT, GX, GY, UX, UY = range(16)
CONSTANT, COSINE, SAMPLED = 0, 1, 2  # width kinds, compiled in (a cached kernel keeps them)
KIND = {WidthKind.CONSTANT: CONSTANT, WidthKind.COSINE: COSINE, WidthKind.SAMPLED: SAMPLED}
ROW = 33  # a curve row: lo, hi, origin, x5 y5 ... x0 y0, dx4 dy4 ... dx0 dy0, ddx3 ... ddy0
_NO_FRAME = (0.0,) * 16
AHEAD = 4  # robots between the stages of the cache hints of frames()


class GeometryLayout(NamedTuple):
    """Offsets into the flat table ``F`` and the scalars of a tube's projection."""

    rows: int  # (N + 2) x ROW curve rows
    bin_row: int  # first row of each lookup bin (as floats)
    seeds: int  # per cell, side by side (one cache line): a, b_x, b_y (s ~ a + b_x x + b_y y)
    # and 1.0 when the cell is single (one arc within reach)
    samples: int  # n_samples x, then n_samples y [m], then their s [m]
    n_samples: int
    width_breaks: int  # sampled width: n_breaks PCHIP breaks [m], then (n_breaks - 1) x 8 rows
    n_breaks: int
    x0: float  # seed grid origin [m] and 1 / cell size [1/m]
    y0: float
    inv: float
    nx: int
    ny: int
    bin_scale: float  # lookup bins per metre of s
    last_bin: float
    passes: int  # steps up from a bin's first row
    reach: float  # fallback search radius [m]
    step_tol: float  # Newton (tube.projection)
    step_max: float
    fprime_min: float
    denom_min: float
    fast_iter: int
    fallback_iter: int
    width_kind: int  # CONSTANT, COSINE or SAMPLED (the profile's tube.WidthKind)
    width_length: float  # the profile (tube.tables.WidthTable): L [m]
    width_mu: float
    width_r_t: float
    width_a: float
    width_b: float
    width_omega: float


_CACHE: weakref.WeakKeyDictionary[Any, tuple[FloatArray, GeometryLayout]] = (
    weakref.WeakKeyDictionary()
)


def tables_of(tube: Any) -> TubeTables:
    """``tube.tables()`` (``controllers.CompiledTubeLike``); a clear error for a tube without."""
    get = getattr(tube, "tables", None)
    if not callable(get):
        raise ControllerError(
            f"impl=compiled needs a tube.Tube, or a tube whose tables() give its tube.TubeTables "
            f"(controllers.CompiledTubeLike); got {type(tube).__name__}"
        )
    try:
        tables = get()
    except TubeError as exc:
        raise ControllerError(f"impl=compiled: tube {getattr(tube, 'name', '?')!r}: {exc}") from exc
    if not isinstance(tables, TubeTables):
        raise ControllerError(
            f"impl=compiled needs tables() to give a tube.TubeTables; {type(tube).__name__}'s "
            f"gave a {type(tables).__name__}"
        )
    return tables


def tube_tables(tube: Any) -> tuple[FloatArray, GeometryLayout]:
    """(F, T) of a tube's projection (``Tube.tables``), cached per tube; the kernel cache
    is checked first (``check_cache``: no kernel runs without these tables)."""
    check_cache()
    try:
        return _CACHE[tube]
    except (KeyError, TypeError):
        pass
    proj = tables_of(tube).projection
    curve, width = proj.curve, proj.width
    parts = {
        "rows": curve.rows,
        "bin_row": np.asarray(curve.bin_row, dtype=float),
        "seeds": np.column_stack([proj.seeds, proj.single.astype(float)]),
        "samples": np.concatenate([proj.samples[:, 0], proj.samples[:, 1], proj.sample_s]),
        "width_breaks": np.concatenate([width.breaks, width.pieces.ravel()]),
    }
    F, offsets = pack(parts)
    T = GeometryLayout(
        **offsets,
        n_samples=len(proj.samples),
        n_breaks=len(width.breaks),
        x0=proj.x0,
        y0=proj.y0,
        inv=proj.inv_cell,
        nx=proj.nx,
        ny=proj.ny,
        bin_scale=curve.bin_scale,
        last_bin=curve.last_bin,
        passes=curve.passes,
        reach=proj.reach,
        step_tol=proj.step_tol,
        step_max=proj.step_max,
        fprime_min=proj.fprime_min,
        denom_min=proj.denom_min,
        fast_iter=proj.fast_iter,
        fallback_iter=proj.fallback_iter,
        width_kind=KIND[width.kind],
        width_length=width.length,
        width_mu=width.mu,
        width_r_t=width.r_t,
        width_a=width.a,
        width_b=width.b,
        width_omega=width.omega,
    )
    _CACHE[tube] = (F, T)
    return F, T


def pack(parts: dict[str, FloatArray]) -> tuple[FloatArray, dict[str, int]]:
    """The arrays one after another in one flat float64 array, and each one's offset."""
    offsets, start = {}, 0
    for name, arr in parts.items():
        offsets[name] = start
        start += arr.size
    return np.concatenate([np.asarray(a, dtype=float).ravel() for a in parts.values()]), offsets


@njit(cache=True, inline="always")
def bisect_right(F: FloatArray, start: int, n: int, x: float) -> int:
    """``bisect.bisect_right`` on the sorted F[start:start + n]."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) >> 1
        if x < F[start + mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, inline="always")
def section_one(F: FloatArray, T: GeometryLayout, s: float) -> tuple[float, float, float, float]:
    """mu, r_t, dmu/ds, dr_t/ds at s, as the profile's ``section_one`` (same operations)."""
    mu, r, dmu, dr = 0.0, 0.0, 0.0, 0.0
    if T.width_kind == CONSTANT:
        mu, r = T.width_mu, T.width_r_t
    elif T.width_kind == COSINE:  # r_t = a + b cos(omega s) on [0, L], a + b beyond
        a, b, length, w = T.width_a, T.width_b, T.width_length, T.width_omega
        mu, r = T.width_mu, T.width_r_t
        if 0.0 <= s <= length:
            arg = w * s
            r, dr = a + b * math.cos(arg), (-b * w) * math.sin(arg)
    else:  # sampled: PCHIP pieces, held beyond the ends
        length, nb, o = T.width_length, T.n_breaks, T.width_breaks
        sc = min(max(s, 0.0), length)
        k = min(bisect_right(F, o, nb, sc), nb - 1) - 1
        c = o + nb + 8 * k  # mu c3..c0, r_t c3..c0
        t = sc - F[o + k]
        mu = ((F[c] * t + F[c + 1]) * t + F[c + 2]) * t + F[c + 3]
        r = ((F[c + 4] * t + F[c + 5]) * t + F[c + 6]) * t + F[c + 7]
        if 0.0 <= s <= length:
            dmu = (3.0 * F[c] * t + 2.0 * F[c + 1]) * t + F[c + 2]
            dr = (3.0 * F[c + 4] * t + 2.0 * F[c + 5]) * t + F[c + 6]
    return mu, r, dmu, dr


@njit(cache=True, inline="always")
def piece(F: FloatArray, T: GeometryLayout, s: float) -> int:
    """Offset in F of the curve row holding arc length s [m], as ``Curve.rows``.

    A row's upper end is read from the row itself (its hi, which ``Curve.rows`` compares):
    the row is fetched next anyway, so a step up touches no other cache line."""
    b = min(max(s * T.bin_scale, 0.0), T.last_bin)
    k = T.rows + ROW * int(F[T.bin_row + int(b)])
    for _ in range(T.passes):
        if s >= F[k + 1]:
            k += ROW
    if s < 0.0:
        k = T.rows
    return k


@njit(cache=True, inline="always")
def _eval_one(F: FloatArray, T: GeometryLayout, s: float) -> tuple[float, ...]:
    """(x, y, dx/ds, dy/ds, d2x/ds2, d2y/ds2) of the curve at s [m], as ``Curve.eval_one``."""
    k = piece(F, T, s)
    t = s - F[k + 2]
    px, py, dx, dy, ddx, ddy = F[k + 3], F[k + 4], F[k + 15], F[k + 16], F[k + 25], F[k + 26]
    for j in range(5, 15, 2):
        px, py = px * t + F[k + j], py * t + F[k + j + 1]
    for j in range(17, 25, 2):
        dx, dy = dx * t + F[k + j], dy * t + F[k + j + 1]
    for j in range(27, 33, 2):
        ddx, ddy = ddx * t + F[k + j], ddy * t + F[k + j + 1]
    return px, py, dx, dy, ddx, ddy


@njit(cache=True, inline="always")
def solve_one(F: FloatArray, T: GeometryLayout, x: float, y: float, s: float, iters: int) -> Any:
    """Newton from seed s and the frame there: (converged, 16-tuple), as ``_solve_one``."""
    lo = hi = 0.0
    k = 0
    ex = ey = dx = dy = ddx = ddy = 0.0
    converged = False
    for _ in range(iters):
        if not lo <= s < hi:  # another piece: fetch its coefficients
            k = piece(F, T, s)
            lo, hi = F[k], F[k + 1]
        t = s - F[k + 2]
        ex = (
            ((((F[k + 3] * t + F[k + 5]) * t + F[k + 7]) * t + F[k + 9]) * t + F[k + 11]) * t
            + F[k + 13]
            - x
        )
        ey = (
            ((((F[k + 4] * t + F[k + 6]) * t + F[k + 8]) * t + F[k + 10]) * t + F[k + 12]) * t
            + F[k + 14]
            - y
        )
        dx = (((F[k + 15] * t + F[k + 17]) * t + F[k + 19]) * t + F[k + 21]) * t + F[k + 23]
        dy = (((F[k + 16] * t + F[k + 18]) * t + F[k + 20]) * t + F[k + 22]) * t + F[k + 24]
        ddx = ((F[k + 25] * t + F[k + 27]) * t + F[k + 29]) * t + F[k + 31]
        ddy = ((F[k + 26] * t + F[k + 28]) * t + F[k + 30]) * t + F[k + 32]
        fp = dx * dx + dy * dy + (ex * ddx + ey * ddy)
        step = -(ex * dx + ey * dy) / (fp if fp > T.fprime_min else T.fprime_min)
        bound = T.step_max + abs(ex) + abs(ey)
        step = bound if step > bound else (-bound if step < -bound else step)
        s += step
        if -T.step_tol < step < T.step_tol:  # converged: apply the last step by Taylor
            half = 0.5 * step
            ex += (dx + half * ddx) * step
            ey += (dy + half * ddy) * step
            dx += ddx * step
            dy += ddy * step
            converged = True
            break
    if not converged:  # the frame at the last iterate
        px, py, dx, dy, ddx, ddy = _eval_one(F, T, s)
        ex, ey = px - x, py - y
    sp = math.sqrt(dx * dx + dy * dy)
    tx, ty = dx / sp, dy / sp
    lam = ex * ty - ey * tx
    kappa = (dx * ddy - dy * ddx) / (sp * sp * sp)
    mu, r, dmu, dr = section_one(F, T, s)
    off = lam - mu
    sig = 1.0 if off >= 0.0 else -1.0
    den = 1.0 - kappa * lam
    w = (dr + sig * dmu) / (den if den > T.denom_min else T.denom_min)
    us = 0.0 if off == 0.0 else sig
    frame = (
        s, tx, ty, -ty, tx, lam, kappa, r, mu, (x + ex) + mu * -ty, (y + ey) + mu * tx,
        r - abs(off), w * tx - sig * -ty, w * ty - sig * tx, us * -ty, us * tx,
    )  # fmt: skip
    return converged, frame


@njit(cache=True)
def fallback_one(F: FloatArray, T: GeometryLayout, x: float, y: float) -> Any:
    """Newton from every arc of samples within reach; the largest d_t wins (lowest s on ties).

    The samples within reach, scanned in index order, form runs of consecutive indices
    (the arcs); each run seeds Newton from its nearest sample (the first on ties).
    Nothing within reach: the nearest sample of all.
    """
    n, ox = T.n_samples, T.samples
    oy, os = ox + n, ox + 2 * n
    r2 = T.reach * T.reach
    best, found = _NO_FRAME, False
    run_best, run_d2, in_run = 0, 0.0, False
    nearest, nearest_d2 = 0, np.inf
    for k in range(n + 1):
        d2 = np.inf
        if k < n:
            ux, uy = F[ox + k] - x, F[oy + k] - y
            d2 = ux * ux + uy * uy
            if d2 < nearest_d2:
                nearest, nearest_d2 = k, d2
        if d2 <= r2:  # within reach: extend the current run
            if not in_run or d2 < run_d2:
                run_best, run_d2 = k, d2
            in_run = True
        elif in_run:  # a run ended: Newton from its nearest sample
            fp = solve_one(F, T, x, y, F[os + run_best], T.fallback_iter)[1]
            if not found or fp[DT] > best[DT] or (fp[DT] == best[DT] and fp[S] < best[S]):
                best = fp
            found, in_run = True, False
    if not found:
        best = solve_one(F, T, x, y, F[os + nearest], T.fallback_iter)[1]
    return best


@njit(cache=True, inline="always")
def _frame(F: FloatArray, T: GeometryLayout, x: float, y: float) -> Any:
    """The frame of point (x, y) [m], as ``Projector.frame_one`` (a 16-tuple)."""
    gu, gv = (x - T.x0) * T.inv, (y - T.y0) * T.inv
    on_grid = 0.0 <= gu < T.nx and 0.0 <= gv < T.ny
    c, seed, iters = T.seeds, 0.0, 0
    if on_grid:
        c += 4 * (int(gv) * T.nx + int(gu))
        seed = F[c] + F[c + 1] * x + F[c + 2] * y
        iters = T.fast_iter
    conv, fp = solve_one(F, T, x, y, seed, iters)  # off the grid: no step, fallback below
    keep = fp[DT] >= 0.0 or (F[c + 3] != 0.0 and abs(fp[LAM]) <= T.reach)
    if not (on_grid and conv and keep):
        fp = fallback_one(F, T, x, y)
    return fp


@njit(cache=True)
def frame_one(F: FloatArray, T: GeometryLayout, x: float, y: float) -> Any:
    """The frame of point (x, y) [m], as ``Projector.frame_one`` (a 16-tuple).

    A compiled function of its own (called, not inlined, by the per-robot kernels: one
    copy to compile, ~20 ns a call); :func:`frames` inlines it for many points.
    """
    return _frame(F, T, x, y)


@njit(cache=True, inline="always")
def _seed_cell(T: GeometryLayout, x: float, y: float) -> int:
    """Offset in F of the seed cell of (x, y), as ``_frame`` finds it; -1 off the grid."""
    gu, gv = (x - T.x0) * T.inv, (y - T.y0) * T.inv
    c = -1
    if 0.0 <= gu < T.nx and 0.0 <= gv < T.ny:
        c = T.seeds + 4 * (int(gv) * T.nx + int(gu))
    return c


@njit(cache=True, inline="always")
def _prefetch_ahead(F: FloatArray, T: GeometryLayout, positions: FloatArray, i: int) -> None:
    """Cache hints for the robots AHEAD, 2 AHEAD and 3 AHEAD places after robot i: the
    seed cell of the farthest, the piece-lookup bin of the middle one (from its seed,
    whose cell was hinted before) and the curve row of the nearest (its bin, likewise).
    Hints change no value; they let a long swarm's table reads overlap (METHODS.md 4.6)."""
    n = len(positions)
    j = i + 3 * AHEAD
    if j < n:
        c = _seed_cell(T, positions[j, 0], positions[j, 1])
        if c >= 0:
            prefetch(F, c)
    for j, row in ((i + 2 * AHEAD, False), (i + AHEAD, True)):
        if j < n:
            x, y = positions[j, 0], positions[j, 1]
            c = _seed_cell(T, x, y)
            if c >= 0:
                s = F[c] + F[c + 1] * x + F[c + 2] * y
                b = T.bin_row + int(min(max(s * T.bin_scale, 0.0), T.last_bin))
                if not row:
                    prefetch(F, b)
                else:
                    k = T.rows + ROW * int(F[b])
                    for line in range(0, ROW + 8, 8):  # the row's 264 bytes
                        prefetch(F, k + line)


@njit(cache=True)
def frames(F: FloatArray, T: GeometryLayout, positions: FloatArray, out: FloatArray) -> None:
    """Frames of every row of ``positions`` (M, 2) into ``out`` (M, 16), with cache hints
    for the robots ahead (:func:`_prefetch_ahead`)."""
    for i in range(len(positions)):
        _prefetch_ahead(F, T, positions, i)
        fp = _frame(F, T, positions[i, 0], positions[i, 1])
        for c in range(16):
            out[i, c] = fp[c]


def project(tube: Any, points: FloatArray) -> Frame:
    """``tube.project(points)`` (M, 2) [m] by the compiled kernel: the same ``Frame``, bit for
    bit (tested), for the closed loop's per-step projection of a compiled controller's run."""
    F, T = tube_tables(tube)
    pts = np.ascontiguousarray(points, dtype=float)
    out = np.empty((len(pts), 16))
    frames(F, T, pts, out)
    return frame_of(out)


def frame_of(out: FloatArray) -> Frame:
    """The ``Frame`` of frames (M, 16) in ``tube.FramePoint`` order (``frames``' output)."""
    col = out.T.copy()  # one contiguous row per field

    def pair(i: int) -> FloatArray:
        return np.ascontiguousarray(col[i : i + 2].T)

    return Frame(
        s=col[S], t=pair(TX), n=pair(NX), lam=col[LAM], kappa=col[KAPPA], r_t=col[RT],
        mu=col[MU], m=pair(MX), d_t=col[DT], grad_d_t=pair(GX), u=pair(UX),
    )  # fmt: skip
