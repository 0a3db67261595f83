"""Compiled ``apf-panel`` (eq. control_highway_dis, METHODS.md 4.2): one robot, and all robots.

:func:`velocity` is ``APFPanel._velocity_one`` in numba, the same operations in the same
order: the line approaching term of eq. Vli (``APFPanel._drive_one``), the pair sum of
eq. Vmij (``apf_kernel.pair_sums``, shared with the compiled ``apf``) and the coincident
push, the panel barriers of eqs. Vtli and Vtri over V_a,i (:func:`tube_push`:
``APFPanel.tube_push_one``, with ``PanelGrid.window_one`` and the closed form of
``controllers.panel_barrier.panel_push_one`` written out on floats), and the saturation,
on the frame of ``geometry.frame_one``. The centralized call (:func:`velocities`) projects
every robot, then runs :func:`velocity` on each robot's CSR neighbours in their order, so
a robot's velocity is bit for bit its own distributed call's; against the python calls
the answers agree to 1e-12 (tested), not to the bit (METHODS.md 4.6).

Parameters and tables travel as one tuple ``P`` (:class:`PanelParams`): the pair part
with the field names of ``apf_kernel.APFParams``, the drive and panel numbers, the nodes'
sections (N, 8) and each wall's panels (2, N, 8).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.apf_kernel import (
    KernelCalls,
    gather_neighbours,
    neighbour_scratch,
    pair_fields,
    pair_sums,
)
from controllers.compiled.geometry import DT, KAPPA, LAM, NX, NY, TX, TY, S, frame_one
from controllers.compiled.geometry import frames as frames_of
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class PanelParams(NamedTuple):
    """The numbers and tables of ``controllers.apf_panel.APFPanel`` that the velocity needs."""

    r_m: float  # 2 r_s [m]; the pair part as apf_kernel.APFParams
    d2_m: float  # r_a + r_s [m]
    k2: float
    eps_m: float
    eps_s: float
    x_cap: float
    log_x_cap: float
    push_0: float
    pair_max: float
    k1: float  # the line approaching term [1/s]
    length: float  # L [m]
    denom_min: float  # lower clip of 1 - kappa lam [-]
    r_a: float  # [m]
    r_s: float  # d of eq. PanelPF [m]
    delta: float  # GAP r_s: psi is linear below rho - r_s = delta [m]
    log_d: float  # ln D of the barrier reading
    k3: float  # [1/s]
    h: float  # node spacing [m]
    n: int  # nodes
    sections: FloatArray  # (N, 8): c, t_c, n_c, lam_min, lam_max of each node's section
    panels: FloatArray  # (2, N, 8): per wall a, t_w, n_in, back, front of each node's panel


# -- eq. PanelPF, one panel (controllers.panel_barrier, scalar functions) ------------------
@njit(cache=True, inline="always")
def _s_fun(z: float) -> float:
    """atan(sqrt z) / sqrt z (z > 0), artanh(sqrt -z) / sqrt -z (z < 0), a series near 0."""
    if abs(z) < 1e-4:
        return 1.0 - z * (1 / 3 - z * (1 / 5 - z * (1 / 7 - z / 9)))
    r = math.sqrt(abs(z))
    if z > 0:
        return math.atan(r) / r
    return math.atanh(min(r, 1.0 - 1e-16)) / r


@njit(cache=True, inline="always")
def _kint(a: float, b: float, h: float, c2: float, d: float) -> float:
    """int_a^b dX / (rho (rho - d)) on a log piece (``panel_barrier._kint_one``)."""
    if a == b:
        return 0.0
    ra, rb = math.hypot(a, h), math.hypot(b, h)
    ab, rr = a * b, ra * rb
    w = (b - a) / (c2 + ab)
    m2 = rr - d * d * (a * a + b * b + h * h) / (rr + ab)
    w2 = d * (b * b - a * a) / ((b * ra + a * rb) * m2)
    return w * _s_fun(c2 * w * w) + w2 * _s_fun(c2 * w2 * w2)


@njit(cache=True, inline="always")
def _asinh_diff(a: float, b: float, h: float) -> float:
    """asinh(b / h) - asinh(a / h) without cancellation (``panel_barrier._asinh_diff_one``)."""
    if a == b:
        return 0.0
    ra, rb = math.hypot(a, h), math.hypot(b, h)
    if a >= 0.0:
        return math.log((b + rb) / (a + ra))
    if b <= 0.0:
        return math.log((abs(a) + ra) / (abs(b) + rb))
    return math.log(b + rb) + math.log(abs(a) + ra) - 2.0 * math.log(h)


@njit(cache=True, inline="always")
def _psi(rho: float, d: float, delta: float, log_d: float) -> float:
    """psi(rho) = ln D - ln(rho - d), linear below rho - d = delta."""
    gap = rho - d
    if gap >= delta:
        return log_d - math.log(gap)
    return log_d - math.log(delta) + (delta - gap) / delta


@njit(cache=True, inline="always")
def panel_push(
    px: float, py: float, pan: FloatArray, d: float, delta: float, log_d: float
) -> tuple[float, float]:
    """-grad Phi of the panel ``pan`` (a, t_w, n_in, back, front) at (px, py)
    (``panel_barrier.panel_push_one``)."""
    ax, ay, tx, ty, nx, ny, back, front = (
        pan[0], pan[1], pan[2], pan[3], pan[4], pan[5], pan[6], pan[7],
    )  # fmt: skip
    qx, qy = px - ax, py - ay
    xi = qx * tx + qy * ty
    a, b = -back - xi, front - xi
    h = abs(qx * nx + qy * ny)
    c2 = h * h - d * d
    lim = (d + delta) ** 2 - h * h
    xs = math.sqrt(lim) if lim > 0.0 else 0.0
    qh = h * (_kint(min(a, -xs), min(b, -xs), h, c2, d) + _kint(max(a, xs), max(b, xs), h, c2, d))
    lo, hi = min(max(a, -xs), xs), min(max(b, -xs), xs)
    if lo != hi and h > 0.0:
        qh += h * _asinh_diff(lo, hi, h) / delta
    along = _psi(math.hypot(b, h), d, delta, log_d) - _psi(math.hypot(a, h), d, delta, log_d)
    return along * tx + qh * nx, along * ty + qh * ny


# -- V_a,i and the tube term (tube.panels.PanelGrid.window_one, APFPanel.tube_push_one) --
@njit(cache=True, inline="always")
def _section_distance(sec: FloatArray, k: int, px: float, py: float) -> float:
    """dist(p, C(c(s_k))) [m]: the distance to node k's section segment."""
    qx, qy = px - sec[k, 0], py - sec[k, 1]
    a = qx * sec[k, 2] + qy * sec[k, 3]
    b = qx * sec[k, 4] + qy * sec[k, 5]
    e = b - min(max(b, sec[k, 6]), sec[k, 7])
    return math.hypot(a, e)


