"""Assumption 1's crossing check (``tube.validate``) in compiled code (numba): is there any?

``validate._check_crossings`` takes every pair of segments whose midpoints lie within
1.0001 times the longest segment (KD-tree pairs), drops a segment's own neighbours on its
polyline and tests the rest for a proper crossing with signs to a relative tolerance.
:func:`any_crossing` answers only whether such a crossing exists: the same pairs and more
(those of segments in neighbouring buckets of a grid with sides of at least that radius;
a pair farther apart cannot cross, since crossing segments have midpoints within half
their summed lengths) under the same test, each orientation the same expression as
numpy's, so the same answer. ``validate`` runs it first from ``validate.COMPILED_SEGMENTS``
segments on, when numba can be imported, and the numpy check (which names the place) only
if it finds a crossing (METHODS.md 2.7). tests/test_tube_kernels.py holds it to the numpy
check; cached on disk as ``tube.seed_grid`` (``make kernels``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@njit(cache=True, error_model="numpy")
def _orient(px: float, py: float, qx: float, qy: float, rx: float, ry: float) -> float:
    return (qx - px) * (ry - py) - (qy - py) * (rx - px)


@njit(cache=True, error_model="numpy")
def _sign(o: float, tol: float) -> int:
    return 1 if o > tol else (-1 if o < -tol else 0)


@njit(cache=True, error_model="numpy")
def _any(
    a: FloatArray,
    b: FloatArray,
    line: NDArray[np.int64],
    seg: NDArray[np.int64],
    length: FloatArray,
    radius: float,
    side: float,
) -> bool:
    n = len(a)
    mx, my = np.empty(n), np.empty(n)
    for i in range(n):
        mx[i] = 0.5 * (a[i, 0] + b[i, 0])
        my[i] = 0.5 * (a[i, 1] + b[i, 1])
    x0, y0 = mx.min(), my.min()
    nbx = int((mx.max() - x0) / side) + 1
    nby = int((my.max() - y0) / side) + 1
    key = np.empty(n, dtype=np.int64)
    start = np.zeros(nbx * nby + 1, dtype=np.int64)
    for i in range(n):  # a counting sort of the segments by bucket
        ix = min(int((mx[i] - x0) / side), nbx - 1)
        iy = min(int((my[i] - y0) / side), nby - 1)
        key[i] = iy * nbx + ix
        start[key[i] + 1] += 1
    for k in range(nbx * nby):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    r2 = radius * radius * (1.0 + 1e-9)
    for i in range(n):
        ix, iy = key[i] % nbx, key[i] // nbx
        for by in range(max(iy - 1, 0), min(iy + 1, nby - 1) + 1):
            lo = by * nbx + max(ix - 1, 0)
            hi = by * nbx + min(ix + 1, nbx - 1)
            for q in range(start[lo], start[hi + 1]):
                j = order[q]
                if j <= i:
                    continue
                dx, dy = mx[i] - mx[j], my[i] - my[j]
                if dx * dx + dy * dy > r2:
                    continue
                if line[i] == line[j] and abs(seg[i] - seg[j]) <= 1:
                    continue
                tol = 1e-9 * length[i] * length[j]
                ax, ay, bx, by_ = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
                cx, cy, ex, ey = a[j, 0], a[j, 1], b[j, 0], b[j, 1]
                s1 = _sign(_orient(ax, ay, bx, by_, cx, cy), tol)
                s2 = _sign(_orient(ax, ay, bx, by_, ex, ey), tol)
                s3 = _sign(_orient(cx, cy, ex, ey, ax, ay), tol)
                s4 = _sign(_orient(cx, cy, ex, ey, bx, by_), tol)
                if s1 * s2 < 0 and s3 * s4 < 0:
                    return True
    return False


def any_crossing(
    a: FloatArray,
    b: FloatArray,
    line: NDArray[np.int64],
    seg: NDArray[np.int64],
    length: FloatArray,
    radius: float,
) -> bool:
    """Whether two of the segments a -> b ((S, 2) each; polyline ``line``, index ``seg``,
    ``length`` (S,)) whose midpoints lie within ``radius`` [m] cross properly (the test of
    ``validate._check_crossings``)."""
    if not len(a):
        return False
    span = np.ptp(0.5 * (a + b), axis=0)
    side = max(1.001 * radius, math.sqrt(float(span[0] * span[1]) / len(a)), 1e-9)
    while (span[0] / side + 1) * (span[1] / side + 1) > 4 * len(a) + 16:
        side *= 2.0  # no more buckets than about four a segment
    return bool(
        _any(
            np.ascontiguousarray(a, dtype=np.float64),
            np.ascontiguousarray(b, dtype=np.float64),
            np.ascontiguousarray(line, dtype=np.int64),
            np.ascontiguousarray(seg, dtype=np.int64),
            np.ascontiguousarray(length, dtype=np.float64),
            float(radius),
            float(side),
        )
    )


if __name__ == "__main__":  # compile (or load) the kernel: `make kernels`
    sq = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    any_crossing(sq[:-1], sq[1:], np.zeros(3, np.int64), np.arange(3), np.ones(3), 2.0)
