"""controllers.apf: eq. modifiedcontroller on a closed-form straight tube and on the presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import controllers
from controllers import smooth
from controllers.apf import APF
from controllers.neighbours import find_neighbours
from tube import ConstantWidth, Curve, Tube, presets
from tube.frame import Frame, FramePoint

R_S, R_A = 0.4, 0.8


class RotatedStraightTube:
    """Test double of ``tube.Tube``: a straight tube of constant section, closed form.

    Curve c(s) = origin + s t, t = (cos a, sin a), n = t rotated +90 deg; the
    section spans lam_min <= lam <= lam_max; kappa = 0 and r_s' = r_s (METHODS.md 2),
    unless ``r_s_prime`` overrides it.
    """

    def __init__(self, angle=0.3, origin=(1.0, -2.0), lam_min=-2.0, lam_max=1.0, r_s_prime=None):
        self.t = np.array([math.cos(angle), math.sin(angle)])
        self.n = np.array([-self.t[1], self.t[0]])
        self.o = np.asarray(origin, dtype=float)
        self.r_t = (lam_max - lam_min) / 2
        self.mu = (lam_max + lam_min) / 2
        self.r_s_prime = r_s_prime

    def modified_safety_radius(self, r_s):
        return r_s if self.r_s_prime is None else self.r_s_prime

    def point_at(self, s, lam):
        s, lam = np.asarray(s, dtype=float), np.asarray(lam, dtype=float)
        return self.o + s[:, None] * self.t + lam[:, None] * self.n

    def project(self, points):
        q = np.asarray(points, dtype=float) - self.o
        s, lam = q @ self.t, q @ self.n
        side = np.sign(lam - self.mu)
        ones = np.ones_like(s)
        return Frame(
            s=s,
            t=np.tile(self.t, (len(s), 1)),
            n=np.tile(self.n, (len(s), 1)),
            lam=lam,
            kappa=0 * s,
            r_t=self.r_t * ones,
            mu=self.mu * ones,
            m=self.o + s[:, None] * self.t + self.mu * self.n,
            d_t=self.r_t - np.abs(lam - self.mu),
            grad_d_t=-side[:, None] * self.n,
            u=side[:, None] * self.n,
        )

    def project_one(self, x, y):
        f = self.project(np.array([[x, y]]))
        row = [float(f.s[0]), *f.t[0], *f.n[0], float(f.lam[0]), 0.0, self.r_t, self.mu]
        row += [*f.m[0], float(f.d_t[0]), *f.grad_d_t[0], *f.u[0]]
        return FramePoint(*map(float, row))


def at(tube, s, lam):
    """World points of tube coordinates (s, lam)."""
    return tube.point_at(np.atleast_1d(s), np.atleast_1d(lam))


def distributed(ctrl, p, v, ids=True):
    """Every robot's own call, with its neighbours' positions (and ids)."""
    nb = find_neighbours(p, ctrl.sense_radius)
    kw = lambda i: {"index": i, "neighbour_indices": nb.of(i)} if ids else {}  # noqa: E731
    return np.array([ctrl.velocity_one(p[i], v[i], p[nb.of(i)], **kw(i)) for i in range(len(p))])


def reference(ctrl, p, v):
    """eq. modifiedcontroller term by term, from controllers.smooth (non-singular states)."""
    f = ctrl.tube.project(p)
    args_m = (ctrl.r_s, ctrl.r_a, ctrl.k2, ctrl.eps_m, ctrl.eps_s)
    args_t = (ctrl.r_s_prime, ctrl.r_a, ctrl.k3, ctrl.eps_t, ctrl.eps_s)
    out = np.zeros_like(p)
    for i in range(len(p)):
        w = v[i] * f.t[i] + smooth.dV_t(f.d_t[i], *args_t) * f.u[i]
        for j in range(len(p)):
            x = np.linalg.norm(p[i] - p[j])
            if j != i and x <= ctrl.sense_radius:
                w = w - smooth.dV_m(x, *args_m) / x * (p[i] - p[j])
        out[i] = w * min(1.0, v[i] / np.linalg.norm(w))
    return out


@pytest.fixture
def tube():
    return RotatedStraightTube()


@pytest.fixture
def apf(tube):
    return APF(tube, R_S, R_A, k2=1.3, k3=0.7, eps_m=1e-3, eps_t=2e-3, eps_s=0.05)


def random_swarm(tube, rng, m=40, length=12.0, special=True):
    """Random robots in and around the tube, with near-contact, coincident and outside cases."""
    s = rng.uniform(0, length, m)
    lam = rng.uniform(tube.mu - 1.2 * tube.r_t, tube.mu + 1.2 * tube.r_t, m)
    p = at(tube, s, lam)
    if special:
        e = np.array([math.cos(1.1), math.sin(1.1)])
        gaps = [2 * R_S * (1 - 1e-7), 2 * R_S * (1 + 1e-7), 0.8 * 0.985, 1e-9, 1e-200, 1.2, 0.0]
        for k, g in enumerate(gaps):
            p[2 * k + 1] = p[2 * k] + g * e
        p[-1] = p[-2]  # three coincident robots
        p[-3] = p[-2]
    v = rng.uniform(0.5, 3.0, m)
    return p, v


# -- the formula ------------------------------------------------------------------------
def test_double_is_the_real_straight_tube(tube):
    """The double stands for ``tube.Tube``: the real tube along the same line and section
    (a ``TubeLike``) gives the same frames, r_s' and APF velocities."""
    t = tube.t
    real = Tube(
        Curve.from_waypoints([tube.o, tube.o + 6.0 * t, tube.o + 12.0 * t]),
        ConstantWidth(-2.0, 1.0, 12.0),
    )
    assert isinstance(real, controllers.TubeLike)
    assert real.modified_safety_radius(R_S) == pytest.approx(R_S, abs=1e-9)
    p, v = random_swarm(tube, np.random.default_rng(4), m=40, special=False)
    want, got = tube.project(p), real.project(p)
    for key in ("s", "t", "n", "lam", "kappa", "r_t", "mu", "m", "d_t", "grad_d_t", "u"):
        np.testing.assert_allclose(getattr(got, key), getattr(want, key), atol=1e-12, err_msg=key)
    for x, y in p[:5]:
        np.testing.assert_allclose(real.project_one(x, y), tube.project_one(x, y), atol=1e-12)
    inside = want.d_t > R_S
    ours = APF(real, R_S, R_A, k2=1.3, k3=0.7, eps_m=1e-3, eps_t=2e-3, eps_s=0.05)
    theirs = APF(tube, R_S, R_A, k2=1.3, k3=0.7, eps_m=1e-3, eps_t=2e-3, eps_s=0.05)
    np.testing.assert_allclose(
        ours.velocities(p, v)[inside], theirs.velocities(p, v)[inside], rtol=1e-9, atol=1e-9
    )


