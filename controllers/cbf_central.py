"""``cbf-central``: one CBF-QP over all robots (METHODS.md 4.3; Wang, Ames, Egerstedt 2017).

    minimize  sum_i |v_i - v_hat_i|^2,   v_hat_i = v_m,i t_c(p_i)
    s.t.      -2 p_ij^T (v_i - v_j) <= gamma_m h_ij      each pair i < j in N
              -grad d_t(p_i)^T v_i  <= gamma_t h_t,i     robots with d_t,i < r_a
              n_k^T v_i <= v_m,i cos(pi/K)               the rotated speed polygon

(rows in ``controllers.qp_rows``). ``pairs`` chooses which pairs get a row
(``controllers.pair_forms``): ``neighbours`` (the sensed pairs, the default), ``all``
(every pair: Wang, Ames and Egerstedt's centralized certificate, the paper's CBF) or
``certified`` (every pair within R* of the other, the only rows of ``all`` that can
bind: the same optimum with O(M) rows). With every h >= 0 the hard QP is feasible
(v = 0 satisfies every row), so infeasibility only follows a violation already
present (Euler error, a relaxed step). A failed solve is counted, re-solved with
the l1 exact-penalty relaxation, and only if that fails too do all robots brake
(v = 0): ``controllers.cbf_base``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from controllers import defaults
from controllers.base import CENTRALIZED, CallInfo, ControllerError
from controllers.cbf_base import CBFBase
from controllers.neighbours import Neighbours
from controllers.pair_forms import all_pairs, certified_pairs
from controllers.qp_rows import CentralBuilder

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike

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
    """``cbf-central``: one sparse QP per step (OSQP with a reused workspace by default).

    pairs (``controllers.defaults.PAIR_FORMS``): which pairs get a row (module
    docstring). With ``all`` and ``certified`` the neighbours passed in are not used:
    the call finds its own pairs, and that search counts in its geometry time.
    """

    name = "cbf-central"
    modes = (CENTRALIZED,)
    defaults = defaults.CBF_CENTRAL
    builder_class = CentralBuilder

    def __init__(self, tube: TubeLike, r_s: float, r_a: float, **params: Any) -> None:
        super().__init__(tube, r_s, r_a, **params)
        pairs = self.options["pairs"]
        if pairs not in defaults.PAIR_FORMS:
            raise ControllerError(
                f"{self.name}: pairs must be one of {', '.join(defaults.PAIR_FORMS)}, got {pairs!r}"
            )
        if pairs != "neighbours" and self.options["cbf_sense"] is not None:
            raise ControllerError(
                f"{self.name}: cbf_sense sets the neighbour radius of pairs='neighbours'; "
                f"pairs={pairs!r} chooses its own pairs"
            )
        self.pairs = str(pairs)
        self._all: tuple[int, NDArray[np.intp]] | None = None  # (M, all_pairs(M)) cached

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "pairs": self.pairs}

    def _pairs(self, positions: FloatArray, v_max: FloatArray, sensed: Neighbours) -> Any:
        """The pairs that get a row in this call (``pairs`` form)."""
        if self.pairs == "neighbours":
            return sensed.pairs
        if self.pairs == "certified":
            return certified_pairs(positions, v_max, self.r_s, self.rows.gamma_m)
        m = len(positions)
        if self._all is None or self._all[0] != m:
            self._all = (m, all_pairs(m))
        return self._all[1]

    def _velocities(
        self, positions: FloatArray, v_max: FloatArray, neighbours: Neighbours
    ) -> FloatArray:
        """All velocities [m/s] (M, 2) from one QP; fills ``self.last``."""
        info = CallInfo()
        t0 = time.perf_counter_ns()
        frame = self.tube.project(positions)
        pairs = self._pairs(positions, v_max, neighbours)
        info.geometry_ns = time.perf_counter_ns() - t0
        rows = (positions, v_max, frame.t, frame.d_t, frame.grad_d_t, pairs)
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
