"""Tube queries (METHODS.md 2) against closed forms and independent Newton solutions.

Accuracy targets (METHODS.md 2): foot point and s 1e-6 m, t_c 1e-6 rad, d_t 1e-6 m,
grad d_t 1e-5; project and project_one agree to 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar

from tube import (
    ConstantWidth,
    CosineWidth,
    Curve,
    Frame,
    SampledWidth,
    Tube,
    TubeError,
    presets,
)

SINES = {"paper-sine": (2.0, 30.0, 30.0, 2.5, 1.0), "tello-lab": (0.6, 8.0, 8.0, 1.0, 0.3)}
Spline = tuple[CubicSpline, np.ndarray]  # the gazebo_spline fixture (tests/conftest.py)
FIELDS = ("s", "t", "n", "lam", "kappa", "r_t", "mu", "m", "d_t", "grad_d_t", "u")


@pytest.fixture(scope="module")
def straight() -> Tube:
    """y in [-1, 2] over x in [0, 10]: asymmetric, mu = 0.5, r_t = 1.5."""
    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    return Tube(curve, ConstantWidth(-1.0, 2.0, curve.length))


@pytest.fixture(scope="module")
def arc() -> Tube:
    """Quarter circle of radius 5 about 0, counterclockwise; lam in [-1, 1.5] (1.5 inward)."""

    def circle(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = 5.0 * np.column_stack((np.cos(u), np.sin(u)))
        return c, np.column_stack((-c[:, 1], c[:, 0])), -c

    curve = Curve.from_function(circle, 0.0, math.pi / 2)
    return Tube(curve, ConstantWidth(-1.0, 1.5, curve.length))


@pytest.fixture(scope="module")
def hairpin() -> Tube:
    """A U-turn whose legs come within 0.2 m wall to wall: exercises the multi-arc fallback."""
    wp = [(0, 0), (8, 0), (12, 1), (14, 4), (12, 7), (8, 7.5), (4, 5), (0, 3.2)]
    curve = Curve.from_waypoints(wp)
    return Tube(curve, ConstantWidth.symmetric(1.5, curve.length))


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _inside(t: Tube, n: int, seed: int, shrink: float = 0.98, ends: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = rng.uniform(ends, t.length - ends, n)
    mu, r, _, _ = t.width.section(s)
    return t.point_at(s, mu + shrink * rng.uniform(-1, 1, n) * r)


# -- closed forms ------------------------------------------------------------------------
def test_straight_closed_form(straight: Tube) -> None:
    rng = np.random.default_rng(0)
    p = np.column_stack((rng.uniform(-3, 13, 2000), rng.uniform(-3, 4, 2000)))
    x, y = p.T
    f = straight.project(p)
    sig = np.where(y >= 0.5, 1.0, -1.0)
    assert np.abs(f.s - x).max() < 1e-12 and np.abs(f.lam - y).max() < 1e-12
    assert np.abs(f.t - [1.0, 0.0]).max() == 0.0 and np.abs(f.n - [0.0, 1.0]).max() == 0.0
    assert np.all(f.kappa == 0.0) and np.allclose(f.r_t, 1.5) and np.allclose(f.mu, 0.5)
    assert np.abs(f.m - np.column_stack((x, np.full_like(x, 0.5)))).max() < 1e-12
    assert np.abs(f.d_t - (1.5 - np.abs(y - 0.5))).max() < 1e-12
    assert np.abs(f.grad_d_t - np.column_stack((0 * x, -sig))).max() < 1e-12
    assert np.abs(f.u - np.column_stack((0 * x, sig))).max() < 1e-12
    assert np.abs(straight.length_to_finish(p) - (x - 10.0)).max() < 1e-12
    truth = np.minimum(2.0 - y, y + 1.0)  # signed: negative outside
    assert np.abs(straight.boundary_distance(p) - truth).max() < 1e-9


def test_midpoint_convention(straight: Tube) -> None:
    """sigma = +1 at lam = mu (grad d_t = -n_c), u = 0."""
    f = straight.project([[4.0, 0.5]])
    assert f.d_t[0] == 1.5 and np.array_equal(f.u[0], [0.0, 0.0])
    assert np.array_equal(f.grad_d_t[0], [0.0, -1.0])
    assert straight.project_one(4.0, 0.5).gy == -1.0


def test_straight_cosine_width_gradient() -> None:
    curve = Curve.from_waypoints([(0.0, 0.0), (20.0, 0.0)])
    t = Tube(curve, CosineWidth(1.5, 0.5, curve.length))
    rng = np.random.default_rng(1)
    x = rng.uniform(0.1, 19.9, 500)
    y = rng.uniform(-0.9, 0.9, 500)
    f = t.project(np.column_stack((x, y)))
    w = 2 * math.pi / 20.0
    dr = -0.5 * w * np.sin(w * x)
    expect = np.column_stack((dr, -np.where(y >= 0, 1.0, -1.0)))
    assert np.abs(f.grad_d_t - expect).max() < 1e-12
    assert np.abs(f.d_t - (1.5 + 0.5 * np.cos(w * x) - np.abs(y))).max() < 1e-12


def test_circular_arc_closed_form(arc: Tube) -> None:
    rng = np.random.default_rng(2)
    theta = rng.uniform(0.15, math.pi / 2 - 0.15, 2000)
    r = rng.uniform(3.0, 6.5, 2000)
    p = np.column_stack((r * np.cos(theta), r * np.sin(theta)))
    f = arc.project(p)
    lam = 5.0 - r
    sig = np.where(lam >= 0.25, 1.0, -1.0)
    t = np.column_stack((-np.sin(theta), np.cos(theta)))
    assert np.abs(f.s - 5.0 * theta).max() < 1e-9
    assert np.abs(f.t - t).max() < 1e-9 and np.abs(f.kappa - 0.2).max() < 1e-9
    assert np.abs(f.lam - lam).max() < 1e-9
    assert np.abs(f.d_t - (1.25 - np.abs(lam - 0.25))).max() < 1e-9
    assert np.abs(f.grad_d_t - (-sig[:, None] * f.n)).max() < 1e-9
    assert np.abs(arc.boundary_distance(p) - np.minimum(6.0 - r, r - 3.5)).max() < 1e-8


# -- the presets against independent solutions -----------------------------------------------
def _true_sine_frame(
    a: float, period: float, width: tuple, p: np.ndarray, sine_arc_length: Callable[..., float]
) -> dict:
    """Newton on the true sine (not the tube's spline) and quad arc length."""
    w = 2 * math.pi / period
    xs = np.linspace(0.0, period * 2, 40001)
    x = float(xs[np.argmin(np.hypot(xs - p[0], a * np.sin(w * xs) - p[1]))])
    for _ in range(60):
        cy, dy, ddy = a * math.sin(w * x), a * w * math.cos(w * x), -a * w * w * math.sin(w * x)
        ex, ey = x - p[0], cy - p[1]
        x -= (ex + ey * dy) / (1.0 + dy * dy + ey * ddy)
    cy, dy, ddy = a * math.sin(w * x), a * w * math.cos(w * x), -a * w * w * math.sin(w * x)
    speed = math.hypot(1.0, dy)
    s, length = sine_arc_length(a, period, x), sine_arc_length(a, period, period)
    t = np.array([1.0, dy]) / speed
    n = np.array([-t[1], t[0]])
    kappa = ddy / speed**3
    lam = float(np.dot(p - (x, cy), n))
    r0, r1 = width
    wl = 2 * math.pi / length
    r_t, dr = r0 + r1 * math.cos(wl * s), -r1 * wl * math.sin(wl * s)
    sig = 1.0 if lam >= 0 else -1.0
    grad = dr / (1.0 - kappa * lam) * t - sig * n
    return {"s": s, "foot": np.array([x, cy]), "t": t, "d_t": r_t - abs(lam), "grad": grad}


@pytest.mark.parametrize("name", list(SINES))
def test_sine_presets_match_newton_on_the_true_sine(
    name: str, sine_arc_length: Callable[..., float]
) -> None:
    a, period, _, r0, r1 = SINES[name]
    t = presets.get(name)
    p = _inside(t, 60, seed=3, ends=0.2)
    p += np.random.default_rng(4).normal(0.0, 0.02, p.shape)  # some just outside
    f = t.project(p)
    for i, q in enumerate(p):
        true = _true_sine_frame(a, period, (r0, r1), q, sine_arc_length)
        foot = f.m[i] - f.mu[i] * f.n[i]
        assert abs(f.s[i] - true["s"]) < 1e-6
        assert np.hypot(*(foot - true["foot"])) < 1e-6
        assert abs(math.asin(_cross(true["t"], f.t[i]))) < 1e-6
        assert abs(f.d_t[i] - true["d_t"]) < 1e-6
        assert np.abs(f.grad_d_t[i] - true["grad"]).max() < 1e-5


def test_gazebo_matches_newton_on_the_spline(
    gazebo_spline: Spline, spline_arc_length: Callable[..., float]
) -> None:
    t = presets.get("gazebo-waypoints")
    spline, u = gazebo_spline
    p = _inside(t, 40, seed=5, ends=0.2)
    f = t.project(p)
    for i, q in enumerate(p):
        grid = np.linspace(0, u[-1], 20001)
        v = float(grid[np.argmin(np.hypot(*(spline(grid) - q).T))])
        for _ in range(60):
            c, d, dd = spline(v), spline(v, 1), spline(v, 2)
            v -= np.dot(c - q, d) / (np.dot(d, d) + np.dot(c - q, dd))
        s = spline_arc_length(spline, u, v)
        tangent = spline(v, 1) / np.hypot(*spline(v, 1))
        lam = _cross(tangent, q - spline(v))
        assert abs(f.s[i] - s) < 1e-6 and abs(f.lam[i] - lam) < 1e-6
        assert abs(math.asin(_cross(tangent, f.t[i]))) < 1e-6
        assert abs(f.d_t[i] - (2.2 - abs(lam))) < 1e-6


@pytest.mark.parametrize("name", ["paper-sine", "tello-lab", "gazebo-waypoints"])
def test_grad_d_t_matches_finite_differences(name: str) -> None:
    t = presets.get(name)
    p = _inside(t, 300, seed=6, shrink=1.1, ends=0.05)
    f = t.project(p)
    p = p[np.abs(f.lam - f.mu) > 1e-3]  # |.| of d_t is not differentiable at lam = mu
    h = 1e-6
    fd = np.column_stack([(t.d_t(p + h * e) - t.d_t(p - h * e)) / (2 * h) for e in np.eye(2)])
    assert np.abs(t.grad_d_t(p) - fd).max() < 1e-5


# -- one algorithm, two paths ---------------------------------------------------------------
def _random_points(t: Tube, n: int, seed: int) -> np.ndarray:
    out = t.outline()
    lo = np.min([out[k].min(axis=0) for k in ("wall_min", "wall_max")], axis=0) - 3.0
    hi = np.max([out[k].max(axis=0) for k in ("wall_min", "wall_max")], axis=0) + 3.0
    rng = np.random.default_rng(seed)
    box = lo + (hi - lo) * rng.random((n, 2))
    far = rng.normal(0.0, 60.0, (n // 20, 2))
    return np.vstack((box, _inside(t, n, seed + 1), far))


@pytest.mark.parametrize("name", [*presets.names(), "hairpin"])
def test_project_and_project_one_agree(name: str, hairpin: Tube) -> None:
    t = hairpin if name == "hairpin" else presets.get(name)
    p = _random_points(t, 2000, seed=7)
    f = t.project(p)
    one = [t.project_one(x, y) for x, y in p.tolist()]
    scalar = {
        "s": [o.s for o in one],
        "t": [(o.tx, o.ty) for o in one],
        "n": [(o.nx, o.ny) for o in one],
        "lam": [o.lam for o in one],
        "kappa": [o.kappa for o in one],
        "r_t": [o.r_t for o in one],
        "mu": [o.mu for o in one],
        "m": [(o.mx, o.my) for o in one],
        "d_t": [o.d_t for o in one],
        "grad_d_t": [(o.gx, o.gy) for o in one],
        "u": [(o.ux, o.uy) for o in one],
    }
    for key in FIELDS:
        assert np.abs(getattr(f, key) - np.asarray(scalar[key])).max() <= 1e-12, key


@pytest.mark.parametrize("name", ["paper-sine", "gazebo-waypoints", "hairpin"])
def test_project_in_small_batches_is_project_one_bit_for_bit(name: str, hairpin: Tube) -> None:
    """Batches below SPLIT_MIN hold points that stop early in place (no split)."""
    t = hairpin if name == "hairpin" else presets.get(name)
    p = _random_points(t, 300, seed=17)
    for k in range(0, len(p), 7):
        f = t.project(p[k : k + 7])
        one = np.array([t.project_one(x, y) for x, y in p[k : k + 7].tolist()])
        vec = np.column_stack([getattr(f, key) for key in FIELDS])
        assert np.array_equal(vec, one), k


def test_hairpin_foot_points_are_the_sections(hairpin: Tube) -> None:
    """Near the narrow gap two arcs are close; the foot point is still the point's section."""
    rng = np.random.default_rng(8)
    s = rng.uniform(0, hairpin.length, 3000)
    lam = rng.uniform(-1.5, 1.5, 3000)
    f = hairpin.project(hairpin.point_at(s, lam))
    assert np.abs(f.s - s).max() < 1e-9 and np.abs(f.lam - lam).max() < 1e-9


def test_beyond_the_ends(straight: Tube) -> None:
    t = presets.get("paper-sine")
    p0, t0, n0, _ = t.curve.frame([0.0])
    q = p0[0] - 2.0 * t0[0] + 1.0 * n0[0]
    f = t.project([q])
    assert f.s[0] == pytest.approx(-2.0, abs=1e-12) and f.kappa[0] == 0.0
    assert f.lam[0] == pytest.approx(1.0, abs=1e-12) and f.r_t[0] == pytest.approx(3.5)
    assert t.length_to_finish([q])[0] == pytest.approx(-2.0 - t.length)
    assert t.boundary_distance([q])[0] == pytest.approx(2.5, abs=1e-9)
    assert not t.contains([q])[0]


# -- boundary distance ----------------------------------------------------------------------
def _true_wall_distance(wall, lo: float, hi: float, q: np.ndarray) -> float:
    grid = np.linspace(lo, hi, 20001)
    k = int(np.argmin(np.hypot(*(wall(grid) - q[:, None]))))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(
        lambda v: float(np.hypot(*(wall(np.array([v]))[:, 0] - q))),
        bounds=(a, b),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return float(res.fun)


def test_boundary_distance_gazebo_against_the_spline_walls(gazebo_spline: Spline) -> None:
    t = presets.get("gazebo-waypoints")
    spline, u = gazebo_spline

    def wall(side: float):
        def w(v: np.ndarray) -> np.ndarray:
            d = spline(v, 1)
            n = np.column_stack((-d[:, 1], d[:, 0])) / np.hypot(*d.T)[:, None]
            return (spline(v) + side * 2.2 * n).T

        return w

    p = _inside(t, 30, seed=9, shrink=1.0, ends=1.0)
    p += np.random.default_rng(10).normal(0, 0.3, p.shape)
    bd = t.boundary_distance(p)
    for i, q in enumerate(p):
        true = min(_true_wall_distance(wall(sd), 0.0, u[-1], q) for sd in (-1.0, 1.0))
        assert abs(abs(bd[i]) - true) < 1e-6


def test_boundary_distance_paper_sine_against_the_sine_walls() -> None:
    a, period, r0, r1 = 2.0, 30.0, 2.5, 1.0
    t = presets.get("paper-sine")
    w = 2 * math.pi / period
    xs = np.linspace(0.0, 30.0, 300001)
    speed = np.hypot(1.0, a * w * np.cos(w * xs))
    s_of_x = CubicSpline(
        xs, np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(xs))))
    )
    length = float(s_of_x(30.0))

    def wall(side: float):
        def fn(x: np.ndarray) -> np.ndarray:
            dy = a * w * np.cos(w * x)
            n = np.vstack((-dy, np.ones_like(x))) / np.hypot(1.0, dy)
            r = r0 + r1 * np.cos(2 * math.pi * s_of_x(x) / length)
            return np.vstack((x, a * np.sin(w * x))) + side * r * n

        return fn

    p = _inside(t, 30, seed=11, shrink=1.0, ends=4.0)
    p += np.random.default_rng(12).normal(0, 0.3, p.shape)
    bd = t.boundary_distance(p)
    inside = t.d_t(p) >= 0
    for i, q in enumerate(p):
        true = min(_true_wall_distance(wall(sd), 0.0, 30.0, q) for sd in (-1.0, 1.0))
        assert abs(abs(bd[i]) - true) < 1e-6
        assert (bd[i] > 0) == inside[i]


@pytest.fixture(scope="module")
def wild() -> Tube:
    """A sine with a strongly varying sampled width: the seeded search is rarely certified."""
    curve = Curve.sine(1.0, 12.0, 24.0)
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, curve.length, 13)
    lam_min, lam_max = -1.0 - rng.uniform(0, 1.5, 13), 1.0 + rng.uniform(0, 1.5, 13)
    return Tube(curve, SampledWidth(s, lam_min, lam_max))


