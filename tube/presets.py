"""The preset tubes of METHODS.md 2, with their exact numbers.

- ``paper-sine`` (section V-A): y = 2 sin(2 pi x / 30), x in [0, 30] m; symmetric
  r_t(s) = 2.5 + cos(2 pi s / L) m.
- ``gazebo-waypoints`` (section V-B): natural cubic spline, chord-length parameter, through
  (17, 0), (20, 0), (32, -8), (41, 0), (31, 7); constant half width 2.2 m.
- ``tello-lab`` (section V-D): y = 0.6 sin(2 pi x / 8), x in [0, 8] m;
  r_t(s) = 1.0 + 0.3 cos(2 pi s / L) m.
- ``dense`` (scaling sweeps): ``dense_tube(length_m)``, paper-sine's centre line continued
  for as many periods as needed, with a constant symmetric half width of 2.5 m.

Tubes are built once per process (cached) and are immutable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache, lru_cache

from scipy.integrate import quad
from scipy.optimize import brentq

from tube.curve import Curve
from tube.errors import TubeError
from tube.tube import Tube
from tube.width import ConstantWidth, CosineWidth

GAZEBO_WAYPOINTS = ((17.0, 0.0), (20.0, 0.0), (32.0, -8.0), (41.0, 0.0), (31.0, 7.0))
GAZEBO_HALF_WIDTH = 2.2  # [m]
DENSE_AMPLITUDE, DENSE_PERIOD, DENSE_HALF_WIDTH = 2.0, 30.0, 2.5  # [m]
DENSE_DEFAULT_LENGTH = 100.0  # length of get("dense") [m]


def _paper_sine() -> Tube:
    curve = Curve.sine(amplitude=2.0, period=30.0, x_end=30.0)
    return Tube(curve, CosineWidth(2.5, 1.0, curve.length), name="paper-sine")


def _gazebo_waypoints() -> Tube:
    curve = Curve.from_waypoints(GAZEBO_WAYPOINTS)
    width = ConstantWidth.symmetric(GAZEBO_HALF_WIDTH, curve.length)
    return Tube(curve, width, name="gazebo-waypoints")


def _tello_lab() -> Tube:
    curve = Curve.sine(amplitude=0.6, period=8.0, x_end=8.0)
    return Tube(curve, CosineWidth(1.0, 0.3, curve.length), name="tello-lab")


def _sine_arc_length(x: float) -> float:
    """Arc length of the dense centre line from 0 to x [m]."""
    w = 2.0 * math.pi / DENSE_PERIOD

    def speed(u: float) -> float:
        return math.hypot(1.0, DENSE_AMPLITUDE * w * math.cos(w * u))

    period = quad(speed, 0.0, DENSE_PERIOD, epsabs=1e-12, epsrel=1e-13, limit=200)[0]
    whole, rest = divmod(x, DENSE_PERIOD)
    return whole * period + quad(speed, 0.0, rest, epsabs=1e-12, epsrel=1e-13, limit=200)[0]


@lru_cache(maxsize=32)
def dense_tube(length_m: float = DENSE_DEFAULT_LENGTH) -> Tube:
    """Sine tube with arc length >= ``length_m`` [m] for the ``dense`` scenario family.

    Centre line y = 2 sin(2 pi x / 30) (paper-sine's) for x in [0, X], X the smallest
    multiple of 1 mm whose arc length is >= length_m; constant symmetric half width
    2.5 m (the width does not grow with the length, so Assumption 1 holds for any
    length: 2.5 m < 1 / max|kappa| = 11.4 m).
    """
    if not (isinstance(length_m, int | float) and math.isfinite(length_m) and length_m > 0):
        raise TubeError(f"dense tube: length must be a number > 0 [m], got {length_m!r}")
    x = brentq(lambda u: _sine_arc_length(u) - length_m, 0.0, float(length_m), xtol=1e-12)
    x_end = math.ceil(x * 1000.0 - 1e-6) / 1000.0
    while _sine_arc_length(x_end) < length_m:
        x_end += 1e-3
    curve = Curve.sine(DENSE_AMPLITUDE, DENSE_PERIOD, x_end)
    width = ConstantWidth.symmetric(DENSE_HALF_WIDTH, curve.length)
    return Tube(curve, width, name=f"dense({length_m:g} m)")


_BUILDERS: dict[str, Callable[[], Tube]] = {
    "paper-sine": _paper_sine,
    "gazebo-waypoints": _gazebo_waypoints,
    "tello-lab": _tello_lab,
    "dense": dense_tube,
}


def names() -> list[str]:
    """Names of the preset tubes."""
    return list(_BUILDERS)


@cache
def get(name: str) -> Tube:
    """The preset tube ``name`` (see ``names()``); built once, then shared."""
    if name not in _BUILDERS:
        raise TubeError(f"unknown tube preset {name!r}; known: {', '.join(_BUILDERS)}")
    return _BUILDERS[name]()
