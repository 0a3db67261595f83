"""``Tube``: a curve virtual tube (paper section II-B) and the queries of METHODS.md 2.

T_V is the union of the cross sections c(s) + lam n_c(s), lam_min(s) <= lam <= lam_max(s),
s in [0, L] (eq. infinitecrosssection); queries beyond [0, L] see the end cross sections
extended straight along the end tangents. Building a Tube checks Assumption 1
(``tube.validate``); a Tube is immutable, its r_s' values are cached.

Conventions: ``boundary_distance`` is > 0 inside the (extended) tube and < 0 outside;
``length_to_finish`` l(p) = s - L is < 0 before the finishing line (eq. arrivialairway);
d_t <= 0 means outside; at lam = mu (the midpoint) sigma = +1, so grad d_t there is
(r_t' + mu') / (1 - kappa lam) t_c - n_c, and u = 0. Foot points: ``tube.projection``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tube import safety_radius
from tube.curve import Curve
from tube.errors import TubeError
from tube.frame import Frame, FramePoint
from tube.points import as_points
from tube.projection import Projector
from tube.tables import TubeTables
from tube.validate import validate
from tube.walls import Walls
from tube.width import Width

FloatArray = NDArray[np.float64]


class Tube:
    """Curve virtual tube from a generating curve and a cross-section profile.

    curve: the generating curve (``tube.curve.Curve``); width: its profile
    (``tube.width``), defined over the same length L; name: for messages and reports.
    ``dim`` is 2 (``tube.tube3d.Tube3D`` has 3).
    """

    dim = 2

    def __init__(self, curve: Curve, width: Width, name: str = "") -> None:
        if not math.isclose(width.length, curve.length, rel_tol=1e-9, abs_tol=1e-9):
            raise TubeError(
                f"width profile length {width.length:.9g} m differs from the curve length "
                f"L = {curve.length:.9g} m"
            )
        self.name = name or curve.description
        self.curve, self.width = curve, width
        validate(curve, width)
        self._projector = Projector(curve, width)
        self.walls = Walls(curve, width, extend=2.0 * self._projector.reach + 1.0)
        self._rs_cache: dict[float, float] = {}
        self._tables: TubeTables | None = None

    @property
    def length(self) -> float:
        """L, the arc length of the generating curve [m]."""
        return self.curve.length

    # -- foot points (Proposition 1) ----------------------------------------------------
    def project(self, points: ArrayLike) -> Frame:
        """Foot-point frames of points (M, 2) [m] (Proposition 1; ``tube.projection``)."""
        return self._projector.frames(as_points(points))

    def project_one(self, x: float, y: float) -> FramePoint:
        """Frame of one point (x, y) [m], plain floats; the same algorithm as ``project``."""
        try:
            finite = x - x == 0.0 and y - y == 0.0  # False for NaN and inf
        except TypeError:
            finite = False
        if not finite:
            raise TubeError(f"point must be two finite numbers, got ({x!r}, {y!r})")
        return self._projector.frame_one(x, y)

    def length_to_finish(self, points: ArrayLike, frame: Frame | None = None) -> FloatArray:
        """l(p) = s - L [m], < 0 before the finishing line (eq. arrivialairway), (M,).

        frame: ``project(points)``, if already at hand (it is not checked).
        """
        return (self.project(points) if frame is None else frame).s - self.length

    def d_t(self, points: ArrayLike) -> FloatArray:
        """d_t = r_t - |p - m|, the in-section margin of eq. Vti [m], (M,)."""
        return self.project(points).d_t

    def grad_d_t(self, points: ArrayLike) -> FloatArray:
        """Gradient of d_t with respect to p (METHODS.md 2), (M, 2) [-]."""
        return self.project(points).grad_d_t

    # -- the boundary ---------------------------------------------------------------------
    def boundary_distance(self, points: ArrayLike, frame: Frame | None = None) -> FloatArray:
        """Signed Euclidean distance to the walls [m], (M,): > 0 inside, < 0 outside.

        The walls c(s) + lam_min/max(s) n_c(s) include their straight extensions beyond
        the ends (``tube.walls``), so "inside" means inside the extended tube. frame:
        ``project(points)``, if already at hand (it is not recomputed, nor checked beyond
        its length); its foot points seed the search along the walls.
        """
        pts = as_points(points)
        f = self._projector.frames(pts) if frame is None else frame
        if len(f.s) != len(pts):
            raise TubeError(f"frame has {len(f.s)} rows for {len(pts)} points")
        dist, ok = self.walls.distance_near(pts, f.s)
        return self.settle_distance(pts, f, dist, ok)

    def settle_distance(
        self, pts: FloatArray, frame: Frame, dist: FloatArray, ok: NDArray[np.bool_]
    ) -> FloatArray:
        """``boundary_distance`` from the foot-point search's distances ``dist`` (M,) [m]
        and certificates ``ok`` (``Walls.distance_near``): the rows outside (d_t < 0) or
        not certified take the general search (``Walls.distance``); ``dist`` is updated."""
        inside = frame.d_t >= 0.0
        rest = np.flatnonzero(~(ok & inside))
        if rest.size:  # outside, or not certified: the general search (tube.walls)
            far, side = self.walls.distance(pts[rest])
            side[inside[rest]] = 1.0  # outside the nearest wall, inside another part
            dist[rest] = far * side
        return dist

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Inside with at least ``margin`` [m] of true clearance, and 0 <= s <= L; (M,)."""
        pts = as_points(points)
        f = self._projector.frames(pts)
        s = f.s
        return (self.boundary_distance(pts, f) >= margin) & (s >= 0.0) & (s <= self.length)

    # -- the tables of compiled code ----------------------------------------------------
    def tables(self) -> TubeTables:
        """The foot-point and wall searches as data (``tube.tables``), for code that runs
        these algorithms without calling this object (the compiled kernels, METHODS.md 4.6).
        Built on first use, then kept; TubeError if the width profile has no table."""
        if self._tables is None:
            self._tables = TubeTables(
                self._projector.table(), self.walls.table(), self.walls.search_table()
            )
        return self._tables

    def __getstate__(self) -> dict[str, object]:
        """Pickled without its tables (views of arrays pickled anyway; rebuilt on use)."""
        return {**self.__dict__, "_tables": None}

    # -- the modified safety radius (eq. rvs1) ------------------------------------------
    def modified_safety_radius(self, r_s: float) -> float:
        """r_s' of eq. rvs1 for safety radius r_s [m] (``tube.safety_radius``), cached."""
        if not (isinstance(r_s, int | float) and math.isfinite(r_s) and r_s > 0):
            raise TubeError(f"safety radius r_s must be a finite number > 0, got {r_s!r}")
        key = float(r_s)
        if key not in self._rs_cache:
            self._rs_cache[key] = safety_radius.modified_safety_radius(self, key)
        return self._rs_cache[key]

    def check_radii(self, r_s: float, r_a: float) -> float:
        """r_s' for r_s [m]; TubeError unless r_s' < r_a [m] (sigma_t of eq. Vti needs it)."""
        r_s_prime = self.modified_safety_radius(r_s)
        if not (isinstance(r_a, int | float) and math.isfinite(r_a) and r_s_prime < r_a):
            raise TubeError(
                f"tube {self.name!r}: the modified safety radius r_s' = {r_s_prime:.9g} m "
                f"(eq. rvs1, r_s = {r_s} m) is not below the avoidance radius r_a = {r_a} m"
            )
        return r_s_prime

    # -- drawing --------------------------------------------------------------------------
    def point_at(self, s: ArrayLike, lam: ArrayLike) -> FloatArray:
        """c(s) + lam n_c(s) for arc lengths s and offsets lam [m] (broadcast), (M, 2)."""
        s_arr, lam_arr = np.broadcast_arrays(
            np.asarray(s, dtype=float).reshape(-1), np.asarray(lam, dtype=float).reshape(-1)
        )
        if not (np.isfinite(s_arr).all() and np.isfinite(lam_arr).all()):
            raise TubeError("point_at: s and lam must be finite")
        p, _, n, _ = self.curve.frame(s_arr)
        return p + lam_arr[:, None] * n

    def outline(self, ds: float = 0.05) -> dict[str, FloatArray]:
        """Samples every ~ds [m] over [0, L]: "s" (N,), "center", "wall_min", "wall_max" (N, 2)."""
        if not (math.isfinite(ds) and ds > 0):
            raise TubeError(f"outline: ds must be > 0, got {ds}")
        s = np.linspace(0.0, self.length, max(2, int(math.ceil(self.length / ds)) + 1))
        p, _, n, _ = self.curve.frame(s)
        lo, hi, _, _ = self.width.bounds(s)
        return {
            "s": s,
            "center": p,
            "wall_min": p + lo[:, None] * n,
            "wall_max": p + hi[:, None] * n,
        }

    def __repr__(self) -> str:
        return f"Tube({self.name!r}, L = {self.length:.6g} m, {self.width!r})"
