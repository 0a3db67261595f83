"""CBF-QP rows against hand-computed rows, without a solver (METHODS.md 4.3-4.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.neighbours import find_neighbours
from controllers.qp_rows import (
    CentralBuilder,
    OneBuilder,
    RowParams,
    pair_rows,
    row_violation,
    speed_base,
    speed_rows,
    tube_active,
    tube_rows,
)
from tube.frame import FramePoint

R = math.sqrt(0.5)  # cos(pi/4) = sin(pi/4): the square (K = 4) keeps the hand rows simple

# three robots: pairs (0, 1) and (0, 2); tube rows for robots 0 and 2 (d_t < r_a = 0.8)
P3 = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.1]])
PAIRS3 = np.array([[0, 1], [0, 2]])
T3 = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
DT3 = np.array([0.5, 1.0, 0.7])
GRAD3 = np.array([[0.0, -1.0], [0.0, 1.0], [0.6, 0.8]])
VM3 = np.array([1.0, 2.0, 3.0])


def params(relax: str = "none", sides: int = 4) -> RowParams:
    return RowParams(r_s=0.4, r_s_prime=0.45, r_a=0.8, speed_sides=sides, relax=relax)


def square(c: float) -> list[list[float]]:
    """Speed rows of the square for heading 0 (c = 1) or 90 deg (c = 0)."""
    if c:
        return [[R, R], [-R, R], [-R, -R], [R, -R]]
    return [[-R, R], [-R, -R], [R, -R], [R, R]]


def hand_central(relax: str) -> tuple[np.ndarray, np.ndarray]:
    v_rows = [
        [2.0, 0, -2.0, 0, 0, 0],  # pair (0, 1): p_01 = (-1, 0), h = 1 - 0.64
        [0, 2.2, 0, 0, 0, -2.2],  # pair (0, 2): p_02 = (0, -1.1), h = 1.21 - 0.64
        [0, 1.0, 0, 0, 0, 0],  # tube, robot 0: -grad = (0, 1)
        [0, 0, 0, 0, -0.6, -0.8],  # tube, robot 2
    ]
    h = [5 * 0.36, 5 * 0.57, 5 * (0.5 - 0.45), 5 * (0.7 - 0.45)]
    for i, c in enumerate([1, 0, 1]):
        for n in square(c):
            row = [0.0] * 6
            row[2 * i : 2 * i + 2] = n
            v_rows.append(row)
            h.append(VM3[i] * R)
    G = np.array(v_rows)
    if relax != "none":
        s = np.zeros((len(G), 3))
        s[0, [0, 1]] = -1  # pair (0, 1) relaxed by delta_0 + delta_1
        s[1, [0, 2]] = -1
        s[2, 0] = -1  # tube rows by delta_i
        s[3, 2] = -1
        G = np.vstack([np.hstack([G, s]), np.hstack([np.zeros((3, 6)), -np.eye(3)])])
        h += [0.0, 0.0, 0.0]
    return G, np.array(h)


@pytest.mark.parametrize("relax", ["none", "quadratic", "l1"])
def test_central_rows_by_hand(relax: str) -> None:
    qp = CentralBuilder(params(relax)).build(P3, VM3, T3, DT3, GRAD3, PAIRS3)
    G, h = hand_central(relax)
    np.testing.assert_allclose(qp.G.toarray(), G, atol=1e-15)
    np.testing.assert_allclose(qp.h, h, atol=1e-15)
    n_s = 3 if relax != "none" else 0
    np.testing.assert_allclose(qp.P.toarray(), np.diag([2.0] * 6 + [2e3] * n_s))
    q = [-2.0, 0, 0, -4.0, -6.0, 0] + [1e4 if relax == "l1" else 0.0] * n_s
    np.testing.assert_allclose(qp.q, q, atol=1e-15)
    assert qp.const == pytest.approx(1 + 4 + 9)
    assert qp.tube_idx.tolist() == [0, 2]
    # the objective is sum |v_i - v_hat_i|^2 (+ slack cost)
    x = np.zeros(6 + n_s)
    x[:6] = [0.5, 0.1, 2.0, -1.0, 0.0, 0.0]
    dev = (0.5 - 1) ** 2 + 0.1**2 + 2.0**2 + (-1 - 2) ** 2 + 9.0
    assert qp.objective(x) == pytest.approx(dev)


def frame_point(t: np.ndarray, d_t: float, grad: np.ndarray) -> FramePoint:
    """A hand-built frame with the fields the rows read (heading, d_t, grad d_t)."""
    return FramePoint(0.0, t[0], t[1], -t[1], t[0], 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, d_t, *grad, 0, 0)


@pytest.mark.parametrize("relax", ["none", "quadratic", "l1"])
def test_one_robot_rows_by_hand(relax: str) -> None:
    qp = OneBuilder(params(relax)).build(P3[0], frame_point(T3[0], DT3[0], GRAD3[0]), 1.0, P3[1:])
    # rows: speed, [slack], tube, pairs; each robot takes half of a pair: gamma_m / 2 = 2.5
    G = [*square(1), [0.0, 1.0], [2.0, 0.0], [0.0, 2.2]]
    h = [R] * 4 + [5 * 0.05, 2.5 * 0.36, 2.5 * 0.57]
    if relax == "none":
        np.testing.assert_allclose(qp.G, G, atol=1e-15)
        np.testing.assert_allclose(qp.q, [-2.0, 0.0])
        assert qp.rows == {
            "speed": slice(0, 4),
            "slack": slice(4, 4),
            "tube": slice(4, 5),
            "pair": slice(5, 7),
        }
    else:
        speed = np.hstack([G[:4], np.zeros((4, 1))])
        others = np.hstack([G[4:], -np.ones((3, 1))])  # tube and pair rows relaxed by delta
        G = np.vstack([speed, [[0.0, 0.0, -1.0]], others])
        h = [*h[:4], 0.0, *h[4:]]
        np.testing.assert_allclose(qp.G, G, atol=1e-15)
        np.testing.assert_allclose(qp.q, [-2.0, 0.0, 1e4 if relax == "l1" else 0.0])
        np.testing.assert_allclose(np.diag(qp.P), [2.0, 2.0, 2e3])
        assert qp.rows["slack"] == slice(4, 5) and qp.rows["pair"] == slice(6, 8)
    np.testing.assert_allclose(qp.h, h, atol=1e-15)


def test_one_robot_buffers_do_not_leak_between_calls() -> None:
    """A robot with fewer rows after one with more: no stale rows, same as a fresh build."""
    b = OneBuilder(params("quadratic", sides=8))
    many = np.array([[0.5 + 0.3 * k, 0.9] for k in range(12)])  # grows the buffers
    b.build(P3[0], frame_point(T3[0], 0.3, GRAD3[0]), 1.0, many)
    qp = b.build(P3[1], frame_point(T3[1], 1.0, GRAD3[1]), 2.0, P3[:1])
    fresh = OneBuilder(params("quadratic", sides=8)).build(
        P3[1], frame_point(T3[1], 1.0, GRAD3[1]), 2.0, P3[:1]
    )
    np.testing.assert_array_equal(qp.G, fresh.G)
    np.testing.assert_array_equal(qp.h, fresh.h)
    assert qp.G.shape == (8 + 1 + 1, 3)  # speed, slack, one pair; no tube row (d_t >= r_a)


def test_one_robot_without_neighbours_or_tube_row() -> None:
    qp = OneBuilder(params("quadratic", sides=8)).build(
        P3[1], frame_point(T3[1], 1.0, GRAD3[1]), 2.0, np.empty((0, 2))
    )
    assert qp.G.shape == (8 + 1, 3)  # speed rows and delta >= 0 only


def test_pair_and_tube_rows() -> None:
    a, b = pair_rows(np.array([[0.0, 0.0]]), np.array([[1.0, 0.5]]), 0.4, 5.0)
    np.testing.assert_allclose(a, [[2.0, 1.0]])
    np.testing.assert_allclose(b, [5.0 * (1.25 - 0.64)])
    # h < 0 inside the collision disc, 0 on it, > 0 outside
    _, b = pair_rows(np.zeros(2), np.array([[0.5, 0.0], [0.8, 0.0], [0.9, 0.0]]), 0.4, 1.0)
    assert b[0] < 0 and b[1] == pytest.approx(0.0) and b[2] > 0
    a, b = tube_rows(np.array([0.3]), np.array([[0.6, -0.8]]), 0.4, 5.0)
    np.testing.assert_allclose(a, [[-0.6, 0.8]])
    np.testing.assert_allclose(b, [-0.5])
    assert tube_active(np.array([0.79, 0.8, 0.81]), 0.8).tolist() == [True, False, False]


@pytest.mark.parametrize("sides", [4, 8, 12])
def test_speed_polygon_inscribed_with_vertex_on_v_hat(sides: int) -> None:
    rng = np.random.default_rng(sides)
    theta = rng.uniform(-math.pi, math.pi, 20)
    t = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    v_m = rng.uniform(0.5, 3.0, 20)
    normals, b = speed_rows(t, v_m, speed_base(sides))
    assert normals.shape == (20, sides, 2)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=2), 1.0)
    np.testing.assert_allclose(b, v_m * math.cos(math.pi / sides))
    for i in range(20):
        # the full-speed nominal v_hat = v_m t is a vertex: feasible, two rows active
        slack = b[i] - normals[i] @ (v_m[i] * t[i])
        assert slack.min() == pytest.approx(0.0, abs=1e-12)
        assert np.sum(np.abs(slack) < 1e-9) == 2
        # every vertex lies on |v| = v_m: the polygon is inscribed in the speed disc
        ang = theta[i] + 2 * math.pi * np.arange(sides) / sides
        vertices = v_m[i] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        assert (normals[i] @ vertices.T - b[i]).max() <= 1e-12


def brute_force_central(p, vm, t, d_t, g, pairs, pr: RowParams):
    """The same QP, row by row with Python loops (the reference for the vectorized build)."""
    m = len(p)
    n = 2 * m + (m if pr.relaxed else 0)
    G, h = [], []
    for i, j in pairs:
        row = np.zeros(n)
        d = p[i] - p[j]
        row[2 * i : 2 * i + 2], row[2 * j : 2 * j + 2] = -2 * d, 2 * d
        if pr.relaxed:
            row[2 * m + i] = row[2 * m + j] = -1
        G.append(row)
        h.append(pr.gamma_m * (d @ d - 4 * pr.r_s**2))
    for i in np.flatnonzero(d_t < pr.r_a):
        row = np.zeros(n)
        row[2 * i : 2 * i + 2] = -g[i]
        if pr.relaxed:
            row[2 * m + i] = -1
        G.append(row)
        h.append(pr.gamma_t * (d_t[i] - pr.r_s_prime))
    for i in range(m):
        th = math.atan2(t[i, 1], t[i, 0])
        for k in range(pr.speed_sides):
            a = th + math.pi / pr.speed_sides + 2 * math.pi * k / pr.speed_sides
            row = np.zeros(n)
            row[2 * i : 2 * i + 2] = math.cos(a), math.sin(a)
            G.append(row)
            h.append(vm[i] * math.cos(math.pi / pr.speed_sides))
    if pr.relaxed:
        for i in range(m):
            row = np.zeros(n)
            row[2 * m + i] = -1
            G.append(row)
            h.append(0.0)
    return np.array(G), np.array(h)


def random_swarm(seed: int, m: int = 30):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 6, (m, 2))
    ang = rng.uniform(-1, 1, m)
    t = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    g = rng.normal(size=(m, 2))
    return p, rng.uniform(0.5, 3, m), t, rng.uniform(0, 2, m), g


@pytest.mark.parametrize("relax", ["none", "quadratic"])
@pytest.mark.parametrize("seed", range(3))
def test_vectorized_build_equals_loops(seed: int, relax: str) -> None:
    p, vm, t, d_t, g = random_swarm(seed)
    pr = RowParams(r_s=0.4, r_s_prime=0.45, r_a=0.8, relax=relax)
    pairs = find_neighbours(p, 1.2).pairs
    qp = CentralBuilder(pr).build(p, vm, t, d_t, g, pairs)
    G, h = brute_force_central(p, vm, t, d_t, g, pairs, pr)
    np.testing.assert_allclose(qp.G.toarray(), G, atol=1e-12)
    np.testing.assert_allclose(qp.h, h, atol=1e-12)
    assert qp.G.format == "csc" and qp.G.has_sorted_indices


def test_pattern_cached_while_unchanged() -> None:
    p, vm, t, d_t, g = random_swarm(4)
    pr = RowParams(r_s=0.4, r_s_prime=0.45, r_a=0.8, relax="quadratic")
    pairs = find_neighbours(p, 1.2).pairs
    builder = CentralBuilder(pr)
    first = builder.build(p, vm, t, d_t, g, pairs)
    assert first.pattern_changed
    p2 = p + 1e-3
    again = builder.build(p2, vm, -t, d_t, g, pairs)
    assert not again.pattern_changed
    fresh = CentralBuilder(pr).build(p2, vm, -t, d_t, g, pairs)
    # same CSC structure, so OSQP's update(Ax=G.data) is valid
    np.testing.assert_array_equal(again.G.indices, first.G.indices)
    np.testing.assert_array_equal(again.G.indptr, first.G.indptr)
    np.testing.assert_array_equal(again.G.data, fresh.G.data)
    np.testing.assert_array_equal(again.h, fresh.h)
    assert builder.build(p2, vm, t, d_t, g, pairs[1:]).pattern_changed  # a pair left
    d_t2 = d_t.copy()
    d_t2[np.argmax(d_t)] = 0.1  # a tube row switched on
    assert builder.build(p2, vm, t, d_t2, g, pairs[1:]).pattern_changed


@pytest.mark.parametrize("relax", ["none", "quadratic", "l1"])
def test_zero_velocity_feasible_when_every_h_nonnegative(relax: str) -> None:
    """METHODS.md 4.3: with every h >= 0, v = 0 (and delta = 0) satisfies every row."""
    pr = params(relax, sides=8)
    rng = np.random.default_rng(11)
    for _ in range(20):
        p = rng.uniform(0, 5, (15, 2))
        pairs = find_neighbours(p, 1.2).pairs
        d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
        pairs = pairs[d >= 0.8]  # keep h_ij >= 0
        d_t = rng.uniform(0.45, 1.5, 15)  # h_t = d_t - r_s' >= 0
        ang = rng.uniform(-3, 3, 15)
        t = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        g = rng.normal(size=(15, 2))
        qp = CentralBuilder(pr).build(p, rng.uniform(0.5, 3, 15), t, d_t, g, pairs)
        assert row_violation(qp.G, qp.h, np.zeros(qp.G.shape[1])) == 0.0
        fp = frame_point(t[0], d_t[0], g[0])
        one = OneBuilder(pr).build(p[0], fp, 1.0, p[pairs[pairs[:, 0] == 0, 1]])
        assert row_violation(one.G, one.h, np.zeros(one.G.shape[1])) == 0.0
    # and with one h < 0 it is not
    qp = CentralBuilder(pr).build(P3 * 0.5, VM3, T3, DT3 + 1, GRAD3, PAIRS3)
    assert row_violation(qp.G, qp.h, np.zeros(qp.G.shape[1])) > 0


def test_half_split_soundness() -> None:
    """If robots i and j each satisfy their hard half rows, the centralized row holds."""
    rng = np.random.default_rng(5)
    pr = params("none", sides=8)
    one, central = OneBuilder(pr), CentralBuilder(pr)
    checked = 0
    for _ in range(200):
        p = rng.uniform(0, 1.2, (2, 2))
        t = np.array([[1.0, 0.0], [1.0, 0.0]])
        fp = frame_point(t[0], 2.0, t[0])
        qi = one.build(p[0], fp, 3.0, p[1:])
        gi, hi = qi.G[qi.rows["pair"]][0].copy(), qi.h[qi.rows["pair"]][0]
        qj = one.build(p[1], fp, 3.0, p[:1])
        gj, hj = qj.G[qj.rows["pair"]][0], qj.h[qj.rows["pair"]][0]
        qc = central.build(p, np.full(2, 3.0), t, np.full(2, 2.0), t, np.array([[0, 1]]))
        v = rng.uniform(-3, 3, (500, 2, 2))
        ok_i = v[:, 0] @ gi <= hi
        ok_j = v[:, 1] @ gj <= hj
        both = ok_i & ok_j
        lhs = v.reshape(500, 4) @ qc.G[[0], :4].toarray().ravel()
        assert np.all(lhs[both] <= qc.h[0] + 1e-12)
        checked += int(both.sum())
    assert checked > 1000


def test_row_violation() -> None:
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert row_violation(G, np.array([1.0, 1.0]), np.array([0.5, 1.5])) == pytest.approx(0.5)
    assert row_violation(G, np.array([1.0, 1.0]), np.array([0.5, 0.5])) == 0.0
    assert row_violation(G, np.array([1.0, 1.0]), np.array([np.nan, 0.0])) == math.inf
