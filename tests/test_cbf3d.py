"""``cbf-central`` and ``cbf-distributed`` on three-dimensional tubes (METHODS.md 4.7): the speed
polytope, the rows against their definitions and finite differences, the QPs against an
independent cvxpy formulation, the options that generalize and those refused, closed loops."""

from __future__ import annotations

import math
from typing import Any

import cvxpy as cp
import numpy as np
import pytest
from scipy.spatial import ConvexHull, HalfspaceIntersection

import controllers
from bench.sim import runner, scenarios
from controllers import ControllerError
from controllers.apf3d import normal_of
from controllers.neighbours import find_neighbours
from controllers.qp_rows import row_violation
from controllers.qp_rows3d import CentralBuilder3D, OneBuilder3D
from controllers.speed_polytope import (
    heading_frame_one,
    heading_frames,
    inscribed_ratio,
    polytope,
    speed_rows3d,
)
from tube import CosineWidth, Curve3D, Tube3D, presets3d

R_S, R_A = 0.4, 0.8
RELAX = ["none", "quadratic", "l1"]
W, W1 = 1e3, 1e4  # controllers.defaults.CBF's slack weights
HOLD = 0.01  # controllers.defaults.HOLD_S: the tube rows' guard of a held command [s]


def hold_term(t: Tube3D, p: np.ndarray, s: float, vm: float) -> float:
    """0.5 T v_m^2 / rho of METHODS.md 4.7, rho = |p - c(s)| from the curve itself."""
    return 0.5 * HOLD * vm**2 / float(np.linalg.norm(p - t.curve.point(np.array([s]))[0]))


@pytest.fixture(scope="module")
def cosine_helix() -> Tube3D:
    """helix-3d's curve with a cosine radius (r_t' != 0: the r_t'(s) grad s term counts)."""
    curve = Curve3D.helix(5.0, 1.0, 2.0 * math.pi)
    return Tube3D(curve, CosineWidth(1.4, 0.2, curve.length), name="cosine helix")