@njit(cache=True, inline="always")
def _window_end(
    P: PanelParams, px: float, py: float, tau: float, k0: int, d0: float, step: int
) -> float:
    """The end of V_a,i beyond node k0 in direction ``step`` (+1: s_+, -1: s_-) [m]."""
    k, d_in = k0, d0
    while True:
        nxt = k + step
        if not 0 <= nxt < P.n:
            return P.n * P.h if step > 0 else 0.0
        d_out = _section_distance(P.sections, nxt, px, py)
        if not d_out < tau:
            frac = (tau - d_in) / (d_out - d_in)
            return (k + 0.5) * P.h + (nxt - k) * P.h * frac
        k, d_in = nxt, d_out


@njit(cache=True, inline="always")
def tube_push(P: PanelParams, px: float, py: float, s: float, d_t: float) -> tuple[float, float]:
    """-(dV_tl/dp_i + dV_tr/dp_i)^T of one robot [m/s], eqs. Vtli and Vtri."""
    tau = P.r_a + (-d_t if d_t < 0.0 else 0.0)
    h, n = P.h, P.n
    k0 = min(max(int(math.floor(s / h)), 0), n - 1)
    d0 = _section_distance(P.sections, k0, px, py)
    sx = sy = 0.0
    if not d0 < tau:  # an empty V_a,i
        return P.k3 * sx, P.k3 * sy
    hi = _window_end(P, px, py, tau, k0, d0, 1)
    lo = _window_end(P, px, py, tau, k0, d0, -1)
    first, last = max(0, int(math.floor(lo / h)) - 1), min(n, int(math.floor(hi / h)) + 2)
    for side in range(2):
        ax = ay = 0.0
        for k in range(first, last):
            w = min((k + 1) * h, hi) - max(k * h, lo)
            if w > 0.0:
                gx, gy = panel_push(px, py, P.panels[side, k], P.r_s, P.delta, P.log_d)
                ax += w * gx
                ay += w * gy
        sx += ax
        sy += ay
    return P.k3 * sx, P.k3 * sy


