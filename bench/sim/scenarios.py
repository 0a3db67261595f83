"""Scenarios: a tube, a swarm start and the controller parameters (METHODS.md section 2).

>>> from bench import scenarios
>>> sc = scenarios.get("paper-sine")           # scenarios.names()
>>> sc = scenarios.get("dense", robots=500)    # the scaling family
>>> sc = scenarios.get("examples/scenario.toml")
>>> sc = scenarios.get("helix-3d")             # scenarios.names3d(): (M, 3) positions
>>> ctrl = sc.controller("apf")

The ``Scenario`` class is ``bench.sim.scenario`` (re-exported here), TOML files are read
by ``bench.sim.scenario_toml``. Every scenario is checked when it is built
(``bench.sim.scenario_checks``): robots start
inside the tube with their safety disc and behind the finishing line (Assumption 2)
and pairwise farther apart than 2 r_s (Assumption 3); errors name the robots.

Robot order: lattices list columns from the back (smallest s) to the front and,
within a column, rows by increasing lam. For ``paper-sine`` this follows the
paper's numbering (section V-A): robots 0-4 (the paper's i = 1..5) are the
back column with v_m = 3.0 m/s, robots 15-19 the front column with 0.9 m/s.
"""

from __future__ import annotations

import functools
import inspect
import math
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

import tube as tube_pkg
from bench.sim import scenario_toml, scenarios3d

# The paper's APF parameters (section V-A, V-B, V-D) and paper-sine's speeds (front to back).
from bench.sim.paper_swarm import PAPER_APF as PAPER_APF
from bench.sim.paper_swarm import PAPER_SPEEDS as PAPER_SPEEDS
from bench.sim.scenario import PERTURB_ROUNDS as PERTURB_ROUNDS
from bench.sim.scenario import Scenario, lattice
from bench.sim.scenario_checks import ScenarioError

if TYPE_CHECKING:
    pass

# The dense family (see dense()).
DENSE_ROBOTS = 100  # swarm size when none is given
DENSE_SPACING_M = 1.25  # lattice spacing at density 1, as paper-sine [m]
DENSE_BACK_S_M = 1.0  # arc length of the back column, as paper-sine [m]
DENSE_AHEAD_M = 30.0  # tube length beyond the lattice length [m]
DENSE_PROBE_M = 30.0  # length of the probe tube read for r_t, mu, kappa_max (a period) [m]
DENSE_CLEARANCE_M = 0.1  # start clearance kept beyond r_s from the walls [m]
DENSE_R_S, DENSE_R_A = 0.4, 0.8  # as paper-sine [m]

# The stress scenarios of claim (d) (METHODS.md 9): where the hard CBF-QP could contradict.
CROWD_ROBOTS, CROWD_DENSITY = 40, 2.4  # dense's limit: spacing 0.807 m against 2 r_s = 0.8 m
SQUEEZE_WIDE_M, SQUEEZE_NARROW_M = 3.0, 0.7  # half widths [m]: 5 abreast, then single file
SQUEEZE_TAPER_S = (8.0, 14.0)  # the tube narrows between these arc lengths [m]
SQUEEZE_LENGTH_M = 30.0


# -- presets (METHODS.md section 2, exact) ----------------------------------------------
def paper_sine() -> Scenario:
    """Section V-A: M = 20 in 4 columns x 5 rows, four maximum speeds (fastest at the back)."""
    t = tube_pkg.presets.get("paper-sine")
    s_back_to_front = (1.0, 2.25, 3.5, 4.75)
    p, col = lattice(t, s_back_to_front, (-2.5, -1.25, 0.0, 1.25, 2.5))
    v = np.asarray(PAPER_SPEEDS[::-1])[col]  # 3.0 m/s at s = 1.0 ... 0.9 m/s at s = 4.75
    return Scenario(
        "paper-sine",
        t,
        p,
        v,
        r_s=0.4,
        r_a=0.8,
        params={"apf": dict(PAPER_APF)},
        description="section V-A: 20 robots, 4 speeds 0.9-3.0 m/s, sine tube of varying width",
    )


def gazebo_waypoints() -> Scenario:
    """Section V-B: the paper's eight multicopters p_2(0) .. p_9(0), v_m = 3 m/s."""
    t = tube_pkg.presets.get("gazebo-waypoints")
    p = [(18, 0.5), (18, -0.5), (19, 0.2), (19, -0.8), (20, -0.5), (20, -1.5), (21, -1), (21, -2)]
    return Scenario(
        "gazebo-waypoints",
        t,
        np.asarray(p, dtype=float),
        np.full(8, 3.0),
        r_s=0.4,
        r_a=0.8,
        params={"apf": dict(PAPER_APF)},
        description="section V-B: 8 robots at 3 m/s along a spline through the paper's waypoints",
    )


