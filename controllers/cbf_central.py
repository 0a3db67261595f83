"""``cbf-central``: one CBF-QP over all robots (METHODS.md 4.3; Wang, Ames, Egerstedt 2017).

    minimize  sum_i |v_i - v_hat_i|^2,   v_hat_i = v_m,i t_c(p_i)
    s.t.      -2 p_ij^T (v_i - v_j) <= gamma_m h_ij      each pair i < j in N
              -grad d_t(p_i)^T v_i  <= gamma_t h_t,i     robots with d_t,i < r_a
              n_k^T v_i <= v_m,i cos(pi/K)               the rotated speed polygon

(rows in ``controllers.qp_rows``). With every h >= 0 the hard QP is feasible
(v = 0 satisfies every row), so infeasibility only follows a violation already
present (Euler error, a relaxed step). A failed solve is counted, re-solved with
the l1 exact-penalty relaxation, and only if that fails too do all robots brake
(v = 0): ``controllers.cbf_base``.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from controllers import defaults
from controllers.base import CENTRALIZED, CallInfo
from controllers.cbf_base import CBFBase
from controllers.neighbours import Neighbours
from controllers.qp_rows import CentralBuilder

FloatArray = NDArray[np.float64]


def clip_speeds(v: FloatArray, v_max: FloatArray) -> int:
    """Scale rows of v (M, 2) [m/s] down to |v_i| <= v_m,i in place; returns how many.

    The speed polygon is inscribed in the disc, so an accepted solution (rows hold to
    row_check_tol) exceeds v_m by at most row_check_tol / cos(pi/K): solver tolerance.
    """
    speed = np.sqrt((v * v).sum(axis=1))
    over = speed > v_max
    if over.any():
        v[over] *= (v_max[over] / speed[over])[:, None]
    return int(over.sum())


class CBFCentral(CBFBase):
    """``cbf-central``: one sparse QP per step (OSQP with a reused workspace by default)."""

    name = "cbf-central"
    modes = (CENTRALIZED,)
    defaults = defaults.CBF_CENTRAL
    builder_class = CentralBuilder

    def _velocities(
        self, positions: FloatArray, v_max: FloatArray, neighbours: Neighbours
    ) -> FloatArray:
        """All velocities [m/s] (M, 2) from one QP; fills ``self.last``."""
        info = CallInfo()
        t0 = time.perf_counter_ns()
        frame = self.tube.project(positions)
        info.geometry_ns = time.perf_counter_ns() - t0
        rows = (positions, v_max, frame.t, frame.d_t, frame.grad_d_t, neighbours.pairs)
        x = self._solve(rows, info, len(positions))
        self.last = info
        if x is None:
            return np.zeros_like(positions)
        qp = self.qp
        v = qp.velocities(x).copy()
        if qp.relax != "none":
            info.max_slack = max(float(qp.slack(x).max(initial=0.0)), 0.0)
        info.extra["clipped"] = clip_speeds(v, v_max)
        info.extra["rows"] = len(qp.h)
        return v