def test_matches_reference_formula(apf, tube):
    rng = np.random.default_rng(1)
    p, v = random_swarm(tube, rng, m=60, special=False)
    got = apf.velocities(p, v)
    ok = tube.project(p).d_t > 0
    np.testing.assert_allclose(got[ok], reference(apf, p, v)[ok], rtol=1e-12, atol=1e-12)


def test_free_flight_is_v_m_t(apf, tube):
    p = at(tube, [1.0, 2.3, 4.0], [tube.mu, tube.mu + 0.6, tube.mu - 0.69])  # > r_a from walls
    v = np.array([0.9, 1.6, 3.0])
    got = apf.velocities(p, v)
    np.testing.assert_array_equal(got, v[:, None] * tube.t)
    np.testing.assert_array_equal(distributed(apf, p, v), got)


def test_wall_pushes_inward(apf, tube):
    for side in (-1, 1):
        d = 0.55  # r_s' < d_t < r_a
        p = at(tube, 2.0, tube.mu + side * (tube.r_t - d))
        got = apf.velocities(p, 2.0)[0]
        f = tube.project(p)
        w = smooth.dV_t(d, R_S, R_A, apf.k3, apf.eps_t, apf.eps_s)
        assert w < 0 and got @ f.u[0] < 0 and got @ tube.t > 0
        raw = 2.0 * tube.t + w * f.u[0]
        np.testing.assert_allclose(got, raw * min(1, 2.0 / np.linalg.norm(raw)), atol=1e-12)


