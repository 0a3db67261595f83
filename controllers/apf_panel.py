"""``apf-panel``: the paper's original controller, eq. control_highway_dis (METHODS.md 4.2).

    v_i = -sat( sat(k1 l(p_i) eta(p_i) t_c(p_i), v_m,i) - sum_{j in N_i} b_ij (p_i - p_j)
                + (dV_tl,i/dp_i)^T + (dV_tr,i/dp_i)^T , v_m,i )

- Line approaching term of eq. Vli: l = s - L < 0 (eq. arrivialairway), eta = 1 / (1 -
  kappa lam) (eq. dl: ds/dx = eta t_c^T). It slows a robot to zero at the finishing line
  (the paper's problem (i), section IV-E): arrivals come later by design.
- Robot avoidance of eq. Vmij, b_ij as ``apf`` (``controllers.pair_term``).
- Tube keeping of eqs. Vtli and Vtri: V_tl,i = k3 sum_{p in V_a,i} phi_l(p_i, p), a
  Riemann sum over the nodes of ``tube.panels`` with weights (cell lengths) [m], phi the
  single-panel barrier of eq. PanelPF read as in ``controllers.panel_barrier``, panels
  along each wall's tangent with the extents of ``controllers.panel_extents``. The term is
  sum of weight x dphi/dp_i with V_a,i held fixed (the paper's gradient of the sum).

Both calls: ``_velocities`` (numpy over robots and nodes) and ``_velocity_one`` (plain
floats), around the terms here as ``controllers.pair_term.APFCalls`` (shared with ``apf``);
they agree to 1e-12. ``impl="compiled"``: both calls in numba
(``controllers.compiled.panel_kernel``, the operations of ``_velocity_one``), which the
compiled closed loop runs too (METHODS.md 3.3, 4.6).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers import defaults, panel_extents
from controllers.base import CENTRALIZED, DISTRIBUTED, Controller, ControllerError
from controllers.compiled import IMPLS, check_impl
from controllers.neighbours import Neighbours
from controllers.pair_term import APFCalls, PairTerm
from controllers.panel_barrier import panel_push, panel_push_one
from controllers.params import numbers
from controllers.smooth import EPS_S_MAX, sat_knots
from tube.panels import SIDES

if TYPE_CHECKING:
    from tube import Tube
    from tube.frame import Frame, FramePoint

DENOM_MIN = 1e-9  # lower clip of 1 - kappa lam in eta (as tube.projection) [-]
_RANGES = {  # accepted parameter ranges [lo, hi)
    "k1": (1e-6, 1e6),
    "k2": (1e-12, 1e12),
    "k3": (1e-12, 1e12),
    "eps_m": (1e-12, 1e12),
    "eps_s": (1e-12, EPS_S_MAX),
    "ds": (1e-4, 1e3),
}


class APFPanel(APFCalls, Controller):
    """The original APF controller of eq. control_highway_dis; centralized and distributed.

    tube: the virtual tube; r_s, r_a: safety and avoidance radii [m]; params: k1 [1/s],
    k2 [m^3/s], k3 [1/s], eps_m, eps_s [-], ds: Riemann spacing of the sums over V_a,i [m]
    (defaults: ``controllers.defaults.APF_PANEL``; ds at most r_a / 2); back_cap: the
    longest back extent a node's panel may take [m] (default: none, so the longest
    candidate, 8 (r_a + r_s); ``controllers.panel_extents.back_candidates``).
    impl: ``python`` (default) or ``compiled`` (``controllers.compiled.panel_kernel``).
    """

    name: ClassVar[str] = "apf-panel"
    modes: ClassVar[tuple[str, ...]] = (CENTRALIZED, DISTRIBUTED)
    uses_ids: ClassVar[bool] = True
    impls: ClassVar[tuple[str, ...]] = IMPLS
    denom_min: ClassVar[float] = DENOM_MIN

    def __init__(
        self, tube: Tube, r_s: float, r_a: float, impl: str = defaults.IMPL, **params: Any
    ) -> None:
        super().__init__(tube, r_s, r_a)
        self.tube: Tube = tube  # the whole tube.Tube, not only the queries of TubeLike
        self.impl = check_impl(self.name, impl, self.impls)
        self.back_cap = _back_cap(params.pop("back_cap", None))
        p = numbers(self.name, params, defaults.APF_PANEL, _RANGES)
        self.k1, self.k2, self.k3 = float(p["k1"]), float(p["k2"]), float(p["k3"])
        self.eps_m, self.eps_s, self.ds = float(p["eps_m"]), float(p["eps_s"]), float(p["ds"])
        if self.ds > self.r_a / 2:
            raise ControllerError(
                f"apf-panel parameter ds = {self.ds} m must be at most r_a / 2 = {self.r_a / 2} m "
                "(the sum over V_a,i needs nodes inside it)"
            )
        if not (hasattr(tube, "curve") and hasattr(tube, "width")):
            raise ControllerError(
                f"apf-panel needs a tube.Tube (its curve and cross sections), got {tube!r}"
            )
        self.pairs = PairTerm(self.r_s, self.r_a, self.k2, self.eps_m, self.eps_s)
        if not self.pairs.x_cap < 2.0 * self.r_s * sat_knots(self.eps_s)[0]:
            raise ControllerError("apf-panel: r_s is too small for these k2, eps_m")
        self.grid = panel_extents.panel_grid(tube, self.ds)
        cap = math.inf if self.back_cap is None else self.back_cap
        extents = panel_extents.choose(tube, self.r_s, self.r_a, self.ds, cap)
        back_max = max(float(b.max()) for b, _ in extents.values())
        self.log_d = panel_extents.log_bound(tube, self.r_s, self.r_a, back_max)
        self._reach = math.ceil(1.25 * self.r_a / self.grid.h) + 1
        self._panels = {}  # side -> (8, N): w, t_w, n_in, back, front per node
        for side in SIDES:
            w, tw, n_in = self.grid.walls[side]
            back, front = extents[side]
            cols = np.column_stack((w, tw, n_in, back, np.full(len(back), front)))
            self._panels[side] = np.ascontiguousarray(cols.T)  # (8, N) for gathers
        self._both = np.ascontiguousarray(np.stack([self._panels[side] for side in SIDES], axis=1))
        self._panels_py = [list(zip(*(self._panels[side].tolist()), strict=True)) for side in SIDES]
        self.compiled: Any = None  # the compiled calls (impl=compiled)
        if self.impl == "compiled":
            from controllers.compiled.panel_kernel import CompiledPanel

            self.compiled = CompiledPanel(self)

    def panel_table(self, side: str) -> NDArray[np.float64]:
        """The panels of the ``side`` wall (``tube.panels.SIDES``), (8, N): anchor w, t_w,
        n_in, back and front extents [m] of each node."""
        return self._panels[side]

    def describe(self) -> dict[str, Any]:
        """Controller name and its parameters."""
        return {
            "controller": self.name,
            "impl": self.impl,
            "k1": self.k1,
            "k2": self.k2,
            "k3": self.k3,
            "eps_m": self.eps_m,
            "eps_s": self.eps_s,
            "ds": self.ds,
            "back_cap": self.back_cap,
        }

    # -- centralized: numpy over robots, pairs and nodes ------------------------------------
    def tube_push(
        self, positions: NDArray[np.float64], s: NDArray[np.float64], d_t: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """-(dV_tl/dp_i + dV_tr/dp_i)^T per robot [m/s] (M, 2), eqs. Vtli and Vtri."""
        tau = self.r_a + np.maximum(-d_t, 0.0)
        kk, weight = self.grid.window(positions, s, tau, self._reach)
        px, py = positions[None, :, :1], positions[None, :, 1:]
        panel = tuple(self._both[:, :, kk])  # (2 walls, M, W) each
        gx, gy = panel_push(px, py, panel, self.r_s, self.log_d)
        w = weight[None]
        return self.k3 * np.column_stack(((w * gx).sum(axis=(0, 2)), (w * gy).sum(axis=(0, 2))))

    def _velocities(
        self,
        positions: NDArray[np.float64],
        v_max: NDArray[np.float64],
        neighbours: Neighbours,
    ) -> NDArray[np.float64]:
        """All robots [m/s], (M, 2): one ``tube.project``, then numpy (``APFCalls``)."""
        if self.compiled is not None:
            return self._compiled_velocities(positions, v_max, neighbours)
        return self._apf_velocities(positions, v_max, neighbours)

    def _drive(self, f: Frame, v_max: NDArray[np.float64]) -> NDArray[np.float64]:
        """-sat(k1 l(p_i) eta(p_i), v_m,i): the speed along t_c (l < 0: forward)."""
        eta = 1.0 / np.maximum(1.0 - f.kappa * f.lam, DENOM_MIN)
        return np.clip(-self.k1 * (f.s - self.tube.length) * eta, -v_max, v_max)

    def _tube_term(
        self, positions: NDArray[np.float64], f: Frame
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        push = self.tube_push(positions, f.s, f.d_t)
        return push[:, 0], push[:, 1]

    # -- distributed: one robot, plain floats ----------------------------------------------
    def tube_push_one(self, px: float, py: float, s: float, d_t: float) -> tuple[float, float]:
        """:meth:`tube_push` of one robot, plain floats."""
        tau = self.r_a + (-d_t if d_t < 0.0 else 0.0)
        r_s, log_d = self.r_s, self.log_d
        sx = sy = 0.0
        nodes = self.grid.window_one(px, py, s, tau)
        for panels in self._panels_py:
            ax = ay = 0.0
            for k, weight in nodes:
                gx, gy = panel_push_one(px, py, panels[k], r_s, log_d)
                ax += weight * gx
                ay += weight * gy
            sx += ax
            sy += ay
        return self.k3 * sx, self.k3 * sy

    def _velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
    ) -> NDArray[np.float64]:
        """One robot [m/s], (2,): one ``tube.project_one``, then floats (``APFCalls``)."""
        if self.compiled is not None:
            return self._compiled_velocity_one(
                position, v_max, neighbour_positions, index, neighbour_indices
            )
        return self._apf_velocity_one(
            position, v_max, neighbour_positions, index, neighbour_indices
        )

    def _drive_one(self, fp: FramePoint, v_max: float) -> float:
        denom = 1.0 - fp.kappa * fp.lam
        eta = 1.0 / (denom if denom > DENOM_MIN else DENOM_MIN)
        g = -self.k1 * (fp.s - self.tube.length) * eta
        return min(max(g, -v_max), v_max)

    def _tube_term_one(self, px: float, py: float, fp: FramePoint) -> tuple[float, float] | None:
        return self.tube_push_one(px, py, fp.s, fp.d_t)


def _back_cap(value: Any) -> float | None:
    """The ``back_cap`` parameter [m]: None (no cap) or a positive finite length."""
    if value is None:
        return None
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0.0):
        raise ControllerError(
            f"apf-panel parameter back_cap must be a positive length [m], got {value!r}"
        )
    return float(value)
