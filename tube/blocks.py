"""The seed grid's single blocks (``tube.projection``, step 1; METHODS.md 2.3).

A block of grid cells is *single* when the curve samples within reach of it form one run
of consecutive indices (one arc of the curve) with max|kappa| reach < 1 over the run. The
samples within radius of each block come as (block, sample) index pairs from the KD-trees
of the blocks and the samples in C (no Python list per block), a chunk of blocks at a
time; the same pairs as query_ball_point's. On a large grid a compiled bucket scan
(``tube.seed_grid.block_runs``) counts them, and a block with a sample within a relative
1e-9 of the radius is left to the KD-trees.

A block is *seedless* when no point of it can keep a root Newton found from its seed
(step 3 keeps one only with |lam| <= reach): no sample lies within the radius (reach +
SAMPLE_DS + the block's half diagonal) and neither straight extension beyond the
samples passes within it, so every point of the block is farther than reach from the
whole curve. Its cells' seed models are not computed (METHODS.md 2.3).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
Runs = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]

BLOCK_CHUNK = 1 << 14  # blocks per KD-tree of the single-block search


class BlockFlags(NamedTuple):
    """Per block of the seed grid, (by, bx) bool each (module docstring)."""

    single: NDArray[np.bool_]
    seedless: NDArray[np.bool_]


def single_blocks(
    grid: tuple[float, float, float, int, int],
    radius: float,
    reach: float,
    samples: FloatArray,
    kappa: FloatArray,
    tree: cKDTree,
    kernel: Any = None,
) -> BlockFlags:
    """The flags of the blocks of ``grid`` = (x0, y0, size, bx, by) [m]. single: the
    samples (n, 2) within ``radius`` [m] of the block's centre are one run and |kappa|
    (n,) reach < 1 over it; seedless: none is, and neither straight extension beyond the
    first and last sample (the curve's, from the first two and last two samples) passes
    within ``radius``. ``tree``: the samples' KD-tree; ``kernel``: ``tube.seed_grid`` or
    None."""
    x0, y0, size, bx, by = grid
    centres = np.column_stack(
        [
            np.tile(x0 + (np.arange(bx) + 0.5) * size, by),
            np.repeat(y0 + (np.arange(by) + 0.5) * size, bx),
        ]
    )
    curvy = float(kappa.max()) * reach >= 1.0
    # A block is single when its samples are one run of consecutive indices (count =
    # hi - lo + 1).
    n = len(centres)
    if kernel is not None:  # the same runs by a bucket scan
        cx, cy = centres[:bx, 0], centres[::bx, 1]
        count, lo, hi, unsure = kernel.block_runs(cx, cy, radius, samples)
        redo = np.flatnonzero(unsure)  # a sample at the radius: the KD-trees' pairs
        if redo.size:
            c, lo_r, hi_r = block_pairs(centres[redo], radius, tree)
            count[redo], lo[redo], hi[redo] = c, lo_r, hi_r
    else:
        count, lo, hi = block_pairs(centres, radius, tree)
    out = np.ones(n, dtype=bool)
    some = np.flatnonzero(count)
    if some.size:
        lo, hi = lo[some], hi[some]
        bad = hi - lo + 1 != count[some]
        if curvy:  # and max |kappa| reach < 1 over the run (tight bends only)
            for i in np.flatnonzero(~bad).tolist():
                bad[i] = float(kappa[lo[i] : hi[i] + 1].max()) * reach >= 1.0
        out[some[bad]] = False
    seedless = (count == 0) & _beyond_rays(centres, samples, radius)
    return BlockFlags(out.reshape(by, bx), seedless.reshape(by, bx))


def per_cell(flags: NDArray[np.bool_], block: int) -> NDArray[np.bool_]:
    """Flags per block (by, bx) as flags per cell (by block, bx block): each block's
    block x block cells take its flag."""
    return np.repeat(np.repeat(flags, block, axis=0), block, axis=1)


def _beyond_rays(centres: FloatArray, samples: FloatArray, radius: float) -> NDArray[np.bool_]:
    """(B,) bool: the centre (B, 2) lies farther than ``radius`` [m] (less a relative 1e-9)
    from both rays that continue the samples (n, 2) straight beyond their ends."""
    far = np.ones(len(centres), dtype=bool)
    for end, before in ((samples[0], samples[1]), (samples[-1], samples[-2])):
        direction = (end - before) / np.hypot(*(end - before))
        rel = centres - end
        along = np.maximum(rel @ direction, 0.0)
        gap = np.hypot(rel[:, 0] - along * direction[0], rel[:, 1] - along * direction[1])
        far &= gap > radius * (1.0 + 1e-9)
    return far


def block_pairs(centres: FloatArray, radius: float, tree: cKDTree) -> Runs:
    """Per centre (B, 2): the number of the tree's points within radius [m], their lowest
    and highest index (-1 and the largest intp if none), from the KD-trees' pairs."""
    n = len(centres)
    count = np.zeros(n, dtype=np.intp)
    lo = np.full(n, np.iinfo(np.intp).max, dtype=np.intp)
    hi = np.full(n, -1, dtype=np.intp)
    for b0 in range(0, n, BLOCK_CHUNK):
        at = slice(b0, min(n, b0 + BLOCK_CHUNK))
        part = cKDTree(centres[at])
        pairs = part.sparse_distance_matrix(tree, radius, output_type="ndarray")
        i, j = pairs["i"], pairs["j"]
        count[at] = np.bincount(i, minlength=at.stop - at.start)
        np.minimum.at(lo[at], i, j)
        np.maximum.at(hi[at], i, j)
    return count, lo, hi
