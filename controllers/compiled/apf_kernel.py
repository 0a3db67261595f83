"""Compiled ``apf`` (eq. modifiedcontroller, METHODS.md 4.1): one robot, and loops over robots.

:func:`velocity` is ``APF._velocity_one`` in numba, the same operations in the same order
(the smooth functions of ``controllers.smooth`` written out on floats, the pair sum of
``controllers.pair_term.PairTerm.sums_one`` apart,
the coincident-robot count, the tube term clamped at d_cap, the saturation), on the frame
of ``geometry.frame_one``. The centralized call (:func:`velocities`) is a single-thread
loop over robots that projects every robot, then runs :func:`velocity` on each robot's
CSR neighbours in their order: a robot's velocity is bit for bit the one its own
distributed call returns. :func:`timed_distributed` is the distributed call of every robot
at one state with the clock read inside compiled code (METHODS.md 5).

APF parameters travel as a float tuple ``P`` (see ``APFParams``), neighbours as
positions with a per-neighbour flag ``lower`` (this robot's id is below the
neighbour's; it only matters for coincident robots).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import RobotTimes
from controllers.compiled.geometry import (
    DT,
    NX,
    NY,
    TX,
    TY,
    UX,
    UY,
    GeometryLayout,
    frame_one,
)
from controllers.compiled.geometry import frames as frames_of
from controllers.compiled.native import monotonic_ns
from controllers.smooth import COT_67_5, SIN_45

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class APFParams(NamedTuple):
    """The numbers of ``controllers.apf.APF`` that the velocity needs."""

    r_m: float  # 2 r_s [m], d1 of sigma_m
    d2_m: float  # r_a + r_s [m]
    k2: float
    eps_m: float
    eps_s: float
    x_cap: float  # below it the pair term continues as PAIR_MAX (1 + 2 ln(x_cap / x)) [m]
    log_x_cap: float
    push_0: float  # coincident robots [m/s]
    pair_max: float
    r_a: float
    d_cap: float  # the tube term's clamp [m]
    r_s_prime: float
    k3: float
    eps_t: float


@njit(cache=True, inline="always")
def dbarrier(x: float, r: float, d2: float, k: float, eps: float, eps_s: float) -> float:
    """``smooth.dbarrier_one``: d/dx of k sigma(x, r, d2) / (eps x + r (y - s(y))), y = x / r."""
    out = 0.0
    if x < d2:
        y = x / r
        x2 = 1.0 + eps_s * COT_67_5
        e, de = 0.0, 0.0  # (y - s(y), 1 - s'(y)), eq. sat
        if y <= x2 - SIN_45 * eps_s:
            pass
        elif y >= x2:
            e, de = y - 1.0, 1.0
        else:
            ya = y - x2
            root = math.sqrt(eps_s * eps_s - ya * ya)
            e, de = y - ((1.0 - eps_s) + root), 1.0 - (-ya / root)
        den = eps * x + r * e
        den2 = den * den
        if den2 == 0.0:  # x = 0 or den^2 underflows: the pole
            out = -math.inf
        else:
            w = d2 - r  # sigma and its derivative, eq. zerofunction
            t = (x - r) / w
            sg, dsg = 1.0, 0.0
            if t >= 1.0:
                sg = 0.0
            elif t > 0.0:
                sg, dsg = 1.0 - t * t * (3.0 - 2.0 * t), -6.0 * t * (1.0 - t) / w
            out = k * (dsg * den - sg * (eps + de)) / den2
    return out


@njit(cache=True, inline="always")
def pair_sums(
    P: Any, px: float, py: float, npos: FloatArray, lower: NDArray[np.bool_], k: int
) -> tuple[float, float, int]:
    """``PairTerm.sums_one`` of eq. Vmij for the robot at (px, py) and its first k
    neighbours npos[:k]: (sum_x, sum_y [m/s], net), net the coincident neighbours (+1 for
    each higher id, -1 for each lower one). P: any parameter tuple with the fields of
    ``APFParams``' pair part (``apf-panel``'s too)."""
    sx = sy = 0.0  # the pair sum apart, as the python calls
    net = 0
    for q in range(k):
        dx, dy = px - npos[q, 0], py - npos[q, 1]
        x = math.hypot(dx, dy)
        if x < P.d2_m:
            if x == 0.0:
                net += 1 if lower[q] else -1
            else:
                if x < P.x_cap:
                    push = P.pair_max * (1.0 + 2.0 * (P.log_x_cap - math.log(x)))
                else:
                    push = -dbarrier(x, P.r_m, P.d2_m, P.k2, P.eps_m, P.eps_s)
                sx += push * (dx / x)
                sy += push * (dy / x)
    return sx, sy, net


@njit(cache=True, inline="always")
def velocity(
    P: APFParams,
    px: float,
    py: float,
    v_max: float,
    fp: Any,
    npos: FloatArray,
    lower: NDArray[np.bool_],
    k: int,
) -> tuple[float, float]:
    """One robot's velocity [m/s] from its frame fp and its first k neighbours npos[:k]."""
    sx, sy, net = pair_sums(P, px, py, npos, lower, k)
    vx, vy = v_max * fp[TX] + sx, v_max * fp[TY] + sy
    if net:
        vx += (net * P.push_0) * fp[NX]
        vy += (net * P.push_0) * fp[NY]
    d = fp[DT]
    if d < P.r_a:  # d_t <= 0: w = -WALL_MAX, full speed to the midpoint
        d = d if d > P.d_cap else P.d_cap
        w = dbarrier(d, P.r_s_prime, P.r_a, P.k3, P.eps_t, P.eps_s)
        vx += w * fp[UX]
        vy += w * fp[UY]
    n = math.hypot(vx, vy)
    if n > v_max:
        vx, vy = vx * (v_max / n), vy * (v_max / n)
    return vx, vy


