"""Three-dimensional tubes (tube.tube3d, METHODS.md 2.10) against closed forms.

References are independent of the code under test: the exact helix with its foot point
by Newton on the closed form, a straight tube and a circular arc in a tilted plane with
closed-form distances, the 2-D tube of the meridian plane for a straight axis, finite
differences for gradients, and the helix's exact rotation-minimizing frame.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import tube
from controllers.tube_protocol import TubeLike, tube_dim
from tube import (
    ConstantWidth,
    CosineWidth,
    Curve,
    Curve3D,
    SampledWidth,
    Tube,
    Tube3D,
    TubeError,
    presets3d,
)

R, C, RADIUS = 5.0, 1.0, 1.6  # helix-3d
SPEED = math.sqrt(R * R + C * C)


def _helix(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = np.column_stack((R * np.cos(theta), R * np.sin(theta), C * theta))
    d = np.column_stack((-R * np.sin(theta), R * np.cos(theta), np.full(len(theta), C)))
    dd = np.column_stack((-R * np.cos(theta), -R * np.sin(theta), np.zeros(len(theta))))
    return c, d, dd


def _helix_foot(p: np.ndarray) -> np.ndarray:
    """theta of the nearest helix point by Newton on the closed form, from the turn of p."""
    angle = np.arctan2(p[:, 1], p[:, 0])
    theta = angle + 2.0 * math.pi * np.round((p[:, 2] / C - angle) / (2.0 * math.pi))
    for _ in range(60):
        c, d, dd = _helix(theta)
        e = c - p
        theta = theta - np.sum(e * d, axis=1) / (np.sum(d * d, axis=1) + np.sum(e * dd, axis=1))
    return theta


def _helix_points(rng: np.random.Generator, n: int, rho_max: float) -> np.ndarray:
    theta = rng.uniform(0.05, 2.0 * math.pi - 0.05, n)
    c, d, dd = _helix(theta)
    t = d / SPEED
    nn = dd / R
    b = np.cross(t, nn)
    rho = rho_max * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    return c + rho[:, None] * (np.cos(phi)[:, None] * nn + np.sin(phi)[:, None] * b)


def _fd_gradient(t: Tube3D, pts: np.ndarray, h: float = 1e-6) -> np.ndarray:
    grad = np.empty_like(pts)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        grad[:, k] = (t.d_t(pts + step) - t.d_t(pts - step)) / (2.0 * h)
    return grad


# -- helix-3d against the exact helix ---------------------------------------------------
def test_helix_preset_numbers() -> None:
    t = presets3d.get("helix-3d")
    assert t.dim == 3 and tube_dim(t) == 3
    assert t.length == pytest.approx(2.0 * math.pi * math.sqrt(26.0), abs=1e-9)
    assert round(t.length, 2) == 32.04
    assert t.width.section([0.0, 10.0, t.length])[1] == pytest.approx([RADIUS] * 3)
    assert presets3d.names() == ["helix-3d", "window-3d"]
    with pytest.raises(TubeError, match="unknown 3-D tube preset 'helix'"):
        presets3d.get("helix")


@pytest.mark.parametrize("rho_max", [1.55, 3.0])  # inside, and out to 1.4 m beyond the wall
def test_helix_against_the_closed_form(rho_max: float) -> None:
    t = presets3d.get("helix-3d")
    pts = _helix_points(np.random.default_rng(1), 2000, rho_max)
    theta = _helix_foot(pts)
    c, d, _ = _helix(theta)
    e = pts - c
    rho = np.linalg.norm(e, axis=1)
    f = t.project(pts)
    assert np.abs(f.s - SPEED * theta).max() < 1e-6
    assert np.abs(t.length_to_finish(pts) - (SPEED * theta - 2.0 * math.pi * SPEED)).max() < 1e-6
    assert np.abs(t.d_t(pts) - (RADIUS - rho)).max() < 1e-6
    assert np.abs(t.grad_d_t(pts) - (-e / rho[:, None])).max() < 1e-5
    assert np.abs(f.t - d / SPEED).max() < 1e-6
    assert np.abs(f.m - c).max() < 1e-6
    assert np.abs(f.kappa - R / SPEED**2).max() < 1e-6
    # constant radius: the wall is the level set distance-to-curve = r_t, so distance = d_t
    assert np.abs(t.boundary_distance(pts) - (RADIUS - rho)).max() < 1e-6
    inside = rho < RADIUS
    assert np.array_equal(t.contains(pts), inside)


def test_project_one_is_project_of_one_row() -> None:
    t = presets3d.get("helix-3d")
    pts = _helix_points(np.random.default_rng(2), 5, 1.5)
    f = t.project(pts)
    for i, (x, y, z) in enumerate(pts.tolist()):
        fp = t.project_one(x, y, z)
        assert fp.s == f.s[i] and fp.d_t == f.d_t[i]
        assert (fp.gx, fp.gy, fp.gz) == tuple(f.grad_d_t[i])
        assert (fp.ux, fp.uy, fp.uz) == tuple(f.u[i])
    with pytest.raises(TubeError, match=r"three finite numbers, got \(1.0, nan, 0.0\)"):
        t.project_one(1.0, math.nan, 0.0)


def test_points_must_be_m_by_3() -> None:
    t = presets3d.get("helix-3d")
    with pytest.raises(TubeError, match=r"must have shape \(M, 3\), got \(1, 2\)"):
        t.d_t([[1.0, 2.0]])
    with pytest.raises(TubeError, match=r"point 1 is not finite: \(1.0, 2.0, inf\)"):
        t.project([[5.0, 0.0, 0.0], [1.0, 2.0, math.inf]])
    with pytest.raises(TubeError, match="frame has 1 rows for 2 points"):
        t.boundary_distance([[5.0, 0.0, 0.0]] * 2, frame=t.project([[5.0, 0.0, 0.0]]))


# -- a straight tube and a circular arc in a tilted plane -----------------------------------
def _tilted_basis() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e1 = np.array([1.0, 2.0, 2.0]) / 3.0
    e2 = np.cross(e1, [0.0, 0.0, 1.0])
    e2 /= np.linalg.norm(e2)
    return e1, e2, np.cross(e1, e2)


def test_straight_tube_with_a_varying_radius() -> None:
    e1, e2, e3 = _tilted_basis()
    a = np.array([1.0, -2.0, 0.5])
    curve = Curve3D.from_waypoints([a, a + 20.0 * e1])
    length = curve.length
    assert length == pytest.approx(20.0, abs=1e-9)
    t = Tube3D(curve, CosineWidth(1.2, 0.4, length))
    rng = np.random.default_rng(3)
    s = rng.uniform(0.5, 19.5, 3000)
    off = rng.uniform(-1.5, 1.5, (3000, 2))
    pts = a + s[:, None] * e1 + off[:, :1] * e2 + off[:, 1:] * e3
    w = 2.0 * math.pi / length
    r, dr = 1.2 + 0.4 * np.cos(w * s), -0.4 * w * np.sin(w * s)
    rho = np.linalg.norm(off, axis=1)
    u = (off[:, :1] * e2 + off[:, 1:] * e3) / rho[:, None]
    f = t.project(pts)
    assert np.abs(f.s - s).max() < 1e-9
    assert np.abs(f.d_t - (r - rho)).max() < 1e-9
    assert np.abs(f.grad_d_t - (dr[:, None] * e1 - u)).max() < 1e-9
    assert np.abs(t.length_to_finish(pts, f) - (s - 20.0)).max() < 1e-9


def test_straight_end_extensions_far_from_the_tube() -> None:
    """Beyond the ends the tube continues as cylinders of the end radius: foot points,
    d_t and the wall distance in closed form, also far past the sampled range."""
    e1, e2, e3 = _tilted_basis()
    a = np.array([1.0, -2.0, 0.5])
    t = Tube3D(Curve3D.from_waypoints([a, a + 20.0 * e1]), CosineWidth(1.2, 0.4, 20.0))
    rng = np.random.default_rng(10)
    s = np.concatenate((rng.uniform(-60.0, -5.0, 500), rng.uniform(25.0, 80.0, 500)))
    off = rng.uniform(-3.0, 3.0, (1000, 2))
    pts = a + s[:, None] * e1 + off[:, :1] * e2 + off[:, 1:] * e3
    rho = np.linalg.norm(off, axis=1)
    f = t.project(pts)
    assert np.abs(f.s - s).max() < 1e-9
    assert np.abs(f.d_t - (1.6 - rho)).max() < 1e-9
    # the end radius 1.6 m is the largest, and the tube proper is >= 5 m away
    assert np.abs(t.boundary_distance(pts, f) - (1.6 - rho)).max() < 1e-9
    assert not t.contains(pts).any()  # not between the start and the finishing line


def test_circular_arc_in_a_tilted_plane() -> None:
    e1, e2, e3 = _tilted_basis()
    origin, big = np.array([0.5, 1.0, -2.0]), 4.0

    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cos, sin = np.cos(u)[:, None], np.sin(u)[:, None]
        return (
            origin + big * (cos * e1 + sin * e2),
            big * (-sin * e1 + cos * e2),
            -big * (cos * e1 + sin * e2),
        )

    curve = Curve3D.from_function(fn, 0.0, 2.0)
    length = curve.length
    assert length == pytest.approx(8.0, abs=1e-9)
    t = Tube3D(curve, CosineWidth(1.2, 0.4, length))
    rng = np.random.default_rng(4)
    phi = rng.uniform(0.1, 1.9, 3000)
    radial = big + rng.uniform(-1.5, 1.5, 3000)
    height = rng.uniform(-1.5, 1.5, 3000)
    cos, sin = np.cos(phi)[:, None], np.sin(phi)[:, None]
    pts = origin + radial[:, None] * (cos * e1 + sin * e2) + height[:, None] * e3
    s = big * phi
    w = 2.0 * math.pi / length
    r, dr = 1.2 + 0.4 * np.cos(w * s), -0.4 * w * np.sin(w * s)
    dist = np.hypot(radial - big, height)
    e = pts - (origin + big * (cos * e1 + sin * e2))
    grad_s = (big / radial)[:, None] * (-sin * e1 + cos * e2)
    f = t.project(pts)
    assert np.abs(f.s - s).max() < 1e-6
    assert np.abs(f.d_t - (r - dist)).max() < 1e-6
    assert np.abs(f.grad_d_t - (dr[:, None] * grad_s - e / dist[:, None])).max() < 1e-5


# -- gradients by finite differences ----------------------------------------------------
@pytest.mark.parametrize("name", ["helix-cosine", "window-3d"])
def test_gradient_against_finite_differences(name: str) -> None:
    if name == "window-3d":
        t = presets3d.get("window-3d")
    else:
        curve = Curve3D.helix(R, C, 2.0 * math.pi)
        t = Tube3D(curve, CosineWidth(1.3, 0.3, curve.length))
    rng = np.random.default_rng(5)
    s = rng.uniform(0.5, t.length - 0.5, 400)
    off = rng.uniform(-0.9, 0.9, (400, 2))
    pts = t.point_at(s, off)
    grad = t.grad_d_t(pts)
    fd = _fd_gradient(t, pts)
    assert np.abs(grad - fd).max() < 1e-6
    # the r_t' grad s term matters here: without it the gradient is off
    f = t.project(pts)
    dr = t.width.section(f.s)[3]
    assert np.abs(dr).max() > 0.02
    assert np.abs(fd - (-f.u)).max() > 0.02


# -- the frame ---------------------------------------------------------------------------
def test_frame_is_orthonormal() -> None:
    for t in (presets3d.get("helix-3d"), presets3d.get("window-3d")):
        s = np.linspace(-2.0, t.length + 2.0, 5001)
        _, tt, n1, n2, _ = t.curve.frame(s)
        for a, b in ((tt, n1), (tt, n2), (n1, n2)):
            assert np.abs(np.sum(a * b, axis=1)).max() < 1e-12
        for a in (tt, n1, n2):
            assert np.abs(np.linalg.norm(a, axis=1) - 1.0).max() < 1e-12
        assert np.abs(np.sum(np.cross(tt, n1) * n2, axis=1) - 1.0).max() < 1e-12


def test_helix_frame_is_the_exact_rotation_minimizing_frame() -> None:
    """On a helix the RMF normal turns against the Frenet frame at the rate -tau."""
    t = presets3d.get("helix-3d")
    s = np.linspace(0.0, t.length, 2001)
    theta = s / SPEED
    _, d, dd = _helix(theta)
    nn = dd / R
    b = np.cross(d / SPEED, nn)
    n1 = t.curve.frame(s)[2]
    psi = np.unwrap(np.arctan2(np.sum(n1 * b, axis=1), np.sum(n1 * nn, axis=1)))
    tau = C / SPEED**2
    assert np.abs(psi + tau * s - psi[0]).max() < 1e-6
    assert tau * t.length > 1.0  # a rate the test can see: the Frenet frame is off by > 1 rad


def test_frame_does_not_flip_through_an_inflection() -> None:
    e1, e2, e3 = _tilted_basis()

    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        one = np.ones((len(u), 1))
        sin, cos = np.sin(u / 2.0)[:, None], np.cos(u / 2.0)[:, None]
        return u[:, None] * e1 + 1.5 * sin * e2, one * e1 + 0.75 * cos * e2, -0.375 * sin * e2

    curve = Curve3D.from_function(fn, 0.5, 4.0 * math.pi - 0.5)  # inflection at u = 2 pi
    s = np.linspace(0.0, curve.length, 20001)
    _, tt, n1, n2, kappa = curve.frame(s)
    assert kappa.min() < 1e-4 and kappa.max() > 0.3
    # A plane curve's rotation-minimizing frame keeps its angle to the plane's normal.
    assert np.abs(np.sum(n1 * e3, axis=1) - float(n1[0] @ e3)).max() < 1e-9
    assert np.abs(np.sum(n2 * e3, axis=1) - float(n2[0] @ e3)).max() < 1e-9
    step = np.linalg.norm(np.diff(n1, axis=0), axis=1)
    assert step.max() < 2.0 * kappa.max() * (s[1] - s[0])  # continuous: no jump anywhere
    # whereas the Frenet binormal flips there
    _, d, dd = curve.evaluate(s)
    binormal = np.cross(d, dd) @ e3
    assert binormal[kappa > 0.1].min() < 0.0 < binormal[kappa > 0.1].max()


def test_frame_is_rotation_minimizing_where_the_curvature_vanishes() -> None:
    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(len(u))
        return (
            np.column_stack((u, 0.1 * u**3, 0.02 * u**4)),
            np.column_stack((1.0 + z, 0.3 * u**2, 0.08 * u**3)),
            np.column_stack((z, 0.6 * u, 0.24 * u**2)),
        )

    curve = Curve3D.from_function(fn, -2.0, 2.0)  # kappa = 0 at u = 0
    s = np.linspace(0.01, curve.length - 0.01, 4001)
    h = 1e-4
    n1_plus, n1_minus = curve.frame(s + h)[2], curve.frame(s - h)[2]
    _, _, n1, n2, kappa = curve.frame(s)
    assert kappa.min() < 1e-3
    twist = np.sum((n1_plus - n1_minus) / (2.0 * h) * n2, axis=1)
    assert np.abs(twist).max() < 1e-6


# -- Assumption 1 -----------------------------------------------------------------------
def test_improper_tubes_are_refused() -> None:
    helix = Curve3D.helix(R, C, 2.0 * math.pi)
    length = helix.length
    with pytest.raises(TubeError, match=r"locally \(Assumption 1\) at s = 0 m.*r_t = 5\.5 m "):
        Tube3D(helix, ConstantWidth.symmetric(5.5, length))
    with pytest.raises(TubeError, match=r"radius of curvature 1/kappa = 5\.2 m"):
        Tube3D(helix, ConstantWidth.symmetric(5.5, length))
    tight = Curve3D.helix(R, 0.3, 4.0 * math.pi)  # turns 1.9 m apart, sections 3.2 m across
    with pytest.raises(TubeError, match=r"globally .*section at s = 0 m meets the section at s = "):
        Tube3D(tight, ConstantWidth.symmetric(RADIUS, tight.length))
    Tube3D(tight, ConstantWidth.symmetric(0.9, tight.length))  # 0.9 < 1.88 / 2: proper
    crossing = Curve3D.from_waypoints([[0, 0, 0], [10, 0, 0], [10, 5, 0], [5, -3, 0]])
    with pytest.raises(TubeError, match=r"globally .* s = [\d.]+ m meets the section at s = "):
        Tube3D(crossing, ConstantWidth.symmetric(0.1, crossing.length))
    with pytest.raises(TubeError, match=r"centred on the curve .* mu = 0\.5 m"):
        Tube3D(helix, ConstantWidth(-1.0, 2.0, length))
    with pytest.raises(TubeError, match=r"radius r_t = 0 m <= 0 at s = 10 m"):
        Tube3D(helix, SampledWidth([0.0, 10.0, length], [-1.0, 0.0, -1.0], [1.0, 0.0, 1.0]))
    with pytest.raises(TubeError, match="differs from the curve length"):
        Tube3D(helix, ConstantWidth.symmetric(1.0, 10.0))
    with pytest.raises(TubeError, match="needs a Curve3D, got Curve"):
        plane = Curve.from_waypoints([[0, 0], [5, 0]])
        Tube3D(plane, ConstantWidth.symmetric(1.0, plane.length))  # type: ignore[arg-type]


def test_assumption_1_errors_are_one_line_and_name_the_place() -> None:
    helix = Curve3D.helix(R, C, 2.0 * math.pi)
    tight = Curve3D.helix(R, 0.3, 4.0 * math.pi)
    bad = [
        (helix, ConstantWidth.symmetric(5.5, helix.length)),
        (tight, ConstantWidth.symmetric(RADIUS, tight.length)),
        (helix, ConstantWidth(-1.0, 2.0, helix.length)),
        (helix, SampledWidth([0.0, 10.0, helix.length], [-1.0, 0.0, -1.0], [1.0, 0.0, 1.0])),
    ]
    for curve, width in bad:
        with pytest.raises(TubeError) as info:
            Tube3D(curve, width)
        text = str(info.value)
        assert "\n" not in text
        assert re.search(r"at s = [-\d.e]+ m", text), text
        assert re.search(r"\(x, y, z\) = \([-\d.e]+, [-\d.e]+, [-\d.e]+\)", text), text


def test_curve_inputs() -> None:
    with pytest.raises(TubeError, match=r"waypoints: expected a list of \[x, y, z\] triples"):
        Curve3D.from_waypoints([[0, 0], [1, 1]])
    with pytest.raises(TubeError, match="waypoints: points 1 and 2 coincide"):
        Curve3D.from_waypoints([[0, 0, 0], [1, 1, 1], [1, 1, 1]])
    with pytest.raises(TubeError, match="helix: need finite R > 0"):
        Curve3D.helix(0.0, 1.0, 1.0)
    pts = np.column_stack((np.linspace(0, 10, 30), np.sin(np.linspace(0, 3, 30)), np.zeros(30)))
    smooth = Curve3D.from_samples(
        pts + 0.01 * np.random.default_rng(6).normal(size=pts.shape), 0.01
    )
    exact = Curve3D.from_samples(pts)
    assert smooth.length == pytest.approx(exact.length, rel=1e-2)
    assert np.abs(exact.point([0.0, exact.length]) - pts[[0, -1]]).max() < 1e-9


# -- the wall distance and r_s' -----------------------------------------------------------
def _straight_pair(radius: np.ndarray, s_knots: np.ndarray) -> tuple[Tube3D, Tube]:
    """A straight 3-D tube along a tilted axis and the 2-D tube of its meridian plane."""
    e1, _, _ = _tilted_basis()
    curve = Curve3D.from_waypoints([np.zeros(3), float(s_knots[-1]) * e1])
    width3 = SampledWidth(s_knots * curve.length / s_knots[-1], -radius, radius)
    plane = Curve.from_waypoints([[0.0, 0.0], [float(s_knots[-1]), 0.0]])
    width2 = SampledWidth(s_knots * plane.length / s_knots[-1], -radius, radius)
    return Tube3D(curve, width3), Tube(plane, width2)


def test_straight_axis_is_its_meridian_plane() -> None:
    """A straight tube is the 2-D tube of its meridian half plane: same distances, same r_s'."""
    t3, t2 = _straight_pair(np.array([2.0, 2.0, 1.0, 1.0, 2.2]), np.array([0, 4, 7, 9, 14.0]))
    rng = np.random.default_rng(7)
    s = rng.uniform(0.2, 13.8, 1500)
    phi = rng.uniform(0, 2 * math.pi, 1500)
    lam = rng.uniform(0.0, 1.0, 1500) * t2.width.section(s)[1] * 1.2  # some outside
    pts3 = t3.point_at(s, np.column_stack((lam * np.cos(phi), lam * np.sin(phi))))
    d3 = t3.boundary_distance(pts3)
    d2 = t2.boundary_distance(np.column_stack((s, lam)))
    assert np.abs(d3 - d2).max() < 1e-8
    assert t3.modified_safety_radius(0.4) == pytest.approx(t2.modified_safety_radius(0.4), abs=2e-9)
    assert t3.modified_safety_radius(0.4) > 0.41  # the tilted wall matters


