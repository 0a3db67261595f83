"""Acceleration-level CBF-QP rows (``order=2``, METHODS.md 4.8), built vectorized; no solver here.

The robots are double integrators p_dot = v, v_dot = a; the decision variables are the
accelerations a_i [m/s^2] (and, relaxed, one slack delta_i per robot). The QPs have the
form of ``controllers.qp_rows`` (minimize 0.5 x^T P x + q^T x + const s.t. G x <= h), with

    minimize  sum_i |a_i - a_hat_i|^2,   a_hat_i = k_v (v_m,i t_c(p_i) - v_i)

(the paper's line term v_m,i t_c as the velocity to track, eq. modifiedcontroller) and rows
(``controllers.barrier2`` for h, h_dot and h_ddot):

- pair (i, j): h_ddot + k1 h_dot + k0 h >= 0 with h = h_ij, that is
  -2 p_ij^T (a_i - a_j) <= 2 |v_ij|^2 + k1 h_dot + k0 h [m^2/s^2];
- tube (robots with d_t < r_a): -grad d_t^T a_i <= v_i^T (Hess d_t) v_i + k1 grad d_t^T v_i
  + k0 (d_t - r_s') [m/s^2];
- speed: the K-gon of the velocity QPs (a vertex on t_c) on the velocity after a control
  period T, n_k^T (v_i + a_i T) <= max(v_m,i cos(pi/K), n_k^T v_i): a face already crossed
  (by at most the polygon's gap to the disc) may not be crossed further; a = 0 satisfies it;
- acceleration: the K-gon inscribed in |a_i| <= a_max with a vertex on a_hat_i (on t_c
  where a_hat_i = 0), n_k^T a_i <= a_max cos(pi/K).

Per robot the "speed" block holds its K speed rows and then its K acceleration rows. Unlike
the velocity QPs, x = 0 satisfies the barrier rows only where their right-hand sides are
>= 0, so the hard QP can be infeasible (claim (d)); the relaxed QP is feasible with a = 0
and delta_i = max(0, -rhs) (the speed and acceleration rows hold at a = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from controllers.qp_rows import (
    CentralBuilder,
    CentralQP,
    DenseQP,
    OneBuilder,
    RowParams,
    _make_pattern,
    speed_base,
    speed_rows,
    tube_active,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
HEADING_MIN = 1e-12  # |a_hat| below this [m/s^2]: the acceleration polygon turns to t_c


@dataclass(frozen=True)
class Order2Params:
    """The order-2 rows' numbers: gains, the acceleration limit and the control period."""

    k0: float  # alpha_1 alpha_2 [1/s^2]
    k1: float  # alpha_1 + alpha_2 [1/s]
    k_v: float  # gain of the nominal a_hat = k_v (v_m t_c - v) [1/s]
    a_max: float  # bound on |a_i| [m/s^2]
    period: float  # T, the control period the speed rows look ahead over [s]
    split: str = "half"  # the distributed pair rows' shares: half | closing (OneBuilder2)


@dataclass
class CentralQP2(CentralQP):
    """:class:`controllers.qp_rows.CentralQP` of the order-2 rows: ``velocities(x)`` gives the
    accelerations (M, 2) [m/s^2]; ``pair_h`` the pair barriers h_ij [m^2] (a pair already
    negative counts in CallInfo.infeasible_pair)."""

    pair_h: FloatArray | None = None


@dataclass
class DenseQP2(DenseQP):
    """:class:`controllers.qp_rows.DenseQP` of one robot's order-2 rows (x = [a_x, a_y(,
    delta)]); ``pair_h`` as :class:`CentralQP2`'s."""

    pair_h: FloatArray | None = None


def _double_base(sides: int) -> FloatArray:
    """The speed K-gon's normals twice, (2K, 2): the speed rows, then the acceleration rows."""
    base = speed_base(sides)
    return np.vstack([base, base])


def _headings(a_hat: FloatArray, t: FloatArray) -> FloatArray:
    """Unit headings of a_hat (M, 2); t_c where |a_hat| < HEADING_MIN."""
    norm = np.hypot(a_hat[:, 0], a_hat[:, 1])
    small = norm < HEADING_MIN
    out = np.where(small[:, None], t, a_hat / np.where(small, 1.0, norm)[:, None])
    return np.ascontiguousarray(out)


SPLIT_EPS = 0.05  # [m/s]: split=closing shares a pair at rest (or parting) in halves
SPLITS = ("half", "closing")


