"""controllers.apf_panel (eq. control_highway_dis) and tube.panels (the sums over V_a,i)."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import controllers
from bench.sim import runner, scenarios
from controllers import panel_extents
from controllers.apf_panel import APFPanel
from controllers.neighbours import find_neighbours
from controllers.panel_barrier import panel_value
from tube import Tube, presets
from tube.curve import Curve
from tube.panels import SIDES, PanelGrid
from tube.width import ConstantWidth, SampledWidth

R_S, R_A = 0.4, 0.8


@cache
def straight(lam_min=-2.0, lam_max=1.5, length=12.0):
    curve = Curve.from_waypoints(
        [(1.0, -2.0), (1.0 + length * math.cos(0.3), -2.0 + length * math.sin(0.3))]
    )
    return Tube(curve, ConstantWidth(lam_min, lam_max, curve.length), name="straight")


def at(tube, s, lam):
    return tube.point_at(np.atleast_1d(s), np.atleast_1d(lam))


def distributed(ctrl, p, v):
    nb = find_neighbours(p, ctrl.sense_radius)
    return np.array(
        [
            ctrl.velocity_one(p[i], v[i], p[nb.of(i)], index=i, neighbour_indices=nb.of(i))
            for i in range(len(p))
        ]
    )


def swarm(tube, rng, m=24):
    """Robots in and around the tube, some beyond its ends, a near pair and a coincident one."""
    s = rng.uniform(-0.5, tube.length + 0.3, m)
    lo, hi, _, _ = tube.width.bounds(np.clip(s, 0, tube.length))
    lam = lo + (hi - lo) * rng.uniform(-0.15, 1.15, m)
    p = at(tube, s, lam)
    p[1] = p[0] + 0.79 * np.array([0.6, 0.8])
    p[3] = p[2]
    return p, rng.uniform(0.5, 3.0, m)


@pytest.fixture(scope="module")
def ctrl():
    return APFPanel(straight(), R_S, R_A, k1=0.7, k2=1.3, k3=0.9, eps_m=1e-3, eps_s=0.05, ds=0.1)


# -- the two calls ----------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(["straight", "tello-lab"]))
def test_both_calls_agree(seed, name):
    tube = straight() if name == "straight" else presets.get(name)
    c = APFPanel(tube, 0.2, 0.4, ds=0.05) if name == "tello-lab" else APFPanel(tube, R_S, R_A)
    p, v = swarm(tube, np.random.default_rng(seed))
    vec = c.velocities(p, v)
    np.testing.assert_allclose(distributed(c, p, v), vec, rtol=0, atol=1e-12)
    assert np.all(np.hypot(*vec.T) <= v * (1 + 1e-12))


# -- the terms ----------------------------------------------------------------------------
def test_line_term_is_saturated_k1_l_eta(ctrl):
    """With k3 -> 0 and no neighbours: v = min(k1 |l| eta, v_m) t_c (eqs. Vli, dl)."""
    c = APFPanel(presets.get("tello-lab"), 0.2, 0.4, k1=0.8, k3=1e-12, ds=0.05)
    tube = c.tube
    p = at(tube, [2.0, 7.5, 7.9], [0.3, -0.2, 0.5])
    v = np.array([0.5, 0.5, 0.5])
    f = tube.project(p)
    speed = np.minimum(0.8 * (tube.length - f.s) / (1 - f.kappa * f.lam), v)
    np.testing.assert_allclose(c.velocities(p, v), speed[:, None] * f.t, atol=1e-9)


def tube_potential(c, p, kk, weight):
    """V_tl + V_tr at p with the nodes and weights of V_a,i held fixed (eqs. Vtli, Vtri)."""
    total = 0.0
    for side in SIDES:
        panel = tuple(c._panels[side][:, kk[0]])
        vals = panel_value(np.array(p[0]), np.array(p[1]), panel, c.r_s, c.log_d)
        total += float((weight[0] * vals).sum())
    return c.k3 * total


@pytest.mark.parametrize("name", ["straight", "paper-sine", "tello-lab"])
def test_tube_term_is_minus_gradient(name):
    tube = straight() if name == "straight" else presets.get(name)
    r_s, r_a = (0.2, 0.4) if name == "tello-lab" else (R_S, R_A)
    c = APFPanel(tube, r_s, r_a, ds=0.05)
    rng = np.random.default_rng(3)
    for _ in range(5):
        s = rng.uniform(0.2 * tube.length, 0.8 * tube.length)
        lo, hi, _, _ = tube.width.bounds(np.array([s]))
        lam = rng.uniform(lo[0] + 1.3 * r_s, hi[0] - 1.3 * r_s)
        p = at(tube, s, lam)
        f = tube.project(p)
        kk, weight = c.grid.window(p, f.s, c.r_a + np.maximum(-f.d_t, 0), c._reach)
        h = 1e-6
        fd = [
            -(tube_potential(c, p[0] + e, kk, weight) - tube_potential(c, p[0] - e, kk, weight))
            / (2 * h)
            for e in (np.array([h, 0]), np.array([0, h]))
        ]
        np.testing.assert_allclose(c.tube_push(p, f.s, f.d_t)[0], fd, rtol=1e-6, atol=1e-6)


def test_window_on_a_straight_tube():
    """V_a,i = (s - r_a, s + r_a) exactly; cut at the tube's ends; both calls alike."""
    tube = straight()
    grid = PanelGrid(tube, 0.07)
    for s, lam, lo, hi in ((5.0, 0.3, 4.2, 5.8), (0.3, -1.0, 0.0, 1.1), (11.9, 1.0, 11.1, 12.0)):
        p = at(tube, s, lam)
        kk, w = grid.window(p, np.array([s]), np.array([R_A]), 3)
        assert w.sum() == pytest.approx(hi - lo, abs=1e-12)
        one = grid.window_one(*p[0], s, R_A)
        assert {k: x for k, x in one} == pytest.approx(
            {int(k): float(x) for k, x in zip(kk[0], w[0], strict=True) if x > 0}, abs=1e-15
        )
        edges = (kk[0] * grid.h)[w[0] > 0]
        assert edges.min() <= lo + 1e-12 and edges.max() + grid.h >= hi - 1e-12