def test_wall_distance_against_a_brute_force_search() -> None:
    t = presets3d.get("window-3d")
    rng = np.random.default_rng(8)
    s = rng.uniform(8.0, 24.0, 40)
    off = rng.uniform(-1.0, 1.0, (40, 2)) * t.width.section(s)[1][:, None]
    pts = t.point_at(s, off)
    got = t.boundary_distance(pts)
    # signed: > 0 inside (|offset| below the radius of the point's own section), < 0 outside
    sign = np.where(np.linalg.norm(off, axis=1) < t.width.section(s)[1], 1.0, -1.0)
    assert 0 < np.sum(sign < 0) < len(sign)  # both kinds are checked
    grid = np.linspace(0.0, t.length, 64001)

    def dist(p: np.ndarray, ss: np.ndarray) -> np.ndarray:
        c, tt, _, _, _ = t.curve.frame(ss)
        q = p - c
        a = np.sum(q * tt, axis=1)
        b = np.sqrt(np.maximum(np.sum(q * q, axis=1) - a * a, 0.0))
        return np.hypot(b - t.width.section(ss)[1], a)

    for p, value, sg in zip(pts, got, sign, strict=True):
        d = dist(p, grid)
        k = int(np.argmin(d))
        best = minimize_scalar(
            lambda x, p=p: float(dist(p, np.array([x]))[0]),
            bounds=(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]),
            method="bounded",
            options={"xatol": 1e-12},
        )
        assert value == pytest.approx(sg * best.fun, abs=1e-8)


