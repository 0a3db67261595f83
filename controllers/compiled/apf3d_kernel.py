"""Compiled ``apf`` on a three-dimensional tube (METHODS.md 4.1, 2.10): one robot, and all.

:func:`velocity` is ``controllers.apf3d.velocity_one`` in numba, the same operations in
the same order: the line term v_m t_c, the pair sum of eq. Vmij in R^3 apart
(``PairTerm.sums_one_3d``: x = |p_i - p_j| the Euclidean norm, the near-contact
continuation, the coincident-robot count), the coincident push along ``normal_of(t_c)``,
the tube term of eq. Vti on d_t clamped at d_cap along u, and the saturation; on the
frame of ``geometry3d.frame_one``. The centralized call (:func:`velocities`) is a
single-thread loop over robots that projects every robot, then runs :func:`velocity` on
each robot's CSR neighbours in their order, so a robot's centralized velocity is bit for
bit its own distributed call's (as in 2-D, ``apf_kernel``); the python centralized call
sums the pairs in another order (numpy's bincount), within 1e-12 m/s.
:func:`timed_distributed` is every robot's distributed call at one state, with the clock
read inside compiled code (METHODS.md 5). Parameters: ``apf_kernel.APFParams``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import RobotTimes
from controllers.compiled.apf_kernel import APFParams, dbarrier, pair_fields
from controllers.compiled.geometry3d import (
    DT,
    FIELDS,
    TX,
    TY,
    TZ,
    UX,
    UY,
    UZ,
    Geometry3DLayout,
    frame_one,
)
from controllers.compiled.geometry3d import frames as frames_of
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@njit(cache=True, inline="always")
def normal_of(tx: float, ty: float, tz: float) -> tuple[float, float, float]:
    """``controllers.apf3d.normal_of`` of one unit tangent: e - (e^T t) t normalized, e the
    world axis least aligned with t (the lowest index on ties)."""
    ax = 0
    if abs(ty) < abs(tx):
        ax = 1
    if abs(tz) < abs((tx, ty)[ax]):
        ax = 2
    dot = (tx, ty, tz)[ax]
    rx, ry, rz = -dot * tx, -dot * ty, -dot * tz
    if ax == 0:
        rx = 1.0 - dot * tx
    elif ax == 1:
        ry = 1.0 - dot * ty
    else:
        rz = 1.0 - dot * tz
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    return rx / n, ry / n, rz / n


@njit(cache=True, inline="always")
def pair_sums(
    P: Any, px: float, py: float, pz: float, npos: FloatArray, lower: NDArray[np.bool_], k: int
) -> tuple[float, float, float, int]:
    """``PairTerm.sums_one_3d`` for the robot at p and its first k neighbours npos[:k]:
    (sum_x, sum_y, sum_z [m/s], net)."""
    sx = sy = sz = 0.0
    net = 0
    for q in range(k):
        dx, dy, dz = px - npos[q, 0], py - npos[q, 1], pz - npos[q, 2]
        x = math.sqrt(dx * dx + dy * dy + dz * dz)
        if x < P.d2_m:
            if x == 0.0:
                net += 1 if lower[q] else -1
            else:
                if x < P.x_cap:
                    push = P.pair_max * (1.0 + 2.0 * (P.log_x_cap - math.log(x)))
                else:
                    push = -dbarrier(x, P.r_m, P.d2_m, P.k2, P.eps_m, P.eps_s)
                scale = push / x
                sx += scale * dx
                sy += scale * dy
                sz += scale * dz
    return sx, sy, sz, net


@njit(cache=True, inline="always")
def velocity(
    P: APFParams,
    px: float,
    py: float,
    pz: float,
    v_max: float,
    fp: Any,
    npos: FloatArray,
    lower: NDArray[np.bool_],
    k: int,
) -> tuple[float, float, float]:
    """One robot's velocity [m/s] from its frame fp and its first k neighbours npos[:k]."""
    tx, ty, tz = fp[TX], fp[TY], fp[TZ]
    vx, vy, vz = v_max * tx, v_max * ty, v_max * tz
    sx, sy, sz, net = pair_sums(P, px, py, pz, npos, lower, k)
    vx += sx
    vy += sy
    vz += sz
    if net:
        nx, ny, nz = normal_of(tx, ty, tz)
        vx += (net * P.push_0) * nx
        vy += (net * P.push_0) * ny
        vz += (net * P.push_0) * nz
    d = fp[DT]
    if d < P.r_a:  # d_t <= 0: w = -WALL_MAX, full speed back toward the centre line
        d = d if d > P.d_cap else P.d_cap
        w = dbarrier(d, P.r_s_prime, P.r_a, P.k3, P.eps_t, P.eps_s)
        vx += w * fp[UX]
        vy += w * fp[UY]
        vz += w * fp[UZ]
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n > v_max:
        vx, vy, vz = vx * (v_max / n), vy * (v_max / n), vz * (v_max / n)
    return vx, vy, vz


@njit(cache=True)
def velocity_one(
    F: FloatArray,
    T: Geometry3DLayout,
    P: APFParams,
    position: FloatArray,
    v_max: float,
    npos: FloatArray,
    lower: NDArray[np.bool_],
    out: FloatArray,
    times: NDArray[np.int64],
) -> None:
    """The distributed call of one robot into ``out`` (3,); times: clock before, after the
    projection, at the end [ns]."""
    times[0] = monotonic_ns()
    px, py, pz = position[0], position[1], position[2]
    fp = frame_one(F, T, px, py, pz)
    times[1] = monotonic_ns()
    out[0], out[1], out[2] = velocity(P, px, py, pz, v_max, fp, npos, lower, len(npos))
    times[2] = monotonic_ns()