@pytest.mark.parametrize("gap", [0.81, 1.0, 1.19])
def test_head_on_pair_pushed_apart(apf, tube, gap):
    """The faster robot behind closes in; the pair terms slow the closing and push them apart."""
    p = at(tube, [2.0, 2.0 + gap], [tube.mu, tube.mu])
    v = np.array([3.0, 0.9])
    got = apf.velocities(p, v)
    e = (p[1] - p[0]) / gap
    free = v[1] - v[0]  # d|p_1 - p_0|/dt without avoidance
    assert (got[1] - got[0]) @ e > free
    assert got[0] @ e < v[0]  # the one behind is held back
    if gap < 0.82:  # deep in the barrier: they separate
        assert (got[1] - got[0]) @ e > 0
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)


def test_side_by_side_pair_closed_form(apf, tube):
    """Two robots 0.92 m apart across the tube: v = sat(v_m t -+ b x n_c), mirror images."""
    p = at(tube, [2.0, 2.0], [tube.mu - 0.46, tube.mu + 0.46])  # d_t = 1.04 > r_a
    v = np.array([1.2, 1.2])
    got = apf.velocities(p, v)
    b = -smooth.dV_m(0.92, R_S, R_A, apf.k2, apf.eps_m, apf.eps_s) / 0.92
    assert b > 0
    for k, sign in ((0, -1), (1, 1)):
        raw = 1.2 * tube.t + sign * b * 0.92 * tube.n
        np.testing.assert_allclose(got[k], raw * 1.2 / np.linalg.norm(raw), atol=1e-12)
    assert got[0] @ tube.n == pytest.approx(-(got[1] @ tube.n), abs=1e-12) and got[0] @ tube.n < 0


# -- properties -------------------------------------------------------------------------
ROBOT = st.tuples(st.floats(0, 4), st.floats(-3.5, 2.5), st.floats(0.1, 5))  # s, lam, v_m


@settings(max_examples=60, deadline=None)
@given(st.lists(ROBOT, min_size=1, max_size=12))  # lam past both walls (-2, 1) too
def test_speed_bound_and_both_calls_agree(robots):
    tube = RotatedStraightTube()
    ctrl = APF(tube, R_S, R_A)
    s, lam, v = (np.array(c) for c in zip(*robots, strict=True))
    p = at(tube, s, lam)
    got = ctrl.velocities(p, v)
    assert np.all(np.isfinite(got))
    assert np.all(np.linalg.norm(got, axis=1) <= v * (1 + 1e-12))
    np.testing.assert_allclose(distributed(ctrl, p, v), got, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_centralized_equals_distributed(apf, tube, seed):
    p, v = random_swarm(tube, np.random.default_rng(seed))
    got = apf.velocities(p, v)
    assert np.all(np.isfinite(got))
    assert np.all(np.linalg.norm(got, axis=1) <= v * (1 + 1e-12))
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)


# -- singular cases ----------------------------------------------------------------------
@pytest.mark.parametrize("lam_off", [0.0, 0.3, 5.0])
def test_outside_the_section_full_speed_to_the_midpoint(apf, tube, lam_off):
    """d_t <= 0: v = -v_m u, whatever the neighbours (Remark 6)."""
    p = at(tube, [2.0, 2.1, 2.0], [tube.mu + tube.r_t + lam_off, tube.mu + 0.6, tube.mu - 1.0])
    p[2] = p[0] + 1e-9  # a near-contact neighbour does not change it
    v = np.array([2.0, 1.0, 1.0])
    got = apf.velocities(p, v)
    f = tube.project(p)
    np.testing.assert_allclose(got[0], -2.0 * f.u[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(distributed(apf, p, v)[0], got[0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("off", [-1e-9, -1e-15, 0.0, 1e-15, 1e-12])
def test_continuous_across_the_wall_even_for_coincident_robots(apf, tube, off):
    """Near d_t = 0 the tube term outweighs full-strength pair terms: no jump at d_t = 0."""
    p = at(tube, [2.0, 2.0, 2.0], [tube.mu - tube.r_t + off] * 3)  # three coincident robots
    v = np.array([1.0, 2.0, 3.0])
    got = apf.velocities(p, v)
    np.testing.assert_allclose(got, v[:, None] * tube.n, rtol=0, atol=1e-12)  # -u = +n_c here
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)


def test_coincident_robots_split_along_n_c(apf, tube):
    p = at(tube, [2.0, 4.0, 6.0, 2.0], [tube.mu, tube.mu, tube.mu, tube.mu])  # 0 and 3 coincide
    v = np.array([1.0, 1.0, 1.0, 2.0])
    got = apf.velocities(p, v)
    np.testing.assert_allclose(got[0], 1.0 * tube.n, atol=1e-12)  # lower index: +n_c
    np.testing.assert_allclose(got[3], -2.0 * tube.n, atol=1e-12)
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)
    # without ids both robots see the same data; each takes +n_c (documented)
    alone = distributed(apf, p, v, ids=False)
    np.testing.assert_allclose(alone[3], 2.0 * tube.n, atol=1e-12)


@pytest.mark.parametrize("gap", [1e-310, 1e-300, 1e-160, 1e-40, 1e-12])
def test_tiny_gaps_stay_finite_full_speed_apart(gap):
    """Near the world origin floats are dense: gaps down to subnormal numbers."""
    tube = RotatedStraightTube(origin=(-3.0, 0.0))  # (0, 0) is inside, d_t = 1.11 m
    apf = APF(tube, R_S, R_A)
    e = np.array([0.6, 0.8])
    p = np.array([[0.0, 0.0], gap * e])
    v = np.array([1.5, 2.5])
    got = apf.velocities(p, v)
    e = p[1] / np.hypot(*p[1])  # the true direction of the stored (maybe subnormal) gap
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, [-1.5 * e, 2.5 * e], atol=1e-12)
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)