def swarm(
    t: Tube3D, seed: int, m: int = 14, r_s_prime: float = R_S, stretch: float = 3.0
) -> tuple[Any, Any]:
    """m robots in a ``stretch`` [m] of the tube: pairwise > 2 r_s apart, d_t > r_s' (every
    h >= 0), many pairs within the neighbour radius and many tube rows."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    s0 = rng.uniform(2.0, t.length - stretch - 2.0)
    while len(pts) < m:
        cand = t.point_at(rng.uniform(s0, s0 + stretch, 400), rng.uniform(-1.2, 1.2, (400, 2)))
        for c in cand[t.d_t(cand) > r_s_prime + 0.01]:
            if len(pts) < m and all(np.linalg.norm(c - q) > 0.82 for q in pts):
                pts.append(c)
    return np.array(pts), rng.uniform(0.5, 3.0, m)


def vertices(t: np.ndarray, sides: int) -> np.ndarray:
    """The speed polytope's vertices for unit heading t (3,), written independently: the
    poles +-t and the rings at polar angles 2 pi l / K, longitudes 2 pi j / K, in the frame
    (a, t x a, t) with a the normal ``apf3d.normal_of`` picks."""
    a = normal_of(t[None])[0]
    b = np.cross(t, a)
    out = [t, -t]
    for l in range(1, sides // 2):
        th = 2.0 * math.pi * l / sides
        for j in range(sides):
            ph = 2.0 * math.pi * j / sides
            out.append(math.sin(th) * (math.cos(ph) * a + math.sin(ph) * b) + math.cos(th) * t)
    return np.array(out)


# -- the speed polytope -----------------------------------------------------------------
@pytest.mark.parametrize("sides", [4, 6, 8, 12, 16])
def test_polytope_lies_in_the_ball_with_the_stated_inscribed_ratio(sides: int) -> None:
    poly = polytope(sides)
    assert len(poly.normals) == sides * sides // 2  # METHODS.md 4.7: F = K^2 / 2
    np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0, atol=1e-15)
    # the vertices of the H-polytope the QP uses, found independently: all in the unit ball
    hs = HalfspaceIntersection(np.column_stack([poly.normals, -poly.bounds]), np.zeros(3))
    corners = hs.intersections
    assert np.linalg.norm(corners, axis=1).max() <= 1.0 + 1e-12
    # ... and they are the stated vertices (on the sphere): the polytope is their hull
    near = np.linalg.norm(corners[:, None] - poly.vertices[None], axis=2).min(axis=1)
    assert near.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(poly.vertices, axis=1), 1.0, atol=1e-15)
    assert ConvexHull(poly.vertices).volume == pytest.approx(ConvexHull(corners).volume, rel=1e-9)
    # each face's vertices lie on its plane, every vertex inside every plane
    slack = poly.bounds[:, None] - poly.normals @ poly.vertices.T
    assert slack.min() > -1e-12
    for f, face in enumerate(poly.faces):
        assert np.abs(slack[f, list(face)]).max() < 1e-12
    # the inscribed-ball ratio: min c_f, in closed form; the figures METHODS.md 4.7 states
    assert poly.inscribed_ratio == pytest.approx(inscribed_ratio(sides), abs=1e-15)
    stated = {8: 0.8629, 12: 0.9351, 16: 0.9626}
    if sides in stated:
        assert round(poly.inscribed_ratio, 4) == stated[sides]
    # the ball of that radius touches the face nearest the centre and lies inside the rest
    assert np.all(poly.bounds >= poly.inscribed_ratio)


def test_polytope_refuses_odd_or_small_sides() -> None:
    for bad in (3, 5, 2):
        with pytest.raises(ValueError, match="even speed_sides >= 4"):
            polytope(bad)


def test_speed_rows_turned_onto_the_heading() -> None:
    rng = np.random.default_rng(3)
    t = rng.normal(size=(50, 3))
    t /= np.linalg.norm(t, axis=1)[:, None]
    t[:3] = np.eye(3)  # the world axes: normal_of's ties
    v_m = rng.uniform(0.5, 3.0, 50)
    poly = polytope(8)
    normals, b = speed_rows3d(t, v_m, poly)
    assert normals.shape == (50, 32, 3) and b.shape == (50, 32)
    frames = heading_frames(t)
    gram = frames @ frames.transpose(0, 2, 1)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-15)
    assert np.all(np.linalg.det(frames) > 0)  # right-handed: a, t x a, t
    for i in range(50):
        one_n, one_b = speed_rows3d(tuple(t[i].tolist()), float(v_m[i]), poly)
        assert np.array_equal(one_n, normals[i]) and np.array_equal(one_b, b[i])
        assert np.array_equal(heading_frame_one(*t[i].tolist()), frames[i])
        # the nominal v_m t is a vertex: every row holds, the K polar triangles are tight
        slack = b[i] - normals[i] @ (v_m[i] * t[i])
        assert slack.min() > -1e-12 and np.sum(np.abs(slack) < 1e-12) == 8
        # the turned H-rows are the hull of the independently written vertices
        vert = v_m[i] * vertices(t[i], 8)
        gap = b[i][:, None] - normals[i] @ vert.T
        assert gap.min() > -1e-12
        assert np.all(np.sum(np.abs(gap) < 1e-9, axis=1) >= 3)  # each face holds >= 3 vertices


# -- the rows: definitions and finite differences ------------------------------------------
@pytest.mark.parametrize("relax", RELAX)
def test_central_rows_against_definitions_and_finite_differences(
    cosine_helix: Tube3D, relax: str
) -> None:
    t = cosine_helix
    ctrl = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, relax=relax)
    r_sp = ctrl.rows.r_s_prime
    p, vm = swarm(t, 1, r_s_prime=r_sp)
    f = t.project(p)
    pairs = find_neighbours(p, ctrl.sense_radius).pairs
    qp = CentralBuilder3D(ctrl.rows).build(p, vm, f.t, f.d_t, f.grad_d_t, pairs, f.r_t - f.d_t)
    G, h, m = qp.G.toarray(), qp.h, len(p)
    rows = qp.rows
    assert qp.dim == 3 and G.shape[1] == 3 * m + (m if relax != "none" else 0)
    assert len(pairs) >= 5 and len(qp.tube_idx) >= 3, (len(pairs), qp.tube_idx)
    eps = 1e-6
    for r, (i, j) in zip(range(rows["pair"].start, rows["pair"].stop), pairs, strict=True):
        hij = lambda a, b: float(np.sum((a - b) ** 2) - 4 * R_S**2)  # noqa: E731
        assert h[r] == pytest.approx(5.0 * hij(p[i], p[j]), abs=1e-12)
        for k in range(3):
            e = np.zeros(3)
            e[k] = eps
            fd_i = (hij(p[i] + e, p[j]) - hij(p[i] - e, p[j])) / (2 * eps)
            fd_j = (hij(p[i], p[j] + e) - hij(p[i], p[j] - e)) / (2 * eps)
            assert -G[r, 3 * i + k] == pytest.approx(fd_i, abs=1e-7)  # row: -grad h^T v <= ..
            assert -G[r, 3 * j + k] == pytest.approx(fd_j, abs=1e-7)
        if relax != "none":
            assert G[r, 3 * m + i] == G[r, 3 * m + j] == -1.0
    step = eps * np.eye(3)
    for r, i in zip(range(rows["tube"].start, rows["tube"].stop), qp.tube_idx, strict=True):
        assert f.d_t[i] < R_A
        b = 5.0 * (f.d_t[i] - r_sp) - hold_term(t, p[i], f.s[i], vm[i])
        assert h[r] == pytest.approx(b, abs=1e-12)
        fd = (t.d_t(p[i] + step) - t.d_t(p[i] - step)) / (2 * eps)
        np.testing.assert_allclose(-G[r, 3 * i : 3 * i + 3], fd, atol=1e-6)
    # speed rows: robot i's block is the polytope turned onto t_c(p_i), bound v_m c_f
    sp = G[rows["speed"]].reshape(m, 32, -1)
    for i in range(m):
        n_i, b_i = speed_rows3d(tuple(f.t[i].tolist()), float(vm[i]), polytope(8))
        np.testing.assert_array_equal(sp[i, :, 3 * i : 3 * i + 3], n_i)
        np.testing.assert_array_equal(h[rows["speed"]][32 * i : 32 * i + 32], b_i)
    np.testing.assert_allclose(qp.q[: 3 * m], -2.0 * (vm[:, None] * f.t).ravel(), atol=1e-15)


def test_one_robot_rows_match_the_centralized_ones(cosine_helix: Tube3D) -> None:
    """Robot i's rows: its speed and tube rows are the centralized ones, each pair row half
    the gain of the centralized row's v_i part (METHODS.md 4.4)."""
    t = cosine_helix
    ctrl = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A)
    p, vm = swarm(t, 2, r_s_prime=ctrl.rows.r_s_prime)
    f = t.project(p)
    nb = find_neighbours(p, ctrl.sense_radius)
    qp = CentralBuilder3D(ctrl.rows).build(p, vm, f.t, f.d_t, f.grad_d_t, nb.pairs, f.r_t - f.d_t)
    G = qp.G.toarray()
    one = OneBuilder3D(ctrl.rows.with_relax("quadratic"))
    for i in range(len(p)):
        fp = t.project_one(*p[i].tolist())
        dq = one.build(p[i], fp, float(vm[i]), p[nb.of(i)])
        assert dq.n_v == 3 and dq.slack_columns == slice(3, 4)
        r = dq.rows
        speed = G[qp.rows["speed"]][32 * i : 32 * i + 32, 3 * i : 3 * i + 3]
        np.testing.assert_allclose(dq.G[r["speed"], :3], speed, atol=1e-12)
        assert np.all(dq.G[r["speed"], 3] == 0.0) and np.all(dq.G[r["pair"], 3] == -1.0)
        if i in qp.tube_idx:
            k = qp.rows["tube"].start + int(np.flatnonzero(qp.tube_idx == i)[0])
            np.testing.assert_allclose(dq.G[r["tube"], :3], G[k : k + 1, 3 * i : 3 * i + 3])
            assert dq.h[r["tube"]][0] == pytest.approx(qp.h[k], abs=1e-9)
        else:
            assert r["tube"].stop == r["tube"].start
        d = p[i] - p[nb.of(i)]
        np.testing.assert_allclose(dq.G[r["pair"], :3], -2.0 * d, atol=1e-15)
        np.testing.assert_allclose(
            dq.h[r["pair"]], 2.5 * (np.sum(d * d, axis=1) - 4 * R_S**2), atol=1e-12
        )