def tello_lab() -> Scenario:
    """Section V-D: six Tello quadcopters, 2 columns x 3 rows, v_m = 0.5 m/s."""
    t = tube_pkg.presets.get("tello-lab")
    p, _ = lattice(t, (0.5, 1.15), (-0.65, 0.0, 0.65))
    return Scenario(
        "tello-lab",
        t,
        p,
        np.full(6, 0.5),
        r_s=0.2,
        r_a=0.4,
        params={"apf": dict(PAPER_APF)},
        description="section V-D: 6 quadcopters at 0.5 m/s in an 8 m lab tube",
    )


class DenseLayout(NamedTuple):
    """The lattice of :func:`dense`: spacing a, row offsets lam, their centre mu, column
    spacing ds [m]; columns; tube length [m]."""

    a: float
    lam: NDArray[np.float64]
    mu: float
    ds: float
    cols: int
    length: float


def dense_layout(robots: int, density: float = 1.0) -> DenseLayout:
    """The lattice of :func:`dense`, without building its tube; ScenarioError if none fits."""
    if isinstance(robots, bool) or not isinstance(robots, int | np.integer) or robots < 1:
        raise ScenarioError(f"dense: robots must be a positive integer, got {robots!r}")
    if not (isinstance(density, int | float) and math.isfinite(density) and density > 0):
        raise ScenarioError(f"dense: density must be a positive number, got {density!r}")
    a = DENSE_SPACING_M / math.sqrt(density)
    if a <= 2 * DENSE_R_S:
        max_density = (DENSE_SPACING_M / (2 * DENSE_R_S)) ** 2
        raise ScenarioError(
            f"dense: density {density} gives a lattice spacing of {a:.4g} m, not above "
            f"2 r_s = {2 * DENSE_R_S} m (Assumption 3); use density < {max_density:.4g}"
        )
    probe = tube_pkg.presets.dense_tube(DENSE_PROBE_M)  # cached; a period of the centre line
    s_probe = np.arange(0.0, probe.length, 0.05)
    fp = probe.project(probe.point_at(s_probe, np.zeros_like(s_probe)))
    r_t, mu, kappa_max = float(fp.r_t.min()), float(fp.mu[0]), float(np.abs(fp.kappa).max())
    reach = r_t - DENSE_R_S - DENSE_CLEARANCE_M
    rows = int(math.floor(2 * reach / a + 1e-9)) + 1 if reach >= 0 else 0
    if rows < 1:
        raise ScenarioError(f"dense: no lattice row fits in the tube (half width {r_t:.4g} m)")
    lam = mu + (np.arange(rows, dtype=float) - (rows - 1) / 2) * a
    ds = a / (1.0 - kappa_max * float(np.abs(lam).max()))
    cols = -(-int(robots) // rows)
    return DenseLayout(a, lam, mu, ds, cols, (cols - 1) * ds + DENSE_AHEAD_M)


def dense(robots: int = DENSE_ROBOTS, density: float = 1.0) -> Scenario:
    """The scaling family: paper-sine's crowding at any M (METHODS.md 2, preset 4).

    Construction. The tube is ``tube.presets.dense_tube(L)``: paper-sine's centre
    line continued, with a fixed cross section (its width does not grow with M, so
    Assumption 1 holds at any M). The start is a lattice of spacing
    a = 1.25 m / sqrt(density) (paper-sine's 1.25 m at density 1, clear of the
    sensing radius r_a + r_s = 1.2 m):

    - rows: as many as fit across the tube with |lam - mu| <= r_t - r_s - 0.1 m,
      a apart and centred on the midline (4 rows at density 1: the tube's constant
      half width of 2.5 m leaves no room for paper-sine's 5 rows at |lam| <= 2.5 m);
    - columns: ceil(M / rows), from s = 1 m forward, a * f apart in s, with
      f = 1 / (1 - kappa_max lam_max) so that on the inside of the tightest bend
      neighbouring columns are still a apart (kappa_max, r_t and mu are read from
      the first 30 m, a period of the centre line); every robot's nearest neighbour is thus a away;
    - the back column holds the remainder, in the rows nearest the midline;
    - v_m cycles 0.9, 1.6, 2.3, 3.0 m/s by column counted from the front, so each
      group of four columns has its fastest robots at the back, as paper-sine;
    - L = lattice length + 30 m; r_s, r_a and the APF parameters are paper-sine's.

    Local density and neighbours per robot therefore do not depend on M.
    ``density`` scales robots per square metre at fixed M: the spacing shrinks by
    sqrt(density) and more rows fit. Densities whose spacing is not above 2 r_s
    (Assumption 3), or where no row fits, are rejected.
    """
    a, lam, mu, ds, cols, length = dense_layout(robots, density)
    rows = len(lam)
    t = tube_pkg.presets.dense_tube(length)
    p, col = lattice(t, DENSE_BACK_S_M + np.arange(cols) * ds, lam)  # back to front
    keep = np.ones(len(p), dtype=bool)
    extra = cols * rows - int(robots)
    if extra:  # drop the outermost rows of the back column (column 0)
        keep[np.argsort(np.abs(lam - mu), kind="stable")[::-1][:extra]] = False
    v = np.asarray(PAPER_SPEEDS)[(cols - 1 - col[keep]) % len(PAPER_SPEEDS)]
    return Scenario(
        "dense",
        t,
        p[keep],
        v,
        r_s=DENSE_R_S,
        r_a=DENSE_R_A,
        params={"apf": dict(PAPER_APF)},
        description=f"{robots} robots in {rows} rows, spacing {a:.3g} m, tube {t.length:.4g} m",
        options={"robots": int(robots), "density": float(density)},
    )


def crowd() -> Scenario:
    """``dense`` at its density limit: 40 robots 0.807 m apart (2 r_s = 0.8 m), 5 abreast."""
    sc = dense(CROWD_ROBOTS, CROWD_DENSITY)
    return replace(
        sc, name="crowd", description=f"dense at density {CROWD_DENSITY}: " + sc.description
    )


def squeeze() -> Scenario:
    """paper-sine's 20 robots (5 abreast, its speeds and radii) in a straight 30 m tube whose
    half width narrows from 3.0 m to 0.7 m between s = 8 and 14 m (monotone cubic): there
    one robot fits abreast (d_t >= r_s' = 0.46 m needs |lam| <= 0.24 m), two do not (each
    needs |lam| >= r_s = 0.4 m)."""
    x = SQUEEZE_LENGTH_M
    curve = tube_pkg.Curve.from_waypoints([(0.0, 0.0), (x / 2, 0.0), (x, 0.0)])
    r = [SQUEEZE_WIDE_M, SQUEEZE_WIDE_M, SQUEEZE_NARROW_M, SQUEEZE_NARROW_M]
    s = [0.0, *SQUEEZE_TAPER_S, curve.length]
    width = tube_pkg.SampledWidth(s, [-v for v in r], r)
    t = tube_pkg.Tube(curve, width, name="squeeze")
    p, col = lattice(t, (1.0, 2.25, 3.5, 4.75), (-2.5, -1.25, 0.0, 1.25, 2.5))
    return Scenario(
        "squeeze",
        t,
        p,
        np.asarray(PAPER_SPEEDS[::-1])[col],
        r_s=0.4,
        r_a=0.8,
        params={"apf": dict(PAPER_APF)},
        t_max=60.0,
        description="paper-sine's swarm, 5 abreast, into a tube that narrows to single file",
    )


_PRESETS: dict[str, Callable[..., Scenario]] = {
    "paper-sine": paper_sine,
    "gazebo-waypoints": gazebo_waypoints,
    "tello-lab": tello_lab,
    "dense": dense,
    "crowd": crowd,
    "squeeze": squeeze,
}


def names() -> list[str]:
    """Names of the preset scenarios on plane tubes, those the families run (``get`` also
    takes the three-dimensional ones of ``names3d`` and a path to a .toml file)."""
    return list(_PRESETS)


def names3d() -> list[str]:
    """Names of the preset scenarios on three-dimensional tubes (``bench.sim.scenarios3d``)."""
    return list(scenarios3d.PRESETS_3D)


@functools.lru_cache(maxsize=256)
def is_3d(name: str) -> bool:
    """Whether scenario ``name`` (a preset, or a path to a ``.toml`` file) is on a
    three-dimensional tube, without building it: a file's ``[tube]`` points decide (one
    that cannot be read counts as plane; building it then says what is wrong)."""
    if not str(name).endswith(".toml"):
        return name in scenarios3d.PRESETS_3D
    try:
        doc = tomllib.loads(Path(name).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    table = doc.get("tube")
    return isinstance(table, dict) and tube_pkg.toml_io.dimension(table) == 3


def get(name: str, **params: Any) -> Scenario:
    """Scenario ``name`` (a preset, or a path to a ``.toml`` file) built with ``params``."""
    if str(name).endswith(".toml"):
        if params:
            raise ScenarioError(f"a TOML scenario takes no parameters, got {sorted(params)}")
        return scenario_toml.load(name)
    builders = {**_PRESETS, **scenarios3d.PRESETS_3D}
    if name not in builders:
        raise ScenarioError(
            f"unknown scenario {name!r}; known: {', '.join(builders)} (or a path to a .toml file)"
        )
    builder = builders[name]
    accepted = list(inspect.signature(builder).parameters)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = f"accepted: {', '.join(accepted)}" if accepted else "it accepts none"
        raise ScenarioError(f"scenario {name!r} has no parameter {', '.join(unknown)}; {takes}")
    return builder(**params)


def load(path: str | Path) -> Scenario:
    """A scenario from a TOML file: :func:`bench.sim.scenario_toml.load` (kept here for callers)."""
    return scenario_toml.load(path)