def test_modified_safety_radius() -> None:
    helix = presets3d.get("helix-3d")
    assert helix.modified_safety_radius(0.4) == pytest.approx(0.4, abs=2e-9)
    window = presets3d.get("window-3d")
    rs = window.modified_safety_radius(0.4)
    assert 2.4 < presets3d.WINDOW_RADIUS / rs < 2.6
    assert window.width.section([window.length / 2])[1][0] == presets3d.WINDOW_RADIUS
    # no point with d_t above r_s' is closer than r_s to the wall
    rng = np.random.default_rng(9)
    s = rng.uniform(0.0, window.length, 20000)
    off = rng.normal(size=(20000, 2))
    off *= (rng.uniform(0, 1, 20000) * window.width.section(s)[1] / np.linalg.norm(off, axis=1))[
        :, None
    ]
    pts = window.point_at(s, off)
    f = window.project(pts)
    dist = window.boundary_distance(pts, f)
    assert np.all(dist[f.d_t > rs] >= 0.4)
    assert np.any((dist < 0.4) & (f.d_t > 0.4))  # and r_s itself would not do
    with pytest.raises(TubeError, match="r_s must be a finite number > 0"):
        helix.modified_safety_radius(-1.0)
    with pytest.raises(TubeError, match=r"r_s' = 0\.4.* not below the avoidance radius"):
        helix.check_radii(0.4, 0.3)


