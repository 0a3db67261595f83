"""The seed grid of the compiled 3-D foot point (``geometry3d``, step 1), built with numpy.

A grid of cubic cells over the curve samples lists, per cell, the runs of sample indices
that can be nearest to some point of the cell, so that the kernel's nearest sample is
the python path's KD-tree answer exactly (METHODS.md 4.6).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

CELL_MIN = 0.4  # the seed grid's smallest cell edge [m]
CELLS_MAX = 2_000_000  # its most cells (the edge grows beyond)


def seed_runs(
    samples: FloatArray, reach: float
) -> tuple[tuple[float, float, float, float, int, int, int], FloatArray, FloatArray]:
    """The seed grid of step 1 (module docstring): ((x0, y0, z0, inv, nx, ny, nz), cells,
    runs). cells (n_cells + 1,): cell c's runs are runs[2 cells[c] : 2 cells[c + 1]]
    (none: scan every sample); runs: (first, end) pairs of sample indices, in index order.
    Cell c = (k z * ny + k y) * nx + k x."""
    from scipy.spatial import cKDTree

    lo = samples.min(axis=0) - reach
    span = samples.max(axis=0) + reach - lo
    edge = max(CELL_MIN, float(np.prod(span) / CELLS_MAX) ** (1.0 / 3.0))
    n = np.maximum(1, np.ceil(span / edge).astype(int))
    k = np.indices(n[::-1]).reshape(3, -1)[::-1].T  # (kx, ky, kz), cell order
    centre = lo + edge * k + 0.5 * edge
    half = 0.5 * math.sqrt(3.0) * edge
    tree = cKDTree(samples)
    d0 = tree.query(centre)[0]
    near = np.flatnonzero(d0 - half <= reach)  # some point of the cell may be within reach
    radius = d0[near] + 2.0 * half + 1e-9  # (rounding: keep the boundary)
    pairs = cKDTree(centre[near]).sparse_distance_matrix(
        tree, float(radius.max(initial=0.0)), output_type="ndarray"
    )
    owner, idx = pairs["i"].astype(np.intp), pairs["j"].astype(np.intp)
    keep = pairs["v"] <= radius[owner]
    owner, idx = owner[keep], idx[keep]
    order = np.lexsort((idx, owner))
    owner, idx = owner[order], idx[order]
    start = np.ones(len(idx), dtype=bool)
    start[1:] = (owner[1:] != owner[:-1]) | (idx[1:] - idx[:-1] != 1)
    first = np.flatnonzero(start)
    end = np.append(first[1:], len(idx))
    runs = np.column_stack((idx[first], idx[end - 1] + 1)).astype(float)
    per_cell = np.bincount(near[owner[first]], minlength=int(np.prod(n)))
    cells = np.concatenate(([0], np.cumsum(per_cell))).astype(float)
    grid = (float(lo[0]), float(lo[1]), float(lo[2]), 1.0 / edge, int(n[0]), int(n[1]), int(n[2]))
    return grid, cells, runs.ravel()
