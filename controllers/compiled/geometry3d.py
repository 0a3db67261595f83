"""Compiled foot points of a three-dimensional tube: ``Projector3D`` (projection3d.py) in numba.

The tube's own tables go in (``Tube3D.tables()``, ``tube.tables3d``), packed by
:func:`tube_tables3d` into one float64 array ``F`` and a NamedTuple of scalars ``T``
(offsets, sizes and constants: ``geometry``'s layout, for the same reasons). Per point,
:func:`frame_one` runs the steps of ``Projector3D.frames`` with the same floating-point
operations in the same order as the python path does for that point (its sums of three
terms left to right, as numpy reduces them):

1. the seed: the nearest curve sample (the python path asks its KD-tree). Here a grid of
   cubic cells over the samples lists, per cell, the runs of sample indices that can be
   nearest to some point of the cell (``seed_grid3d.seed_runs``: by the triangle inequality, the
   samples within d0 + 2 h of the cell's centre, d0 the centre's nearest-sample distance
   and h the cell's half diagonal: for p in the cell the nearest sample lies within
   d0 + h of p), so the nearest sample is the nearest one of those runs, exactly; a point
   off the grid, or in a cell no point of which has a sample within reach, scans every
   sample;
2. Newton on f(s) = (c(s) - p)^T c'(s) with the safeguards of ``tube.projection``;
3. acceptance: converged with d_t >= 0;
4. else the fallback: Newton from the nearest sample of every run of consecutive samples
   within reach of p (a scan of all samples in index order; the python path's KD-tree
   ball query gives the same set), the root of largest d_t kept, the lowest s on ties;
   no sample within reach: the nearest sample of all;

then the frame at the foot point (``Projector3D.assemble``): the rotation-minimizing n1
by one double reflection from the piece's origin frame (``tube.rmf.reflect_twice``),
n2 = t x n1, d_t, u and grad d_t = r_t'(s) grad s - u. A frame is a 28-tuple in
``tube.Frame3D`` field order (the ``S`` ... ``UZ`` indices). The width profile is read
as the python path reads it: constant, cosine (the same libm cos and sin), or the PCHIP
pieces summed as scipy's ``PPoly`` sums them (powers of t, not Horner).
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
from controllers.compiled.geometry import bisect_right, pack
from controllers.compiled.seed_grid3d import seed_runs
from tube import Frame3D, TubeError, WidthKind

FloatArray = NDArray[np.float64]

# Frame3D fields, in order (offset: 2 fields, the others scalars or 3-vectors)
S, TX, TY, TZ, N1X, N1Y, N1Z, N2X, N2Y, N2Z, OFF1, OFF2, RHO, KAPPA = range(14)
C2X, C2Y, C2Z, RT, MX, MY, MZ, DT, GX, GY, GZ, UX, UY, UZ = range(14, 28)
FIELDS = 28
CONSTANT, COSINE, SAMPLED = 0, 1, 2  # width kinds (as geometry's)
KIND = {WidthKind.CONSTANT: CONSTANT, WidthKind.COSINE: COSINE, WidthKind.SAMPLED: SAMPLED}
ROW = 61  # a piece: 54 Horner coefficients (level-major, 9 per level), origin, t0 xyz, n0 xyz
ORIGIN, FRAME_T, FRAME_N = 54, 55, 58


class Geometry3DLayout(NamedTuple):
    """Offsets into the flat table ``F`` and the scalars of a 3-D tube's projection."""

    rows: int  # (N + 2) x ROW piece rows
    knots: int  # N + 1 knots [m]
    n_knots: int
    samples: int  # n_samples x 3, row by row [m]
    sample_s: int  # n_samples arc lengths [m]
    n_samples: int
    cells: int  # per cell the first of its runs (as floats), n_cells + 1 entries
    runs: int  # (first, end) sample index pairs
    width_breaks: int  # sampled width: n_breaks breaks [m], then (n_breaks - 1) x 8 rows
    n_breaks: int
    x0: float  # seed grid origin [m], 1 / cell edge [1/m], cells per axis
    y0: float
    z0: float
    inv: float
    nx: int
    ny: int
    nz: int
    reach: float  # fallback search radius [m]
    step_tol: float  # Newton (tube.projection)
    step_max: float
    fprime_min: float
    denom_min: float
    fast_iter: int
    fallback_iter: int
    width_kind: int
    width_length: float
    width_r_t: float
    width_a: float
    width_b: float
    width_omega: float


