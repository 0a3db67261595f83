"""The acceleration-level CBF-QPs (order=2, controllers.qp_rows2 / cbf_order2 / barrier2) and
the acceleration-commanded robot (bench.sim.robots): METHODS.md 3.1 and 4.8.

- each order-2 QP (centralized, distributed) against its own cvxpy formulation written from
  the math (not from G, h), on random states, with Hess d_t by differences of grad d_t;
- h_dot and h_ddot of both barriers against finite differences along a trajectory;
- the robot's exact integration, its inner velocity loop, the one-line errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import cli
from bench.errors import UsageError
from bench.sim import robots, runner, scenarios
from bench.sim.robots import RobotModel
from controllers import ControllerError
from controllers.barrier2 import pair_terms, tube_curvature, tube_curvature_one
from controllers.cbf_order2 import brake

cp = pytest.importorskip("cvxpy")

A_MAX, PERIOD = 5.0, 0.01


S_RANGE = {"paper-sine": (2.0, 8.0), "squeeze": (8.5, 17.0), "gazebo-waypoints": (1.0, 5.0)}


def _state(sc, rng, near_walls: bool = True, speed: float = 1.0):
    """Random positions in a stretch of the tube (the taper of squeeze), half of them within
    r_a of a wall when ``near_walls``, and random velocities with |v_i| <= speed v_m,i."""
    m = sc.robots
    lo, hi = S_RANGE[sc.name]
    s = rng.uniform(lo, hi, m)
    mu, r, _, _ = sc.tube.width.section(s)
    lam = mu + rng.uniform(-1.0, 1.0, m) * (r - 0.45)
    if near_walls:
        push = rng.random(m) < 0.5
        side = np.where(rng.random(m) < 0.5, -1.0, 1.0)
        lam = np.where(push, mu + side * (r - rng.uniform(0.45, 0.75, m)), lam)
    p = sc.tube.point_at(s, lam)
    f = sc.tube.project(p)
    ang = rng.uniform(-0.8, 0.8, m)
    c, sn = np.cos(ang), np.sin(ang)
    t = f.t
    head = np.column_stack([c * t[:, 0] - sn * t[:, 1], sn * t[:, 0] + c * t[:, 1]])
    return p, (speed * rng.uniform(0.0, 1.0, m) * sc.v_max)[:, None] * head


def _hess_fd(tube, p, v, eps=1e-5):
    """v^T Hess d_t v by central differences of grad d_t along v (independent of barrier2)."""
    gp = tube.project(p + eps * v).grad_d_t
    gm = tube.project(p - eps * v).grad_d_t
    return ((gp - gm) * v).sum(axis=1) / (2 * eps)


def _polygon(theta, sides):
    ang = theta + math.pi / sides + 2 * math.pi * np.arange(sides) / sides
    return np.column_stack([np.cos(ang), np.sin(ang)])


def _reference(ctrl, p, v, vmax, pairs, half: bool):
    """The order-2 QP of METHODS.md 4.8 in cvxpy, written from the math: (objective, a)."""
    tube, rows, o = ctrl.tube, ctrl.rows, ctrl.options
    k0, k1, kv, k = o["k0"], o["k1"], o["k_v"], rows.speed_sides
    f = tube.project(p)
    hv = _hess_fd(tube, p, v)
    m = len(p)
    a = cp.Variable((m, 2))
    a_hat = kv * (vmax[:, None] * f.t - v)
    cons = []
    for i, j in pairs:
        d, w = p[i] - p[j], v[i] - v[j]
        rhs = 2 * w @ w + k1 * 2 * d @ w + k0 * (d @ d - 4 * rows.r_s**2)
        if half:  # each robot's half of the pair row (METHODS.md 4.4)
            cons += [-2 * d @ a[i] <= rhs / 2, 2 * d @ a[j] <= rhs / 2]
        else:
            cons.append(-2 * d @ (a[i] - a[j]) <= rhs)
    for i in np.flatnonzero(f.d_t < rows.r_a):
        g = f.grad_d_t[i]
        cons.append(hv[i] + g @ a[i] + k1 * g @ v[i] + k0 * (f.d_t[i] - rows.r_s_prime) >= 0)
    for i in range(m):
        nrm = _polygon(math.atan2(f.t[i, 1], f.t[i, 0]), k)
        bound = np.maximum(vmax[i] * math.cos(math.pi / k), nrm @ v[i])
        cons.append(nrm @ (v[i] + PERIOD * a[i]) <= bound)
        head = a_hat[i] if np.linalg.norm(a_hat[i]) > 1e-12 else f.t[i]
        nrm = _polygon(math.atan2(head[1], head[0]), k)
        cons.append(nrm @ a[i] <= A_MAX * math.cos(math.pi / k))
    prob = cp.Problem(cp.Minimize(cp.sum_squares(a - a_hat)), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status, prob.value, a.value


@pytest.mark.parametrize("scenario", ["paper-sine", "squeeze"])
@pytest.mark.parametrize("seed", range(4))
def test_central_order2_qp_matches_its_cvxpy_formulation(scenario, seed):
    sc = scenarios.get(scenario)
    rng = np.random.default_rng(seed)
    p, v = _state(sc, rng)
    ctrl = sc.controller("cbf-central", order=2, a_max=A_MAX, period=PERIOD, warm=False)
    a = ctrl.velocities(p, sc.v_max, robot_velocities=v)
    pairs = ctrl.qp.pairs
    status, value, ref = _reference(ctrl, p, v, sc.v_max, pairs, half=False)
    info = ctrl.last
    if status == "infeasible":  # certified by both
        assert info.infeasible == 1 and info.recoveries + info.brakes >= 1
        return
    assert status == "optimal" and info.infeasible == 0 and info.failed == 0
    got = float(((a - ctrl.qp.q[: 2 * len(p)].reshape(-1, 2) / -2) ** 2).sum())
    assert got == pytest.approx(value, rel=1e-5, abs=1e-6)
    assert np.abs(a - ref).max() < 1e-3
    assert ctrl.describe()["order"] == 2


@pytest.mark.parametrize("split", ["closing", "half"])
@pytest.mark.parametrize("scenario", ["paper-sine", "squeeze"])
@pytest.mark.parametrize("seed", range(2))
def test_distributed_order2_qp_matches_its_cvxpy_formulation(scenario, seed, split):
    sc = scenarios.get(scenario)
    rng = np.random.default_rng(100 + seed)
    p, v = _state(sc, rng)
    ctrl = sc.controller(
        "cbf-distributed", order=2, a_max=A_MAX, period=PERIOD, relax="none", split=split
    )
    nb = ctrl.velocities(p, sc.v_max, robot_velocities=v)  # noqa: F841 - fills last
    from controllers import find_neighbours

    near = find_neighbours(p, ctrl.sense_radius)
    checked = 0
    for i in range(len(p)):
        js = near.of(i)
        a_i = ctrl.velocity_one(p[i], sc.v_max[i], p[js], velocity=v[i], neighbour_velocities=v[js])
        info = ctrl.last
        # the robot's own QP: its rows only (pairs (i, j) with i's half)
        idx = np.concatenate([[i], js])
        sub_pairs = [(0, 1 + n) for n in range(len(js))]
        status, value, ref = _reference_one(ctrl, p[idx], v[idx], sc.v_max[idx], sub_pairs)
        if status == "infeasible":
            assert info.infeasible == 1
            continue
        assert status == "optimal" and info.infeasible == 0 and info.failed == 0
        assert np.abs(a_i - ref).max() < 1e-3, (i, a_i, ref)
        checked += 1
    assert checked >= 3  # the others certified infeasible by both


def _reference_one(ctrl, p, v, vmax, pairs):
    """Robot 0's own QP (its half of each pair row, its tube, speed and acceleration rows)."""
    tube, rows, o = ctrl.tube, ctrl.rows, ctrl.options
    k0, k1, kv, k = o["k0"], o["k1"], o["k_v"], rows.speed_sides
    f = tube.project(p[:1])
    hv = _hess_fd(tube, p[:1], v[:1])[0]
    a = cp.Variable(2)
    a_hat = kv * (vmax[0] * f.t[0] - v[0])
    cons = []
    for _, j in pairs:
        d, w = p[0] - p[j], v[0] - v[j]
        rhs = 2 * w @ w + k1 * 2 * d @ w + k0 * (d @ d - 4 * rows.r_s**2)
        share = 0.5
        if o["split"] == "closing":  # the robot closing in takes the larger share
            u = d / np.linalg.norm(d)
            c_i, c_j = max(0.0, -u @ v[0]), max(0.0, u @ v[j])
            share = (c_i + 0.05) / (c_i + c_j + 0.1)
        cons.append(-2 * d @ a <= share * rhs)
    if f.d_t[0] < rows.r_a:
        g = f.grad_d_t[0]
        cons.append(hv + g @ a + k1 * g @ v[0] + k0 * (f.d_t[0] - rows.r_s_prime) >= 0)
    nrm = _polygon(math.atan2(f.t[0, 1], f.t[0, 0]), k)
    bound = np.maximum(vmax[0] * math.cos(math.pi / k), nrm @ v[0])
    cons.append(nrm @ (v[0] + PERIOD * a) <= bound)
    head = a_hat if np.linalg.norm(a_hat) > 1e-12 else f.t[0]
    nrm = _polygon(math.atan2(head[1], head[0]), k)
    cons.append(nrm @ a <= A_MAX * math.cos(math.pi / k))
    prob = cp.Problem(cp.Minimize(cp.sum_squares(a - a_hat)), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status, prob.value, a.value


@pytest.mark.parametrize("split", ["half", "closing"])
def test_shared_rows_imply_the_central_row(split):
    from controllers.qp_rows2 import shares

    sc = scenarios.get("paper-sine")
    rng = np.random.default_rng(7)
    p = sc.positions
    _, v = _state(sc, rng, near_walls=False, speed=0.5)
    ctrl = sc.controller(
        "cbf-distributed", order=2, a_max=A_MAX, period=PERIOD, relax="none", split=split
    )
    a = ctrl.velocities(p, sc.v_max, robot_velocities=v)
    assert ctrl.last.infeasible == 0 and ctrl.last.solves == len(p)
    d = p[:5] - p[5:10]
    for i in range(5):  # robot i against j = 5 + i: sigma_ij + sigma_ji = 1
        one = shares(split, d[i : i + 1], v[i], v[5 + i : 6 + i])
        two = shares(split, -d[i : i + 1], v[5 + i], v[i : i + 1])
        assert float(np.asarray(one + two).ravel()[0]) == pytest.approx(1.0)
    from controllers import find_neighbours

    for i, j in find_neighbours(p, ctrl.sense_radius).pairs:
        d, w, h = p[i] - p[j], v[i] - v[j], None
        _, h, h_dot, two_w2 = pair_terms(p[i], p[j], v[i], v[j], ctrl.rows.r_s)
        rhs = two_w2 + ctrl.options["k1"] * h_dot + ctrl.options["k0"] * h
        assert -2 * d @ (a[i] - a[j]) <= rhs + 1e-5
        del w


# -- barrier derivatives against finite differences ------------------------------------------
@pytest.mark.parametrize("scenario", ["paper-sine", "squeeze", "gazebo-waypoints"])
def test_tube_barrier_derivatives_along_a_trajectory(scenario):
    sc = scenarios.get(scenario)
    rng = np.random.default_rng(3)
    p0, v0 = _state(sc, rng)
    acc = rng.normal(scale=2.0, size=p0.shape)
    tau = 1e-3

    def d_t(t):
        return sc.tube.project(p0 + v0 * t + 0.5 * acc * t * t).d_t

    f = sc.tube.project(p0)
    h_dot_fd = (d_t(tau) - d_t(-tau)) / (2 * tau)
    h_ddot_fd = (d_t(tau) - 2 * d_t(0.0) + d_t(-tau)) / tau**2
    curv = tube_curvature(sc.tube, f.s, f.t, f.n, f.lam, f.kappa, f.mu, v0)
    h_dot = (f.grad_d_t * v0).sum(axis=1)
    h_ddot = curv + (f.grad_d_t * acc).sum(axis=1)
    # robots away from the midline kink (d_t's ridge) and inside the tube
    ok = (np.abs(f.lam - f.mu) > 0.05) & (f.d_t > 0)
    assert ok.sum() >= 5
    np.testing.assert_allclose(h_dot[ok], h_dot_fd[ok], atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(h_ddot[ok], h_ddot_fd[ok], atol=2e-3, rtol=1e-3)
    # and the curvature term itself is not trivially zero where the tube bends or narrows
    assert np.abs(curv[ok]).max() > 1e-2


@pytest.mark.parametrize("scenario", ["paper-sine", "squeeze", "gazebo-waypoints", "tello-lab"])
def test_one_robot_curvature_is_the_array_path_s(scenario):
    """``tube_curvature_one`` (plain floats: ``section_one``, ``eval_one``) gives the array
    path's v^T Hess v to round-off, at robots inside, near the walls and past the ends."""
    sc = scenarios.get(scenario)
    rng = np.random.default_rng(8)
    length = sc.tube.curve.length
    s = np.concatenate([rng.uniform(0.0, length, 40), [-0.5, 1e-5, length - 1e-5, length + 0.5]])
    mu, r, _, _ = sc.tube.width.section(s)
    p = sc.tube.point_at(s, mu + rng.uniform(-0.95, 0.95, len(s)) * r)
    v = rng.normal(scale=2.0, size=p.shape)
    f = sc.tube.project(p)
    want = tube_curvature(sc.tube, f.s, f.t, f.n, f.lam, f.kappa, f.mu, v)
    got = [
        tube_curvature_one(sc.tube, sc.tube.project_one(*q), *w) for q, w in zip(p, v, strict=True)
    ]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert np.abs(want).max() > 1e-2  # the tube bends or narrows somewhere


def test_pair_barrier_derivatives_along_a_trajectory():
    rng = np.random.default_rng(5)
    p_i, p_j, v_i, v_j, a_i, a_j = rng.normal(size=(6, 2))
    r_s, tau = 0.4, 1e-3

    def h(t):
        pi = p_i + v_i * t + 0.5 * a_i * t * t
        pj = p_j + v_j * t + 0.5 * a_j * t * t
        return float(((pi - pj) ** 2).sum() - 4 * r_s**2)

    d, h0, h_dot, two_w2 = pair_terms(p_i, p_j, v_i, v_j, r_s)
    assert h0 == pytest.approx(h(0.0))
    assert h_dot == pytest.approx((h(tau) - h(-tau)) / (2 * tau), rel=1e-6)
    h_ddot = two_w2 + 2 * d @ (a_i - a_j)
    assert h_ddot == pytest.approx((h(tau) - 2 * h(0.0) + h(-tau)) / tau**2, rel=1e-5)


# -- infeasibility: certified, counted, recovered ----------------------------------------------
def test_closing_pair_is_certified_infeasible_and_recovered():
    sc = scenarios.get("paper-sine")
    p = np.array([[2.0, 0.0], [2.9, 0.0]])
    v = np.array([[3.0, 0.0], [-3.0, 0.0]])  # head-on at 6 m/s, 0.1 m from the pair barrier
    vmax = np.array([3.0, 3.0])
    # alpha_1 = alpha_2 = 10 / s: the row asks 2 |v_ij|^2 + k1 h_dot + k0 h = 72 - 216 + 17
    # = -127 m^2/s^2 of -2 p_ij^T a_ij, which |a| <= 5 m/s^2 bounds by 2 (0.9) (2 a_max)
    gains = {"k0": 100.0, "k1": 20.0}
    for name in ("cbf-central", "cbf-distributed"):
        ctrl = sc.controller(name, order=2, a_max=A_MAX, period=PERIOD, relax="none", **gains)
        a = ctrl.velocities(p, vmax, robot_velocities=v)
        info = ctrl.last
        assert info.infeasible >= 1 and info.failed == 0, (name, info)
        assert info.recoveries + info.brakes == info.infeasible
        assert np.isfinite(a).all() and (np.hypot(a[:, 0], a[:, 1]) <= A_MAX * (1 + 1e-9)).all()
        assert a[0, 0] < 0 < a[1, 0]  # both decelerate
    # the distributed call says which robot's call ran the recovery path: both did here
    assert ctrl.last.extra["robot_recovery"].tolist() == [True, True]


def test_the_recovery_path_s_cost_from_known_call_times():
    """``metrics.recovery_cost`` on call times whose truth is known: per-robot calls where
    the CallInfo has them, whole calls elsewhere; a per-robot list without its flags is
    clean when its call ran no recovery and cannot be told apart when it did."""
    from bench.sim.metrics import recovery_cost
    from controllers.base import CallInfo

    def robots(ns, flags=None, infeasible=0):
        info = CallInfo(infeasible=infeasible)
        info.extra["robot_ns"] = np.array(ns, dtype=np.int64)
        if flags is not None:
            info.extra["robot_recovery"] = np.array(flags, dtype=bool)
        return info

    # clean calls of 100 ns, recovery calls of 300 ns: a factor of 3, 600 of 900 ns
    infos = [robots([100, 300, 100], [False, True, False], 1), robots([100, 300], [0, 1], 1)]
    got = recovery_cost(infos, np.array([500, 400]))
    assert got == {"recovery_time_share": 600 / 900, "recovery_cost_factor": 3.0}
    # a constant slowdown of every call moves neither figure
    slow = [
        robots([2 * t for t in i.extra["robot_ns"]], i.extra["robot_recovery"], 1) for i in infos
    ]
    assert recovery_cost(slow, np.array([1000, 800])) == got
    # no recovery: no share, no factor; whole calls (a centralized QP) by their call_ns
    clean = recovery_cost([robots([100, 100])], np.array([200]))
    assert clean["recovery_time_share"] == 0.0 and math.isnan(clean["recovery_cost_factor"])
    whole = recovery_cost([CallInfo(), CallInfo(infeasible=1), CallInfo()], np.array([10, 50, 30]))
    assert whole == {"recovery_time_share": 50 / 90, "recovery_cost_factor": 50 / 20}
    # a recovery in a call whose robots' flags are missing: not measured
    unknown = recovery_cost([robots([100, 300], None, 1)], np.array([400]))
    assert all(math.isnan(v) for v in unknown.values())


def test_brake_stops_within_the_period_or_decelerates_at_a_max():
    v = np.array([[3.0, 4.0], [0.01, 0.0], [0.0, 0.0]])
    a = brake(v, 0.01, 5.0)
    np.testing.assert_allclose(a[0], [-3.0, -4.0])  # |v| / T = 500 > 5: a_max along -v
    np.testing.assert_allclose(a[1], [-1.0, 0.0])  # stops within T
    np.testing.assert_allclose(a[2], [0.0, 0.0])


# -- options ------------------------------------------------------------------------------------
def test_order_options_are_checked_and_order1_is_unchanged():
    sc = scenarios.get("paper-sine")
    plain = sc.controller("cbf-central")
    assert "order" not in plain.describe() and not plain.needs_velocities
    assert plain.command == "velocity"
    for bad, word in (
        ({"order": 3}, "order must be 1 or 2"),
        ({"k0": 2.0}, "apply to order=2 only"),
        ({"order": 2, "k1": -1.0}, "k1 must be a positive"),
        ({"order": 2, "decompose": True}, "decompose"),
        ({"order": 2, "pairs": "certified"}, "certified"),
        ({"order": 2, "split": "closing"}, "distributed pair rows only"),
        ({"order": 2, "k0": 5.0, "k1": 4.0}, "k1\\^2 >= 4 k0"),
    ):
        with pytest.raises(ControllerError, match=word):
            sc.controller("cbf-central", **bad)
    for name in ("cbf-distributed", "cbf-central"):
        with pytest.raises(ControllerError, match="order=2 runs impl=python only"):
            sc.controller(name, order=2, impl="compiled")
    ctrl = sc.controller("cbf-central", order=2)
    with pytest.raises(ControllerError, match="needs the robots' velocities"):
        ctrl.velocities(sc.positions, sc.v_max)
    with pytest.raises(ControllerError, match="needs a_max and period"):
        ctrl.velocities(sc.positions, sc.v_max, robot_velocities=np.zeros((sc.robots, 2)))


# -- the acceleration-commanded robot -------------------------------------------------------------
def test_accel_step_is_exact_for_a_held_acceleration():
    rng = np.random.default_rng(1)
    v, a = rng.normal(size=(2, 6, 2))
    a *= 0.5
    dt = 0.05
    v_end, v_mean, used = robots.accel_step(v, a, dt, 10.0)
    # fine Euler steps of p_dot = v, v_dot = a converge to it
    n = 20000
    p, vv = np.zeros_like(v), v.copy()
    for _ in range(n):
        p += vv * (dt / n) + 0.5 * a * (dt / n) ** 2
        vv += a * (dt / n)
    np.testing.assert_allclose(v_end, vv, atol=1e-12)
    np.testing.assert_allclose(v_mean * dt, p, atol=1e-12)
    big = np.array([[30.0, 40.0]])
    _, _, used = robots.accel_step(np.zeros((1, 2)), big, dt, 5.0)
    np.testing.assert_allclose(used, [[3.0, 4.0]])


def test_inner_loop_is_the_double_integrator_with_tau_one_over_k_v():
    accel = RobotModel(robot_model="acceleration", a_max_mps2=5.0)
    assert accel.tau_s == pytest.approx(0.1) and accel.has_velocities and accel.accelerations
    double = RobotModel(robot_model="double", a_max_mps2=5.0, tau_s=0.1)
    rng = np.random.default_rng(2)
    cmd = rng.normal(size=(4, 2)) * 2
    one, two = robots.Actuator(accel, 4), robots.Actuator(double, 4)
    idx, p = np.arange(4), np.zeros((4, 2))
    for _ in range(30):
        p1, m1 = one.advance(idx, p, cmd, 0.01)
        p2, m2 = two.advance(idx, p, cmd, 0.01)
        assert np.array_equal(p1, p2) and np.array_equal(m1, m2)
        p = p1
    # a = k_v (v_c - v) clipped: from rest, the first step's acceleration is at most a_max
    fresh = robots.Actuator(accel, 1)
    fresh.advance(np.arange(1), np.zeros((1, 2)), np.array([[3.0, 0.0]]), 0.01)
    assert fresh.v[0, 0] == pytest.approx(0.05)  # k_v * 3 = 30 > 5: a_max for 0.01 s


def test_acceleration_model_settings():
    with pytest.raises(UsageError, match="needs --a-max"):
        RobotModel(robot_model="acceleration")
    with pytest.raises(UsageError, match="double or acceleration"):
        RobotModel(robot_model="first-order", a_max_mps2=3.0)
    model = RobotModel(robot_model="acceleration", a_max_mps2=4.0, tau_s=0.2)
    assert model.tau_s == 0.2 and RobotModel.from_settings(model.settings(0.01)) == model


def test_order2_needs_the_acceleration_robot(capsys):
    sc = scenarios.get("tello-lab")
    ctrl = sc.controller("cbf-central", order=2)
    for model in (robots.IDEAL, RobotModel(robot_model="double", a_max_mps2=5.0)):
        with pytest.raises(UsageError, match="needs --robot-model acceleration"):
            runner.run(sc, ctrl, t_max=0.05, robot=model)
    code = cli.main(
        ["simulate", "--scenario", "tello-lab", "--controller", "cbf-distributed"]
        + ["--param", "order=2", "--t-max", "0.05", "--no-figures"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "needs --robot-model acceleration" in err[-1] and len(err) == 1


@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
def test_order2_closed_loop_keeps_its_bounds(name):
    sc = scenarios.get("tello-lab")
    model = RobotModel(robot_model="acceleration", a_max_mps2=5.0)
    res = runner.run(sc, sc.controller(name, order=2), t_max=1.5, robot=model)
    m = res.metrics
    assert m["order"] == 2 and m["a_max"] == 5.0 and m["period"] == sc.dt
    assert m["robot_model"] == "acceleration"
    assert m["violation_steps"] == 0 and m["failed"] == 0
    for key in ("infeasible", "failed", "brakes", "recoveries"):
        assert key in m
    share = m["recovery_time_share"]  # a run measures its recovery path's cost
    assert share == 0.0 if m["infeasible"] + m["failed"] == 0 else 0.0 < share < 1.0
    # velocity-level controllers drive the same robot through the inner loop
    res = runner.run(sc, "apf", t_max=1.5, robot=model)
    assert res.metrics["robot_model"] == "acceleration"


# -- recorded timing states carry velocities -----------------------------------------------------
def test_recorded_states_carry_velocities_and_time_the_order2_calls(tmp_path):
    from bench.timing import protocol, states

    sc = scenarios.get("tello-lab")
    model = RobotModel(robot_model="acceleration", a_max_mps2=5.0)
    got = states.record_states(sc, k=4, horizon_s=1.0, robot=model)
    assert all(
        st.velocities is not None and st.velocities.shape == st.positions.shape for st in got
    )
    assert np.abs(got[-1].velocities).max() > 0  # the robots moved
    plain = states.record_states(sc, k=4, horizon_s=1.0)
    assert all(st.velocities is None for st in plain)
    path = states.save_states(tmp_path / "s.npz", got, {"x": 1})
    back, _ = states.load_states(path)
    for a, b in zip(got, back, strict=True):
        assert np.array_equal(a.velocities, b.velocities) and np.array_equal(
            a.positions, b.positions
        )
    for name, mode in (("cbf-central", "centralized"), ("cbf-distributed", "distributed")):
        ctrl = sc.controller(name, order=2, a_max=5.0, period=sc.dt)
        samples = protocol.time_replay(ctrl, got, mode, warmup=1)
        assert samples is not None
        with pytest.raises(ValueError, match="needs the robots' velocities"):
            protocol.time_replay(ctrl, plain, mode, warmup=0)
