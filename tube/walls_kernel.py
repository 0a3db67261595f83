"""The walls' pieces and ``distance_near`` table (``tube.walls``) in compiled code (numba).

:func:`hermite_pieces` writes the cubic Hermite pieces through the wall samples (a3, a2,
a1, a0 per axis, each numpy's expression) in one pass instead of a dozen array passes and
an ``hstack``.

``Walls._build_near`` gathers the non-empty pieces of both walls and rewrites each cubic
in u = s - s_j (b3 = a3 / h^3, b2 = a2 / h^2, b1 = a1 / h), a dozen whole-array passes;
:func:`near_table` writes the same (9, 2K) table in one pass per piece, each entry the
same expression (h^3 as pow(h, 3), h^2 as h h, as numpy's power) and so the same bits
(METHODS.md 2.5). ``Walls`` calls it from
``walls.COMPILED_PIECES`` pieces on when numba can be imported; tests/test_tube_kernels.py
holds it to the numpy path. Cached on disk as ``tube.seed_grid`` (``make kernels``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@njit(cache=True, error_model="numpy")
def _fill(
    pieces: FloatArray, h: FloatArray, s: FloatArray, both: NDArray[np.intp], rows: FloatArray
) -> None:
    for c in range(len(both)):
        j = both[c]
        hb = h[j]
        h2, h3 = hb * hb, math.pow(hb, 3.0)
        for axis in range(2):
            rows[c, axis] = pieces[j, axis] / h3  # b3
            rows[c, 2 + axis] = pieces[j, 2 + axis] / h2  # b2
            rows[c, 4 + axis] = pieces[j, 4 + axis] / hb  # b1
            rows[c, 6 + axis] = pieces[j, 6 + axis]  # b0 = a0
        rows[c, 8] = s[j]


@njit(cache=True, error_model="numpy")
def _hermite(w: FloatArray, dw: FloatArray, h: FloatArray, pieces: FloatArray) -> None:
    for j in range(len(h)):
        hj = h[j]
        for axis in range(2):
            w0, w1, d0, d1 = w[j, axis], w[j + 1, axis], dw[j, axis], dw[j + 1, axis]
            pieces[j, axis] = 2.0 * (w0 - w1) + hj * (d0 + d1)  # a3
            pieces[j, 2 + axis] = 3.0 * (w1 - w0) - hj * (2.0 * d0 + d1)  # a2
            pieces[j, 4 + axis] = hj * d0  # a1
            pieces[j, 6 + axis] = w0  # a0


def hermite_pieces(w: FloatArray, dw: FloatArray, h: FloatArray) -> FloatArray:
    """``Walls``' cubic Hermite pieces (N - 1, 8) (a3x a3y a2x a2y a1x a1y a0x a0y) through
    the samples w (N, 2) with derivatives dw (N, 2), h (N - 1,) apart [m]."""
    pieces = np.empty((len(h), 8))
    _hermite(
        np.ascontiguousarray(w, dtype=np.float64),
        np.ascontiguousarray(dw, dtype=np.float64),
        np.ascontiguousarray(h, dtype=np.float64),
        pieces,
    )
    return pieces


def near_table(
    pieces: FloatArray, h: FloatArray, s: FloatArray, both: NDArray[np.intp]
) -> FloatArray:
    """The (9, 2K) table of ``Walls._build_near`` for the pieces ``both`` (2K,) of the
    Hermite pieces (N - 1, 8) (a3x a3y a2x a2y a1x a1y a0x a0y), their lengths h (N - 1,)
    and starts s (N,) [m]. Written piece by piece into a (2K, 9) array and returned as its
    transpose (a view): one piece's 9 entries are one contiguous row, as the compiled near
    search reads them; the values are those of the (9, 2K) layout."""
    rows = np.empty((len(both), 9))
    _fill(
        np.ascontiguousarray(pieces),
        np.ascontiguousarray(h),
        np.ascontiguousarray(s),
        np.ascontiguousarray(both, dtype=np.intp),
        rows,
    )
    return rows.T


if __name__ == "__main__":  # compile (or load) the kernel: `make kernels`
    near_table(np.ones((3, 8)), np.ones(3), np.arange(4.0), np.arange(3))
    hermite_pieces(np.ones((3, 2)), np.ones((3, 2)), np.ones(2))
