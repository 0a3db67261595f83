"""The generating curve of a three-dimensional tube, c(s) in R^3, s in [0, L] its arc length.

The same representation as the plane curve (``tube.curve``, METHODS.md 2.1): C2 quintic
Hermite pieces in arc length matching c, the unit tangent and d2c/ds2 of the source at
knots about ``KNOT_SPACING`` apart, knot arc lengths by Gauss-Legendre quadrature, pieces
halved until every midpoint lies within ``MIDPOINT_TOL`` of the source; beyond [0, L] the
curve continues straight along its end tangents. Each piece also starts a frame: the
rotation-minimizing normal n1 at its first knot (``tube.rmf``), so that the frame at any
s is one double reflection from the knot below (METHODS.md 2.10).

Sources: a parametric function (``from_function``, ``helix``), waypoints through a natural
cubic spline with chord-length parameter (``from_waypoints``), or sampled points through
an interpolating or smoothing spline (``from_samples``), as in 2-D.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, make_splprep

from tube import rmf
from tube.curve import _GL_W, _GL_X, _REFINEMENTS, KNOT_SPACING, MIDPOINT_TOL, _quintic_rows
from tube.errors import TubeError
from tube.points import TRIPLES, as_points
from tube.tables import frozen
from tube.tables3d import CurveTable3D

FloatArray = NDArray[np.float64]
# A source curve: u (N,) -> c(u), dc/du, d2c/du2, each (N, 3).
Source3D = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]
ORIGIN = 54  # row of the table holding each piece's origin s_k


def _norm(v: FloatArray) -> FloatArray:
    return np.sqrt(np.sum(v * v, axis=-1))


def _chord_parameter(pts: FloatArray, what: str) -> FloatArray:
    """Cumulative chord length of the polyline ``pts`` [m]; consecutive duplicates rejected."""
    chord = _norm(np.diff(pts, axis=0))
    dup = np.flatnonzero(chord <= 1e-12 * max(1.0, float(np.abs(pts).max())))
    if dup.size:
        raise TubeError(f"{what}: points {dup[0]} and {dup[0] + 1} coincide at {pts[dup[0]]}")
    return np.concatenate(([0.0], np.cumsum(chord)))


def _gauss_length(source: Source3D, ua: FloatArray, ub: FloatArray) -> FloatArray:
    """Arc length of the source from ua to ub, per interval, by Gauss-Legendre [m]."""
    half = 0.5 * (ub - ua)
    u = (0.5 * (ua + ub))[:, None] + half[:, None] * _GL_X
    speed = _norm(source(u.ravel())[1]).reshape(u.shape)
    return half * (speed @ _GL_W)


def _table(coef: FloatArray, origin: FloatArray) -> FloatArray:
    """(55, N + 2): per piece 6 Horner levels x (c, c', c'' in x, y, z), tau^5 first, zeros
    above each degree; row ORIGIN the piece's origin s_k [m]. coef: ``_quintic_rows``'s
    (N + 2, 45) columns for three coordinates."""
    cols = coef.T
    table = np.zeros((6, 9, cols.shape[1]))
    table[:, 0:3] = cols[0:18].reshape(6, 3, -1)
    table[1:, 3:6] = cols[18:33].reshape(5, 3, -1)
    table[2:, 6:9] = cols[33:45].reshape(4, 3, -1)
    return np.vstack([table.reshape(54, -1), origin[None, :]])


class Curve3D:
    """Simple open space curve c(s), s in [0, L] [m], with straight end extensions.

    Build with ``from_function``, ``helix``, ``from_waypoints`` or ``from_samples``.
    ``dim`` is 3; ``description`` says where it came from.
    """

    dim = 3

    def __init__(self, source: Source3D, breaks: ArrayLike, description: str) -> None:
        self.description = description
        u_breaks = np.asarray(breaks, dtype=float)
        if u_breaks.ndim != 1 or len(u_breaks) < 2 or np.any(np.diff(u_breaks) <= 0):
            raise TubeError(f"{description}: parameter break points must increase")
        s, coef, c, t, self._source_breaks = self._fit(source, u_breaks)
        self.length = float(s[-1])  # L [m]
        self._knots = s
        ends = np.zeros((2, 45))  # c(end) + tau t_c(end): rows 0 (s < 0) and N + 1 (s > L)
        ends[:, 12:15], ends[:, 15:18], ends[:, 30:33] = t[[0, -1]], c[[0, -1]], t[[0, -1]]
        origin = np.concatenate(([0.0], s[:-1], [s[-1]]))
        self._table = _table(np.vstack([ends[:1], coef, ends[1:]]), origin)
        # The rotation-minimizing n1 at each piece's origin knot (tube.rmf), and the
        # tangent there: row 0 and row 1 start at knot 0, row N + 1 at knot N.
        rows = np.arange(1, len(s))
        _, d, _, w = self.evaluate_rows(rows, np.diff(s))
        t_end = (d / _norm(d.T)).T
        t_knot = np.vstack([t[:1], t_end])  # the tangent each piece ends with
        n1 = rmf.transport(w.T, t_knot, rmf.start_normal(t[0]))
        self._frame_t = np.ascontiguousarray(np.vstack([t[:1], t[:-1], t[-1:]]).T)
        self._frame_n = np.ascontiguousarray(np.vstack([n1[:1], n1[:-1], n1[-1:]]).T)

    @staticmethod
    def _fit(
        source: Source3D, u_breaks: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Knots s_k, quintic rows (N, 45), c and t_c at the knots, s of the source's breaks.

        ``tube.curve.Curve._fit`` in three coordinates: the same knots rule and refinement.
        """
        pieces = len(u_breaks) - 1
        grid = u_breaks[:-1, None] + np.diff(u_breaks)[:, None] * np.linspace(0, 1, 17)
        pts = source(grid.ravel())[0].reshape(pieces, 17, 3)
        n_sub = np.maximum(1, np.ceil(_norm(np.diff(pts, axis=1)).sum(axis=1) / KNOT_SPACING))
        n_sub = n_sub.astype(int)
        for _ in range(_REFINEMENTS):
            piece = np.repeat(np.arange(pieces), n_sub)
            first = np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
            frac = (np.arange(len(piece)) - first) / n_sub[piece]
            u = np.append(u_breaks[piece] + frac * np.diff(u_breaks)[piece], u_breaks[-1])
            c, c1, c2 = source(u)
            if not all(a.shape == (len(u), 3) for a in (c, c1, c2)):
                raise TubeError("curve: the source must return three (N, 3) arrays")
            if not np.all(np.isfinite(c) & np.isfinite(c1) & np.isfinite(c2)):
                raise TubeError("curve: the source is not finite everywhere")
            speed = _norm(c1)
            if speed.min() <= 1e-12 * max(1.0, float(speed.max())):
                k = int(np.argmin(speed))
                raise TubeError(f"curve: zero speed (a cusp) at {_where(c[k])}")
            h = _gauss_length(source, u[:-1], u[1:])
            s = np.concatenate(([0.0], np.cumsum(h)))
            tangent = c1 / speed[:, None]
            normal_acc = c2 - np.sum(c2 * tangent, axis=1)[:, None] * tangent
            coef = _quintic_rows(c, tangent, normal_acc / speed[:, None] ** 2, h)
            u_mid = 0.5 * (u[:-1] + u[1:])
            tau = _gauss_length(source, u[:-1], u_mid)
            mid = _table(coef, np.zeros(len(h)))
            err = _norm((_horner(mid, tau)[0] - source(u_mid)[0].T).T)
            bad = np.unique(piece[err > MIDPOINT_TOL + 8e-16 * float(np.abs(c).max())])
            if not bad.size:
                return s, coef, c, tangent, s[np.concatenate(([0], np.cumsum(n_sub)))]
            n_sub[bad] *= 2
        raise TubeError(f"curve: cannot represent the source to {MIDPOINT_TOL} m")

    # -- constructors ----------------------------------------------------------------
    @classmethod
    def from_function(
        cls,
        fn: Source3D,
        u_start: float,
        u_end: float,
        breaks: ArrayLike | None = None,
        description: str = "parametric space curve",
    ) -> Curve3D:
        """Curve u -> fn(u) for u in [u_start, u_end]; fn returns c, dc/du, d2c/du2 (N, 3).

        ``breaks``: interior parameters where d3c/du3 may jump (keeps the fit accurate).
        """
        if not (math.isfinite(u_start) and math.isfinite(u_end) and u_end > u_start):
            raise TubeError(f"{description}: need finite u_start < u_end, got {u_start}, {u_end}")
        inner = np.asarray([] if breaks is None else breaks, dtype=float)
        inner = inner[(inner > u_start) & (inner < u_end)]
        return cls(fn, np.unique(np.concatenate(([u_start, u_end], inner))), description)

    @classmethod
    def helix(
        cls, radius: float, rise: float, theta_end: float, theta_start: float = 0.0
    ) -> Curve3D:
        """c(theta) = (R cos theta, R sin theta, C theta), theta in [theta_start, theta_end];
        R = radius [m], C = rise per radian [m]."""
        values = (radius, rise, theta_end, theta_start)
        if not all(math.isfinite(v) for v in values) or radius <= 0:
            raise TubeError(f"helix: need finite R > 0, C and a theta range; got {values}")

        def fn(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            cos, sin = np.cos(u), np.sin(u)
            c = np.column_stack((radius * cos, radius * sin, rise * u))
            c1 = np.column_stack((-radius * sin, radius * cos, np.full(len(u), rise)))
            c2 = np.column_stack((-radius * cos, -radius * sin, np.zeros(len(u))))
            return c, c1, c2

        text = (
            f"helix (R cos t, R sin t, C t), R = {radius:g} m, C = {rise:g} m, "
            f"t in [{theta_start:g}, {theta_end:g}]"
        )
        return cls.from_function(fn, theta_start, theta_end, description=text)

    @classmethod
    def from_waypoints(cls, waypoints: ArrayLike) -> Curve3D:
        """Natural cubic spline through the waypoints (M, 3), chord-length parameter [m]."""
        pts = as_points(waypoints, "waypoints", minimum=2, wording=TRIPLES, dim=3)
        u = _chord_parameter(pts, "waypoints")
        spline = CubicSpline(u, pts, bc_type="natural")
        return cls(_spline_source(spline), u, f"natural cubic spline through {len(pts)} waypoints")

    @classmethod
    def from_samples(cls, samples: ArrayLike, smoothing: float = 0.0) -> Curve3D:
        """Cubic spline through sampled points (M, 3), chord-length parameter; ``smoothing``
        > 0 is scipy ``make_splprep``'s bound on the summed squared residuals [m^2]."""
        pts = as_points(samples, "samples", minimum=2, wording=TRIPLES, dim=3)
        u = _chord_parameter(pts, "samples")
        if not (math.isfinite(smoothing) and smoothing >= 0):
            raise TubeError(f"samples: smoothing must be >= 0, got {smoothing}")
        if smoothing == 0:
            spline = CubicSpline(u, pts, bc_type="natural")
            return cls(_spline_source(spline), u, f"cubic spline through {len(pts)} samples")
        if len(pts) < 4:
            raise TubeError(f"samples: a smoothing spline needs at least 4 points, got {len(pts)}")
        bspline, _ = make_splprep(pts.T, u=u, s=smoothing)
        text = f"smoothing spline (s = {smoothing:g} m^2) through {len(pts)} samples"
        return cls(_bspline_source(bspline), np.unique(bspline.t), text)

    # -- evaluation -------------------------------------------------------------------
    def rows(self, s: FloatArray) -> NDArray[np.intp]:
        """Piece of each s: 0 before the start, k for s_(k-1) <= s < s_k, N + 1 from L on."""
        return np.searchsorted(self._knots, s, "right")

    def evaluate_rows(
        self, rows: NDArray[np.intp], tau: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """c, c', c'' and the chord direction w = (c - c(s_k)) / tau of the given pieces at
        tau = s - s_k; each (3, M)."""
        return _horner(np.take(self._table, rows, axis=1), tau)

    def evaluate_t(
        self, s: FloatArray
    ) -> tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray]:
        """Pieces of s (M,) and c, c', c'', chord direction there ((3, M) each)."""
        k = self.rows(s)
        return (k, *self.evaluate_rows(k, s - self._table[ORIGIN, k]))

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """c(s), dc/ds, d2c/ds2 at arc lengths s (M,) [m]; each (M, 3)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        k = self.rows(s)
        c, d, dd, _ = self.evaluate_rows(k, s - self._table[ORIGIN, k])
        return c.T, d.T, dd.T

    def point(self, s: ArrayLike) -> FloatArray:
        """c(s), (M, 3) [m]."""
        return self.evaluate(s)[0]

    def frame_rows(
        self, rows: NDArray[np.intp], d: FloatArray, w: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """t, n1, n2 (each (3, M)) from the pieces' c' and chord directions (``evaluate_rows``)."""
        t = d / np.sqrt(np.sum(d * d, axis=0))
        n1 = rmf.reflect_twice(w, self._frame_t[:, rows], self._frame_n[:, rows], t)
        return t, n1, np.cross(t, n1, axis=0)

    def frame(
        self, s: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """c(s), unit tangent t_c, rotation-minimizing normals n1, n2 (each (M, 3)) and
        the curvature kappa >= 0 [1/m] at arc lengths s."""
        s = np.asarray(s, dtype=float).reshape(-1)
        k = self.rows(s)
        c, d, dd, w = self.evaluate_rows(k, s - self._table[ORIGIN, k])
        t, n1, n2 = self.frame_rows(k, d, w)
        return c.T, t.T, n1.T, n2.T, curvature(d, dd)

    def kappa(self, s: ArrayLike) -> FloatArray:
        """Curvature |c' x c''| / |c'|^3 at s [1/m], 0 beyond the ends."""
        _, d, dd = self.evaluate(s)
        return curvature(d.T, dd.T)

    def table(self) -> CurveTable3D:
        """The pieces, knots and piece frames as data (``tube.tables3d``; what
        ``evaluate_t`` and ``frame_rows`` read)."""
        return CurveTable3D(
            columns=frozen(self._table),
            knots=frozen(self._knots),
            frame_t=frozen(self._frame_t),
            frame_n=frozen(self._frame_n),
        )

    def breaks(self) -> FloatArray:
        """Arc lengths of the source's break points (spline knots), 0 and L included [m]."""
        return self._source_breaks.copy()

    def knots(self) -> FloatArray:
        """Arc lengths of the knots, 0 = s_0 < ... < s_N = L [m]."""
        return self._knots.copy()

    def __repr__(self) -> str:
        return f"Curve3D({self.description}, L = {self.length:.6g} m)"


def curvature(d: FloatArray, dd: FloatArray) -> FloatArray:
    """|c' x c''| / |c'|^3 of derivatives given as (3, M) arrays [1/m]."""
    cross = np.cross(d, dd, axis=0)
    speed = np.sqrt(np.sum(d * d, axis=0))
    return np.sqrt(np.sum(cross * cross, axis=0)) / speed**3


def _horner(
    columns: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """c, c', c'', chord direction of ``_table`` columns (55, M) at tau; each (3, M)."""
    coef = columns[:54].reshape(6, 9, -1)
    acc = coef[0] * tau
    for level in range(1, 5):
        acc += coef[level]
        if level < 4:
            acc *= tau
    w = acc[0:3].copy()  # c1 + tau (c2 + ...): the chord (c - c0) / tau, also at tau = 0
    acc *= tau
    acc += coef[5]
    return acc[0:3], acc[3:6], acc[6:9], w


def _where(p: FloatArray) -> str:
    return f"(x, y, z) = ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g})"


def _spline_source(spline: CubicSpline) -> Source3D:
    def fn(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return spline(u), spline(u, 1), spline(u, 2)

    return fn


def _bspline_source(bspline: Any) -> Source3D:
    def fn(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return bspline(u).T, bspline(u, 1).T, bspline(u, 2).T

    return fn