@pytest.mark.parametrize("name", [*presets.names(), "hairpin", "wild"])
def test_boundary_distance_from_a_frame_is_the_general_search(
    name: str, hairpin: Tube, wild: Tube
) -> None:
    """The foot-point-seeded search (certified rows) agrees with the KD-tree search."""
    t = {"hairpin": hairpin, "wild": wild}.get(name) or presets.get(name)
    p = _random_points(t, 2000, seed=21)
    f = t.project(p)
    far, side = t.walls.distance(p)
    side[f.d_t >= 0.0] = 1.0
    bd = t.boundary_distance(p, frame=f)
    assert np.abs(bd - far * side).max() < 1e-12
    assert np.array_equal(bd, t.boundary_distance(p))
    near, ok = t.walls.distance_near(p, f.s)
    inside = f.d_t >= 0.0
    assert np.abs(near - far)[ok & inside].max() < 1e-12
    if name in ("paper-sine", "gazebo-waypoints", "dense"):  # the fast path is the rule
        assert ok[inside & (f.s >= 0.0) & (f.s <= t.length)].all()


def test_boundary_distance_frame_must_match_the_points(straight: Tube) -> None:
    f = straight.project([[1.0, 0.0], [2.0, 0.0]])
    with pytest.raises(TubeError, match="2 rows for 1 points"):
        straight.boundary_distance([[1.0, 0.0]], frame=f)