_CACHE: weakref.WeakKeyDictionary[Any, tuple[FloatArray, Geometry3DLayout]] = (
    weakref.WeakKeyDictionary()
)


def tables_of3d(tube: Any) -> Any:
    """``tube.tables()`` of a three-dimensional tube (a ``tube.tables3d.TubeTables3D``); a
    clear error for a tube without."""
    from tube.tables3d import TubeTables3D

    get = getattr(tube, "tables", None)
    if not callable(get):
        raise ControllerError(
            f"impl=compiled in 3D needs a tube.Tube3D, or a tube whose tables() give its "
            f"tube.tables3d.TubeTables3D; got {type(tube).__name__}"
        )
    try:
        tables = get()
    except TubeError as exc:
        raise ControllerError(f"impl=compiled: tube {getattr(tube, 'name', '?')!r}: {exc}") from exc
    if not isinstance(tables, TubeTables3D):
        raise ControllerError(
            f"impl=compiled in 3D needs tables() to give a tube.tables3d.TubeTables3D; "
            f"{type(tube).__name__}'s gave a {type(tables).__name__}"
        )
    return tables


def tube_tables3d(tube: Any) -> tuple[FloatArray, Geometry3DLayout]:
    """(F, T) of a three-dimensional tube's projection (``Tube3D.tables``), cached per tube;
    the kernel cache is checked first (``check_cache``: no kernel runs without these)."""
    check_cache()
    try:
        return _CACHE[tube]
    except (KeyError, TypeError):
        pass
    proj = tables_of3d(tube).projection
    curve, width = proj.curve, proj.width
    rows = np.column_stack([curve.columns.T, curve.frame_t.T, curve.frame_n.T])
    grid, cells, runs = seed_runs(np.asarray(proj.samples), proj.reach)
    parts = {
        "rows": rows,
        "knots": np.asarray(curve.knots),
        "samples": np.asarray(proj.samples),
        "sample_s": np.asarray(proj.sample_s),
        "cells": cells,
        "runs": runs,
        "width_breaks": np.concatenate([width.breaks, width.pieces.ravel()]),
    }
    F, offsets = pack(parts)
    x0, y0, z0, inv, nx, ny, nz = grid
    T = Geometry3DLayout(
        **offsets,
        n_knots=len(curve.knots),
        n_samples=len(proj.samples),
        n_breaks=len(width.breaks),
        x0=x0,
        y0=y0,
        z0=z0,
        inv=inv,
        nx=nx,
        ny=ny,
        nz=nz,
        reach=proj.reach,
        step_tol=proj.step_tol,
        step_max=proj.step_max,
        fprime_min=proj.fprime_min,
        denom_min=proj.denom_min,
        fast_iter=proj.fast_iter,
        fallback_iter=proj.fallback_iter,
        width_kind=KIND[width.kind],
        width_length=width.length,
        width_r_t=width.r_t,
        width_a=width.a,
        width_b=width.b,
        width_omega=width.omega,
    )
    _CACHE[tube] = (F, T)
    return F, T


@njit(cache=True, inline="always")
def section(F: FloatArray, T: Geometry3DLayout, s: float) -> tuple[float, float]:
    """r_t and dr_t/ds at s, as the profile's vectorized ``section`` computes them."""
    r, dr = 0.0, 0.0
    if T.width_kind == CONSTANT:
        r = T.width_r_t
    elif T.width_kind == COSINE:  # r_t = a + b cos(omega s) on [0, L], a + b beyond
        r = T.width_r_t
        if 0.0 <= s <= T.width_length:
            arg = T.width_omega * s
            r = T.width_a + T.width_b * math.cos(arg)
            dr = (-T.width_b * T.width_omega) * math.sin(arg)
    else:  # sampled: PCHIP pieces held beyond the ends, summed as scipy's PPoly does
        length, nb, o = T.width_length, T.n_breaks, T.width_breaks
        sc = min(max(s, 0.0), length)
        k = min(bisect_right(F, o, nb, sc), nb - 1) - 1
        c = o + nb + 8 * k + 4  # r_t: c3 c2 c1 c0
        t = sc - F[o + k]
        t2 = t * t
        r = (((0.0 + F[c + 3]) + F[c + 2] * t) + F[c + 1] * t2) + F[c] * (t2 * t)
        if 0.0 <= s <= length:
            dr = ((0.0 + F[c + 2]) + F[c + 1] * t * 2.0) + F[c] * t2 * 3.0
    return r, dr