def _scan3d(t: Tube3D, r_s: float, s: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """r_s' per ray independently of tube.safety_radius3d: a grid scan of d_t from the wall
    (0 to 1 m in 1 cm steps: the wall tilts little, |r_t'| < 0.25, so no point with
    d_t > 2 r_s is closer than r_s) for the last point closer than r_s, then bisection; rays at
    arc lengths s and angles phi (pairs) about the section's centre, public queries only."""
    d = np.linspace(0.0, 1.0, 101)
    off = np.column_stack((np.cos(phi), np.sin(phi)))
    r = t.width.section(s)[1]
    ss, dd = np.repeat(s, len(d)), np.tile(d, len(s))
    rho = np.repeat(r, len(d)) - dd
    pts = t.point_at(ss, np.repeat(off, len(d), axis=0) * rho[:, None])
    below = (t.boundary_distance(pts) < r_s).reshape(len(s), len(d))
    below &= d <= r[:, None]
    last = len(d) - 1 - np.argmax(below[:, ::-1], axis=1)
    lo, hi = d[last], d[np.minimum(last + 1, len(d) - 1)]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        near = t.boundary_distance(t.point_at(s, off * (r - mid)[:, None])) < r_s
        lo, hi = np.where(near, mid, lo), np.where(near, hi, mid)
    return hi


def test_modified_safety_radius_against_a_brute_force_scan() -> None:
    """window-3d: rays every 10 cm x 16 directions over the narrowing half of the window
    (the radius is constant before it, and the profile is symmetric about L/2), then
    5 mm x 1/2 degree around the best ray."""
    t = presets3d.get("window-3d")
    r_s = 0.4
    r_s_prime = t.modified_safety_radius(r_s)
    mid = 0.5 * t.length
    s_grid = np.linspace(mid - presets3d.WINDOW_RAMP - 0.5, mid, 66)
    phi_grid = 2.0 * math.pi * np.arange(16) / 16
    s, phi = np.repeat(s_grid, 16), np.tile(phi_grid, len(s_grid))
    v = _scan3d(t, r_s, s, phi)
    k = int(np.argmax(v))
    fs = s[k] + np.linspace(-0.05, 0.05, 21)
    fp = phi[k] + np.radians(np.linspace(-12.0, 12.0, 49))
    fine = _scan3d(t, r_s, np.repeat(fs, len(fp)), np.tile(fp, len(fs)))
    brute = max(float(v.max()), float(fine.max()))
    assert r_s + 0.01 < brute <= r_s_prime + 2e-9  # r_s' bounds every scanned ray from above
    assert r_s_prime - brute < 1e-6  # and is tight


# -- the 2-D API, and what plug-ins see --------------------------------------------------
def test_dimension_is_a_property_of_the_tube() -> None:
    assert tube.presets.get("paper-sine").dim == 2 and Tube.dim == 2
    assert tube_dim(tube.presets.get("paper-sine")) == 2
    assert tube_dim(object()) == 2  # a plug-in tube without dim is a 2-D one
    assert isinstance(presets3d.get("helix-3d"), TubeLike)

    class Odd:
        dim = 4

    with pytest.raises(TubeError, match="dim must be 2 or 3, got 4"):
        tube_dim(Odd())


def test_drawing() -> None:
    t = presets3d.get("helix-3d")
    surf = t.surface(ds=0.5, sides=8)
    n = len(surf["s"])
    assert surf["wall"].shape == (n, 8, 3) and surf["center"].shape == (n, 3)
    rho = np.linalg.norm(surf["wall"] - surf["center"][:, None], axis=2)
    assert np.abs(rho - RADIUS).max() < 1e-12
    assert np.abs(t.d_t(surf["wall"].reshape(-1, 3))).max() < 1e-9
    p = t.point_at([1.0, 2.0], [[0.5, 0.0]])
    assert np.abs(t.project(p).offset - [[0.5, 0.0], [0.5, 0.0]]).max() < 1e-9
    with pytest.raises(TubeError, match="surface: need ds > 0"):
        t.surface(ds=0.0)


def test_constant_radius_wall_distance_is_d_t_inside() -> None:
    """helix-3d has a constant radius: inside, the wall distance is d_t (tube.walls3d), and
    the candidate search that a varying radius needs gives the same to 1e-12 m; outside,
    the search runs as before."""
    t = presets3d.get("helix-3d")
    walls = t.walls
    assert walls.constant
    rng = np.random.default_rng(11)
    s = rng.uniform(0.0, t.length, 2000)
    ab = rng.uniform(-1.0, 1.0, (2000, 2)) * rng.uniform(0.0, 2.2, (2000, 1))  # in and out
    pts = t.point_at(s, ab)
    f = t.project(pts)
    fast = t.boundary_distance(pts, f)
    searched = walls._search(pts, f.s, f.d_t)
    inside = f.d_t >= 0.0
    assert inside.any() and (~inside).any()
    assert np.abs(fast - searched).max() < 1e-12
    np.testing.assert_array_equal(fast[inside], f.d_t[inside])
    np.testing.assert_array_equal(fast[~inside], searched[~inside])
    assert not presets3d.get("window-3d").walls.constant  # its radius narrows
