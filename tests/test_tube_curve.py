"""tube.curve and tube.width: arc-length curves and cross-section profiles."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from tube import ConstantWidth, CosineWidth, Curve, SampledWidth, TubeError

Spline = tuple[CubicSpline, np.ndarray]  # the gazebo_spline fixture (tests/conftest.py)


@pytest.mark.parametrize(("a", "period", "x_end"), [(2.0, 30.0, 30.0), (0.6, 8.0, 8.0)])
def test_sine_matches_closed_form(
    a: float, period: float, x_end: float, sine_arc_length: Callable[..., float]
) -> None:
    curve = Curve.sine(a, period, x_end)
    w = 2 * math.pi / period
    assert curve.length == pytest.approx(sine_arc_length(a, period, x_end), abs=1e-10)
    x = np.random.default_rng(0).uniform(0.0, x_end, 40)
    s = np.array([sine_arc_length(a, period, xi) for xi in x])
    p, t, n, kappa = curve.frame(s)
    slope = a * w * np.cos(w * x)
    speed = np.hypot(1.0, slope)
    assert np.abs(p - np.column_stack((x, a * np.sin(w * x)))).max() < 1e-9
    assert np.abs(t - np.column_stack((1 / speed, slope / speed))).max() < 1e-9
    assert np.abs(n - np.column_stack((-t[:, 1], t[:, 0]))).max() == 0.0
    assert np.abs(kappa - (-a * w * w * np.sin(w * x)) / speed**3).max() < 1e-6


def test_waypoints_are_the_natural_chord_length_spline(
    gazebo_waypoints: np.ndarray, gazebo_spline: Spline, spline_arc_length: Callable[..., float]
) -> None:
    curve = Curve.from_waypoints(gazebo_waypoints)
    spline, u = gazebo_spline
    assert curve.length == pytest.approx(spline_arc_length(spline, u, u[-1]), abs=1e-10)
    for v in np.random.default_rng(1).uniform(0, u[-1], 20):
        s = spline_arc_length(spline, u, v)
        assert np.abs(curve.point([s])[0] - spline(v)).max() < 1e-9
    assert (
        np.abs(curve.point(curve.breaks()) - gazebo_waypoints).max() < 1e-9
    )  # through the waypoints


def test_samples_interpolate_or_smooth() -> None:
    x = np.linspace(0, 10, 41)
    pts = np.column_stack((x, np.sin(x / 3)))
    exact = Curve.from_samples(pts)
    assert np.abs(exact.point(exact.breaks()) - pts).max() < 1e-9
    noisy = pts + np.random.default_rng(2).normal(0, 0.01, pts.shape)
    smooth = Curve.from_samples(noisy, smoothing=0.01)
    assert smooth.length == pytest.approx(exact.length, rel=1e-2)
    with pytest.raises(TubeError, match="smoothing"):
        Curve.from_samples(pts, smoothing=-1.0)


def test_extension_beyond_the_ends_is_straight() -> None:
    curve = Curve.sine(2.0, 30.0, 30.0)
    length = curve.length
    p0, t0, _, _ = curve.frame([0.0])
    p1, t1, _, _ = curve.frame([length])
    for ds in (0.5, 3.0):
        q, t, _, kappa = curve.frame([-ds, length + ds])
        assert np.abs(q[0] - (p0[0] - ds * t0[0])).max() < 1e-12
        assert np.abs(q[1] - (p1[0] + ds * t1[0])).max() < 1e-12
        assert np.abs(t - np.vstack((t0, t1))).max() < 1e-12
        assert np.all(kappa == 0.0)


def test_eval_one_equals_eval(gazebo_waypoints: np.ndarray) -> None:
    curve = Curve.from_waypoints(gazebo_waypoints)
    s = np.concatenate((np.random.default_rng(3).uniform(-2, curve.length + 2, 300), curve.knots()))
    p, d, dd = curve.eval(s)
    one = np.array([curve.eval_one(float(v)) for v in s])
    assert np.array_equal(one, np.column_stack((p, d, dd))[:, [0, 1, 2, 3, 4, 5]])


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([(0.0, 0.0)], "at least 2"),
        ([(0.0, 0.0), (math.nan, 1.0)], "point 1 is not finite"),
        ([(0.0, 0.0), (1.0, 1.0), (1.0, 1.0)], "points 1 and 2 coincide"),
        ([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "shape"),
    ],
)
def test_bad_waypoints(points: list, message: str) -> None:
    with pytest.raises(TubeError, match=message):
        Curve.from_waypoints(points)


# -- widths ----------------------------------------------------------------------------
def _profiles() -> list:
    s = np.linspace(0.0, 20.0, 6)
    return [
        ConstantWidth(-1.0, 2.0, 20.0),
        CosineWidth(2.5, 1.0, 20.0),
        CosineWidth(1.0, 0.3, 20.0, mu=0.2),
        SampledWidth(s, -1.0 - 0.1 * s, 1.0 + 0.05 * s**1.5),
    ]


@pytest.mark.parametrize("width", _profiles(), ids=repr)
def test_width_derivatives_and_scalar_path(width) -> None:
    s = np.random.default_rng(4).uniform(0.01, 19.99, 200)
    h = 1e-6
    lo, hi, dlo, dhi = width.bounds(s)
    fd_lo = (width.lam_min(s + h) - width.lam_min(s - h)) / (2 * h)
    fd_hi = (width.lam_max(s + h) - width.lam_max(s - h)) / (2 * h)
    assert np.abs(dlo - fd_lo).max() < 1e-6 and np.abs(dhi - fd_hi).max() < 1e-6
    assert np.all(hi > lo)
    probe = np.concatenate((s, [-3.0, 0.0, 20.0, 25.0]))
    one = np.array([width.section_one(float(v)) for v in probe])
    assert np.abs(one - np.column_stack(width.section(probe))).max() < 1e-14


@pytest.mark.parametrize("width", _profiles(), ids=repr)
def test_width_is_held_beyond_the_ends(width) -> None:
    mu, r, dmu, dr = width.section(np.array([-5.0, -1e-9, 20.0 + 1e-9, 30.0]))
    mu0, r0, _, _ = width.section(np.array([0.0, 20.0]))
    assert np.allclose(mu, [mu0[0], mu0[0], mu0[1], mu0[1]], atol=1e-12)
    assert np.allclose(r, [r0[0], r0[0], r0[1], r0[1]], atol=1e-12)
    assert np.all(dmu == 0.0) and np.all(dr == 0.0)


def test_bad_widths() -> None:
    with pytest.raises(TubeError, match="finite"):
        ConstantWidth(-1.0, math.inf, 10.0)
    with pytest.raises(TubeError, match=r"lam_max\[1\] is not finite"):
        SampledWidth([0.0, 5.0], [-1.0, -1.0], [1.0, math.nan])
    with pytest.raises(TubeError, match="start at 0 and increase"):
        SampledWidth([0.0, 5.0, 4.0], [-1.0] * 3, [1.0] * 3)


def test_sine_speed_is_the_source_s_to_the_bit() -> None:
    """``Curve.sine`` passes its speed alone to the Gauss-Legendre lengths; the curve built
    from the full source (no ``speed``) has the same knots and pieces, to the bit."""
    a, period, x_end = 2.0, 30.0, 95.0
    fast = Curve.sine(a, period, x_end)
    w = 2.0 * math.pi / period

    def fn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sin, cos = np.sin(w * x), np.cos(w * x)
        c1 = np.column_stack([np.ones_like(x), a * w * cos])
        return np.column_stack([x, a * sin]), c1, np.column_stack([0 * x, -a * w * w * sin])

    slow = Curve.from_function(fn, 0.0, x_end)
    assert fast.knots().tobytes() == slow.knots().tobytes()
    assert fast.row_table().tobytes() == slow.row_table().tobytes()
    u = np.linspace(-1.0, 100.0, 1001)
    speed = np.hypot(1.0, a * w * np.cos(w * u))
    assert speed.tobytes() == np.hypot(*fn(u)[1].T).tobytes()