@njit(cache=True, inline="always")
def gather(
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
        npos[k, 0], npos[k, 1], npos[k, 2] = positions[j, 0], positions[j, 1], positions[j, 2]
        lower[k] = (i < j) if ids else True
        k += 1
    return k


@njit(cache=True, inline="always")
def scratch(indptr: IntArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Buffers for the neighbours of the robot with the most: positions and ``lower``."""
    width = 0
    for i in range(len(indptr) - 1):
        width = max(width, indptr[i + 1] - indptr[i])
    return np.empty((width, 3)), np.empty(width, dtype=np.bool_)


@njit(cache=True)
def velocities(
    F: FloatArray,
    T: Geometry3DLayout,
    P: APFParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    frames: FloatArray,
    out: FloatArray,
) -> tuple[int, int]:
    """The centralized call: every robot's velocity into ``out`` (M, 3), single thread;
    frames (M, 28) is scratch. Returns the time of the projections and of the APF terms
    [ns] (the geometry / build split)."""
    t0 = monotonic_ns()
    frames_of(F, T, positions, frames)
    t1 = monotonic_ns()
    npos, lower = scratch(indptr)
    for i in range(len(positions)):
        k = gather(positions, indptr, indices, i, True, npos, lower)
        fr = frames[i]
        fp = (
            fr[0], fr[1], fr[2], fr[3], fr[4], fr[5], fr[6], fr[7], fr[8], fr[9], fr[10],
            fr[11], fr[12], fr[13], fr[14], fr[15], fr[16], fr[17], fr[18], fr[19], fr[20],
            fr[21], fr[22], fr[23], fr[24], fr[25], fr[26], fr[27],
        )  # fmt: skip
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        out[i, 0], out[i, 1], out[i, 2] = velocity(P, px, py, pz, v_max[i], fp, npos, lower, k)
    return t1 - t0, monotonic_ns() - t1


@njit(cache=True)
def timed_distributed(
    F: FloatArray,
    T: Geometry3DLayout,
    P: APFParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    out: FloatArray,
    geometry_ns: NDArray[np.int64],
    total_ns: NDArray[np.int64],
) -> None:
    """Each robot's own distributed call at one state, timed by a clock read in compiled
    code (``apf_kernel.timed_distributed`` in R^3: neighbours gathered untimed, no ids)."""
    npos, lower = scratch(indptr)
    for i in range(len(positions)):
        k = gather(positions, indptr, indices, i, False, npos, lower)
        t0 = monotonic_ns()
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        fp = frame_one(F, T, px, py, pz)
        t1 = monotonic_ns()
        out[i, 0], out[i, 1], out[i, 2] = velocity(P, px, py, pz, v_max[i], fp, npos, lower, k)
        t2 = monotonic_ns()
        geometry_ns[i], total_ns[i] = t1 - t0, t2 - t0


class CompiledAPF3D:
    """The compiled calls of one ``APF`` controller on a three-dimensional tube."""

    def __init__(self, ctrl: Any) -> None:
        from controllers.compiled.geometry3d import tube_tables3d

        self.F, self.T = tube_tables3d(ctrl.tube)
        self.P = APFParams(
            **pair_fields(ctrl.pairs),
            r_a=ctrl.r_a,
            d_cap=ctrl.d_cap,
            r_s_prime=ctrl.r_s_prime,
            k3=ctrl.k3,
            eps_t=ctrl.eps_t,
        )
        self._times = np.zeros(3, dtype=np.int64)
        self._frames = np.empty((0, FIELDS))

    def velocities(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """The centralized call: (velocities (M, 3), geometry_ns, build_ns)."""
        m = len(positions)
        if len(self._frames) < m:
            self._frames = np.empty((m, FIELDS))
        out = np.empty((m, 3))
        pos = np.ascontiguousarray(positions, dtype=float)
        vm = np.ascontiguousarray(v_max, dtype=float)
        geo, build = velocities(
            self.F, self.T, self.P, pos, vm, nb.indptr, nb.indices, self._frames, out
        )
        return out, geo, build

    def velocity_one(
        self,
        position: FloatArray,
        v_max: float,
        neighbour_positions: FloatArray,
        lower: NDArray[np.bool_],
    ) -> Any:
        """One robot's call: (velocity (3,), geometry_ns, build_ns)."""
        out = np.empty(3)
        t = self._times
        npos = np.ascontiguousarray(neighbour_positions, dtype=float).reshape(-1, 3)
        pos = np.ascontiguousarray(position, dtype=float)
        velocity_one(self.F, self.T, self.P, pos, float(v_max), npos, lower, out, t)
        return out, int(t[1] - t[0]), int(t[2] - t[1])

    def timed_distributed(self, positions: FloatArray, v_max: FloatArray, nb: Any) -> Any:
        """Every robot's distributed call at one state: (velocities, ``RobotTimes``)."""
        m = len(positions)
        out = np.empty((m, 3))
        geo, total = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
        pos = np.ascontiguousarray(positions, dtype=float)
        vm = np.ascontiguousarray(v_max, dtype=float)
        timed_distributed(self.F, self.T, self.P, pos, vm, nb.indptr, nb.indices, out, geo, total)
        return out, RobotTimes(total_ns=total, geometry_ns=geo, build_ns=total - geo)