def test_nearer_of_two_near_contact_neighbours_wins():
    """Magnitudes past the cap keep their order (hypothesis found the plain cap cancelling)."""
    tube = RotatedStraightTube(origin=(-3.0, 0.0))
    apf = APF(tube, R_S, R_A)
    e = np.array([0.6, 0.8])
    p = np.array([[0.0, 0.0], 1e-38 * e, -1e-214 * e])  # robot 0 is nearer to robot 2
    v = np.ones(3)
    got = apf.velocities(p, v)
    np.testing.assert_allclose(got[0], e, atol=1e-12)  # pushed away from robot 2
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)
    # continuous at the cap, decreasing below it, largest for coincident robots
    x_cap = apf._x_cap
    assert apf._near_push_one(x_cap) == pytest.approx(
        -smooth.dV_m(x_cap, R_S, R_A, apf.k2, apf.eps_m, apf.eps_s), rel=1e-12
    )
    pushes = [apf._near_push_one(x) for x in (x_cap / 2, 1e-100, 1e-300, 1e-320)]
    assert np.all(np.diff(pushes) > 0) and apf.push_0 > pushes[-1] and np.isfinite(apf.push_0)


def test_mirror_neighbours_cancel_exactly_in_both_calls():
    """A robot midway between two near-contact ones keeps v_m t_c: the pair sum is formed
    apart from v_m t_c in both calls, so the exact cancellation does not lose v_m t_c."""
    tube = RotatedStraightTube(origin=(-3.0, 0.0))
    apf = APF(tube, R_S, R_A)
    e = np.array([0.6, 0.8])
    p = np.array([1e-30 * e, [0.0, 0.0], -1e-30 * e])
    v = np.array([1.0, 2.0, 1.0])
    got = apf.velocities(p, v)
    np.testing.assert_array_equal(got[1], 2.0 * tube.t)
    np.testing.assert_allclose(got[[0, 2]], [e, -e], atol=1e-12)
    np.testing.assert_allclose(distributed(apf, p, v), got, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d", [1e-300, 1e-30, 1e-9])
def test_tiny_wall_margin_stays_finite(apf, tube, d):
    p = at(tube, 2.0, tube.mu + tube.r_t - d)
    got = apf.velocities(p, 1.0)
    np.testing.assert_allclose(got[0], -tube.n, atol=1e-9)
    np.testing.assert_allclose(distributed(apf, p, np.ones(1))[0], got[0], atol=1e-12)


# -- construction, bookkeeping, bad input ---------------------------------------------
def test_describe_callinfo_and_neighbours(apf, tube):
    assert apf.describe() == {
        "controller": "apf",
        "impl": "python",
        "k2": 1.3,
        "k3": 0.7,
        "eps_m": 1e-3,
        "eps_t": 2e-3,
        "eps_s": 0.05,
    }
    assert set(APF.modes) == {controllers.CENTRALIZED, controllers.DISTRIBUTED}
    p, v = random_swarm(tube, np.random.default_rng(3), special=False)
    got = apf.velocities(p, v)
    info = apf.last
    assert info.geometry_ns > 0 and info.build_ns > 0 and info.solve_ns == 0
    np.testing.assert_array_equal(apf.velocities(p, v, find_neighbours(p, 1.2)), got)
    assert apf.last is not info
    apf.velocity_one(p[0], v[0], p[1:3])
    assert apf.last.geometry_ns > 0 and apf.last.solve_ns == 0
    np.testing.assert_array_equal(apf.velocities(p, 1.5), apf.velocities(p, np.full(len(p), 1.5)))


def test_defaults_and_create(tube):
    ctrl = controllers.create("apf", tube=tube, r_s=R_S, r_a=R_A)
    assert isinstance(ctrl, APF)
    assert ctrl.describe() == {"controller": "apf", "impl": "python", **controllers.defaults.APF}
    assert ctrl.r_s_prime == R_S


@pytest.mark.parametrize(
    ("positions", "match"),
    [
        ([[0, 0], [1, 0], [2, 0], [np.nan, 0]], "robot 3"),
        ([[0, 0], [1, np.inf]], "robot 1"),
        ([0.0, 1.0], "shape"),
        (np.zeros((3, 3)), "shape"),
        (np.zeros((0, 2)), "empty"),
    ],
)
def test_bad_positions(apf, positions, match):
    with pytest.raises(controllers.ControllerError, match=match):
        apf.velocities(positions, 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"r_a": 0.4}, "r_a must exceed r_s"),
        ({"r_a": 0.3}, "r_a must exceed r_s"),
        ({"k4": 1.0}, "unknown apf parameter.*k4.*accepted: k2, k3, eps_m, eps_t, eps_s"),
        ({"k2": -1.0}, "k2"),
        ({"eps_m": 0.0}, "eps_m"),
        ({"eps_s": 3.5}, "eps_s"),
        ({"k3": "1"}, "k3"),
        ({"k3": True}, "k3"),
        ({"eps_t": math.nan}, "eps_t"),
    ],
)
def test_bad_construction(tube, kwargs, match):
    kw = {"r_s": R_S, "r_a": R_A, **kwargs}
    with pytest.raises(controllers.ControllerError, match=match):
        APF(tube, **kw)