@njit(cache=True, inline="always")
def piece(F: FloatArray, T: Geometry3DLayout, s: float) -> int:
    """Offset in F of the piece row of arc length s [m] (``Curve3D.rows``: searchsorted right)."""
    return T.rows + ROW * bisect_right(F, T.knots, T.n_knots, s)


@njit(cache=True, inline="always")
def curve_at(F: FloatArray, k: int, tau: float) -> tuple[float, ...]:
    """c, c', c'' (x, y, z each) and the chord direction w of the piece at offset k, at
    tau = s - s_k: ``tube.curve3d._horner`` on one column (a 12-tuple)."""
    cx, cy, cz = F[k] * tau, F[k + 1] * tau, F[k + 2] * tau
    dx, dy, dz = F[k + 3] * tau, F[k + 4] * tau, F[k + 5] * tau
    ex, ey, ez = F[k + 6] * tau, F[k + 7] * tau, F[k + 8] * tau
    for level in range(1, 5):
        o = k + 9 * level
        cx, cy, cz = cx + F[o], cy + F[o + 1], cz + F[o + 2]
        dx, dy, dz = dx + F[o + 3], dy + F[o + 4], dz + F[o + 5]
        ex, ey, ez = ex + F[o + 6], ey + F[o + 7], ez + F[o + 8]
        if level < 4:
            cx, cy, cz = cx * tau, cy * tau, cz * tau
            dx, dy, dz = dx * tau, dy * tau, dz * tau
            ex, ey, ez = ex * tau, ey * tau, ez * tau
    wx, wy, wz = cx, cy, cz
    o = k + 45
    cx, cy, cz = cx * tau + F[o], cy * tau + F[o + 1], cz * tau + F[o + 2]
    dx, dy, dz = dx * tau + F[o + 3], dy * tau + F[o + 4], dz * tau + F[o + 5]
    ex, ey, ez = ex * tau + F[o + 6], ey * tau + F[o + 7], ez * tau + F[o + 8]
    return cx, cy, cz, dx, dy, dz, ex, ey, ez, wx, wy, wz


@njit(cache=True, inline="always")
def _clip_below(x: float, lo: float) -> float:
    """``np.maximum(x, lo)`` (NaN stays NaN)."""
    return x if (x > lo or x != x) else lo


@njit(cache=True)
def newton(
    F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float, s: float, iters: int
) -> tuple[float, bool]:
    """Step 2 from seed s: (root, converged), as ``Projector3D.newton`` for one point."""
    converged = False
    for _ in range(iters):
        k = piece(F, T, s)
        c = curve_at(F, k, s - F[k + ORIGIN])
        ex, ey, ez = c[0] - px, c[1] - py, c[2] - pz
        fp = (c[3] * c[3] + c[4] * c[4] + c[5] * c[5]) + (ex * c[6] + ey * c[7] + ez * c[8])
        h = -(ex * c[3] + ey * c[4] + ez * c[5]) / _clip_below(fp, T.fprime_min)
        bound = T.step_max + (abs(ex) + abs(ey) + abs(ez))
        h = min(h, bound)
        h = max(h, -bound)
        s += h
        if abs(h) < T.step_tol:
            converged = True
            break
    return s, converged


@njit(cache=True)
def margin(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float, s: float) -> float:
    """d_t = r_t(s) - |p - c(s)| [m] (``Projector3D.margin``)."""
    k = piece(F, T, s)
    c = curve_at(F, k, s - F[k + ORIGIN])
    ex, ey, ez = px - c[0], py - c[1], pz - c[2]
    return section(F, T, s)[0] - math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True, inline="always")
def _d2(F: FloatArray, o: int, px: float, py: float, pz: float) -> float:
    ux, uy, uz = F[o] - px, F[o + 1] - py, F[o + 2] - pz
    return ux * ux + uy * uy + uz * uz