def test_riemann_sum_converges():
    """The tube term converges as ds shrinks (midpoint rule: error ~ ds^2)."""
    tube = presets.get("tello-lab")
    p = at(tube, [2.0, 4.5, 6.1], [0.5, -0.2, 0.3])
    f = tube.project(p)
    pushes = []
    for ds in (0.2, 0.1, 0.05, 0.025, 0.0125):
        c = APFPanel(tube, 0.2, 0.4, ds=ds)
        pushes.append(c.tube_push(p, f.s, f.d_t))
    errors = [np.abs(x - pushes[-1]).max() for x in pushes[:-1]]
    assert np.all(np.diff(errors) < 0)
    assert errors[-1] < 1e-3 * np.abs(pushes[-1]).max()


def test_a_robot_outside_moves_back_in():
    tube = straight()
    c = APFPanel(tube, R_S, R_A)
    p = at(tube, [4.0, 6.0], [2.2, -2.6])  # 0.7 m beyond the lam_max wall, 0.6 m beyond lam_min
    v = c.velocities(p, np.array([1.0, 1.0]))
    n = tube.project(p).n
    assert v[0] @ n[0] < -0.1 and v[1] @ n[1] > 0.1  # back toward the tube (not at full speed)


# -- parameters ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("params", "word"),
    [
        ({"k1": -1.0}, "k1"),
        ({"k3": 0}, "k3"),
        ({"ds": 0.0}, "ds"),
        ({"ds": 0.5}, "ds"),
        ({"eps_s": 5.0}, "eps_s"),
        ({"k1": True}, "k1"),
        ({"eps_t": 1e-6}, "eps_t"),
    ],
)
def test_bad_parameters(params, word):
    with pytest.raises(controllers.ControllerError, match=word):
        controllers.create("apf-panel", tube=straight(), r_s=R_S, r_a=R_A, **params)


def test_registered_and_described():
    c = controllers.create("apf-panel", tube=straight(), r_s=R_S, r_a=R_A, k1=2.0)
    assert isinstance(c, APFPanel) and "apf-panel" in controllers.available()
    assert c.describe() == {
        "controller": "apf-panel",
        "impl": "python",
        "k1": 2.0,
        "k2": 1.0,
        "k3": 1.0,
        "eps_m": 1e-6,
        "eps_s": 1e-6,
        "ds": 0.05,
        "back_cap": None,
    }