def shares(split: str, d: FloatArray, v_i: FloatArray, v_j: FloatArray) -> Any:
    """Robot i's shares sigma_ij of its pair rows (OneBuilder2), d = p_i - p_j (k, 2)."""
    if split == "half":
        return 0.5
    dist = np.sqrt((d * d).sum(axis=1))
    dist = np.where(dist > 0.0, dist, 1.0)
    c_i = np.maximum(-(d @ v_i) / dist, 0.0)
    c_j = np.maximum((d * v_j).sum(axis=1) / dist, 0.0)
    return (c_i + SPLIT_EPS) / (c_i + c_j + 2.0 * SPLIT_EPS)


class CentralBuilder2(CentralBuilder):
    """The centralized order-2 QP (module docstring), on the pattern machinery of
    :class:`controllers.qp_rows.CentralBuilder` with 2K rows per robot in its speed block."""

    def __init__(self, params: RowParams, o2: Order2Params) -> None:
        super().__init__(params)
        self.o2 = o2
        self.sides = params.speed_sides
        self.half = speed_base(params.speed_sides)

    _base = staticmethod(_double_base)

    def build(  # type: ignore[override]
        self,
        positions: FloatArray,
        velocities: FloatArray,
        v_max: FloatArray,
        t: FloatArray,
        d_t: FloatArray,
        grad_d_t: FloatArray,
        curvature: FloatArray,
        pairs: IntArray,
    ) -> CentralQP2:
        """The QP for M robots at ``positions`` [m] moving at ``velocities`` [m/s] with
        headings t_c, margins d_t [m], gradients grad d_t, v^T (Hess d_t) v [m/s^2]
        (``barrier2.tube_curvature``), all (M,) or (M, 2), pairs (P, 2) with i < j."""
        pr, o2 = self.params, self.o2
        m, k = len(positions), self.sides
        tube_idx = np.flatnonzero(tube_active(d_t, pr.r_a))
        pat = self._pattern
        changed = not (
            pat is not None
            and pat.key == (m, pr.relax, len(pairs), len(tube_idx))
            and np.array_equal(pat.pairs, pairs)
            and np.array_equal(pat.tube_idx, tube_idx)
        )
        if changed:
            pat = self._pattern = _make_pattern(m, pairs, tube_idx, 2 * k, pr, 2)
        assert pat is not None
        i, j = pairs[:, 0], pairs[:, 1]
        v = velocities
        d = positions[i] - positions[j]
        w = v[i] - v[j]
        h = (d * d).sum(axis=1) - 4.0 * pr.r_s * pr.r_s
        b_p = 2.0 * (w * w).sum(axis=1) + o2.k1 * 2.0 * (d * w).sum(axis=1) + o2.k0 * h
        a_p = -2.0 * d
        g = grad_d_t[tube_idx]
        v_t = v[tube_idx]
        b_t = (
            curvature[tube_idx]
            + o2.k1 * (g * v_t).sum(axis=1)
            + o2.k0 * (d_t[tube_idx] - pr.r_s_prime)
        )
        a_hat = o2.k_v * (v_max[:, None] * t - v)
        normals = np.empty((m, 2 * k, 2))
        _, c_v = speed_rows(t, v_max, self.half, out=normals[:, :k])
        speed_rows(_headings(a_hat, t), v_max, self.half, out=normals[:, k:])
        nv = np.einsum("mkd,md->mk", normals[:, :k], v)
        h_s = np.empty((m, 2 * k))
        h_s[:, :k] = (np.maximum(np.asarray(c_v)[:, None], nv) - nv) / o2.period
        h_s[:, k:] = o2.a_max * math.cos(math.pi / k)
        vals = np.empty(len(pat.perm))
        nb = pat.nnz_blocks
        vals[nb["pair_v"]] = np.concatenate([a_p, -a_p], axis=1).ravel()
        vals[nb["tube_v"]] = (-g).ravel()
        vals[nb["speed_v"]] = normals.ravel()
        vals[nb["minus_one"]] = -1.0
        rows = pat.rows
        hh = np.empty(pat.shape[0])
        hh[rows["pair"]] = b_p
        hh[rows["tube"]] = b_t
        hh[rows["speed"]] = h_s.ravel()
        hh[rows["slack"]] = 0.0
        G = sp.csc_matrix((vals[pat.perm], pat.indices, pat.indptr), shape=pat.shape)
        q = np.zeros(pat.shape[1])
        q[: 2 * m] = -2.0 * a_hat.ravel()
        if pr.relax == "l1":
            q[2 * m :] = pr.w1
        return CentralQP2(
            P=pat.P,
            q=q,
            G=G,
            h=hh,
            const=float((a_hat * a_hat).sum()),
            robots=m,
            pairs=pat.pairs,
            tube_idx=pat.tube_idx,
            relax=pr.relax,
            rows=rows,
            pattern_changed=changed,
            dim=2,
            pair_h=h,
        )


