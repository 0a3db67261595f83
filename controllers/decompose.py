"""The exact decomposition of ``cbf-central``'s QP over its pair-row graph (METHODS.md 4.3).

The QP of ``controllers.qp_rows.CentralQP``

    minimize  sum_i |v_i - v_hat_i|^2 (+ slack cost of delta_i)
    s.t.      -2 p_ij^T (v_i - v_j) <= gamma_m h_ij (+ delta_i + delta_j)   pair rows
              -grad d_t(p_i)^T v_i  <= gamma_t h_t,i (+ delta_i)          tube rows
              n_k^T v_i <= v_m,i cos(pi/K),  -delta_i <= 0                 speed, slack rows

is separable: the cost is a sum over robots, a pair row couples only the two robots it
names (v_i, v_j and their slacks) and every other row touches one robot. So it splits into
independent QPs over the connected components of the graph whose edges are the pair rows;
the optimum is the components' optima side by side, and the QP is feasible iff every
component's is. A call (:func:`split`) sorts the components into three kinds:

- *free*: every row of the component holds at x0 = (v_hat, 0) to ``FREE_TOL``; x0 minimizes
  the cost over all of delta >= 0, so it is the component's optimum. No solve.
- *dense*: the other components of at most ``dense_max`` robots, each a small dense QP
  (:class:`DenseBlock`) for an active-set solver (DAQP).
- *rest*: the union of the larger ones, one sparse QP (built on those robots by
  :func:`restrict`, so that its own builder keeps its pattern and a workspace is updated
  while it is unchanged).

:func:`components` numbers the components by their smallest robot, and everything here
iterates in that order: a call is deterministic. :func:`size_distribution` summarizes the
component sizes of recorded states (the table of METHODS.md 4.3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from controllers.qp_rows import CentralQP

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Components:
    """Connected components of the pair-row graph of M robots.

    labels: (M,) component of each robot, numbered 0.. in the order of their smallest
    robot; sizes: (C,) robots per component.
    """

    labels: IntArray
    sizes: IntArray

    @property
    def count(self) -> int:
        return len(self.sizes)


def components(robots: int, pairs: IntArray) -> Components:
    """The components of the graph on ``robots`` nodes whose edges are ``pairs`` (P, 2)."""
    if len(pairs) == 0:
        return Components(np.arange(robots, dtype=np.intp), np.ones(robots, dtype=np.intp))
    graph = sp.coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(robots, robots)
    )
    _, raw = connected_components(graph, directed=False)
    # number the components by their smallest robot whatever order scipy chose
    _, first = np.unique(raw, return_index=True)
    rank = np.empty(len(first), dtype=np.intp)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    labels = rank[raw].astype(np.intp)
    return Components(labels, np.bincount(labels).astype(np.intp))


def size_distribution(states: Sequence[FloatArray], pairs_of: Any) -> dict[str, float]:
    """Component sizes over several states, pooled: what a decomposed call meets.

    states: positions (m, 2) or (m, 3) [m] of each state; pairs_of: positions -> pairs (P, 2) (for
    ``pairs="neighbours"``, ``find_neighbours(p, r_a + r_s).pairs``). Returns the mean
    robots per state, mean components per state, the share of robots alone (singletons)
    and in components of at most 4 and 16 robots, the median and 90th percentile of the
    size of a robot's component (robot-weighted), and the largest component's mean and
    maximum share of its state's robots. Geometry only: no solve, no timing.
    """
    robot_sizes, largest, counts, robots = [], [], [], []
    for p in states:
        c = components(len(p), pairs_of(p))
        robot_sizes.append(c.sizes[c.labels])
        largest.append(c.sizes.max() / len(p))
        counts.append(c.count)
        robots.append(len(p))
    s = np.concatenate(robot_sizes)
    return {
        "states": len(states),
        "robots": float(np.mean(robots)),
        "components": float(np.mean(counts)),
        "alone": float(np.mean(s == 1)),
        "le4": float(np.mean(s <= 4)),
        "le16": float(np.mean(s <= 16)),
        "median": float(np.median(s)),
        "p90": float(np.percentile(s, 90)),
        "largest_mean": float(np.mean(largest)),
        "largest_max": float(np.max(largest)),
    }


@dataclass
class DenseBlock:
    """One component's QP, dense: x = [v of its robots (in order), their slacks].

    The rows are the component's rows of the full QP in their order there, so "pair",
    "tube", "speed" and "slack" follow each other as in ``CentralQP.rows``; ``columns``
    are this block's columns in the full QP's x.
    """

    P: FloatArray
    q: FloatArray
    G: FloatArray
    h: FloatArray
    relax: str
    rows: dict[str, slice]
    robots: IntArray  # the component's robots, increasing
    columns: IntArray
    const: float = 0.0
    dim: int = 2  # velocity components per robot

    @property
    def slack_columns(self) -> slice:
        return slice(self.dim * len(self.robots), len(self.q))

    def objective(self, x: FloatArray) -> float:
        return float(0.5 * x @ (self.P @ x) + self.q @ x + self.const)


@dataclass
class Split:
    """A built QP sorted into components (module docstring).

    x: the full QP's x with every free component at its optimum x0 (zeros elsewhere);
    free, dense: how many components of each kind; rest: the robots of the larger busy
    components, increasing (solved together as one sparse QP).
    """

    x: FloatArray
    comps: Components
    free: int
    dense: int
    rest: IntArray
    blocks: list[DenseBlock]  # the dense components' QPs, in the order of their smallest robot


def split(qp: CentralQP, comps: Components, dense_max: int, free_tol: float) -> Split:
    """Sort the components of ``qp`` (built on the pairs ``comps`` was found from)."""
    m, relaxed, d = qp.robots, qp.relax != "none", qp.dim
    labels, sizes = comps.labels, comps.sizes
    rows = qp.rows
    k = (rows["speed"].stop - rows["speed"].start) // max(m, 1)
    everyone = np.arange(m, dtype=np.intp)
    row_robot = np.concatenate(
        [qp.pairs[:, 0], qp.tube_idx, np.repeat(everyone, k), everyone if relaxed else everyone[:0]]
    )
    row_comp = labels[row_robot]
    x = np.zeros(len(qp.q))
    x[: d * m] = -0.5 * qp.q[: d * m]  # v_hat (q = -2 v_hat); slack 0
    busy = np.zeros(comps.count, dtype=bool)
    busy[row_comp[qp.G @ x - qp.h > free_tol]] = True
    small = sizes <= dense_max
    is_dense = busy & small
    dense_ids = np.flatnonzero(is_dense)
    rest = np.flatnonzero((busy & ~small)[labels])
    busy_robot = busy[labels]
    x[: d * m].reshape(m, d)[busy_robot] = 0.0  # filled by the solves

    blocks = (
        _dense_blocks(qp, comps, is_dense, dense_ids, row_comp, relaxed) if len(dense_ids) else []
    )
    return Split(x, comps, int((~busy).sum()), len(dense_ids), rest, blocks)


def _dense_blocks(
    qp: CentralQP,
    comps: Components,
    is_dense: NDArray[np.bool_],
    dense_ids: IntArray,
    row_comp: IntArray,
    relaxed: bool,
) -> list[DenseBlock]:
    """The dense components' blocks, scattered from the full QP's CSC G in one pass."""
    m, d = qp.robots, qp.dim
    labels, sizes = comps.labels, comps.sizes
    per = d + 1 if relaxed else d
    # each robot's rank within its component (robots of a component in increasing order)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    rank = np.empty(m, dtype=np.intp)
    rank[order] = np.arange(m) - starts[labels[order]]
    # columns: robot, component, local column (velocities first, then slacks)
    n_cols = len(qp.q)
    col = np.arange(n_cols)
    col_robot = np.where(col < d * m, col // d, col - d * m)
    col_comp = labels[col_robot]
    local_col = np.where(
        col < d * m, d * rank[col_robot] + col % d, d * sizes[col_comp] + rank[col_robot]
    )
    # rows: local row = rank of the row within its component, in the full QP's order
    row_order = np.argsort(row_comp, kind="stable")
    n_rows_c = np.bincount(row_comp, minlength=comps.count)
    row_starts = np.concatenate([[0], np.cumsum(n_rows_c)[:-1]])
    local_row = np.empty(len(row_comp), dtype=np.intp)
    local_row[row_order] = np.arange(len(row_comp)) - row_starts[row_comp[row_order]]
    # flat buffers of the dense components only: offsets of G, q (columns) and h (rows)
    nc = np.where(is_dense, per * sizes, 0)
    nr = np.where(is_dense, n_rows_c, 0)
    g_off = np.concatenate([[0], np.cumsum(nr * nc)])
    c_off = np.concatenate([[0], np.cumsum(nc)])
    r_off = np.concatenate([[0], np.cumsum(nr)])
    G = qp.G
    entry_col = np.repeat(col, np.diff(G.indptr))
    entry_row = G.indices
    e_comp = col_comp[entry_col]
    keep = is_dense[e_comp]
    ec, er, ek = entry_col[keep], entry_row[keep], e_comp[keep]
    a_flat = np.zeros(int(g_off[-1]))
    a_flat[g_off[ek] + local_row[er] * nc[ek] + local_col[ec]] = G.data[keep]
    ckeep = is_dense[col_comp]
    cpos = c_off[col_comp[ckeep]] + local_col[ckeep]
    q_flat = np.empty(int(c_off[-1]))
    q_flat[cpos] = qp.q[ckeep]
    cols_flat = np.empty(int(c_off[-1]), dtype=np.intp)
    cols_flat[cpos] = col[ckeep]
    p_flat = np.empty(int(c_off[-1]))
    p_flat[cpos] = qp.P.diagonal()[ckeep]
    rkeep = is_dense[row_comp]
    h_flat = np.empty(int(r_off[-1]))
    h_flat[r_off[row_comp[rkeep]] + local_row[rkeep]] = qp.h[rkeep]
    n_pair = np.bincount(labels[qp.pairs[:, 0]], minlength=comps.count)
    n_tube = np.bincount(labels[qp.tube_idx], minlength=comps.count)
    k = (qp.rows["speed"].stop - qp.rows["speed"].start) // max(m, 1)
    out = []
    for c in dense_ids.tolist():
        r0, r1, c0, c1 = r_off[c], r_off[c + 1], c_off[c], c_off[c + 1]
        s, a, b = int(sizes[c]), int(n_pair[c]), int(n_pair[c] + n_tube[c])
        out.append(
            DenseBlock(
                P=np.diag(p_flat[c0:c1]),
                q=q_flat[c0:c1],
                G=a_flat[g_off[c] : g_off[c + 1]].reshape(int(nr[c]), int(nc[c])),
                h=h_flat[r0:r1],
                relax=qp.relax,
                rows={
                    "pair": slice(0, a),
                    "tube": slice(a, b),
                    "speed": slice(b, b + k * s),
                    "slack": slice(b + k * s, int(nr[c])),
                },
                robots=order[starts[c] : starts[c] + s],
                columns=cols_flat[c0:c1],
                dim=d,
            )
        )
    return out


def restrict(rows: tuple[Any, ...], member: NDArray[np.bool_]) -> tuple[Any, ...]:
    """The builder's inputs (positions, v_max, t, d_t, grad_d_t, pairs (, rho)) of the
    robots ``member`` (M,) only, a union of components: every pair of theirs has both
    robots in it; pairs renumbered, still sorted."""
    positions, v_max, t, d_t, grad_d_t, pairs, *per_robot = rows
    idx = np.flatnonzero(member)
    new = np.full(len(member), -1, dtype=np.intp)
    new[idx] = np.arange(len(idx))
    sub = pairs[member[pairs[:, 0]]] if len(pairs) else pairs
    head = (positions[idx], v_max[idx], t[idx], d_t[idx], grad_d_t[idx], new[sub])
    return head + tuple(a[idx] for a in per_robot)
