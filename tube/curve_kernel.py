"""``Curve.eval`` and ``Curve.frame`` in compiled code (numba), for large batches of s.

The numpy path gathers each point's 30 coefficients (a strided gather, the larger part of
its time) and runs Horner a whole array at a time; :func:`evaluate` runs, per point, the
same piece lookup (``searchsorted`` of the knots, "right", as ``Curve.rows``) and the
same Horner steps in the same order (``tube.curve.horner``), and :func:`frame` the same
speed (hypot), tangent, normal and curvature (pow(speed, 3)) as ``Curve.frame``: the same
bits, in the same array layouts (METHODS.md 2.1). ``Curve`` calls them from
``curve.COMPILED_POINTS`` points on when numba can be imported; tests/test_tube_kernels.py
holds them to the numpy path. Cached on disk as ``tube.seed_grid`` (``make kernels``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@njit(cache=True, error_model="numpy")
def _evaluate(
    s: FloatArray,
    knots: FloatArray,
    origin: FloatArray,
    coef: FloatArray,
    p: FloatArray,
    d: FloatArray,
    dd: FloatArray,
    frame: bool,
    t: FloatArray,
    n: FloatArray,
    kappa: FloatArray,
) -> None:
    nk = len(knots)
    k = 0
    for i in range(len(s)):
        si = s[i]
        # searchsorted(knots, si, "right"): the last piece, the next, or by bisection
        if not ((k == 0 or knots[k - 1] <= si) and (k == nk or si < knots[k])):
            if k < nk and knots[k] <= si and (k + 1 == nk or si < knots[k + 1]):
                k += 1
            else:
                lo, hi = 0, nk
                while lo < hi:
                    mid = (lo + hi) // 2
                    if knots[mid] <= si:
                        lo = mid + 1
                    else:
                        hi = mid
                k = lo
        tau = si - origin[k]
        px = coef[k, 0] * tau + coef[k, 2]
        py = coef[k, 1] * tau + coef[k, 3]
        for j in range(4, 12, 2):
            px = px * tau + coef[k, j]
            py = py * tau + coef[k, j + 1]
        dx = coef[k, 12] * tau + coef[k, 14]
        dy = coef[k, 13] * tau + coef[k, 15]
        for j in range(16, 22, 2):
            dx = dx * tau + coef[k, j]
            dy = dy * tau + coef[k, j + 1]
        ddx = coef[k, 22] * tau + coef[k, 24]
        ddy = coef[k, 23] * tau + coef[k, 25]
        for j in range(26, 30, 2):
            ddx = ddx * tau + coef[k, j]
            ddy = ddy * tau + coef[k, j + 1]
        p[0, i], p[1, i] = px, py
        if frame:
            speed = math.hypot(dx, dy)
            tx, ty = dx / speed, dy / speed
            t[0, i], t[1, i] = tx, ty
            n[i, 0], n[i, 1] = -ty, tx
            kappa[i] = (dx * ddy - dy * ddx) / math.pow(speed, 3.0)
        else:
            d[0, i], d[1, i] = dx, dy
            dd[0, i], dd[1, i] = ddx, ddy


def evaluate(
    s: FloatArray, knots: FloatArray, origin: FloatArray, coef: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """c(s), dc/ds, d2c/ds2 (each (M, 2), the transposes of (2, M) arrays, as
    ``Curve.eval``) at s (M,), for knots s_0..s_N, piece origins (N + 2,) and the pieces'
    coefficients (N + 2, 30) in ``_quintic_rows`` order."""
    m = len(s)
    p, d, dd = np.empty((2, m)), np.empty((2, m)), np.empty((2, m))
    empty = np.empty((0, 0))
    _evaluate(s, knots, origin, coef, p, d, dd, False, empty, empty, np.empty(0))
    return p.T, d.T, dd.T


def frame(
    s: FloatArray, knots: FloatArray, origin: FloatArray, coef: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``Curve.frame`` at s (M,): c(s), t_c ((M, 2), transposes of (2, M) arrays), n_c
    ((M, 2), C order) and kappa (M,); the arguments as :func:`evaluate`'s."""
    m = len(s)
    p, t, n, kappa = np.empty((2, m)), np.empty((2, m)), np.empty((m, 2)), np.empty(m)
    empty = np.empty((0, 0))
    _evaluate(s, knots, origin, coef, p, empty, empty, True, t, n, kappa)
    return p.T, t.T, n, kappa


if __name__ == "__main__":  # compile (or load) the kernels: `make kernels`
    line = np.linspace(0.0, 1.0, 4)
    rows = np.zeros((3, 30))
    rows[:, 20] = 1.0
    frame(line, np.array([0.0, 1.0]), np.zeros(3), rows)
    evaluate(line, np.array([0.0, 1.0]), np.zeros(3), rows)