@pytest.mark.parametrize("cap", [0.0, -1.0, math.inf, math.nan, True, "2"])
def test_bad_back_cap(cap):
    with pytest.raises(controllers.ControllerError, match="back_cap must be a positive length"):
        controllers.create("apf-panel", tube=straight(), r_s=R_S, r_a=R_A, back_cap=cap)


def test_back_cap_bounds_the_chosen_extents():
    """No cap and a cap at the longest candidate choose the same extents; a cap keeps every
    node's back extent at or below it, and a cap below every candidate is taken itself."""
    tube = presets.get("paper-sine")
    unit = R_S + R_A
    assert panel_extents.back_candidates(R_S, R_A) == tuple(f * unit for f in panel_extents.BACK)
    assert panel_extents.back_candidates(R_S, R_A, 2.5 * unit) == (unit, 2 * unit)
    assert panel_extents.back_candidates(R_S, R_A, 0.5) == (0.5,)
    free = panel_extents.choose(tube, R_S, R_A, 0.05)
    top = panel_extents.choose(tube, R_S, R_A, 0.05, 8 * unit)
    short = panel_extents.choose(tube, R_S, R_A, 0.05, unit)
    for side in SIDES:
        np.testing.assert_array_equal(free[side][0], top[side][0])
        np.testing.assert_array_equal(short[side][0], np.full(len(short[side][0]), unit))
    a = APFPanel(tube, R_S, R_A)
    b = APFPanel(tube, R_S, R_A, back_cap=8 * unit)
    p, v = swarm(tube, np.random.default_rng(4))
    np.testing.assert_array_equal(a.velocities(p, v), b.velocities(p, v))
    # the short panels fail DirL / DirR at more nodes (METHODS.md 4.2)
    c_free = panel_extents.check(tube, R_S, R_A, 0.05)
    c_short = panel_extents.check(tube, R_S, R_A, 0.05, unit)
    assert np.mean(c_short.margin["min"] < 0) > np.mean(c_free.margin["min"] < 0)


# -- impl=compiled: the same operations in numba --------------------------------------------
@pytest.mark.parametrize("name", ["straight", "paper-sine", "tello-lab"])
def test_compiled_calls_agree_with_the_python_calls(name):
    tube = straight() if name == "straight" else presets.get(name)
    r_s, r_a = (0.2, 0.4) if name == "tello-lab" else (R_S, R_A)
    kw = {"k1": 0.7, "k3": 0.9, "back_cap": 2.0} if name == "straight" else {}
    py = APFPanel(tube, r_s, r_a, **kw)
    cc = APFPanel(tube, r_s, r_a, impl="compiled", **kw)
    rng = np.random.default_rng(11)
    for _ in range(3):
        p, v = swarm(tube, rng)
        central = cc.velocities(p, v)
        np.testing.assert_allclose(central, py.velocities(p, v), rtol=0, atol=1e-12)
        one = distributed(cc, p, v)
        np.testing.assert_allclose(one, distributed(py, p, v), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(one, central)  # a robot's own call, bit for bit
    assert cc.describe()["impl"] == "compiled"


# -- DirL / DirR ----------------------------------------------------------------------------
def test_dir_check_straight_and_narrowing():
    """A straight tube of constant width satisfies DirL / DirR everywhere; a tube that
    narrows fast enough does not, and the check finds where."""
    ok = panel_extents.check(straight(), R_S, R_A, 0.1)
    for side in SIDES:
        assert np.all(ok.margin[side] >= 0) and np.all(ok.gap[side] >= -1e-9)
    curve = Curve.from_waypoints([(0.0, 0.0), (12.0, 0.0)])
    width = SampledWidth([0.0, curve.length], [-3.5, -1.2], [3.5, 1.2])
    narrowing = Tube(curve, width, name="narrowing")
    bad = panel_extents.check(narrowing, R_S, R_A, 0.1)
    runs = bad.intervals(bad.margin["min"])
    assert runs and all(0 < a <= b < 12 for a, b, _ in runs)
    assert "DirL" in bad.summary("narrowing")


@pytest.mark.slow
def test_tello_lab_closed_loop():
    sc = scenarios.get("tello-lab")
    res = runner.run(sc, "apf-panel")
    m = res.metrics
    assert m["status"] == "arrived" and m["arrived"] == 6
    assert m["min_pair_margin_m"] > 0.1 and m["min_boundary_margin_m"] > 0.0
