"""Three-dimensional scenarios (METHODS.md 2.10): ``helix-3d``, ``window-3d``, ``dense-3d``.

>>> from bench import scenarios
>>> sc = scenarios.get("helix-3d")                  # positions (20, 3)
>>> sc = scenarios.get("dense-3d", robots=500)      # the 3-D scaling family

Their starts are ring lattices: a column at arc length s_k holds ``count`` robots on the
circle of radius rho about c(s_k) in the cross section, at angles 2 pi j / count + k twist
in the rotation-minimizing frame (n1, n2) (``tube.rmf``); robot order is columns from the
back, then j. Speeds by column, fastest at the back, as ``paper-sine``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bench.sim.paper_swarm import PAPER_APF, PAPER_SPEEDS
from bench.sim.scenario import Scenario
from bench.sim.scenario_checks import ScenarioError
from tube import ConstantWidth, Curve3D, Tube3D, presets3d

R_S, R_A = 0.4, 0.8  # as paper-sine [m]

# helix-3d and window-3d: paper-sine's columns, a ring of 5 at 1.1 m, each column turned
# by pi / 5 against the one behind (pairs then start 1.209 m apart on the helix, beyond
# the sensing radius r_a + r_s = 1.2 m; wall distance 0.5 m on the helix, 0.9 m in the
# window tube's 2 m).
COLUMNS_S = (1.0, 2.25, 3.5, 4.75)  # [m]
RING_ROBOTS, RING_RHO = 5, 1.1  # robots per column; their distance from the centre line [m]

# dense-3d: the helix of helix-3d continued (more turns), robots per m^3 scaled by density.
DENSE_ROBOTS = 100
DENSE_SPACING_M = 1.25  # nearest-neighbour spacing at density 1 [m]
DENSE_BACK_S_M = 1.0
DENSE_AHEAD_M = 30.0  # tube length beyond the lattice [m]
DENSE_CLEARANCE_M = 0.1  # start clearance beyond r_s from the wall [m]


def ring_lattice(
    t: Tube3D, s: ArrayLike, rho: float, count: int, twist: float
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Points c(s_k) + rho (cos phi n1 + sin phi n2), phi = 2 pi j / count + k twist
    (module docstring): the (len(s) count, 3) positions [m] and each one's column."""
    s_arr = np.asarray(s, dtype=float)
    col = np.repeat(np.arange(len(s_arr)), count)
    phi = 2.0 * math.pi * np.tile(np.arange(count), len(s_arr)) / count + col * twist
    off = rho * np.column_stack((np.cos(phi), np.sin(phi)))
    return t.point_at(s_arr[col], off), col


def _speeds(col: NDArray[np.intp], cols: int) -> NDArray[np.float64]:
    """v_m by column, cycling 0.9, 1.6, 2.3, 3.0 m/s counted from the front."""
    return np.asarray(PAPER_SPEEDS)[(cols - 1 - col) % len(PAPER_SPEEDS)]


def _rings(name: str, t: Tube3D, description: str) -> Scenario:
    p, col = ring_lattice(t, COLUMNS_S, RING_RHO, RING_ROBOTS, math.pi / RING_ROBOTS)
    return Scenario(
        name,
        cast(Any, t),  # Scenario.tube is typed as the plane Tube (bench.sim.scenario)
        p,
        _speeds(col, len(COLUMNS_S)),
        r_s=R_S,
        r_a=R_A,
        params={"apf": dict(PAPER_APF)},
        description=description,
    )


def helix_3d() -> Scenario:
    """20 robots (4 columns x 5) at paper-sine's speeds in the helix-3d tube (METHODS.md 2.10)."""
    return _rings(
        "helix-3d",
        presets3d.get("helix-3d"),
        "20 robots, 4 speeds 0.9-3.0 m/s, one helix turn (R = 5 m, C = 1 m), radius 1.6 m",
    )


def window_3d() -> Scenario:
    """helix-3d's swarm in the window-3d tube, which narrows to 2.5 r_s' half way."""
    t = presets3d.get("window-3d")
    return _rings(
        "window-3d",
        t,
        f"20 robots climbing through a window of radius {presets3d.WINDOW_RADIUS} m "
        f"(tube radius {presets3d.WINDOW_WIDE} m)",
    )