# -- the held command's guard (METHODS.md 4.7) ------------------------------------------------
def test_guarded_tube_row_keeps_the_discrete_barrier_condition() -> None:
    """On helix-3d, states near the wall and velocities on the guarded row's boundary
    (the worst it admits) anywhere in the speed ball: an Euler step of dt = hold_s keeps
    h_t(p + v dt) >= (1 - gamma_t dt) h_t(p) to the third-order remainder; the unguarded
    row (hold_s = 0) admits a step along the tangent at the outer wall that breaks it."""
    t = presets3d.get("helix-3d")
    rng = np.random.default_rng(3)
    guarded = controllers.create("cbf-distributed", tube=t, r_s=R_S, r_a=R_A)
    assert guarded.rows.hold_s == HOLD and guarded.describe()["hold_s"] == HOLD
    r_sp, gamma, dt = guarded.rows.r_s_prime, 5.0, HOLD
    s = rng.uniform(3.0, 29.0, 300)
    phi = rng.uniform(0.0, 2 * math.pi, 300)
    rho = rng.uniform(1.0, 1.2, 300)  # d_t in [0.4, 0.6] m: the row is on
    p = t.point_at(s, rho[:, None] * np.column_stack((np.cos(phi), np.sin(phi))))
    f = t.project(p)
    worst = np.inf
    for i in range(len(p)):
        g, h0, vm = f.grad_d_t[i], f.d_t[i] - r_sp, 3.0
        b = gamma * h0 - hold_term(t, p[i], f.s[i], vm)
        for _ in range(20):  # -g^T v = b (the row tight), |v| <= v_m
            u = rng.normal(size=3)
            u -= (u @ g) * g / (g @ g)
            v = -b * g / (g @ g) + u / np.linalg.norm(u) * rng.uniform(0, 1) * vm * 0.99
            if np.linalg.norm(v) > vm:
                continue
            h1 = float(t.d_t((p[i] + v * dt)[None])[0]) - r_sp
            worst = min(worst, h1 - (1 - gamma * dt) * h0)
    assert worst > -1e-7, worst  # third order: (v dt)^3 / rho^2 ~ 2e-8 m
    # the unguarded row: along the tangent on the outer side of the helix it loses
    theta = 16.0 / math.sqrt(26.0)  # s = 16 m on c(theta) = (5 cos, 5 sin, theta)
    outward = np.array([math.cos(theta), math.sin(theta), 0.0])  # away from the helix axis
    q = t.curve.point(np.array([16.0]))[0] + 1.2 * outward  # on the limit: h_t = 0
    fq = t.project(q[None])
    h0 = float(fq.d_t[0]) - r_sp
    v = 3.0 * fq.t[0]
    assert -fq.grad_d_t[0] @ v <= gamma * h0  # the first-order row admits it
    h1 = float(t.d_t((q + v * dt)[None])[0]) - r_sp
    assert abs(h0) < 1e-9 and h1 < -5e-5  # 0.5 dt^2 v^2 kappa_w = 7.0e-5 m