@pytest.mark.parametrize("r_s_prime", [R_A, 0.9, 0.0])
def test_modified_safety_radius_must_be_below_r_a(r_s_prime):
    with pytest.raises(controllers.ControllerError, match="modified safety radius"):
        APF(RotatedStraightTube(r_s_prime=r_s_prime), R_S, R_A)


# -- the real presets ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper-sine", "gazebo-waypoints", "tello-lab"])
def test_presets_both_calls_agree(name):
    t = presets.get(name)
    r_s, r_a = (0.2, 0.4) if name == "tello-lab" else (0.4, 0.8)
    ctrl = APF(t, r_s, r_a)
    rng = np.random.default_rng(11)
    m = 40
    s = rng.uniform(0, t.length, m)
    frac = rng.uniform(-1.1, 1.1, m)  # beyond +-1: outside the section
    f0 = t.project(t.point_at(s, np.zeros(m)))
    p = t.point_at(s, f0.mu + frac * f0.r_t)
    p[1] = p[0] + [2 * r_s * (1 + 1e-7), 0]
    p[3] = p[2] + [1e-9, 0]
    p[5] = p[4]
    v = rng.uniform(0.5, 3.0, m)
    got = ctrl.velocities(p, v)
    assert np.all(np.isfinite(got)) and np.all(np.linalg.norm(got, axis=1) <= v * (1 + 1e-12))
    np.testing.assert_allclose(distributed(ctrl, p, v), got, rtol=0, atol=1e-12)
    ok = np.ones(m, dtype=bool)
    ok[:6] = False  # the formula term by term, away from the singular cases
    ok &= t.project(p).d_t > 0
    with np.errstate(divide="ignore", invalid="ignore"):  # rows of the singular robots
        want = reference(ctrl, p, v)
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["paper-sine", "gazebo-waypoints", "tello-lab"])
def test_presets_free_flight_on_the_midline(name):
    t = presets.get(name)
    ctrl = APF(t, 0.2, 0.4)
    s = np.array([t.length / 2])
    p = t.point_at(s, t.project(t.point_at(s, [0.0])).mu)
    f = t.project(p)
    assert f.d_t[0] > ctrl.r_a
    np.testing.assert_allclose(ctrl.velocities(p, 1.7)[0], 1.7 * f.t[0], rtol=0, atol=1e-15)
