"""The robot-avoidance term of the APF controllers: sum_{j in N_i} b_ij (p_i - p_j) (eq. Vmij).

b_ij = -(dV_m,ij/dx) / x at x = |p_i - p_j|, V_m,ij of eq. Vmij (``controllers.smooth``).
Shared by ``apf`` (eq. modifiedcontroller) and ``apf-panel`` (eq. control_highway_dis),
whose robot-avoidance terms are the same. Both calls side by side: :meth:`PairTerm.sums`
(numpy over the pairs of a ``Neighbours``) and :meth:`PairTerm.sums_one` (one robot, plain
floats), with the same operations in the same order.

Singular cases (METHODS.md 4.1). Below the distance x_cap where a pair term reaches
``PAIR_MAX`` its magnitude continues as PAIR_MAX (1 + 2 ln(x_cap / x)): finite,
continuous and still decreasing. Coincident robots (x = 0) are counted apart, as an integer
``net`` per robot: +1 for each coincident neighbour with a higher index, -1 for each with a
lower one; the caller adds net p_0 n_c (p_0 = ``push_0``, the magnitude at the smallest
float) after the other terms.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numpy.typing import NDArray

from controllers.neighbours import Neighbours
from controllers.smooth import dbarrier, dbarrier_one

PAIR_MAX = 1e20
"""Cap of a pair term's magnitude |dV_m/dx| [m/s] ("full strength"), far above any v_m."""

F64 = NDArray[np.float64]
TINIEST = 5e-324  # the smallest positive float [m]


class PairTerm:
    """sum_j b_ij (p_i - p_j) for safety radius r_s, avoidance radius r_a [m] and eq. Vmij's
    k2 [m^3/s], eps_m, eps_s [-]."""

    def __init__(self, r_s: float, r_a: float, k2: float, eps_m: float, eps_s: float) -> None:
        self.k2, self.eps_m, self.eps_s = k2, eps_m, eps_s
        self.r_m = 2.0 * r_s  # d1 of sigma_m and the scale of s in eq. Vmij
        self.d2 = r_a + r_s
        self.x_cap = math.sqrt(k2 / (eps_m * PAIR_MAX))  # where k2 / (eps_m x^2) = PAIR_MAX
        self._log_x_cap = math.log(self.x_cap)
        self.push_0 = self.near_push_one(TINIEST)  # coincident robots [m/s]

    def near_push_one(self, x: float) -> float:
        """Pair-term magnitude below x_cap [m/s]: PAIR_MAX (1 + 2 ln(x_cap / x)), 0 < x."""
        return PAIR_MAX * (1.0 + 2.0 * (self._log_x_cap - math.log(x)))

    def sums(
        self, positions: NDArray[np.float64], neighbours: Neighbours
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp] | None]:
        """(sum_x, sum_y, net) per robot [m/s]; net is None without coincident pairs."""
        m = len(positions)
        pairs = neighbours.pairs
        if not len(pairs):
            return np.zeros(m), np.zeros(m), None
        i, j = pairs[:, 0], pairs[:, 1]
        dx = positions[i, 0] - positions[j, 0]
        dy = positions[i, 1] - positions[j, 1]
        x = np.hypot(dx, dy)
        xc = np.maximum(x, self.x_cap)
        push = -dbarrier(xc, self.r_m, self.d2, self.k2, self.eps_m, self.eps_s)
        near = x < self.x_cap
        with np.errstate(divide="ignore", invalid="ignore"):
            if near.any():  # PAIR_MAX (1 + 2 ln(x_cap / x)), see the module docstring
                push[near] = PAIR_MAX * (1.0 + 2.0 * (self._log_x_cap - np.log(x[near])))
            fx, fy = push * (dx / x), push * (dy / x)
        same = x == 0.0
        net: NDArray[np.intp] | None = None
        if same.any():  # counted apart: +1 for the lower index i, -1 for j
            fx[same] = fy[same] = 0.0
            net = np.bincount(i[same], minlength=m) - np.bincount(j[same], minlength=m)
        sx = cast(F64, np.bincount(i, fx, m) - np.bincount(j, fx, m))
        sy = cast(F64, np.bincount(i, fy, m) - np.bincount(j, fy, m))
        return sx, sy, net

    def sums_one(
        self,
        px: float,
        py: float,
        neighbour_positions: NDArray[np.float64],
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
    ) -> tuple[float, float, int]:
        """(sum_x, sum_y, net) of one robot at (px, py) [m/s], plain floats.

        Without robot ids every coincident neighbour counts +1 (as if this robot had the
        lower index): the positions alone cannot tell two coincident robots apart.
        """
        r, d2, k2, eps_m, eps_s = self.r_m, self.d2, self.k2, self.eps_m, self.eps_s
        x_cap = self.x_cap
        sx = sy = 0.0
        net = 0
        for q, (qx, qy) in enumerate(neighbour_positions.tolist()):
            dx, dy = px - qx, py - qy
            x = math.hypot(dx, dy)
            if x >= d2:
                continue
            if x == 0.0:
                net += 1 if _lower(index, neighbour_indices, q) else -1
                continue
            near = x < x_cap
            push = self.near_push_one(x) if near else -dbarrier_one(x, r, d2, k2, eps_m, eps_s)
            sx += push * (dx / x)
            sy += push * (dy / x)
        return sx, sy, net


def _lower(index: int | None, neighbour_indices: NDArray[np.intp] | None, q: int) -> bool:
    """Coincident-pair tie-break: is this robot's id below neighbour q's? True without ids."""
    return index is None or neighbour_indices is None or index < int(neighbour_indices[q])