def test_hold_s_is_checked_and_bound_to_the_run() -> None:
    """hold_s: a number >= 0 in 3-D (0 gives the unguarded rows), only 0 in the plane; not
    given, a run binds it to its command hold (dt or the control period); given shorter
    than that, the run is refused naming the parameter."""
    t = presets3d.get("helix-3d")
    assert controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, hold_s=0).rows.hold_s == 0
    for bad in (-0.01, "x", math.inf, True):
        with pytest.raises(ControllerError, match="hold_s must be a number >= 0 s"):
            controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, hold_s=bad)
    plane = scenarios.get("paper-sine")
    ctrl = plane.controller("cbf-distributed")
    assert ctrl.rows.hold_s == 0.0 and "hold_s" not in ctrl.describe()  # 2-D as published
    with pytest.raises(ControllerError, match="hold_s guards the tube rows of a three-dim"):
        plane.controller("cbf-distributed", hold_s=0.01)
    sc = scenarios.get("helix-3d")
    for name, kw in (("cbf-central", {}), ("cbf-central", {"impl": "compiled"})):
        ctrl = sc.controller(name, **kw)
        runner.run(sc, ctrl, dt=0.02, t_max=0.04)
        assert ctrl.rows.hold_s == ctrl.describe()["hold_s"] == 0.02
        assert (
            ctrl.recovery_builder.params.hold_s == 0.02 and ctrl.rest_builder.params.hold_s == 0.02
        )
    ctrl = sc.controller("cbf-distributed", impl="compiled")
    runner.run(sc, ctrl, dt=0.02, t_max=0.04)
    assert ctrl.compiled.C.hold_half == 0.01 and ctrl.builder.params.hold_s == 0.02
    with pytest.raises(ControllerError, match=r"hold_s = 0.01 s guards a shorter .* 0.02 s"):
        runner.run(sc, sc.controller("cbf-central", hold_s=0.01), dt=0.02, t_max=0.1)
    runner.run(sc, sc.controller("cbf-central", hold_s=0.03), dt=0.02, t_max=0.04)  # longer: kept