class OneBuilder2(OneBuilder):
    """Robot i's order-2 QP (module docstring) from its own state and its neighbours'.

    Pair rows take a share sigma_ij of the right-hand side, -2 p_ij^T a_i <= sigma_ij
    (2 |v_ij|^2 + k1 h_dot + k0 h) (+ delta) with sigma_ij + sigma_ji = 1: if both robots of
    a pair satisfy their hard shares, the centralized row holds (p_ji = -p_ij), as in
    METHODS.md 4.4. ``split``: ``half`` (sigma = 1/2, METHODS.md 4.4's halves) or ``closing``
    (sigma_ij = (c_i + eps) / (c_i + c_j + 2 eps), c_i = max(0, -p_ij^T v_i / |p_ij|) the
    speed at which robot i closes in, c_j = max(0, p_ij^T v_j / |p_ij|) robot j's, eps =
    ``SPLIT_EPS``: the robot that closes in takes the larger share; both robots compute the
    same two numbers from the same positions and velocities). Rows: the speed block (K speed,
    K acceleration), the slack row when relaxed, the tube row, the pair rows.
    """

    def __init__(self, params: RowParams, o2: Order2Params) -> None:
        super().__init__(params)
        self.o2 = o2
        self.sides = params.speed_sides
        self.half = speed_base(params.speed_sides)

    _base = staticmethod(_double_base)

    def build(  # type: ignore[override]
        self,
        position: FloatArray,
        velocity: FloatArray,
        fp: Any,
        v_max: float,
        neighbour_positions: FloatArray,
        neighbour_velocities: FloatArray,
        curvature: float,
    ) -> DenseQP2:
        """The QP of the robot at ``position`` (2,) [m] moving at ``velocity`` (2,) [m/s],
        frame ``fp`` (``tube.FramePoint``), neighbours at (k, 2) [m] moving at (k, 2) [m/s],
        v^T (Hess d_t) v = ``curvature`` [m/s^2]."""
        pr, o2 = self.params, self.o2
        n_nb = len(neighbour_positions)
        if n_nb > self._cap:
            self._grow(2 * n_nb)
        G, hh, k = self._G, self._h, self.sides
        tx, ty = fp.tx, fp.ty
        vx, vy = float(velocity[0]), float(velocity[1])
        ax_hat = o2.k_v * (v_max * tx - vx)
        ay_hat = o2.k_v * (v_max * ty - vy)
        norm = math.hypot(ax_hat, ay_hat)
        heading = (ax_hat / norm, ay_hat / norm) if norm >= HEADING_MIN else (tx, ty)
        _, c_v = speed_rows((tx, ty), v_max, self.half, out=G[:k, :2])
        speed_rows(heading, v_max, self.half, out=G[k : 2 * k, :2])
        nv = G[:k, 0] * vx + G[:k, 1] * vy
        hh[:k] = (np.maximum(float(c_v), nv) - nv) / o2.period
        hh[k : 2 * k] = o2.a_max * math.cos(math.pi / k)
        r = self._r_tube
        n_t = 1 if fp.d_t < pr.r_a else 0
        if n_t:
            G[r, 0], G[r, 1] = -fp.gx, -fp.gy
            hh[r] = curvature + o2.k1 * (fp.gx * vx + fp.gy * vy) + o2.k0 * (fp.d_t - pr.r_s_prime)
        r_p = r + n_t
        end = r_p + n_nb
        h_pair = None
        if n_nb:
            d = position - neighbour_positions
            w = velocity - neighbour_velocities
            h_pair = (d * d).sum(axis=1) - 4.0 * pr.r_s * pr.r_s
            G[r_p:end, :2] = -2.0 * d
            rhs = 2.0 * (w * w).sum(axis=1) + o2.k1 * 2.0 * (d * w).sum(axis=1) + o2.k0 * h_pair
            hh[r_p:end] = rhs * shares(o2.split, d, velocity, neighbour_velocities)
        q = self._q
        q[0] = -2.0 * ax_hat
        q[1] = -2.0 * ay_hat
        return DenseQP2(
            self.P,
            q,
            G[:end],
            hh[:end],
            ax_hat * ax_hat + ay_hat * ay_hat,
            pr.relax,
            r,
            n_t,
            pair_h=h_pair,
        )
