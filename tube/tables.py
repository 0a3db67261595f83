"""A tube's numbers as plain data (``Tube.tables()``): for code that cannot call its methods.

The compiled kernels (``controllers.compiled``, METHODS.md 4.6) run the tube's own
algorithms, step for step, on these tables: the foot point of ``tube.projection``
(:class:`ProjectionTable`, with the curve's pieces, :class:`CurveTable`, and the
cross-section profile, :class:`WidthTable`), the wall distance from a foot point of
``tube.walls`` (:class:`WallTable`) and its general search (:class:`WallSearchTable`).
Every array is a read-only view or copy of what the python path itself reads, so the
same operations on them give the same numbers, bit for bit. Each part is built by its
owner (``Curve.table``, ``Width.table``, ``Projector.table``, ``Walls.table``,
``Walls.search_table``); ``Tube.tables`` builds them once and keeps them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def frozen(values: ArrayLike, dtype: type = np.float64) -> NDArray[Any]:
    """``values`` as a read-only array (a view when it already has the dtype)."""
    out: NDArray[Any] = np.asarray(values, dtype=dtype).view()
    out.flags.writeable = False
    return out


class WidthKind(enum.IntEnum):
    """The cross-section profiles that a table describes (``tube.width``)."""

    CONSTANT = 0  # ConstantWidth: mu, r_t
    COSINE = 1  # CosineWidth: r_t = a + b cos(omega s) on [0, L], mu
    SAMPLED = 2  # SampledWidth: PCHIP pieces of mu and r_t between breaks


@dataclass(frozen=True, eq=False)
class WidthTable:
    """A profile as data. Fields a kind does not use are 0 (or empty arrays).

    kind: which profile. length: L [m]. mu: the midpoint offset [m] (constant, cosine).
    r_t: the half width [m] (constant), and the cosine's r_t at both ends and beyond
    them (a + b). a, b [m], omega = 2 pi / L [1/m]: the cosine's r_t = a + b cos(omega s).
    breaks (n,) [m] and pieces (n - 1, 8): the sampled profile's PCHIP pieces, per piece
    the cubic coefficients of mu then of r_t (t^3 first, t = s - breaks[k]).
    """

    kind: WidthKind
    length: float
    mu: float = 0.0
    r_t: float = 0.0
    a: float = 0.0
    b: float = 0.0
    omega: float = 0.0
    breaks: FloatArray = field(default_factory=lambda: frozen(np.zeros(0)))
    pieces: FloatArray = field(default_factory=lambda: frozen(np.zeros((0, 8))))


@dataclass(frozen=True, eq=False)
class CurveTable:
    """The generating curve's pieces (``tube.curve``) and their O(1) lookup.

    rows (N + 2, 33): per piece lo, hi [m] (lo <= s < hi), origin s_k [m], then the 30
    Horner coefficients of c, c', c'' (``Curve.rows_py``; rows 0 and N + 1: the straight
    extensions). bin_row: the first row of each lookup bin (bin = floor(s bin_scale),
    clipped to [0, last_bin]); passes: the most steps up from a bin's first row.
    """

    rows: FloatArray
    bin_row: IntArray
    bin_scale: float  # lookup bins per metre of s [1/m]
    last_bin: float
    passes: int


@dataclass(frozen=True, eq=False)
class ProjectionTable:
    """The foot-point search of ``tube.projection`` (its steps 1-4) as data.

    Seed grid: nx x ny cells of size 1 / inv_cell from (x0, y0) [m], row by row; per cell
    seeds[c] = (a, b_x, b_y) of the linear model s ~ a + b_x x + b_y y, and single[c]:
    one arc of the curve within reach of the cell. The fallback's curve samples:
    samples (n, 2) [m] at arc lengths sample_s (n,) [m], searched within ``reach`` [m].
    Newton's settings: the constants of ``tube.projection`` (STEP_TOL, STEP_MAX,
    FPRIME_MIN, DENOM_MIN, FAST_ITER, FALLBACK_ITER).
    """

    curve: CurveTable
    width: WidthTable
    x0: float
    y0: float
    inv_cell: float  # 1 / cell size [1/m]
    nx: int
    ny: int
    seeds: FloatArray
    single: BoolArray
    samples: FloatArray
    sample_s: FloatArray
    reach: float
    step_tol: float
    step_max: float
    fprime_min: float
    denom_min: float
    fast_iter: int
    fallback_iter: int


@dataclass(frozen=True, eq=False)
class WallTable:
    """The wall search from a foot point (``Walls.distance_near``) as data.

    pieces (9, 2K): per non-empty cubic piece (the lam_min wall's K, then the lam_max
    wall's), its coefficients in u = s - s_j [m], b3x b3y b2x b2y b1x b1y b0x b0y (u^3
    first), then its start s_j [m]; start (K - 1,): the pieces' starts but the first
    (piece k holds start[k - 1] <= s < start[k], both ends open); clean (K,): pieces that
    may be certified. The certificate: tilt G, kappa_max [1/m], stretch_min, speed_max,
    the window radii bend_radii [m] and bend_levels ((len(bend_radii) + 1) x 2K bend
    bounds K [1/m], level j at j 2K; empty for a constant width, tilt = 0). Newton's
    settings: iterations, tol [m], max_step [m], slack [m] (``tube.walls``'s NEAR_*);
    far [m]: the distance given to a wall whose search did not converge.
    """

    pieces: FloatArray
    start: FloatArray
    clean: BoolArray
    tilt: float
    kappa_max: float
    stretch_min: float
    speed_max: float
    bend_radii: FloatArray
    bend_levels: FloatArray
    iterations: int
    tol: float
    max_step: float
    slack: float
    far: float


@dataclass(frozen=True, eq=False)
class WallSearchTable:
    """The general wall search (``Walls.distance``) as data.

    points (N, 2): both walls' samples [m] (the lam_min wall's, then the lam_max wall's),
    side (N,): -1 / +1 (which wall); sides (N, 2): the pieces left and right of each
    sample (-1: none); pieces (N - 1, 8): each cubic Hermite piece's a3x a3y a2x a2y a1x
    a1y a0x a0y in tau in [0, 1]; lo, hi (N - 1,): its tau range (+-inf: the outermost
    pieces, extended). nearest: the samples whose pieces are searched (WALL_K);
    iterations: the clamped Newton's; tol: its stop on the largest tau step.
    """

    points: FloatArray
    side: FloatArray
    sides: IntArray
    pieces: FloatArray
    lo: FloatArray
    hi: FloatArray
    nearest: int
    iterations: int
    tol: float


@dataclass(frozen=True, eq=False)
class TubeTables:
    """``Tube.tables()``: the foot-point search, the wall search from a foot point and the
    general wall search of one tube."""

    projection: ProjectionTable
    walls: WallTable
    search: WallSearchTable
