"""r_s' of eq. rvs1 (tube.safety_radius) against closed forms and a brute-force scan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tube import ConstantWidth, Curve, Tube, TubeError, presets

PRESET_R_S = {"paper-sine": 0.4, "gazebo-waypoints": 0.4, "tello-lab": 0.2}


@pytest.fixture(scope="module")
def straight() -> Tube:
    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    return Tube(curve, ConstantWidth(-1.0, 2.0, curve.length))


@pytest.mark.parametrize("r_s", [0.1, 0.4, 0.7])
def test_straight_constant_width_gives_r_s(straight: Tube, r_s: float) -> None:
    assert straight.modified_safety_radius(r_s) == r_s


def test_whole_sections_within_r_s(straight: Tube) -> None:
    """r_s > r_t: every point is closer than r_s to a wall, so r_s' = max r_t."""
    assert straight.modified_safety_radius(2.0) == 1.5


def test_circular_arc_gives_r_s() -> None:
    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = 5.0 * np.column_stack((np.cos(u), np.sin(u)))
        return c, np.column_stack((-c[:, 1], c[:, 0])), -c

    curve = Curve.from_function(fn, 0.0, math.pi / 2)
    t = Tube(curve, ConstantWidth.symmetric(1.5, curve.length))
    assert t.modified_safety_radius(0.4) == pytest.approx(0.4, abs=2e-9)
    assert t.modified_safety_radius(0.4) >= 0.4


def _scan(t: Tube, r_s: float, s: np.ndarray, side: float) -> np.ndarray:
    """METHODS.md 2's method, independently: grid scan of each section, last crossing, bisection.

    Grid: d = d_t from 0 (wall) to 1.2 m in steps of 1 cm, through the public queries only.
    """
    d = np.linspace(0.0, 1.2, 121)
    mu, r, _, _ = t.width.section(s)
    ss, dd = np.repeat(s, len(d)), np.tile(d, len(s))
    lam = np.repeat(mu, len(d)) + side * (np.repeat(r, len(d)) - dd)
    below = (t.boundary_distance(t.point_at(ss, lam)) < r_s).reshape(len(s), len(d))
    below &= d <= r[:, None]  # up to the midpoint
    last = len(d) - 1 - np.argmax(below[:, ::-1], axis=1)  # last grid point closer than r_s
    lo, hi = d[last], d[np.minimum(last + 1, len(d) - 1)]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        near = t.boundary_distance(t.point_at(s, mu + side * (r - mid))) < r_s
        lo, hi = np.where(near, mid, lo), np.where(near, hi, mid)
    return hi


def _brute_force(t: Tube, r_s: float) -> float:
    """Max of ``_scan`` over sections every 10 cm, then every 1 mm around the best."""
    best = -1.0
    for side in (-1.0, 1.0):
        s = np.linspace(0.0, t.length, int(t.length / 0.1) + 1)
        v = _scan(t, r_s, s, side)
        k = int(np.argmax(v))
        s_fine = np.clip(np.linspace(s[k] - 0.1, s[k] + 0.1, 201), 0.0, t.length)
        best = max(best, float(v[k]), float(_scan(t, r_s, s_fine, side).max()))
    return best


@pytest.mark.parametrize("name", list(PRESET_R_S))
def test_presets_against_a_brute_force_scan(name: str) -> None:
    t = presets.get(name)
    r_s = PRESET_R_S[name]
    r_s_prime = t.modified_safety_radius(r_s)
    brute = _brute_force(t, r_s)
    assert r_s <= brute <= r_s_prime + 2e-9  # r_s' bounds every scanned section from above
    assert r_s_prime - brute < 1e-6  # and is tight


def test_cached_and_checked() -> None:
    t = presets.get("paper-sine")
    r_s_prime = t.modified_safety_radius(0.4)
    assert t.modified_safety_radius(0.4) is r_s_prime
    assert t.check_radii(0.4, 0.8) == r_s_prime
    with pytest.raises(TubeError, match=r"r_s' = 0\.41\d* m .*r_s = 0\.4 m.* r_a = 0\.41 m"):
        t.check_radii(0.4, 0.41)
    for bad in (0.0, -0.1, math.nan, math.inf, "0.4"):
        with pytest.raises(TubeError, match="r_s must be a finite number > 0"):
            t.modified_safety_radius(bad)  # type: ignore[arg-type]