class DenseLayout3D(NamedTuple):
    """The lattice of :func:`dense_3d`: spacing a [m], robots per ring, ring radius [m],
    the twist between columns [rad], column spacing ds [m], columns, tube length [m]."""

    a: float
    per_ring: int
    rho: float
    twist: float
    ds: float
    cols: int
    length: float


def dense_layout_3d(robots: int, density: float = 1.0) -> DenseLayout3D:
    """The lattice of :func:`dense_3d`, without building its tube; ScenarioError if none fits."""
    if isinstance(robots, bool) or not isinstance(robots, int | np.integer) or robots < 1:
        raise ScenarioError(f"dense-3d: robots must be a positive integer, got {robots!r}")
    if not (isinstance(density, int | float) and math.isfinite(density) and density > 0):
        raise ScenarioError(f"dense-3d: density must be a positive number, got {density!r}")
    a = DENSE_SPACING_M / density ** (1.0 / 3.0)
    rho = presets3d.HELIX_RADIUS - R_S - DENSE_CLEARANCE_M
    if not (2.0 * R_S < a <= 2.0 * rho):
        lo = (DENSE_SPACING_M / (2.0 * rho)) ** 3
        hi = (DENSE_SPACING_M / (2.0 * R_S)) ** 3
        raise ScenarioError(
            f"dense-3d: density {density} gives a spacing of {a:.4g} m; it must lie in "
            f"(2 r_s, 2 rho] = ({2 * R_S}, {2 * rho:.4g}] m (density in [{lo:.4g}, {hi:.4g}))"
        )
    count = int(math.floor(math.pi / math.asin(a / (2.0 * rho)) + 1e-9))
    twist = math.pi / count
    # the next column's nearest robot is turned by pi / count: in-plane chord 2 rho sin(twist
    # / 2); the rest of a must come from s, shortened on the inside of the bend by
    # 1 - kappa rho (kappa = R / (R^2 + C^2), the helix's)
    chord = 2.0 * rho * math.sin(0.5 * twist)
    kappa = presets3d.HELIX_R / (presets3d.HELIX_R**2 + presets3d.HELIX_C**2)
    ds = math.sqrt(max(a * a - chord * chord, 0.25 * a * a)) / (1.0 - kappa * rho)
    cols = -(-int(robots) // count)
    return DenseLayout3D(a, count, rho, twist, ds, cols, (cols - 1) * ds + DENSE_AHEAD_M)


def dense_tube_3d(length: float) -> Tube3D:
    """helix-3d's helix (R = 5 m, C = 1 m) and radius, continued to arc length ``length`` [m]."""
    speed = math.hypot(presets3d.HELIX_R, presets3d.HELIX_C)
    curve = Curve3D.helix(presets3d.HELIX_R, presets3d.HELIX_C, length / speed)
    width = ConstantWidth.symmetric(presets3d.HELIX_RADIUS, curve.length)
    return Tube3D(curve, width, name=f"dense-3d helix, L = {curve.length:.4g} m")


def dense_3d(robots: int = DENSE_ROBOTS, density: float = 1.0) -> Scenario:
    """The 3-D scaling family (METHODS.md 2.10): helix-3d's tube continued to L(M), rings of
    robots a = 1.25 m / density^(1/3) apart at 1.1 m from the centre line, columns turned
    by pi / count; robots per m^3 scale with density; the back column holds the remainder."""
    a, per_ring, rho, twist, ds, cols, length = dense_layout_3d(robots, density)
    t = dense_tube_3d(length)
    p, col = ring_lattice(t, DENSE_BACK_S_M + np.arange(cols) * ds, rho, per_ring, twist)
    keep = np.ones(len(p), dtype=bool)
    keep[: cols * per_ring - int(robots)] = False  # the back column gives up its first robots
    return Scenario(
        "dense-3d",
        cast(Any, t),
        p[keep],
        _speeds(col[keep], cols),
        r_s=R_S,
        r_a=R_A,
        params={"apf": dict(PAPER_APF)},
        description=(
            f"{robots} robots in rings of {per_ring}, spacing {a:.3g} m, "
            f"helix tube {t.length:.4g} m"
        ),
        options={"robots": int(robots), "density": float(density)},
    )


PRESETS_3D = {"helix-3d": helix_3d, "window-3d": window_3d, "dense-3d": dense_3d}
