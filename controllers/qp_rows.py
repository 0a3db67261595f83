"""CBF-QP rows (METHODS.md 4.3-4.4; Wang, Ames, Egerstedt 2017), built vectorized; no solver here.

Every QP here has the qpsolvers form

    minimize    0.5 x^T P x + q^T x (+ const)
    subject to  G x <= h

so that building is separate from solving (``controllers.solvers``) and testable
without a solver. The objective ``sum_i |v_i - v_hat_i|^2`` is P = 2 I,
q = -2 v_hat, const = |v_hat|^2, so ``objective(x)`` is the squared deviation
itself [m^2/s^2].

Barriers of the single integrator p_dot = v, enforced as h_dot >= -gamma h:

- pair (i, j): h_ij = |p_ij|^2 - (2 r_s)^2 [m^2], p_ij = p_i - p_j; row
  -2 p_ij^T (v_i - v_j) <= gamma_m h_ij [m^2/s].
- tube: h_t = d_t - r_s' [m] (d_t of eq. Vti, r_s' of eq. rvs1); row
  -grad d_t(p_i)^T v_i <= gamma_t h_t [m/s], for robots with d_t < r_a only.
- speed: a regular K-gon inscribed in |v_i| <= v_m,i with a vertex along v_hat_i:
  n_k^T v_i <= v_m,i cos(pi/K), n_k at angles theta_i + pi/K + 2 pi k/K.

Relaxation (``relax``): ``none`` (hard); ``quadratic`` (a slack delta_i >= 0 per
robot, cost w delta^2; a centralized pair row is relaxed by delta_i + delta_j, a
tube row by delta_i, speed rows never); ``l1`` (cost w1 delta + w delta^2, an
exact penalty). Slack is in the units of the row it relaxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from controllers.defaults import CBF
from controllers.speed_polytope import speed_base, speed_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class RowParams:
    """The numbers that define the rows: radii [m], gains [1/s], polygon, relaxation.

    Gains, polygon and weights default to ``controllers.defaults.CBF``; relax to hard rows.
    """

    r_s: float  # safety radius [m]
    r_s_prime: float  # modified safety radius r_s' of eq. rvs1 [m]
    r_a: float  # avoidance radius [m]; tube rows switch on where d_t < r_a
    gamma_m: float = float(CBF["gamma_m"])  # pair class-K gain [1/s]
    gamma_t: float = float(CBF["gamma_t"])  # tube class-K gain [1/s]
    speed_sides: int = int(CBF["speed_sides"])  # K, sides of the speed polygon
    relax: str = "none"  # none | quadratic | l1
    w: float = float(CBF["w"])  # quadratic slack weight
    w1: float = float(CBF["w1"])  # linear slack weight (relax=l1)
    hold_s: float = 0.0  # command hold the tube rows guard (``hold_loss``; 0: none) [s]

    @property
    def relaxed(self) -> bool:
        return self.relax != "none"

    def with_relax(self, relax: str) -> RowParams:
        """The same rows with another relaxation (the l1 recovery re-solve)."""
        return RowParams(**{**self.__dict__, "relax": relax})


# -- the row builders shared by the centralized and distributed QPs -------------------
def pair_rows(
    p_i: FloatArray, p_j: FloatArray, r_s: float, gamma: float
) -> tuple[FloatArray, FloatArray]:
    """Pair rows a^T (v_i - v_j) <= b: a = -2 p_ij (P, 2) [m], b = gamma h_ij (P,) [m^2/s].

    ``p_i`` broadcasts against ``p_j`` ((2,) against (k, 2) for one robot; (3,), (k, 3) in 3-D).
    The distributed QP passes gamma_m / 2 (each robot takes half, METHODS.md 4.4).
    """
    d = p_i - p_j
    return -2.0 * d, gamma * ((d * d).sum(axis=-1) - 4.0 * r_s * r_s)


def tube_rows(
    d_t: FloatArray | float,
    grad_d_t: Any,
    r_s_prime: float,
    gamma_t: float,
    loss: FloatArray | float = 0.0,
) -> tuple[FloatArray, FloatArray | float]:
    """Tube rows a^T v_i <= b: a = -grad d_t [-], b = gamma_t (d_t - r_s') - loss [m/s]
    (eq. Vti; ``loss``: ``hold_loss``, 0 in the plane).

    grad_d_t: (M, 2) with d_t (M,), or a (gx, gy) pair with a float d_t (one robot).
    """
    return np.negative(grad_d_t), gamma_t * (d_t - r_s_prime) - loss


def hold_loss(hold_s: float, v_max: FloatArray | float, rho: FloatArray | float) -> Any:
    """The tube row's guard against a command held for ``hold_s`` [s] (METHODS.md 4.7,
    "The held command"): 0.5 hold_s v_m^2 / rho [m/s], rho = |p - c(s)| = r_t - d_t [m].

    Over a step p -> p + v T, d_t loses at most 0.5 T^2 |v|^2 lambda, lambda the largest
    curvature of |p - c(s)| inside the tube (1 / rho, across the section, for a constant
    radius); subtracted from the row's right-hand side, it keeps d_t (t + T) - r_s' >=
    (1 - gamma_t T) h_t whenever the row holds and |v| <= v_m."""
    return 0.5 * hold_s * v_max * v_max / rho


def tube_active(d_t: FloatArray, r_a: float) -> NDArray[np.bool_]:
    """Robots that carry a tube row: d_t < r_a (where the APF's V_t is non-zero)."""
    return d_t < r_a


def row_violation(G: Any, h: FloatArray, x: FloatArray) -> float:
    """Largest excess max(G x - h, 0) of a candidate solution [row units]; inf for NaN x."""
    worst = float((G @ x - h).max(initial=0.0))  # NaN propagates through max
    return worst if worst == worst else math.inf


# -- the centralized QP: sparse CSC over all robots -----------------------------------
@dataclass
class CentralQP:
    """One QP over all robots: x = [v_1x, v_1y, ..., v_Mx, v_My, delta_1 .. delta_M].

    Rows of G in blocks ``rows[name]``: "pair" (one per unordered pair i < j), "tube"
    (robots ``tube_idx``), "speed" (K per robot, robot-major) and, when relaxed,
    "slack" (-delta_i <= 0). ``pattern_changed`` is False when the sparsity pattern
    equals the previous build's (same M, pairs, tube set, relax): then only G.data,
    q and h differ, and a solver workspace can be updated instead of set up anew.
    """

    P: sp.csc_matrix
    q: FloatArray
    G: sp.csc_matrix
    h: FloatArray
    const: float
    robots: int
    pairs: IntArray
    tube_idx: IntArray
    relax: str
    rows: dict[str, slice]
    pattern_changed: bool = True
    dim: int = 2  # velocity components per robot (3 on a three-dimensional tube)

    @property
    def n_v(self) -> int:
        return self.dim * self.robots

    def objective(self, x: FloatArray) -> float:
        """0.5 x^T P x + q^T x + const: sum |v_i - v_hat_i|^2 plus slack cost."""
        return float(0.5 * x @ (self.P @ x) + self.q @ x + self.const)

    def velocities(self, x: FloatArray) -> FloatArray:
        return x[: self.n_v].reshape(self.robots, self.dim)

    def slack(self, x: FloatArray) -> FloatArray:
        return x[self.n_v :]

    @property
    def slack_columns(self) -> slice:
        """The columns of x that are slack variables (empty when not relaxed)."""
        return slice(self.n_v, len(self.q))


@dataclass
class _Pattern:
    """Cached sparsity pattern: COO coordinates and their CSC order."""

    key: tuple[Any, ...]
    pairs: IntArray
    tube_idx: IntArray
    perm: IntArray  # CSC order of the COO values
    indices: IntArray
    indptr: IntArray
    shape: tuple[int, int]
    rows: dict[str, slice]
    P: sp.csc_matrix
    nnz_blocks: dict[str, slice]  # value slices per block, COO order


class CentralBuilder:
    """Builds the centralized QP of METHODS.md 4.3, vectorized (no Python loop over pairs).

    The sparsity pattern (COO coordinates, their CSC permutation, P) is cached and
    reused while M, the pairs, the tube set and ``relax`` are unchanged; each build
    then only recomputes values. ``dim`` velocity components per robot, speed rows of
    :meth:`_speed` (3 and the polytope: ``controllers.qp_rows3d.CentralBuilder3D``).
    """

    dim: ClassVar[int] = 2

    def __init__(self, params: RowParams) -> None:
        self.params = params
        self.base = self._base(params.speed_sides)
        self._pattern: _Pattern | None = None

    _base = staticmethod(speed_base)  # the speed rows' normals before turning, (K, dim)

    def reset(self) -> None:
        self._pattern = None

    def _speed(self, t: FloatArray, v_max: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The speed rows' normals (M, K, dim) and right-hand sides (M K,), robot-major."""
        normals, b_s = speed_rows(t, v_max, self.base)
        return normals, np.repeat(b_s, len(self.base))

    def build(
        self,
        positions: FloatArray,
        v_max: FloatArray,
        t: FloatArray,
        d_t: FloatArray,
        grad_d_t: FloatArray,
        pairs: IntArray,
        rho: FloatArray | None = None,
    ) -> CentralQP:
        """The QP for M robots at ``positions`` [m] with headings t_c, margins d_t [m]
        and gradients grad d_t (all (M,) or (M, dim)), pairs (P, 2) with i < j; rho (M,):
        the distances |p - c(s)| [m] where ``params.hold_s`` > 0 (``hold_loss``)."""
        pr, d = self.params, self.dim
        m = len(positions)
        tube_idx = np.flatnonzero(tube_active(d_t, pr.r_a))
        pat = self._pattern
        changed = not (
            pat is not None
            and pat.key == (m, pr.relax, len(pairs), len(tube_idx))
            and np.array_equal(pat.pairs, pairs)
            and np.array_equal(pat.tube_idx, tube_idx)
        )
        if changed:
            pat = self._pattern = _make_pattern(m, pairs, tube_idx, len(self.base), pr, d)
        assert pat is not None
        i, j = pairs[:, 0], pairs[:, 1]
        a_p, b_p = pair_rows(positions[i], positions[j], pr.r_s, pr.gamma_m)
        loss = 0.0
        if pr.hold_s:
            assert rho is not None
            loss = hold_loss(pr.hold_s, v_max[tube_idx], rho[tube_idx])
        a_t, b_t = tube_rows(d_t[tube_idx], grad_d_t[tube_idx], pr.r_s_prime, pr.gamma_t, loss)
        normals, h_s = self._speed(t, v_max)
        vals = np.empty(len(pat.perm))
        nb = pat.nnz_blocks
        vals[nb["pair_v"]] = np.concatenate([a_p, -a_p], axis=1).ravel()
        vals[nb["tube_v"]] = a_t.ravel()
        vals[nb["speed_v"]] = normals.ravel()
        vals[nb["minus_one"]] = -1.0
        rows = pat.rows
        h = np.empty(pat.shape[0])
        h[rows["pair"]] = b_p
        h[rows["tube"]] = b_t
        h[rows["speed"]] = h_s
        h[rows["slack"]] = 0.0
        G = sp.csc_matrix((vals[pat.perm], pat.indices, pat.indptr), shape=pat.shape)
        v_hat = v_max[:, None] * t
        q = np.zeros(pat.shape[1])
        q[: d * m] = -2.0 * v_hat.ravel()
        if pr.relax == "l1":
            q[d * m :] = pr.w1
        return CentralQP(
            P=pat.P,
            q=q,
            G=G,
            h=h,
            const=float((v_hat * v_hat).sum()),
            robots=m,
            pairs=pat.pairs,
            tube_idx=pat.tube_idx,
            relax=pr.relax,
            rows=rows,
            pattern_changed=changed,
            dim=d,
        )


def _make_pattern(
    m: int, pairs: IntArray, tube_idx: IntArray, k: int, pr: RowParams, d: int = 2
) -> _Pattern:
    """COO coordinates of every block, in the value order ``CentralBuilder.build`` fills."""
    n_p, n_t = len(pairs), len(tube_idx)
    relaxed = pr.relaxed
    n_slack = m if relaxed else 0
    r_tube = n_p
    r_speed = n_p + n_t
    r_slack = r_speed + m * k
    n_rows = r_slack + n_slack
    n_cols = d * m + n_slack
    i, j = pairs[:, 0], pairs[:, 1]
    comp = np.arange(d)  # (in 2-D: [2 i, 2 i + 1] of robot i)
    # pair rows: [a_x, a_y(, a_z)] on v_i, [-a_x, -a_y(, -a_z)] on v_j
    pr_rows = np.repeat(np.arange(n_p), 2 * d)
    pr_cols = np.concatenate([d * i[:, None] + comp, d * j[:, None] + comp], axis=1).ravel()
    tb_rows = np.repeat(r_tube + np.arange(n_t), d)
    tb_cols = (d * tube_idx[:, None] + comp).ravel()
    robot = np.repeat(np.arange(m), k)
    sp_rows = np.repeat(r_speed + np.arange(m * k), d)
    sp_cols = (d * robot[:, None] + comp).ravel()
    blocks_r = [pr_rows, tb_rows, sp_rows]
    blocks_c = [pr_cols, tb_cols, sp_cols]
    if relaxed:  # -delta_i (- delta_j) on pair rows, -delta_i on tube rows, -delta_i <= 0
        blocks_r += [np.repeat(np.arange(n_p), 2), r_tube + np.arange(n_t), r_slack + np.arange(m)]
        blocks_c += [
            d * m + np.stack([i, j], axis=1).ravel(),
            d * m + tube_idx,
            d * m + np.arange(m),
        ]
    rows = np.concatenate(blocks_r).astype(np.intp)
    cols = np.concatenate(blocks_c).astype(np.intp)
    # COO order already lists each column's entries by increasing row (blocks are
    # row-ordered and so are the entries within each block): a stable sort by column
    # gives the CSC order with sorted row indices.
    perm = np.argsort(cols, kind="stable")
    indptr = np.zeros(n_cols + 1, dtype=np.intp)
    np.cumsum(np.bincount(cols, minlength=n_cols), out=indptr[1:])
    e_p, e_t, e_s = 2 * d * n_p, d * n_t, d * m * k
    nnz_blocks = {
        "pair_v": slice(0, e_p),
        "tube_v": slice(e_p, e_p + e_t),
        "speed_v": slice(e_p + e_t, e_p + e_t + e_s),
        "minus_one": slice(e_p + e_t + e_s, len(rows)),
    }
    diag = np.concatenate([np.full(d * m, 2.0), np.full(n_slack, 2.0 * pr.w)])
    return _Pattern(
        key=(m, pr.relax, n_p, n_t),
        pairs=pairs.copy(),
        tube_idx=tube_idx,
        perm=perm,
        indices=rows[perm],
        indptr=indptr,
        shape=(n_rows, n_cols),
        rows={
            "pair": slice(0, n_p),
            "tube": slice(r_tube, r_speed),
            "speed": slice(r_speed, r_slack),
            "slack": slice(r_slack, n_rows),
        },
        P=sp.csc_matrix((diag, np.arange(n_cols), np.arange(n_cols + 1)), shape=(n_cols, n_cols)),
        nnz_blocks=nnz_blocks,
    )


# -- the distributed QP: one robot, small dense ---------------------------------------
@dataclass
class DenseQP:
    """One robot's QP: x = [v_x, v_y] or [v_x, v_y, delta].

    Rows of G: "speed" (K), then when relaxed "slack" (-delta <= 0), then "tube"
    (0 or 1), then "pair" (one per neighbour); ``rows`` gives the slices. The
    arrays are views of the builder's buffers, valid until its next build.
    """

    P: FloatArray
    q: FloatArray
    G: FloatArray
    h: FloatArray
    const: float
    relax: str
    tube_row: int  # index of the tube row (absent when the pair rows start there)
    n_tube: int
    pattern_changed: ClassVar[bool] = True  # dense: no workspace to update between builds
    n_v: int = 2  # velocity components (3 on a three-dimensional tube)

    @property
    def rows(self) -> dict[str, slice]:
        r, p = self.tube_row, self.tube_row + self.n_tube
        s = r - (1 if self.relax != "none" else 0)
        return {
            "speed": slice(0, s),
            "slack": slice(s, r),
            "tube": slice(r, p),
            "pair": slice(p, len(self.h)),
        }

    @property
    def slack_columns(self) -> slice:
        """The column of x that is the slack delta (empty when not relaxed)."""
        return slice(self.n_v, len(self.q))

    def objective(self, x: FloatArray) -> float:
        return float(0.5 * x @ (self.P @ x) + self.q @ x + self.const)


class OneBuilder:
    """Builds robot i's QP of METHODS.md 4.4 from its own frame and its neighbours' positions.

    Pair rows take half the gain, -2 p_ij^T v_i <= (gamma_m / 2) h_ij (+ delta): if
    both robots of a pair satisfy their hard halves, the centralized row holds.

    Written for speed (one call per robot per step): the rows live in buffers kept
    between calls whose constant entries (slack column, slack row) are written once;
    every call recomputes all its own values from its own inputs (``dim``: as above).
    """

    dim: ClassVar[int] = 2

    def __init__(self, params: RowParams) -> None:
        self.params = params
        self.base = self._base(params.speed_sides)
        k, d = len(self.base), self.dim
        self.n = d + 1 if params.relaxed else d
        self.P = np.diag(([2.0] * d + [2.0 * params.w])[: self.n])
        self._half_gamma = 0.5 * params.gamma_m
        self._r_tube = k + (1 if params.relaxed else 0)  # first row after speed (and slack)
        self._q = np.zeros(self.n)
        if params.relax == "l1":
            self._q[d] = params.w1
        self._grow(8)

    _base = staticmethod(speed_base)  # the speed rows' normals before turning, (K, dim)

    def reset(self) -> None:
        """Nothing to forget: every build writes all of its values anew."""

    def _grow(self, neighbours: int) -> None:
        cap = self._r_tube + 1 + neighbours
        self._G = np.zeros((cap, self.n))
        self._h = np.zeros(cap)
        if self.params.relaxed:  # -delta on the slack row and on every tube and pair row
            self._G[len(self.base) :, self.dim] = -1.0
        self._cap = neighbours

    def build(
        self, position: FloatArray, fp: Any, v_max: float, neighbour_positions: FloatArray
    ) -> DenseQP:
        """The QP of the robot at ``position`` (2,) [m] with speed v_m [m/s], neighbours
        (k, 2) [m] and frame ``fp`` (a ``tube.FramePoint``: tx, ty, d_t, gx, gy)."""
        pr = self.params
        k = len(neighbour_positions)
        if k > self._cap:
            self._grow(2 * k)
        G, h, n_s = self._G, self._h, len(self.base)
        tx, ty = fp.tx, fp.ty
        _, h[:n_s] = speed_rows((tx, ty), v_max, self.base, out=G[:n_s, :2])
        r = self._r_tube
        n_t = 1 if fp.d_t < pr.r_a else 0
        if n_t:
            G[r, :2], h[r] = tube_rows(fp.d_t, (fp.gx, fp.gy), pr.r_s_prime, pr.gamma_t)
        r_p = r + n_t
        end = r_p + k
        if k:
            G[r_p:end, :2], h[r_p:end] = pair_rows(
                position, neighbour_positions, pr.r_s, self._half_gamma
            )
        q = self._q
        q[0] = -2.0 * v_max * tx
        q[1] = -2.0 * v_max * ty
        return DenseQP(self.P, q, G[:end], h[:end], v_max * v_max, pr.relax, r, n_t)