# -- the velocity ----------------------------------------------------------------------------
@njit(cache=True, inline="always")
def velocity(
    P: PanelParams,
    px: float,
    py: float,
    v_max: float,
    fp: Any,
    npos: FloatArray,
    lower: NDArray[np.bool_],
    k: int,
) -> tuple[float, float]:
    """One robot's velocity [m/s] from its frame fp and its first k neighbours npos[:k]."""
    denom = 1.0 - fp[KAPPA] * fp[LAM]
    eta = 1.0 / (denom if denom > P.denom_min else P.denom_min)
    g = min(max(-P.k1 * (fp[S] - P.length) * eta, -v_max), v_max)
    vx, vy = g * fp[TX], g * fp[TY]
    sx, sy, net = pair_sums(P, px, py, npos, lower, k)
    vx += sx
    vy += sy
    if net:
        vx += (net * P.push_0) * fp[NX]
        vy += (net * P.push_0) * fp[NY]
    wx, wy = tube_push(P, px, py, fp[S], fp[DT])
    vx += wx
    vy += wy
    n = math.hypot(vx, vy)
    if n > v_max:
        vx, vy = vx * (v_max / n), vy * (v_max / n)
    return vx, vy


@njit(cache=True)
def velocity_one(
    F: FloatArray,
    T: Any,
    P: PanelParams,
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


@njit(cache=True)
def velocities(
    F: FloatArray,
    T: Any,
    P: PanelParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    frames: FloatArray,
    out: FloatArray,
) -> tuple[int, int]:
    """The centralized call: every robot's velocity into ``out`` (M, 2), single thread.

    frames (M, 16) is scratch for the projections. Returns the time of the projections
    and of the terms [ns] (the geometry / build split).
    """
    t0 = monotonic_ns()
    frames_of(F, T, positions, frames)
    return monotonic_ns() - t0, velocities_framed(P, positions, v_max, indptr, indices, frames, out)


@njit(cache=True)
def velocities_framed(
    P: PanelParams,
    positions: FloatArray,
    v_max: FloatArray,
    indptr: IntArray,
    indices: IntArray,
    frames: FloatArray,
    out: FloatArray,
) -> int:
    """:func:`velocities` from the positions' projections already in ``frames`` (the
    compiled loop hands over those it measured, METHODS.md 3.3); the terms' time [ns]."""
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


class CompiledPanel(KernelCalls):
    """The compiled calls of one ``APFPanel`` controller (its tube tables, parameters and
    the panel tables it built)."""

    _central = staticmethod(velocities)
    _one = staticmethod(velocity_one)

    def __init__(self, ctrl: Any) -> None:
        super().__init__()
        from controllers.compiled.geometry import tube_tables
        from controllers.panel_barrier import GAP
        from tube.panels import SIDES

        self.F, self.T = tube_tables(ctrl.tube)
        grid = ctrl.grid
        sections = np.column_stack((grid.c, grid.t, grid.nrm, grid.lo, grid.hi))
        panels = np.stack([ctrl.panel_table(side).T for side in SIDES])
        self.P = PanelParams(
            **pair_fields(ctrl.pairs),
            k1=ctrl.k1,
            length=float(ctrl.tube.length),
            denom_min=ctrl.denom_min,
            r_a=ctrl.r_a,
            r_s=ctrl.r_s,
            delta=GAP * ctrl.r_s,
            log_d=ctrl.log_d,
            k3=ctrl.k3,
            h=float(grid.h),
            n=int(grid.n),
            sections=np.ascontiguousarray(sections, dtype=float),
            panels=np.ascontiguousarray(panels, dtype=float),
        )
