"""``apf`` on a three-dimensional tube: eq. modifiedcontroller in R^3 (METHODS.md 4.1, 2.10).

    v_i = sat( v_m,i t_c(p_i) + sum_{j in N_i} b_ij (p_i - p_j) + dV_t/dd(d_t,i) u_i , v_m,i )

term for term the plane controller's (``controllers.apf``): the line term along the
unit tangent t_c of the foot point, the pair term of eq. Vmij with the Euclidean
distance in R^3 (``PairTerm.sums_3d``), the tube term of eq. Vti on d_t = r_t(s) -
|p - c(s)| along u = (p - c(s)) / |p - c(s)|, and the vector saturation. The tube term
is again -(I - t t^T) c_i: grad d_t = r_t'(s) grad s - u with grad s parallel to t_c at
the foot point (``tube.projection3d``), so the projection leaves dV_t/dd u.

Singular cases as in 2-D (``controllers.apf``): d_t <= 0 clamps the tube term at
-WALL_MAX u (full speed back toward the centre line); p on the centre line has u = 0 (no
tube term, as u = 0 at p = m in 2-D); coincident robots push along ``normal_of(t_c)``,
the unit normal that both robots evaluate identically from the common tangent (in 2-D,
n_c), +1 for the lower index. Both calls make one foot-point query each
(``Tube3D.project`` / ``project_one``), timed as geometry.
"""

from __future__ import annotations

import math
from time import perf_counter_ns
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from controllers.base import CallInfo
from controllers.neighbours import Neighbours
from controllers.smooth import dbarrier, dbarrier_one

if TYPE_CHECKING:
    from controllers.apf import APF

F64 = NDArray[np.float64]


def normal_of(t: F64) -> F64:
    """A unit normal of each unit tangent t (M, 3): e - (e^T t) t normalized, e the world axis
    least aligned with t (the lowest index on ties)."""
    axis = np.argmin(np.abs(t), axis=1)
    e = np.zeros_like(t)
    e[np.arange(len(t)), axis] = 1.0
    r = e - np.sum(e * t, axis=1)[:, None] * t
    return r / np.sqrt(np.sum(r * r, axis=1))[:, None]


def velocities(ctrl: APF, positions: F64, v_max: F64, neighbours: Neighbours) -> F64:
    """All robots [m/s], (M, 3): one ``Tube3D.project``, then numpy over robots and pairs."""
    t0 = perf_counter_ns()
    f: Any = ctrl.tube.project(positions)
    t1 = perf_counter_ns()
    v = v_max[:, None] * f.t
    sums, net = ctrl.pairs.sums_3d(positions, neighbours)
    v += sums
    if net is not None:  # coincident robots: +1 for the lower index, -1 for the higher
        v += (net * ctrl.pairs.push_0)[:, None] * normal_of(f.t)
    w = dbarrier(
        np.maximum(f.d_t, ctrl.d_cap), ctrl.r_s_prime, ctrl.r_a, ctrl.k3, ctrl.eps_t, ctrl.eps_s
    )
    v += w[:, None] * f.u
    n = np.sqrt(np.sum(v * v, axis=1))
    v *= (v_max / np.where(n > v_max, n, v_max))[:, None]
    ctrl.last = CallInfo(geometry_ns=t1 - t0, build_ns=perf_counter_ns() - t1)
    return v


def velocity_one(
    ctrl: APF,
    position: F64,
    v_max: float,
    neighbour_positions: F64,
    index: int | None = None,
    neighbour_indices: NDArray[np.intp] | None = None,
) -> F64:
    """One robot [m/s], (3,): one ``Tube3D.project_one``, then floats over its neighbours."""
    t0 = perf_counter_ns()
    px, py, pz = position.tolist()
    fp: Any = ctrl.tube.project_one(px, py, pz)  # type: ignore[call-arg]
    t1 = perf_counter_ns()
    vx, vy, vz = v_max * fp.tx, v_max * fp.ty, v_max * fp.tz
    sx, sy, sz, net = ctrl.pairs.sums_one_3d(
        (px, py, pz), neighbour_positions, index, neighbour_indices
    )
    vx += sx
    vy += sy
    vz += sz
    if net:
        nx, ny, nz = normal_of(np.array([[fp.tx, fp.ty, fp.tz]]))[0].tolist()
        vx += (net * ctrl.pairs.push_0) * nx
        vy += (net * ctrl.pairs.push_0) * ny
        vz += (net * ctrl.pairs.push_0) * nz
    d = fp.d_t
    if d < ctrl.r_a:  # beyond r_a the barrier is flat: no term
        d = d if d > ctrl.d_cap else ctrl.d_cap
        w = dbarrier_one(d, ctrl.r_s_prime, ctrl.r_a, ctrl.k3, ctrl.eps_t, ctrl.eps_s)
        vx += w * fp.ux
        vy += w * fp.uy
        vz += w * fp.uz
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n > v_max:
        vx, vy, vz = vx * (v_max / n), vy * (v_max / n), vz * (v_max / n)
    ctrl.last = CallInfo(geometry_ns=t1 - t0, build_ns=perf_counter_ns() - t1)
    return np.array((vx, vy, vz))
