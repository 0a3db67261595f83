"""``Tube3D``: a curve virtual tube in R^3 with circular cross sections (METHODS.md 2.10).

T_V is the union of the discs {c(s) + v : v normal to t_c(s), |v| <= r_t(s)}, s in [0, L]
(the paper's eq. infinitecrosssection with a disc for the segment), continued straight
beyond the ends. The queries are those of ``tube.Tube`` on (M, 3) arrays: foot points
(``tube.projection3d``), length_to_finish l(p) = s - L (eq. arrivialairway), d_t =
r_t(s(p)) - |p - c(s(p))| (eq. Vti) and its gradient, the true wall distance
(``tube.walls3d``) and r_s' (``tube.safety_radius3d``). Building a Tube3D checks
Assumption 1 in 3-D (``tube.validate3d``); it is immutable, its r_s' values cached.

``dim`` is 3 (``tube.Tube.dim`` is 2). The width profile is any ``tube.width.Width`` whose
sections are centred (mu = 0): r_t(s) is its half width. ``tables()`` gives the foot-point
search as data (``tube.tables3d``) for the compiled kernels (``controllers.compiled``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tube import safety_radius3d
from tube.curve3d import Curve3D
from tube.errors import TubeError
from tube.frame import Frame3D, FramePoint3D
from tube.points import QUERY_3D, as_points
from tube.projection3d import Projector3D
from tube.tables3d import TubeTables3D
from tube.validate3d import validate3d
from tube.walls3d import Walls3D
from tube.width import Width

FloatArray = NDArray[np.float64]


def _points(points: ArrayLike) -> FloatArray:
    return as_points(points, wording=QUERY_3D, dim=3)


class Tube3D:
    """Three-dimensional curve virtual tube: a space curve and its radius profile.

    curve: the generating curve (``tube.curve3d.Curve3D``); width: a centred profile
    (``tube.width``, r_t its half width) over the same length L; name: for messages.
    """

    dim = 3

    def __init__(self, curve: Curve3D, width: Width, name: str = "") -> None:
        if not isinstance(curve, Curve3D):
            raise TubeError(f"a Tube3D needs a Curve3D, got {type(curve).__name__}")
        if not math.isclose(width.length, curve.length, rel_tol=1e-9, abs_tol=1e-9):
            raise TubeError(
                f"width profile length {width.length:.9g} m differs from the curve length "
                f"L = {curve.length:.9g} m"
            )
        self.name = name or curve.description
        self.curve, self.width = curve, width
        validate3d(curve, width)
        self._projector = Projector3D(curve, width)
        self.walls = Walls3D(self._projector)
        self._rs_cache: dict[float, float] = {}
        self._tables: TubeTables3D | None = None

    @property
    def length(self) -> float:
        """L, the arc length of the generating curve [m]."""
        return self.curve.length

    # -- foot points ----------------------------------------------------------------------
    def project(self, points: ArrayLike) -> Frame3D:
        """Foot-point frames of points (M, 3) [m] (``tube.projection3d``)."""
        return self._projector.frames(_points(points))

    def project_one(self, x: float, y: float, z: float) -> FramePoint3D:
        """Frame of one point (x, y, z) [m] as plain floats; ``project`` of one row."""
        try:
            finite = all(v - v == 0.0 for v in (x, y, z))  # False for NaN and inf
        except TypeError:
            finite = False
        if not finite:
            raise TubeError(f"point must be three finite numbers, got ({x!r}, {y!r}, {z!r})")
        f = self._projector.frames(np.array([[x, y, z]], dtype=float))
        row = (f.s[0], *f.t[0], f.kappa[0], f.r_t[0], *f.m[0], f.d_t[0], *f.grad_d_t[0], *f.u[0])
        return FramePoint3D(*(float(v) for v in row))

    def length_to_finish(self, points: ArrayLike, frame: Frame3D | None = None) -> FloatArray:
        """l(p) = s - L [m], < 0 before the finishing line (eq. arrivialairway), (M,).

        frame: ``project(points)``, if already at hand (it is not checked)."""
        return (self.project(points) if frame is None else frame).s - self.length

    def d_t(self, points: ArrayLike) -> FloatArray:
        """d_t = r_t(s) - |p - c(s)|, the in-section margin of eq. Vti [m], (M,)."""
        return self.project(points).d_t

    def grad_d_t(self, points: ArrayLike) -> FloatArray:
        """Gradient of d_t with respect to p (``tube.projection3d``), (M, 3) [-]."""
        return self.project(points).grad_d_t

    def tables(self) -> TubeTables3D:
        """The foot-point search as data (``tube.tables3d``), for the compiled kernels
        (METHODS.md 4.6); built on first use, then kept. TubeError for a profile without
        a table."""
        if self._tables is None:
            self._tables = TubeTables3D(self._projector.table())
        return self._tables

    def __getstate__(self) -> dict[str, object]:
        """Pickled without its tables (rebuilt on use)."""
        return {**self.__dict__, "_tables": None}

    # -- the boundary ---------------------------------------------------------------------
    def boundary_distance(self, points: ArrayLike, frame: Frame3D | None = None) -> FloatArray:
        """Signed Euclidean distance to the wall [m], (M,): > 0 inside, < 0 outside the
        extended tube (``tube.walls3d``). frame: ``project(points)``, if at hand."""
        pts = _points(points)
        f = self._projector.frames(pts) if frame is None else frame
        if len(f.s) != len(pts):
            raise TubeError(f"frame has {len(f.s)} rows for {len(pts)} points")
        return self.walls.distance(pts, f.s, f.d_t)

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Inside with at least ``margin`` [m] of true clearance, and 0 <= s <= L; (M,)."""
        pts = _points(points)
        f = self._projector.frames(pts)
        dist = self.walls.distance(pts, f.s, f.d_t)
        return (dist >= margin) & (f.s >= 0.0) & (f.s <= self.length)

    # -- the modified safety radius -------------------------------------------------------
    def modified_safety_radius(self, r_s: float) -> float:
        """r_s' for safety radius r_s [m] (``tube.safety_radius3d``), cached."""
        if not (isinstance(r_s, int | float) and math.isfinite(r_s) and r_s > 0):
            raise TubeError(f"safety radius r_s must be a finite number > 0, got {r_s!r}")
        key = float(r_s)
        if key not in self._rs_cache:
            self._rs_cache[key] = safety_radius3d.modified_safety_radius(self, key)
        return self._rs_cache[key]

    def check_radii(self, r_s: float, r_a: float) -> float:
        """r_s' for r_s [m]; TubeError unless r_s' < r_a [m] (sigma_t of eq. Vti needs it)."""
        r_s_prime = self.modified_safety_radius(r_s)
        if not (isinstance(r_a, int | float) and math.isfinite(r_a) and r_s_prime < r_a):
            raise TubeError(
                f"tube {self.name!r}: the modified safety radius r_s' = {r_s_prime:.9g} m "
                f"(r_s = {r_s} m) is not below the avoidance radius r_a = {r_a} m"
            )
        return r_s_prime

    # -- drawing --------------------------------------------------------------------------
    def point_at(self, s: ArrayLike, offset: ArrayLike) -> FloatArray:
        """c(s) + a n1(s) + b n2(s) for arc lengths s (M,) and offsets (a, b) (M, 2) [m]."""
        s_arr = np.asarray(s, dtype=float).reshape(-1)
        off = np.asarray(offset, dtype=float).reshape(-1, 2)
        if len(off) == 1 and len(s_arr) != 1:
            off = np.repeat(off, len(s_arr), axis=0)
        if len(off) != len(s_arr) or not (np.isfinite(s_arr).all() and np.isfinite(off).all()):
            raise TubeError("point_at: s (M,) and offset (M, 2) must be finite and match")
        c, _, n1, n2, _ = self.curve.frame(s_arr)
        return c + off[:, :1] * n1 + off[:, 1:] * n2

    def surface(self, ds: float = 0.05, sides: int = 24) -> dict[str, FloatArray]:
        """Samples every ~ds [m] over [0, L]: "s" (N,), "center" (N, 3), "r_t" (N,) and
        "wall" (N, sides, 3), the section circles (for drawing)."""
        if not (math.isfinite(ds) and ds > 0 and isinstance(sides, int) and sides >= 3):
            raise TubeError(f"surface: need ds > 0 and sides >= 3, got {ds}, {sides}")
        s = np.linspace(0.0, self.length, max(2, int(math.ceil(self.length / ds)) + 1))
        c, _, n1, n2, _ = self.curve.frame(s)
        r = self.width.section(s)[1]
        phi = 2.0 * math.pi * np.arange(sides) / sides
        ring = np.cos(phi)[None, :, None] * n1[:, None] + np.sin(phi)[None, :, None] * n2[:, None]
        return {"s": s, "center": c, "r_t": r, "wall": c[:, None] + r[:, None, None] * ring}

    def __repr__(self) -> str:
        return f"Tube3D({self.name!r}, L = {self.length:.6g} m, {self.width!r})"