@njit(cache=True)
def velocity_one(
    F: FloatArray,
    T: GeometryLayout,
    P: APFParams,
    position: FloatArray,
    v_max: float,
    npos: FloatArray,
    lower: NDArray[np.bool_],
    out: FloatArray,
    times: NDArray[np.int64],
) -> None:
    """The distributed call of one robot into ``out`` (2,); times: clock before, after the
    projection, at the end [ns]."""
    times[0] = monotonic_ns()
    fp = frame_one(F, T, position[0], position[1])
    times[1] = monotonic_ns()
    out[0], out[1] = velocity(P, position[0], position[1], v_max, fp, npos, lower, len(npos))
    times[2] = monotonic_ns()


@njit(cache=True, inline="always")
def neighbour_scratch(indptr: IntArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Buffers for the neighbours of the robot with the most: positions and ``lower``."""
    width = 0
    for i in range(len(indptr) - 1):
        width = max(width, indptr[i + 1] - indptr[i])
    return np.empty((width, 2)), np.empty(width, dtype=np.bool_)


@njit(cache=True, inline="always")
def gather_neighbours(
    positions: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    i: int,
    ids: bool,
    npos: FloatArray,
    lower: NDArray[np.bool_],
) -> int:
    """Robot i's neighbours' positions into npos, ``lower`` from ids (all True without)."""
    k = 0
    for c in range(indptr[i], indptr[i + 1]):
        j = indices[c]
        npos[k, 0], npos[k, 1] = positions[j, 0], positions[j, 1]
        lower[k] = (i < j) if ids else True
        k += 1
    return k


@njit(cache=True)
def velocities(
    F: FloatArray,
    T: GeometryLayout,
    P: APFParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    frames: FloatArray,
    out: FloatArray,
) -> tuple[int, int]:
    """The centralized call: every robot's velocity into ``out`` (M, 2), single thread.

    frames (M, 16) is scratch for the projections. Returns the time of the projections
    and of the APF terms [ns] (the geometry / build split).
    """
    t0 = monotonic_ns()
    frames_of(F, T, positions, frames)
    return monotonic_ns() - t0, velocities_framed(P, positions, v_max, indptr, indices, frames, out)


@njit(cache=True)
def velocities_framed(
    P: APFParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    frames: FloatArray,
    out: FloatArray,
) -> int:
    """:func:`velocities` from the positions' projections already in ``frames`` (the
    compiled loop hands over those it measured, METHODS.md 3.3); the APF terms' time [ns]."""
    t0 = monotonic_ns()
    npos, lower = neighbour_scratch(indptr)
    for i in range(len(positions)):
        k = gather_neighbours(positions, indptr, indices, i, True, npos, lower)
        fr = frames[i]
        fp = (
            fr[0], fr[1], fr[2], fr[3], fr[4], fr[5], fr[6], fr[7],
            fr[8], fr[9], fr[10], fr[11], fr[12], fr[13], fr[14], fr[15],
        )  # fmt: skip
        out[i, 0], out[i, 1] = velocity(
            P, positions[i, 0], positions[i, 1], v_max[i], fp, npos, lower, k
        )
    return monotonic_ns() - t0


