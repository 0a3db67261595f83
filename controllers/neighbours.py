"""Neighbour sets N_i = {j : |p_i - p_j| <= radius} (paper section II-C), by KD-tree.

``scipy.spatial.cKDTree.query_pairs`` is O(M log M + P); no M x M array is formed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Neighbours:
    """Neighbour pairs of a swarm, in two layouts.

    pairs: (P, 2) int array of unordered pairs (i, j), i < j, sorted; the
        centralized paths use it.
    indptr, indices: CSR adjacency (both directions), robot i's neighbours are
        ``indices[indptr[i]:indptr[i + 1]]`` in increasing order; the
        distributed paths use it.
    """

    robots: int
    pairs: NDArray[np.intp]
    indptr: NDArray[np.intp]
    indices: NDArray[np.intp]

    def of(self, i: int) -> NDArray[np.intp]:
        """Indices of robot i's neighbours."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]]


def find_neighbours(positions: NDArray[np.float64], radius: float) -> Neighbours:
    """All pairs within ``radius`` [m] (inclusive), by KD-tree."""
    m = len(positions)
    if m < 2:
        pairs = np.empty((0, 2), dtype=np.intp)
    else:
        pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray").astype(np.intp)
        if len(pairs):
            order = np.lexsort((pairs[:, 1], pairs[:, 0]))
            pairs = pairs[order]
    return neighbours_from_pairs(m, pairs)


def neighbours_from_pairs(robots: int, pairs: NDArray[np.intp]) -> Neighbours:
    """Build both layouts from sorted unordered pairs (i < j)."""
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((dst, src))
    counts = np.bincount(src, minlength=robots)
    indptr = np.zeros(robots + 1, dtype=np.intp)
    np.cumsum(counts, out=indptr[1:])
    return Neighbours(robots, pairs, indptr, dst[order].astype(np.intp))
