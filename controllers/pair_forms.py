"""Which pairs get a row in ``cbf-central`` (METHODS.md 4.3): the pair forms.

- ``neighbours``: the sensed pairs, within ``sense_radius`` (r_a + r_s, or ``cbf_sense``):
  what the APF sees; the default.
- ``all``: every pair, M (M - 1) / 2 rows (:func:`all_pairs`): the centralized
  certificate of Wang, Ames and Egerstedt (2017), the paper's CBF.
- ``certified``: every pair that can bind (:func:`certified_pairs`, within R* of
  :func:`binding_radius`): the rows of ``all`` that are not implied by the speed
  polygons, so the same feasible set and the same optimum as ``all`` with O(M) rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def binding_radius(v_sum: Any, r_s: float, gamma: float) -> Any:
    """R* [m]: beyond it a pair row cannot bind, whatever the velocities in the polygons.

    With |v_i| <= v_m,i (the speed polygon is inscribed in that disc) the row's left
    side is at most 2 |p_ij| (v_m,i + v_m,j) = 2 d V, below gamma (d^2 - (2 r_s)^2) as
    soon as d > R* = (V + sqrt(V^2 + 4 gamma^2 r_s^2)) / gamma (the larger root of
    gamma d^2 - 2 V d - 4 gamma r_s^2). Slack only loosens a row, so a row of a pair
    farther apart than R* holds at every feasible point of every relaxation: leaving it
    out changes neither the feasible set nor the optimum. v_sum: V [m/s].
    """
    v = np.asarray(v_sum, dtype=float)
    return (v + np.sqrt(v * v + 4.0 * gamma * gamma * r_s * r_s)) / gamma


def certified_pairs(positions: FloatArray, v_max: FloatArray, r_s: float, gamma: float) -> IntArray:
    """Every pair (i < j, sorted) that can bind: |p_ij| <= R*(v_m,i + v_m,j) (binding_radius).

    Found by KD-tree within the largest R* (two fastest robots), then each pair kept
    against its own R*: O(M log M + pairs), and O(M) pairs at a bounded density.
    """
    if len(positions) < 2:
        return np.empty((0, 2), dtype=np.intp)
    top = float(binding_radius(2.0 * float(np.max(v_max)), r_s, gamma))
    found = cKDTree(positions).query_pairs(top * (1.0 + 1e-9), output_type="ndarray")
    pairs = found.astype(np.intp)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    i, j = pairs[:, 0], pairs[:, 1]
    d = positions[i] - positions[j]
    reach = binding_radius(v_max[i] + v_max[j], r_s, gamma)
    return pairs[(d * d).sum(axis=1) <= reach * reach]


def all_pairs(m: int) -> IntArray:
    """Every pair (i < j) of m robots, sorted: M (M - 1) / 2 rows (the paper's CBF)."""
    i, j = np.triu_indices(m, 1)
    return np.column_stack([i, j]).astype(np.intp)