@njit(cache=True)
def nearest_all(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float) -> int:
    """The nearest sample of all (the first on ties), by a scan."""
    best, best_d2 = 0, np.inf
    for j in range(T.n_samples):
        d2 = _d2(F, T.samples + 3 * j, px, py, pz)
        if d2 < best_d2:
            best, best_d2 = j, d2
    return best


@njit(cache=True, inline="always")
def nearest(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float) -> int:
    """Step 1: the nearest sample (the KD-tree's query), through the seed grid's runs."""
    gu, gv, gw = (px - T.x0) * T.inv, (py - T.y0) * T.inv, (pz - T.z0) * T.inv
    a = b = 0
    if 0.0 <= gu < T.nx and 0.0 <= gv < T.ny and 0.0 <= gw < T.nz:
        c = T.cells + (int(gw) * T.ny + int(gv)) * T.nx + int(gu)
        a, b = int(F[c]), int(F[c + 1])
    best = 0
    if a == b:  # off the grid, or no point of the cell has a sample within reach
        best = nearest_all(F, T, px, py, pz)
    else:
        best_d2 = np.inf
        for r in range(a, b):
            o = T.runs + 2 * r
            for j in range(int(F[o]), int(F[o + 1])):
                d2 = _d2(F, T.samples + 3 * j, px, py, pz)
                if d2 < best_d2:
                    best, best_d2 = j, d2
    return best


@njit(cache=True)
def fallback(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float) -> float:
    """Step 4: the root of largest d_t (lowest s on ties) over Newton from the nearest
    sample of each run of consecutive samples within reach (the first on ties); none
    within reach: Newton from the nearest sample of all."""
    n = T.n_samples
    r2 = T.reach * T.reach
    best_s, best_d, found = 0.0, 0.0, False
    run_best, run_dist, in_run = 0, 0.0, False
    for j in range(n + 1):
        d2 = np.inf
        if j < n:
            d2 = _d2(F, T.samples + 3 * j, px, py, pz)
        if d2 <= r2:  # within reach: extend the current run
            dist = math.sqrt(d2)  # the KD-tree's distances order the run
            if not in_run or dist < run_dist:
                run_best, run_dist = j, dist
            in_run = True
        elif in_run:  # a run ended: Newton from its nearest sample
            s = newton(F, T, px, py, pz, F[T.sample_s + run_best], T.fallback_iter)[0]
            d = margin(F, T, px, py, pz, s)
            if not found or d > best_d or (d == best_d and s < best_s):
                best_s, best_d = s, d
            found, in_run = True, False
    if not found:
        j = nearest_all(F, T, px, py, pz)
        best_s = newton(F, T, px, py, pz, F[T.sample_s + j], T.fallback_iter)[0]
    return best_s


@njit(cache=True, inline="always")
def foot_point(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float) -> float:
    """Steps 1-4: s(p) [m] (``Projector3D.foot_points`` of one point)."""
    seed = F[T.sample_s + nearest(F, T, px, py, pz)]
    s, conv = newton(F, T, px, py, pz, seed, T.fast_iter)
    if not (conv and margin(F, T, px, py, pz, s) >= 0.0):
        s = fallback(F, T, px, py, pz)
    return s


