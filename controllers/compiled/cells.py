"""Neighbour sets and the closest pair inside compiled code: a uniform cell list (numba).

``controllers.find_neighbours`` asks scipy's KD-tree, which compiled code cannot call.
Here the robots are binned into square cells of side h >= R (1 + 2^-20) over their
bounding box (a counting sort by cell, robots in index order within a cell), and robot i
looks at the 3 x 3 cells around its own: any robot within R of it lies there, since two
coordinates less than R apart fall in cells at most one apart (the margin 2^-20 R covers
the rounding of (x - x0) / h for boxes up to ~1e9 R across). A pair is a neighbour pair
when dx^2 + dy^2 <= R^2, dx = x_i - x_j (on a three-dimensional tube dx^2 + dy^2 + dz^2,
the cells still over x and y: two robots within R are within R in x and y): the
KD-tree's own arithmetic for p = 2 (its squared distance summed from 0 in coordinate
order, compared with R * R), so the sets
are those of ``find_neighbours``, pairs at distance exactly R included (tested on random
states, on cell borders and at distance R). Rows come out in the CSR layout of
``controllers.Neighbours`` (both directions, each row in increasing index order).

A box with more cells than ``4 M + 64`` takes larger cells (still >= R): memory and the
build stay O(M). :func:`closest_pair` finds the smallest squared distance from the same
cells, doubling h until some pair lies within h (then no closer pair can lie farther
than one cell apart, the margin again covering rounding), each pair of adjacent cells
visited once; it is the same value as the all-pairs minimum of
``bench.sim.metrics.min_pair_distance``, whose pairs have the same dx^2 + dy^2.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
MARGIN = 1.0 + 2.0**-20  # cell side over the radius (module docstring)


def cell_capacity(robots: int) -> int:
    """Cells a grid of ``robots`` robots may use (its ``start`` array has one more)."""
    return 4 * robots + 64


@njit(cache=True, inline="always")
def squared(pos: FloatArray, i: int, j: int) -> float:
    """|p_i - p_j|^2 summed in coordinate order (the KD-tree's), of rows of 2 or 3."""
    dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
    d2 = dx * dx + dy * dy
    if pos.shape[1] == 3:
        dz = pos[i, 2] - pos[j, 2]
        d2 += dz * dz
    return d2


@njit(cache=True, inline="always")
def bin_robots(
    pos: FloatArray, n: int, h: float, start: IntArray, order: IntArray, cell: IntArray
) -> tuple[float, float, float, int, int]:
    """Bin the first n robots (finite positions) into cells of side >= h: ``order`` lists
    the robots cell by cell (index order within a cell), cell c holding
    order[start[c]:start[c + 1]]; ``cell`` is each robot's cell. Returns (x0, y0, side,
    nx, ny)."""
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    if n == 0:
        x0 = y0 = x1 = y1 = 0.0
    for i in range(n):
        x0, x1 = min(x0, pos[i, 0]), max(x1, pos[i, 0])
        y0, y1 = min(y0, pos[i, 1]), max(y1, pos[i, 1])
    cap = len(start) - 1
    side = h
    nx = ny = 1
    while side < np.inf:  # the cell counts in floats first: a wide box never overflows int
        fx, fy = (x1 - x0) / side, (y1 - y0) / side
        if (fx + 1.0) * (fy + 1.0) <= cap:  # >= nx * ny below
            nx, ny = int(fx) + 1, int(fy) + 1
            break
        side *= 1.5
    cells = nx * ny
    for c in range(cells + 1):
        start[c] = 0
    for i in range(n):
        c = int((pos[i, 1] - y0) / side) * nx + int((pos[i, 0] - x0) / side)
        cell[i] = c
        start[c + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    for c in range(cells, 0, -1):  # fill from each cell's start: shift the ends down
        start[c] = start[c - 1]
    for i in range(n):
        c = cell[i]
        order[start[c + 1]] = i
        start[c + 1] += 1
    start[0] = 0
    return x0, y0, side, nx, ny


@njit(cache=True)
def neighbours(
    pos: FloatArray,
    n: int,
    radius: float,
    start: IntArray,
    order: IntArray,
    cell: IntArray,
    indptr: IntArray,
    indices: IntArray,
) -> int:
    """The neighbour sets (|p_i - p_j| <= radius) of the first n robots into the CSR
    ``indptr`` (n + 1), ``indices``; returns the entries written, or minus the entries
    needed when ``indices`` is too short (nothing usable is written then)."""
    _, _, side, nx, ny = bin_robots(pos, n, radius * MARGIN, start, order, cell)
    r2 = radius * radius
    cap = len(indices)
    w = 0
    indptr[0] = 0
    for i in range(n):
        cx, cy = cell[i] % nx, cell[i] // nx
        row = w
        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = gy * nx + gx
                for q in range(start[c], start[c + 1]):
                    j = order[q]
                    if j != i and squared(pos, i, j) <= r2:
                        if w < cap:
                            indices[w] = j
                        w += 1
        if w <= cap:  # the row in increasing index order (insertion sort: rows are short)
            for a in range(row + 1, w):
                j = indices[a]
                b = a - 1
                while b >= row and indices[b] > j:
                    indices[b + 1] = indices[b]
                    b -= 1
                indices[b + 1] = j
        indptr[i + 1] = w
    return w if w <= cap else -w


@njit(cache=True, inline="always")
def _pairs_min(
    pos: FloatArray, start: IntArray, order: IntArray, a: int, b: int, best: float
) -> float:
    """min(best, the smallest squared distance of a robot of cell a and one of cell b > a)."""
    for p in range(start[a], start[a + 1]):
        i = order[p]
        for q in range(start[b], start[b + 1]):
            d2 = squared(pos, i, order[q])
            if d2 < best:
                best = d2
    return best


@njit(cache=True)
def closest_pair(
    pos: FloatArray, n: int, h: float, start: IntArray, order: IntArray, cell: IntArray
) -> float:
    """The smallest squared distance over pairs of the first n robots (inf below two).

    h > 0: the first cell side to try (any value gives the same result; one near the
    closest distance saves passes). Each pair of robots in one cell or in two adjacent
    cells is visited once (the cell's own pairs and its four forward neighbours); the
    squares of dx and -dx are equal, so the minimum is that of every such pair."""
    best = np.inf
    side = h if h > 0.0 else 1.0
    while n >= 2:
        _, _, side, nx, ny = bin_robots(pos, n, side, start, order, cell)
        for cy in range(ny):
            for cx in range(nx):
                c = cy * nx + cx
                for p in range(start[c], start[c + 1]):  # pairs within the cell
                    i = order[p]
                    for q in range(p + 1, start[c + 1]):
                        d2 = squared(pos, i, order[q])
                        if d2 < best:
                            best = d2
                if cx + 1 < nx:
                    best = _pairs_min(pos, start, order, c, c + 1, best)
                if cy + 1 < ny:
                    if cx > 0:
                        best = _pairs_min(pos, start, order, c, c + nx - 1, best)
                    best = _pairs_min(pos, start, order, c, c + nx, best)
                    if cx + 1 < nx:
                        best = _pairs_min(pos, start, order, c, c + nx + 1, best)
        if best * (MARGIN * MARGIN) <= side * side or (nx == 1 and ny == 1):
            break
        best = np.inf
        side *= 2.0
    return best
