"""``apf``: the paper's modified swarm controller, eq. modifiedcontroller (METHODS.md 4.1).

    v_i = sat( v_m,i t_c(p_i) + sum_{j in N_i} b_ij (p_i - p_j) + dV_t/dd(d_t,i) u_i , v_m,i )

with b_ij = -(dV_m,ij/dx) / x at x = |p_i - p_j| (eq. Vmij), V_t,i of eq. Vti,
u_i = (p_i - m) / |p_i - m| (0 when p_i = m) and sat the vector saturation of
section II-A (scale to length v_m,i when longer).

The tube term is the paper's -(I - t t^T) c_i written out. With
p = c(s) + lam n_c and m = c(s) + mu n_c on the same cross section, r_t and m
depend on p only through the foot-point arc length s, and ds/dp is parallel to
t_c^T, so c_i^T = dV_t/dd ( [r_t'(s) - u^T m'(s)] ds/dp - u^T ) and the first
part is parallel to t_c^T. (I - t t^T) removes it, and leaves u since
u = sign(lam - mu) n_c is normal to t_c: -(I - t t^T) c_i = dV_t/dd u_i.

On a three-dimensional tube (``dims``) both calls are ``controllers.apf3d``'s, the same
terms in R^3 (impl=compiled: ``controllers.compiled.apf3d_kernel``). Singular cases
(METHODS.md 2), the same in both calls; the pair sums and the frame of both calls (foot
point, coincident push, saturation, CallInfo) are ``controllers.pair_term`` (shared with
``apf-panel``). |dV/dx| grows like k / (eps x^2)
as x -> 0 (and d_t -> 0). Below the distance x_cap where a pair term reaches
``PAIR_MAX`` its magnitude continues as PAIR_MAX (1 + 2 ln(x_cap / x)): finite
(below 1500 PAIR_MAX down to the smallest float), continuous and still
decreasing, so a nearer neighbour still pushes harder (a plain cap would make two
near-contact neighbours cancel to rounding noise). The tube term is clamped at
``WALL_MAX`` = 1e30 PAIR_MAX, above any sum of pair terms. The saturation then
gives full speed along the resulting direction.

- d_t,i <= 0 (on or outside the wall of its cross section): V_t is not defined
  there; the tube term keeps its value at d_t -> 0+, -WALL_MAX u_i, and the other
  terms add (at most a few PAIR_MAX), so v_i = -v_m,i u_i, full speed toward the
  midpoint, to ~1e-30 relative (Remark 6: the tube term dominates). Unlike
  overriding v_i at d_t <= 0, this is continuous across d_t = 0, so the two calls,
  whose projections agree to 1e-12, agree there too.
- x = 0 (coincident robots): the direction of p_i - p_j is undefined. The pair
  pushes with p_0 = ``APF.push_0``, the magnitude at the smallest float (so the
  largest), the lower-index robot along +n_c(p), the other along -n_c(p), p the
  common position (both robots evaluate the same n_c). A robot adds
  net p_0 n_c after its other pair terms, net = (coincident neighbours with a
  higher index) - (those with a lower one): an integer count, so a robot between
  two coincident ones (net = 0) keeps its finite terms in both calls. The
  distributed call cannot tell two coincident robots apart by positions (their
  inputs are identical), so it needs the robot ids: ``velocity_one(..., index=i,
  neighbour_indices=ids)``. Without ids it counts every coincident neighbour
  as +1, as if it had the lower index.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers import apf3d, defaults
from controllers.base import (
    CENTRALIZED,
    DISTRIBUTED,
    Controller,
    ControllerError,
    checked_r_s_prime,
)
from controllers.compiled import IMPLS, check_impl
from controllers.neighbours import Neighbours
from controllers.pair_term import APFCalls, PairTerm
from controllers.params import numbers
from controllers.smooth import EPS_S_MAX, dbarrier, dbarrier_one, sat_knots

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike
    from tube.frame import Frame, FramePoint

WALL_MAX = 1e50
"""Cap of the tube term's magnitude |dV_t/dd| [m/s]; above any sum of pair terms."""

_RANGES = {  # accepted [lo, hi); eps_s below EPS_S_MAX keeps x1 > 0 in eq. sat
    **{key: (1e-12, 1e12) for key in ("k2", "k3", "eps_m", "eps_t")},
    "eps_s": (1e-12, EPS_S_MAX),
}