@njit(cache=True)
def timed_distributed(
    F: FloatArray,
    T: GeometryLayout,
    P: APFParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    out: FloatArray,
    geometry_ns: NDArray[np.int64],
    total_ns: NDArray[np.int64],
) -> None:
    """Each robot's own distributed call at one state, timed by a clock read in compiled code.

    Per robot: its neighbours' positions are gathered (its sensed input, untimed, without
    ids as the timing protocol's python call), then the clock is read before the call,
    after its projection and at its end: total_ns[i] and geometry_ns[i] [ns].
    """
    m = len(positions)
    npos, lower = neighbour_scratch(indptr)
    for i in range(m):
        k = gather_neighbours(positions, indptr, indices, i, False, npos, lower)
        t0 = monotonic_ns()
        px, py = positions[i, 0], positions[i, 1]
        fp = frame_one(F, T, px, py)
        t1 = monotonic_ns()
        out[i, 0], out[i, 1] = velocity(P, px, py, v_max[i], fp, npos, lower, k)
        t2 = monotonic_ns()
        geometry_ns[i], total_ns[i] = t1 - t0, t2 - t0


def pair_fields(pairs: Any) -> dict[str, float]:
    """The pair part of a parameter tuple (``APFParams``' first nine fields) from a
    ``controllers.pair_term.PairTerm``."""
    from controllers.pair_term import PAIR_MAX

    return {
        "r_m": pairs.r_m,
        "d2_m": pairs.d2,
        "k2": pairs.k2,
        "eps_m": pairs.eps_m,
        "eps_s": pairs.eps_s,
        "x_cap": pairs.x_cap,
        "log_x_cap": math.log(pairs.x_cap),
        "push_0": pairs.push_0,
        "pair_max": PAIR_MAX,
    }


class KernelCalls:
    """The Python side of an APF form's compiled calls: ``F``, ``T`` (the tube tables), ``P``
    (its parameter tuple) set by the subclass, and its module's ``velocities`` and
    ``velocity_one`` kernels as ``_central`` and ``_one``."""

    F: FloatArray
    T: GeometryLayout
    P: Any
    _central: Any
    _one: Any

    def __init__(self) -> None:
        self._times = np.zeros(3, dtype=np.int64)
        self._frames = np.empty((0, 16))

    def velocities(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """The centralized call: (velocities (M, 2), geometry_ns, build_ns)."""
        m = len(positions)
        if len(self._frames) < m:
            self._frames = np.empty((m, 16))
        out = np.empty((m, 2))
        geo, build = self._central(
            self.F, self.T, self.P, positions, v_max, nb.indptr, nb.indices, self._frames, out
        )
        return out, geo, build

    def velocity_one(
        self,
        position: FloatArray,
        v_max: float,
        neighbour_positions: FloatArray,
        lower: NDArray[np.bool_],
    ) -> Any:
        """One robot's call: (velocity (2,), geometry_ns, build_ns)."""
        out = np.empty(2)
        t = self._times
        npos = np.ascontiguousarray(neighbour_positions, dtype=float).reshape(-1, 2)
        pos = np.ascontiguousarray(position, dtype=float)
        self._one(self.F, self.T, self.P, pos, float(v_max), npos, lower, out, t)
        return out, int(t[1] - t[0]), int(t[2] - t[1])


class CompiledAPF(KernelCalls):
    """The compiled calls of one ``APF`` controller (its tube tables and parameters)."""

    _central = staticmethod(velocities)
    _one = staticmethod(velocity_one)

    def __init__(self, ctrl: Any) -> None:
        super().__init__()
        from controllers.compiled.geometry import tube_tables

        self.F, self.T = tube_tables(ctrl.tube)
        self.P = APFParams(
            **pair_fields(ctrl.pairs),
            r_a=ctrl.r_a,
            d_cap=ctrl.d_cap,
            r_s_prime=ctrl.r_s_prime,
            k3=ctrl.k3,
            eps_t=ctrl.eps_t,
        )

    def timed_distributed(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """Every robot's distributed call at one state: (velocities, ``RobotTimes``)."""
        m = len(positions)
        out = np.empty((m, 2))
        geo, total = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
        timed_distributed(
            self.F, self.T, self.P, positions, v_max, nb.indptr, nb.indices, out, geo, total
        )
        return out, RobotTimes(total_ns=total, geometry_ns=geo, build_ns=total - geo)