def test_contains_with_margin(straight: Tube) -> None:
    p = np.array([[5.0, 1.5], [5.0, 1.6], [5.0, -0.6], [-0.1, 0.0], [10.1, 0.0], [5.0, 3.0]])
    assert straight.contains(p).tolist() == [True, True, True, False, False, False]
    assert straight.contains(p, margin=0.45).tolist() == [True, False, False, False, False, False]


def test_point_at_and_outline() -> None:
    t = presets.get("paper-sine")
    out = t.outline(ds=0.5)
    assert set(out) == {"s", "center", "wall_min", "wall_max"}
    assert out["s"][0] == 0.0 and out["s"][-1] == t.length
    assert np.abs(t.point_at(out["s"], -out["s"] * 0 - 1.0) - out["center"]).max() > 0.9
    f = t.project(out["wall_max"])
    assert np.abs(f.s - out["s"]).max() < 1e-9 and np.abs(f.d_t).max() < 1e-9
    assert np.abs(t.point_at(out["s"], f.lam) - out["wall_max"]).max() < 1e-9
    assert out["wall_max"][0, 1] - out["center"][0, 1] == pytest.approx(3.5 * f.n[0, 1])


# -- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([[0.0, 0.0], [1.0, math.nan]], "point 1 is not finite"),
        ([[0.0, 0.0], [math.inf, 1.0], [math.nan, 0.0]], "point 1 is not finite"),
        ([[0.0, 0.0, 0.0]], r"shape \(M, 2\)"),
        ([1.0, 2.0], r"shape \(M, 2\)"),
        ([["a", "b"]], "array of numbers"),
    ],
)
def test_bad_points(straight: Tube, points: list, message: str) -> None:
    for query in (straight.project, straight.d_t, straight.boundary_distance, straight.contains):
        with pytest.raises(TubeError, match=message):
            query(points)


@pytest.mark.parametrize("xy", [(math.nan, 0.0), (0.0, math.inf), ("a", 0.0), (None, 1.0)])
def test_bad_point_one(straight: Tube, xy: tuple) -> None:
    with pytest.raises(TubeError, match="finite"):
        straight.project_one(*xy)


def test_empty_query(straight: Tube) -> None:
    f = straight.project(np.zeros((0, 2)))
    assert isinstance(f, Frame) and f.s.shape == (0,) and f.t.shape == (0, 2)
    assert straight.boundary_distance(np.zeros((0, 2))).shape == (0,)
    assert straight.boundary_distance(np.zeros((0, 2)), frame=f).shape == (0,)
