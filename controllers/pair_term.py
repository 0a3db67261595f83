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

:class:`APFCalls` is the rest the two controllers' calls share around their own terms:
the foot-point frame, the pair sums and the coincident push, the vector saturation and
the ``CallInfo`` of the call (METHODS.md 4.1, 4.2).
"""

from __future__ import annotations

import abc
import math
from time import perf_counter_ns
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from controllers.base import CallInfo
from controllers.neighbours import Neighbours
from controllers.smooth import dbarrier, dbarrier_one

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike
    from tube.frame import Frame, FramePoint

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

    def sums_3d(
        self, positions: NDArray[np.float64], neighbours: Neighbours
    ) -> tuple[NDArray[np.float64], NDArray[np.intp] | None]:
        """:meth:`sums` in R^3: the sums (M, 3) [m/s] and net (None without coincident
        pairs); the same terms, |p_i - p_j| the Euclidean norm of three components."""
        m = len(positions)
        pairs = neighbours.pairs
        if not len(pairs):
            return np.zeros((m, 3)), None
        i, j = pairs[:, 0], pairs[:, 1]
        d = positions[i] - positions[j]
        x = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        xc = np.maximum(x, self.x_cap)
        push = -dbarrier(xc, self.r_m, self.d2, self.k2, self.eps_m, self.eps_s)
        near = x < self.x_cap
        with np.errstate(divide="ignore", invalid="ignore"):
            if near.any():  # PAIR_MAX (1 + 2 ln(x_cap / x)), see the module docstring
                push[near] = PAIR_MAX * (1.0 + 2.0 * (self._log_x_cap - np.log(x[near])))
            f = (push / x)[:, None] * d
        same = x == 0.0
        net: NDArray[np.intp] | None = None
        if same.any():  # counted apart: +1 for the lower index i, -1 for j
            f[same] = 0.0
            net = np.bincount(i[same], minlength=m) - np.bincount(j[same], minlength=m)
        out = np.column_stack(
            [np.bincount(i, f[:, k], m) - np.bincount(j, f[:, k], m) for k in range(3)]
        )
        return cast(F64, out), net

    def sums_one_3d(
        self,
        p: tuple[float, float, float],
        neighbour_positions: NDArray[np.float64],
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
    ) -> tuple[float, float, float, int]:
        """:meth:`sums_one` in R^3 for one robot at p: (sum_x, sum_y, sum_z, net)."""
        r, d2, k2, eps_m, eps_s = self.r_m, self.d2, self.k2, self.eps_m, self.eps_s
        px, py, pz = p
        sx = sy = sz = 0.0
        net = 0
        for q, (qx, qy, qz) in enumerate(neighbour_positions.tolist()):
            dx, dy, dz = px - qx, py - qy, pz - qz
            x = math.sqrt(dx * dx + dy * dy + dz * dz)
            if x >= d2:
                continue
            if x == 0.0:
                net += 1 if _lower(index, neighbour_indices, q) else -1
                continue
            near = x < self.x_cap
            push = self.near_push_one(x) if near else -dbarrier_one(x, r, d2, k2, eps_m, eps_s)
            scale = push / x
            sx += scale * dx
            sy += scale * dy
            sz += scale * dz
        return sx, sy, sz, net


def _lower(index: int | None, neighbour_indices: NDArray[np.intp] | None, q: int) -> bool:
    """Coincident-pair tie-break: is this robot's id below neighbour q's? True without ids."""
    return index is None or neighbour_indices is None or index < int(neighbour_indices[q])


class APFCalls(abc.ABC):
    """The two calls of an APF controller around its own drive and tube terms.

    v_i = sat( g_i t_c(p_i) + sum_{j in N_i} b_ij (p_i - p_j) + net_i p_0 n_c(p_i) + w_i , v_m,i )

    with g_i the signed speed along t_c of :meth:`_drive` (``apf``: v_m,i; ``apf-panel``:
    its saturated line approaching term), the pair sums and coincident push of
    :class:`PairTerm` (``pairs``), w_i the tube term of :meth:`_tube_term` and sat the
    vector saturation of section II-A (METHODS.md 4.1, 4.2). Each call makes one foot-point
    query (timed as ``geometry_ns``), the rest is ``build_ns`` of ``last``. Mixed into a
    ``Controller`` that sets ``pairs``; the terms are added in this order, so both
    controllers' numbers are those of their own calls written out.
    """

    tube: TubeLike
    pairs: PairTerm
    last: CallInfo
    compiled: Any  # the compiled calls (impl=compiled, ``controllers.compiled``), else None

    def _compiled_velocities(
        self, positions: NDArray[np.float64], v_max: NDArray[np.float64], neighbours: Neighbours
    ) -> NDArray[np.float64]:
        """The centralized call through ``compiled`` (its geometry / build split in ``last``)."""
        v, geometry_ns, build_ns = self.compiled.velocities(positions, v_max, neighbours)
        self.last = CallInfo(geometry_ns=geometry_ns, build_ns=build_ns)
        return cast("NDArray[np.float64]", v)

    def _compiled_velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        index: int | None,
        neighbour_indices: NDArray[np.intp] | None,
    ) -> NDArray[np.float64]:
        """One robot's call through ``compiled``; the coincident-pair tie-break from the ids
        (all lower without them, as :func:`_lower`)."""
        lower = np.ones(len(neighbour_positions), dtype=bool)
        if index is not None and neighbour_indices is not None:
            lower = index < np.asarray(neighbour_indices)
        v, geometry_ns, build_ns = self.compiled.velocity_one(
            position, v_max, neighbour_positions, lower
        )
        self.last = CallInfo(geometry_ns=geometry_ns, build_ns=build_ns)
        return cast("NDArray[np.float64]", v)

    @abc.abstractmethod
    def _drive(self, f: Frame, v_max: NDArray[np.float64]) -> NDArray[np.float64]:
        """g per robot [m/s], (M,): the speed along t_c before the other terms."""

    @abc.abstractmethod
    def _tube_term(
        self, positions: NDArray[np.float64], f: Frame
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The tube term per robot [m/s]: its x and y components, (M,) each."""

    @abc.abstractmethod
    def _drive_one(self, fp: FramePoint, v_max: float) -> float:
        """:meth:`_drive` of one robot, a plain float."""

    @abc.abstractmethod
    def _tube_term_one(self, px: float, py: float, fp: FramePoint) -> tuple[float, float] | None:
        """:meth:`_tube_term` of one robot at (px, py), plain floats (None: no term)."""

    def _apf_velocities(
        self,
        positions: NDArray[np.float64],
        v_max: NDArray[np.float64],
        neighbours: Neighbours,
    ) -> NDArray[np.float64]:
        """All robots [m/s], (M, 2): one ``tube.project``, then numpy over robots and pairs."""
        t0 = perf_counter_ns()
        f = self.tube.project(positions)
        t1 = perf_counter_ns()
        g = self._drive(f, v_max)
        vx = g * f.t[:, 0]
        vy = g * f.t[:, 1]
        sx, sy, net = self.pairs.sums(positions, neighbours)
        vx += sx
        vy += sy
        if net is not None:  # coincident robots: +1 for the lower index, -1 for the higher
            vx += (net * self.pairs.push_0) * f.n[:, 0]
            vy += (net * self.pairs.push_0) * f.n[:, 1]
        wx, wy = self._tube_term(positions, f)
        vx += wx
        vy += wy
        n = np.hypot(vx, vy)
        scale = v_max / np.where(n > v_max, n, v_max)
        v = np.column_stack((vx * scale, vy * scale))
        self.last = CallInfo(geometry_ns=t1 - t0, build_ns=perf_counter_ns() - t1)
        return v

    def _apf_velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
    ) -> NDArray[np.float64]:
        """One robot [m/s], (2,): one ``tube.project_one``, then floats over its neighbours."""
        t0 = perf_counter_ns()
        px, py = position.tolist()
        fp = self.tube.project_one(px, py)
        t1 = perf_counter_ns()
        g = self._drive_one(fp, v_max)
        vx, vy = g * fp.tx, g * fp.ty
        sx, sy, net = self.pairs.sums_one(px, py, neighbour_positions, index, neighbour_indices)
        vx += sx
        vy += sy
        if net:
            vx += (net * self.pairs.push_0) * fp.nx
            vy += (net * self.pairs.push_0) * fp.ny
        w = self._tube_term_one(px, py, fp)
        if w is not None:
            vx += w[0]
            vy += w[1]
        n = math.hypot(vx, vy)
        if n > v_max:
            vx, vy = vx * (v_max / n), vy * (v_max / n)
        v = np.array((vx, vy))
        self.last = CallInfo(geometry_ns=t1 - t0, build_ns=perf_counter_ns() - t1)
        return v