# -- the QPs against an independent cvxpy formulation -----------------------------------------
def reference(
    t: Tube3D,
    p: np.ndarray,
    vm: np.ndarray,
    pairs: Any,
    relax: str,
    r_s_prime: float,
    gamma_pair: float = 5.0,
    one: int | None = None,
) -> tuple[np.ndarray, float]:
    """The CBF-QP written from its definitions in cvxpy (speed limit as the hull of the
    polytope's vertices, convex weights): min sum |v_i - v_m t_i|^2 (+ slack cost) s.t.
    the pair, tube and speed constraints. one: robot i's QP alone (pairs: its neighbours,
    the half gain in ``gamma_pair``), else every robot's. Returns v (M, 3) or (3,) and the
    optimal cost."""
    f = t.project(p)
    robots = [one] if one is not None else list(range(len(p)))
    v = {i: cp.Variable(3) for i in robots}
    d = {i: cp.Variable(nonneg=True) for i in robots} if relax != "none" else {}
    lam = {i: cp.Variable(2 + 8 * 3, nonneg=True) for i in robots}  # K = 8: 26 vertices
    cons = []
    for i in robots:
        vert = vm[i] * vertices(f.t[i], 8)
        cons += [v[i] == vert.T @ lam[i], cp.sum(lam[i]) == 1]
        if f.d_t[i] < R_A:
            b = 5.0 * (f.d_t[i] - r_s_prime) - hold_term(t, p[i], f.s[i], vm[i])
            cons.append(-f.grad_d_t[i] @ v[i] <= b + d.get(i, 0))
    for i, j in pairs:
        pij = p[i] - p[j]
        hij = float(pij @ pij - 4 * R_S**2)
        if one is None:
            lhs, rel = -2 * pij @ (v[i] - v[j]), d.get(i, 0) + d.get(j, 0)
        else:
            lhs, rel = -2 * pij @ v[i], d.get(i, 0)
        cons.append(lhs <= gamma_pair * hij + rel)
    cost = sum(cp.sum_squares(v[i] - vm[i] * f.t[i]) for i in robots)
    if relax != "none":
        cost += sum(W * cp.square(d[i]) for i in robots)
    if relax == "l1":
        cost += sum(W1 * d[i] for i in robots)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == cp.OPTIMAL
    out = np.array([v[i].value for i in robots])
    return (out[0] if one is not None else out), float(prob.value)


@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("seed", [4, 5])
def test_central_qp_matches_the_independent_formulation(
    cosine_helix: Tube3D, relax: str, seed: int
) -> None:
    t = cosine_helix
    ctrl = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, relax=relax)
    p, vm = swarm(t, seed, r_s_prime=ctrl.rows.r_s_prime)
    nb = find_neighbours(p, ctrl.sense_radius)
    v = ctrl.velocities(p, vm, nb)
    assert v.shape == (len(p), 3) and ctrl.last.solves == 1 and ctrl.last.recoveries == 0
    v_ref, f_ref = reference(t, p, vm, nb.pairs, relax, ctrl.rows.r_s_prime)
    qp, x = ctrl.qp, ctrl.x
    assert row_violation(qp.G, qp.h, x) <= 1e-6
    assert qp.objective(x) == pytest.approx(f_ref, rel=1e-5, abs=1e-6)
    np.testing.assert_allclose(v, v_ref, atol=2e-3)  # OSQP's tol 1e-6 on a flat optimum
    assert np.all(np.linalg.norm(v, axis=1) <= vm * (1 + 1e-12))
    # some rows bind (the state is not free flight)
    assert f_ref > 1e-3