@njit(cache=True, inline="always")
def assemble(F: FloatArray, T: Geometry3DLayout, px: float, py: float, pz: float, s: float) -> Any:
    """The frame of p at foot point s, a 28-tuple in Frame3D order (``Projector3D.assemble``)."""
    k = piece(F, T, s)
    c = curve_at(F, k, s - F[k + ORIGIN])
    dx, dy, dz, ddx, ddy, ddz, wx, wy, wz = c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]
    sp = math.sqrt(dx * dx + dy * dy + dz * dz)
    tx, ty, tz = dx / sp, dy / sp, dz / sp
    # n1: one double reflection from the piece's origin frame (tube.rmf.reflect_twice)
    t0x, t0y, t0z = F[k + FRAME_T], F[k + FRAME_T + 1], F[k + FRAME_T + 2]
    r0x, r0y, r0z = F[k + FRAME_N], F[k + FRAME_N + 1], F[k + FRAME_N + 2]
    f1 = 2.0 / (wx * wx + wy * wy + wz * wz)
    g = f1 * (wx * r0x + wy * r0y + wz * r0z)
    rlx, rly, rlz = r0x - g * wx, r0y - g * wy, r0z - g * wz
    g = f1 * (wx * t0x + wy * t0y + wz * t0z)
    vx, vy, vz = tx - (t0x - g * wx), ty - (t0y - g * wy), tz - (t0z - g * wz)
    c2 = vx * vx + vy * vy + vz * vz
    f2 = 2.0 / c2 if c2 > 0.0 else 0.0
    g = f2 * (vx * rlx + vy * rly + vz * rlz)
    n1x, n1y, n1z = rlx - g * vx, rly - g * vy, rlz - g * vz
    n2x, n2y, n2z = ty * n1z - tz * n1y, tz * n1x - tx * n1z, tx * n1y - ty * n1x
    ex, ey, ez = px - c[0], py - c[1], pz - c[2]
    rho = math.sqrt(ex * ex + ey * ey + ez * ez)
    ux = uy = uz = 0.0
    ax, ay, az = n1x, n1y, n1z  # on the centre line -n1 stands for u in grad d_t
    if rho != 0.0:
        ux, uy, uz = ex / rho, ey / rho, ez / rho
        ax, ay, az = ux, uy, uz
    r, dr = section(F, T, s)
    fp = (dx * dx + dy * dy + dz * dz) - (ex * ddx + ey * ddy + ez * ddz)
    w = dr / _clip_below(fp, T.denom_min)
    kx, ky, kz = dy * ddz - dz * ddy, dz * ddx - dx * ddz, dx * ddy - dy * ddx
    kappa = math.sqrt(kx * kx + ky * ky + kz * kz) / math.pow(sp, 3.0)
    return (
        s, tx, ty, tz, n1x, n1y, n1z, n2x, n2y, n2z,
        ex * n1x + ey * n1y + ez * n1z, ex * n2x + ey * n2y + ez * n2z, rho, kappa,
        ddx, ddy, ddz, r, c[0], c[1], c[2], r - rho,
        w * dx - ax, w * dy - ay, w * dz - az, ux, uy, uz,
    )  # fmt: skip


@njit(cache=True)
def frame_one(F: FloatArray, T: Geometry3DLayout, x: float, y: float, z: float) -> Any:
    """The frame of point (x, y, z) [m] (a 28-tuple), as ``Tube3D.project_one``."""
    return assemble(F, T, x, y, z, foot_point(F, T, x, y, z))


@njit(cache=True)
def frames(F: FloatArray, T: Geometry3DLayout, positions: FloatArray, out: FloatArray) -> None:
    """Frames of every row of ``positions`` (M, 3) into ``out`` (M, 28), one
    :func:`frame_one` call each (a call, not a second inlined copy: compile time)."""
    for i in range(len(positions)):
        fp = frame_one(F, T, positions[i, 0], positions[i, 1], positions[i, 2])
        for c in range(FIELDS):
            out[i, c] = fp[c]


def project(tube: Any, points: FloatArray) -> Frame3D:
    """``tube.project(points)`` (M, 3) [m] by the compiled kernel: a ``Frame3D`` (within
    1e-12 of the python one, tested), for the runner's per-step frames of a compiled run."""
    F, T = tube_tables3d(tube)
    pts = np.ascontiguousarray(points, dtype=float)
    out = np.empty((len(pts), FIELDS))
    frames(F, T, pts, out)
    return frame_of(out)


def frame_of(out: FloatArray) -> Frame3D:
    """The ``Frame3D`` of frames (M, 28) in its field order (``frames``' output)."""
    col = out.T.copy()

    def vec(i: int, n: int = 3) -> FloatArray:
        return np.ascontiguousarray(col[i : i + n].T)

    return Frame3D(
        s=col[S], t=vec(TX), n1=vec(N1X), n2=vec(N2X), offset=vec(OFF1, 2), rho=col[RHO],
        kappa=col[KAPPA], c2=vec(C2X), r_t=col[RT], m=vec(MX), d_t=col[DT],
        grad_d_t=vec(GX), u=vec(UX),
    )  # fmt: skip
