"""The preset three-dimensional tubes of METHODS.md 2.10, with their exact numbers.

- ``helix-3d``: c(theta) = (R cos theta, R sin theta, C theta), R = 5 m, C = 1 m,
  theta in [0, 2 pi] (L = 2 pi sqrt(R^2 + C^2) = 32.038 m); constant radius 1.6 m.
- ``window-3d``: a climbing curve c(u) = (u, A sin(2 pi u / X), H (1 - cos(pi u / X)) / 2),
  u in [0, X], X = 30 m, A = 2 m, H = 6 m; its radius is 2 m, narrows (PCHIP) between
  s = L/2 - 6 m and L/2 to WINDOW_RADIUS and widens again by s = L/2 + 6 m. WINDOW_RADIUS
  is 2.5 r_s' of this tube for r_s = 0.4 m (a test holds it there).

Kept apart from ``tube.presets`` (the 2-D tubes every 2-D family iterates over). Tubes
are built once per process (cached) and are immutable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np
from numpy.typing import NDArray

from tube.curve3d import Curve3D
from tube.errors import TubeError
from tube.tube3d import Tube3D
from tube.width import ConstantWidth, SampledWidth

FloatArray = NDArray[np.float64]

HELIX_R, HELIX_C, HELIX_RADIUS = 5.0, 1.0, 1.6  # [m]
WINDOW_X, WINDOW_A, WINDOW_H = 30.0, 2.0, 6.0  # [m]
WINDOW_WIDE, WINDOW_RADIUS, WINDOW_RAMP = 2.0, 1.03, 6.0  # [m]


def helix_tube() -> Tube3D:
    """``helix-3d`` (module docstring)."""
    curve = Curve3D.helix(HELIX_R, HELIX_C, 2.0 * math.pi)
    return Tube3D(curve, ConstantWidth.symmetric(HELIX_RADIUS, curve.length), name="helix-3d")


def _climb(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    w, v = 2.0 * math.pi / WINDOW_X, math.pi / WINDOW_X
    half = 0.5 * WINDOW_H
    c = np.column_stack((u, WINDOW_A * np.sin(w * u), half * (1.0 - np.cos(v * u))))
    c1 = np.column_stack((np.ones(len(u)), WINDOW_A * w * np.cos(w * u), half * v * np.sin(v * u)))
    c2 = np.column_stack(
        (np.zeros(len(u)), -WINDOW_A * w * w * np.sin(w * u), half * v * v * np.cos(v * u))
    )
    return c, c1, c2


def window_tube(radius: float = WINDOW_RADIUS) -> Tube3D:
    """``window-3d`` (module docstring), its narrowest radius ``radius`` [m]."""
    curve = Curve3D.from_function(_climb, 0.0, WINDOW_X, description="climbing sine")
    mid = 0.5 * curve.length
    s = np.array([0.0, mid - WINDOW_RAMP, mid, mid + WINDOW_RAMP, curve.length])
    r = np.array([WINDOW_WIDE, WINDOW_WIDE, radius, WINDOW_WIDE, WINDOW_WIDE])
    return Tube3D(curve, SampledWidth(s, -r, r), name="window-3d")


_BUILDERS: dict[str, Callable[[], Tube3D]] = {
    "helix-3d": helix_tube,
    "window-3d": window_tube,
}


def names() -> list[str]:
    """Names of the preset three-dimensional tubes."""
    return list(_BUILDERS)


@cache
def get(name: str) -> Tube3D:
    """The preset tube ``name`` (see ``names()``); built once, then shared."""
    if name not in _BUILDERS:
        raise TubeError(f"unknown 3-D tube preset {name!r}; known: {', '.join(_BUILDERS)}")
    return _BUILDERS[name]()