@pytest.mark.parametrize("relax", RELAX)
def test_distributed_qp_matches_the_independent_formulation(
    cosine_helix: Tube3D, relax: str
) -> None:
    t = cosine_helix
    ctrl = controllers.create("cbf-distributed", tube=t, r_s=R_S, r_a=R_A, relax=relax)
    p, vm = swarm(t, 6, r_s_prime=ctrl.rows.r_s_prime)
    nb = find_neighbours(p, ctrl.sense_radius)
    v_all = ctrl.velocities(p, vm, nb)
    busy = 0
    for i in range(0, len(p), 2):  # half of them: a cvxpy problem each
        near = nb.of(i)
        v = ctrl.velocity_one(p[i], vm[i], p[near])
        assert np.array_equal(v, v_all[i])  # the all-robots call is each robot's call
        pairs = [(i, j) for j in near]
        v_ref, f_ref = reference(t, p, vm, pairs, relax, ctrl.rows.r_s_prime, 2.5, one=i)
        qp, x = ctrl.qp, ctrl.x
        assert row_violation(qp.G, qp.h, x) <= 1e-6
        assert qp.objective(x) == pytest.approx(f_ref, rel=1e-6, abs=1e-8)
        np.testing.assert_allclose(v, v_ref, atol=1e-4)  # DAQP's tol 1e-6, l1's w1 = 1e4
        busy += f_ref > 1e-6
    assert busy >= 3


@pytest.mark.parametrize("pairs", ["all", "certified"])
def test_pair_forms_and_decomposition_in_3d(cosine_helix: Tube3D, pairs: str) -> None:
    t = cosine_helix
    base = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, pairs="all")
    p, vm = swarm(t, 7, m=18, r_s_prime=base.rows.r_s_prime, stretch=8.0)
    v0 = base.velocities(p, vm)
    f0 = base.qp.objective(base.x)
    for kw in ({"pairs": pairs}, {"pairs": pairs, "decompose": True, "dense_max": 4}):
        ctrl = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, **kw)
        v = ctrl.velocities(p, vm)
        np.testing.assert_allclose(v, v0, atol=1e-4)
        assert ctrl.qp.objective(ctrl.x) == pytest.approx(f0, rel=1e-5, abs=1e-7)
        # every all-pairs row holds
        assert row_violation(base.qp.G, base.qp.h, np.concatenate([v.ravel()])) <= 1e-5
    dec = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A, decompose=True)
    dec.velocities(p, vm)
    assert dec.last.extra["components"] >= 2


def test_half_split_soundness_in_3d(cosine_helix: Tube3D) -> None:
    """Both robots' hard halves imply the centralized pair row (METHODS.md 4.4)."""
    t = cosine_helix
    ctrl = controllers.create("cbf-distributed", tube=t, r_s=R_S, r_a=R_A, relax="none")
    p, vm = swarm(t, 8, r_s_prime=ctrl.rows.r_s_prime)
    nb = find_neighbours(p, ctrl.sense_radius)
    v = ctrl.velocities(p, vm, nb)
    for i, j in nb.pairs:
        d = p[i] - p[j]
        assert -2 * d @ (v[i] - v[j]) <= 5.0 * (d @ d - 4 * R_S**2) + 1e-6


def test_free_flight_reaches_full_speed_along_the_tangent() -> None:
    t = presets3d.get("helix-3d")
    c, tan, _, _, _ = t.curve.frame([8.0, 20.0])
    for name in ("cbf-central", "cbf-distributed"):
        ctrl = controllers.create(name, tube=t, r_s=R_S, r_a=R_A)
        v = ctrl.velocities(c, [3.0, 1.5])
        np.testing.assert_allclose(v, [3.0 * tan[0], 1.5 * tan[1]], atol=1e-6)


