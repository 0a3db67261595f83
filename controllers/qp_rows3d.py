"""CBF-QP rows on a three-dimensional tube (METHODS.md 4.7): three velocity variables per robot.

The rows of ``controllers.qp_rows`` in R^3, term for term:

- pair (i, j): h_ij = |p_ij|^2 - (2 r_s)^2 with the Euclidean distance in R^3; row
  -2 p_ij^T (v_i - v_j) <= gamma_m h_ij (the distributed QP: gamma_m / 2 on -2 p_ij^T v_i);
- tube: h_t = d_t - r_s', d_t = r_t(s) - |p - c(s)| and grad d_t of the 3-D tube
  (``tube.projection3d``); row -grad d_t(p_i)^T v_i <= gamma_t h_t - ``hold_loss``,
  where d_t < r_a (the guard of a held command, METHODS.md 4.7);
- speed: the polytope of ``controllers.speed_polytope`` turned onto v_hat_i = v_m,i t_c(p_i),
  n_f^T v_i <= v_m,i c_f (K^2 / 2 rows for ``speed_sides`` K, in place of the K-gon's K).

The objective, the slack and its relaxations are the plane ones; x = [v_1x, v_1y, v_1z,
..., delta_1 ..] (centralized) or [v_x, v_y, v_z (, delta)] (one robot).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers.qp_rows import (
    CentralBuilder,
    DenseQP,
    OneBuilder,
    hold_loss,
    pair_rows,
    tube_rows,
)
from controllers.speed_polytope import polytope, speed_rows3d

FloatArray = NDArray[np.float64]


class CentralBuilder3D(CentralBuilder):
    """``qp_rows.CentralBuilder`` with three columns per robot and the speed polytope."""

    dim: ClassVar[int] = 3

    def _base(self, sides: int) -> FloatArray:
        self.poly = polytope(sides)
        return self.poly.normals

    def _speed(self, t: FloatArray, v_max: FloatArray) -> tuple[FloatArray, FloatArray]:
        normals, bounds = speed_rows3d(t, v_max, self.poly)
        return normals, bounds.ravel()


class OneBuilder3D(OneBuilder):
    """``qp_rows.OneBuilder`` for a robot of a three-dimensional tube: x = [v_x, v_y, v_z
    (, delta)], the rows speed (F), [slack], tube (0 or 1), pairs, in that order."""

    dim: ClassVar[int] = 3

    def _base(self, sides: int) -> FloatArray:
        self.poly = polytope(sides)
        return self.poly.normals

    def build(
        self, position: FloatArray, fp: Any, v_max: float, neighbour_positions: FloatArray
    ) -> DenseQP:
        """The QP of the robot at ``position`` (3,) [m] with speed v_m [m/s], neighbours
        (k, 3) [m] and frame ``fp`` (a ``tube.FramePoint3D``: tx, ty, tz, d_t, gx, gy, gz)."""
        pr = self.params
        k = len(neighbour_positions)
        if k > self._cap:
            self._grow(2 * k)
        G, h, n_s = self._G, self._h, len(self.base)
        tx, ty, tz = fp.tx, fp.ty, fp.tz
        _, h[:n_s] = speed_rows3d((tx, ty, tz), v_max, self.poly, out=G[:n_s, :3])
        r = self._r_tube
        n_t = 1 if fp.d_t < pr.r_a else 0
        if n_t:
            loss = hold_loss(pr.hold_s, v_max, fp.r_t - fp.d_t) if pr.hold_s else 0.0
            G[r, :3], h[r] = tube_rows(
                fp.d_t, (fp.gx, fp.gy, fp.gz), pr.r_s_prime, pr.gamma_t, loss
            )
        r_p = r + n_t
        end = r_p + k
        if k:
            G[r_p:end, :3], h[r_p:end] = pair_rows(
                position, neighbour_positions, pr.r_s, self._half_gamma
            )
        q = self._q
        q[0] = -2.0 * v_max * tx
        q[1] = -2.0 * v_max * ty
        q[2] = -2.0 * v_max * tz
        return DenseQP(self.P, q, G[:end], h[:end], v_max * v_max, pr.relax, r, n_t, n_v=3)
