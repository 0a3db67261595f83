"""Assumption 1 (tube.validate): improper tubes are rejected, naming the place."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tube import ConstantWidth, CosineWidth, Curve, SampledWidth, Tube, TubeError


def _circle(radius: float, angle: float) -> Curve:
    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = radius * np.column_stack((np.cos(u), np.sin(u)))
        return c, np.column_stack((-c[:, 1], c[:, 0])), -c

    return Curve.from_function(fn, 0.0, angle)


def test_self_intersecting_curve() -> None:
    curve = Curve.from_waypoints([(0, 0), (10, 0), (10, 5), (5, -3)])
    with pytest.raises(TubeError, match=r"self-intersects between s = [\d.]+ m and s = [\d.]+ m"):
        Tube(curve, ConstantWidth.symmetric(0.1, curve.length))


def test_half_width_reaching_the_radius_of_curvature() -> None:
    curve = _circle(2.0, 1.0)  # counterclockwise: the centre of curvature is on the left
    with pytest.raises(TubeError, match=r"locally .* s = 0 m.*lam_max = 2\.5 m on the concave"):
        Tube(curve, ConstantWidth.symmetric(2.5, curve.length))
    # Only the concave side counts: a wide right side and a narrow left side are proper.
    Tube(curve, ConstantWidth(-3.0, 1.0, curve.length))
    with pytest.raises(TubeError, match=r"radius of curvature 1/\|kappa\| = 2 m"):
        Tube(curve, ConstantWidth(-3.0, 2.0, curve.length))


def test_clockwise_turn_checks_the_right_side() -> None:
    curve = Curve.from_waypoints([(0, 0), (5, -1), (8, -4), (9, -9)])
    radius = 1.0 / float(np.abs(curve.kappa(np.linspace(0, curve.length, 4001))).max())
    with pytest.raises(TubeError, match=r"lam_min = .* on the concave \(right\) side"):
        Tube(curve, ConstantWidth(-1.05 * radius, 0.5, curve.length))
    Tube(curve, ConstantWidth(-0.9 * radius, 3.0 * radius, curve.length))


@pytest.mark.parametrize(
    "width",
    [
        ConstantWidth(0.5, 0.5, 10.0),
        ConstantWidth(1.0, -1.0, 10.0),
        CosineWidth(0.5, 1.0, 10.0),
        SampledWidth([0.0, 5.0, 10.0], [-1.0, 0.2, -1.0], [1.0, 0.1, 1.0]),
    ],
    ids=["zero", "negative", "cosine-dips-below-0", "sampled-pinch"],
)
def test_zero_or_negative_width(width) -> None:
    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    with pytest.raises(TubeError, match=r"r_t = -?[\d.e-]+ m <= 0 at s = [\d.]+ m, \(x, y\)"):
        Tube(curve, width)


def test_u_turn_whose_far_sides_overlap() -> None:
    curve = Curve.from_waypoints([(0, 0), (10, 0), (16, 5), (10, 10), (5, 8), (0, 2.0)])
    overlap = r"globally .* wall lam_max near s = [\d.]+ m crosses (wall|the finishing line)"
    with pytest.raises(TubeError, match=overlap):
        Tube(curve, ConstantWidth.symmetric(1.5, curve.length))
    Tube(curve, ConstantWidth.symmetric(0.5, curve.length))  # narrower: proper


def test_fewer_than_two_waypoints_and_bad_input() -> None:
    with pytest.raises(TubeError, match="at least 2"):
        Curve.from_waypoints([(1.0, 2.0)])
    with pytest.raises(TubeError, match="point 2 is not finite"):
        Curve.from_waypoints([(0.0, 0.0), (1.0, 0.0), (2.0, math.inf)])
    with pytest.raises(TubeError, match="u_start < u_end"):
        Curve.from_function(lambda u: (u, u, u), 1.0, 1.0)  # type: ignore[arg-type, return-value]


def test_width_length_must_match_the_curve() -> None:
    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    with pytest.raises(TubeError, match="differs from the curve length L = 10 m"):
        Tube(curve, ConstantWidth.symmetric(1.0, 12.0))