# -- what is refused in 3D ----------------------------------------------------------------------
def test_unsupported_combinations_are_one_line_errors() -> None:
    t = presets3d.get("helix-3d")
    cases = [
        ("cbf-central", {"speed_sides": 7}, r"speed_sides must be even in 3D"),
        ("cbf-distributed", {"speed_sides": 3}, r"speed_sides must be even in 3D"),
    ]
    for name, kw, match in cases:
        with pytest.raises(ControllerError, match=match) as info:
            controllers.create(name, tube=t, r_s=R_S, r_a=R_A, **kw)
        assert "\n" not in str(info.value)
    ctrl = controllers.create("cbf-central", tube=t, r_s=R_S, r_a=R_A)
    with pytest.raises(ControllerError, match=r"shape \(M, 3\) for a three-dimensional tube"):
        ctrl.velocities(np.zeros((3, 2)), 1.0)


# -- closed loops -----------------------------------------------------------------------------
# Forward Euler (dt = 0.01 s) on a curved wall: without the guard of a held command
# (hold_s = 0), a robot riding the wall at speed v loses 0.5 dt^2 v^2 kappa_w per step
# (kappa_w = kappa / (1 + kappa rho), rho = 1.2 m) and |h| settles at v^2 dt kappa_w /
# (2 gamma_t) = 1.41 mm for v = 3 m/s (METHODS.md 4.7). With the guard (the default) the
# step keeps h_t(t + dt) >= (1 - gamma_t dt) h_t up to its third-order remainder.
GUARDED_WALL_M = 1e-5


# Whole helix-3d runs cost about 50 s (cbf-central) and 2 min (cbf-distributed, its
# per-robot 3-D foot points) on 2 cores (METHODS.md 4.7 gives their figures); make test
# runs the first seconds, the packed start opening up with the swarm at its densest.
HORIZON_S = {"cbf-central": 8.0, "cbf-distributed": 4.0}
# cbf-distributed in its compiled call (METHODS.md 4.6, 4.7: the same rows and DAQP
# routine, its hold guard the same arithmetic), some 7x cheaper than the python call in
# this loop: tests/test_compiled3d.py holds the two calls to 1e-12 m/s on helix-3d's
# start (1e-11 m/s on crowded states) and the minima and path length of the first
# second of this run to 1e-9 m (test_runner_runs_the_compiled_3d_controllers).
# cbf-central's compiled call is its decomposed QP, not its default
# (tests/test_central_compiled.py): the python one here.
IMPL = {"cbf-central": "python", "cbf-distributed": "compiled"}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
def test_helix_3d_closed_loop(name: str) -> None:
    """helix-3d over ``HORIZON_S``, in ``IMPL``: no robot leaves the tube; min pair distance
    within 1e-3 m of 2 r_s (the quadratic slack of cbf-distributed's default within 1e-2
    m), the wall distance within ``GUARDED_WALL_M`` of r_s (the held command's guard).
    Its first second (the same steps as a run of t_max = 1 s: the runner is
    deterministic): (M, 3) through the runner, both barriers within 1e-3 m."""
    sc = scenarios.get("helix-3d")
    ctrl = sc.controller(name, impl=IMPL[name])
    res = runner.run(sc, ctrl, t_max=HORIZON_S[name], record_trajectory=True)
    m = res.metrics
    first = res.steps.iloc[:101]  # t = 0 .. 1 s
    assert res.trajectory is not None and res.trajectory.shape[1:] == (20, 3)
    assert (first["min_pair_distance_m"].dropna() > 2 * sc.r_s - 1e-3).all()
    assert (first["min_boundary_distance_m"] > sc.r_s - 1e-3).all()
    moved = np.linalg.norm(np.diff(res.trajectory[:101], axis=0), axis=2).sum(axis=0)
    assert moved.mean() > 0.5  # the path length of the first second
    assert m["status"] == "timeout" and m["left_tube"] == 0 and m["path_length_m"] > 1.0
    assert m["failed"] == m["infeasible"] == m["brakes"] == 0
    pair_tol = 1e-3 if name == "cbf-central" else 1e-2
    assert m["min_pair_distance_m"] > 2 * sc.r_s - pair_tol
    assert m["min_boundary_distance_m"] > sc.r_s - GUARDED_WALL_M