class APF(APFCalls, Controller):
    """The modified APF controller of eq. modifiedcontroller; centralized and distributed.

    tube: the virtual tube; r_s, r_a: safety and avoidance radii [m];
    params: k2, k3 [m^3/s], eps_m, eps_t, eps_s [-] (defaults: ``controllers.defaults.APF``).
    r_s' = tube.modified_safety_radius(r_s) (eq. rvs1, ``r_s_prime``) is computed once here.
    impl: ``python`` (default) or ``compiled`` (``controllers.compiled.apf_kernel``, in 3-D
    ``apf3d_kernel``: the same operations in numba, bit for bit between its two calls).
    """

    name: ClassVar[str] = "apf"
    modes: ClassVar[tuple[str, ...]] = (CENTRALIZED, DISTRIBUTED)
    uses_ids: ClassVar[bool] = True
    impls: ClassVar[tuple[str, ...]] = IMPLS
    dims: ClassVar[tuple[int, ...]] = (2, 3)  # in 3-D: controllers.apf3d (compiled: apf3d_kernel)

    def __init__(
        self, tube: TubeLike, r_s: float, r_a: float, impl: str = defaults.IMPL, **params: Any
    ) -> None:
        super().__init__(tube, r_s, r_a)
        self.impl = check_impl(self.name, impl, self.impls)
        p = numbers(self.name, params, defaults.APF, _RANGES)
        self.k2, self.k3 = float(p["k2"]), float(p["k3"])
        self.eps_m, self.eps_t, self.eps_s = float(p["eps_m"]), float(p["eps_t"]), float(p["eps_s"])
        self.r_s_prime = checked_r_s_prime(self.name, tube, self.r_s, self.r_a)
        self.pairs = PairTerm(self.r_s, self.r_a, self.k2, self.eps_m, self.eps_s)
        # Where k / (eps x^2) reaches the caps; both lie in the k / (eps x) piece (x < r x1).
        self._x_cap = self.pairs.x_cap
        self._near_push_one = self.pairs.near_push_one
        self.push_0 = self.pairs.push_0  # coincident robots [m/s]
        self.d_cap = math.sqrt(self.k3 / (self.eps_t * WALL_MAX))  # the tube term's clamp [m]
        x1 = sat_knots(self.eps_s)[0]
        if not (self._x_cap < self.pairs.r_m * x1 and self.d_cap < self.r_s_prime * x1):
            raise ControllerError("apf: r_s or r_s' is too small for these k2, k3, eps_m, eps_t")
        self.compiled: Any = None  # the compiled calls (impl=compiled)
        if self.impl == "compiled" and self.dim == 3:
            from controllers.compiled.apf3d_kernel import CompiledAPF3D

            self.compiled = CompiledAPF3D(self)
        elif self.impl == "compiled":
            from controllers.compiled.apf_kernel import CompiledAPF

            self.compiled = CompiledAPF(self)

    def describe(self) -> dict[str, Any]:
        """Controller name, implementation and its five parameters."""
        return {
            "controller": self.name,
            "impl": self.impl,
            "k2": self.k2,
            "k3": self.k3,
            "eps_m": self.eps_m,
            "eps_t": self.eps_t,
            "eps_s": self.eps_s,
        }

    # -- centralized: numpy over robots and pairs ----------------------------------------
    def _velocities(
        self,
        positions: NDArray[np.float64],
        v_max: NDArray[np.float64],
        neighbours: Neighbours,
    ) -> NDArray[np.float64]:
        """All robots [m/s], (M, 2): one ``tube.project``, then numpy over robots and pairs
        (``APFCalls``)."""
        if self.compiled is not None:
            return self._compiled_velocities(positions, v_max, neighbours)
        if self.dim == 3:
            return apf3d.velocities(self, positions, v_max, neighbours)
        return self._apf_velocities(positions, v_max, neighbours)

    def _drive(self, f: Frame, v_max: NDArray[np.float64]) -> NDArray[np.float64]:
        """v_m,i: full speed along t_c."""
        return v_max

    def _tube_term(
        self, positions: NDArray[np.float64], f: Frame
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """dV_t/dd(d_t,i) u_i; d_t <= 0: w = -WALL_MAX, full speed to the midpoint."""
        w = dbarrier(
            np.maximum(f.d_t, self.d_cap), self.r_s_prime, self.r_a, self.k3, self.eps_t, self.eps_s
        )
        return w * f.u[:, 0], w * f.u[:, 1]

    # -- distributed: one robot, plain floats --------------------------------------------
    def _velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
    ) -> NDArray[np.float64]:
        """One robot [m/s], (2,): one ``tube.project_one``, then floats over its neighbours
        (``APFCalls``)."""
        if self.compiled is not None:
            return self._compiled_velocity_one(
                position, v_max, neighbour_positions, index, neighbour_indices
            )
        if self.dim == 3:
            return apf3d.velocity_one(
                self, position, v_max, neighbour_positions, index, neighbour_indices
            )
        return self._apf_velocity_one(
            position, v_max, neighbour_positions, index, neighbour_indices
        )

    def _drive_one(self, fp: FramePoint, v_max: float) -> float:
        return v_max

    def _tube_term_one(self, px: float, py: float, fp: FramePoint) -> tuple[float, float] | None:
        d = fp.d_t
        if not d < self.r_a:  # beyond r_a the barrier is flat: no term
            return None
        d = d if d > self.d_cap else self.d_cap  # d_t <= 0: w = -WALL_MAX, as above
        w = dbarrier_one(d, self.r_s_prime, self.r_a, self.k3, self.eps_t, self.eps_s)
        return w * fp.ux, w * fp.uy
