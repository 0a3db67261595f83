"""The generating curve c(s), s in [0, L] its arc length (paper section II-B (i)).

Whatever its source, a curve is converted once into C2 quintic Hermite pieces in arc
length: at knots s_k the position c, the unit tangent dc/ds and d2c/ds2 of the source
curve are matched exactly, with s_k from 10-point Gauss-Legendre quadrature of |dc/du| on
the source parameter u. Knots include the source's own break points (spline knots), and
the build checks at every piece's midpoint that the interpolant stays within
``MIDPOINT_TOL`` of the source, halving pieces until it does. A projection on the curve
therefore returns the true arc length directly.

Sources: a parametric function (``from_function``, ``sine``), waypoints through a natural
cubic spline with chord-length parameter (``from_waypoints``), or a sampled polyline
through an interpolating or smoothing cubic spline (``from_samples``).

Beyond [0, L] the curve continues straight along its end tangents (two extra linear pieces,
so kappa = 0 there): queries past the ends see the end cross sections extended.
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, make_splprep

from tube.errors import TubeError
from tube.points import PAIRS, as_points
from tube.tables import CurveTable, frozen

FloatArray = NDArray[np.float64]
# A source curve: u (N,) -> c(u), dc/du, d2c/du2, each (N, 2).
Source = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]
# Its speed |dc/du| alone, u (N,) -> (N,): np.hypot of the source's dc/du, the same bits.
Speed = Callable[[FloatArray], FloatArray]

KNOT_SPACING = 0.1  # target arc length between knots [m]
MIDPOINT_TOL = 1e-10  # largest allowed interpolant-to-source distance at a piece midpoint [m]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_REFINEMENTS = 6


COMPILED_POINTS = 1 << 17  # from this many points on, eval and frame run compiled (numba)


@functools.cache
def _kernel_module() -> Any:
    """``tube.curve_kernel`` if numba can be imported, else None."""
    try:
        from tube import curve_kernel
    except ImportError:  # no numba: the numpy path
        return None
    return curve_kernel


def _compiled(points: int) -> Any:
    """The compiled evaluation for a batch of this many points, or None (numpy then)."""
    return _kernel_module() if points >= COMPILED_POINTS else None


def _chord_parameter(pts: FloatArray, what: str) -> FloatArray:
    """Cumulative chord length of the polyline ``pts`` [m]; consecutive duplicates rejected."""
    chord = np.hypot(*np.diff(pts, axis=0).T)
    dup = np.flatnonzero(chord <= 1e-12 * max(1.0, float(np.abs(pts).max())))
    if dup.size:
        raise TubeError(f"{what}: points {dup[0]} and {dup[0] + 1} coincide at {pts[dup[0]]}")
    return np.concatenate(([0.0], np.cumsum(chord)))


def _speed_of(source: Source) -> Speed:
    """|dc/du| of a source from its full evaluation."""
    return lambda u: np.hypot(*source(u)[1].T)


def _gauss_length(speed_fn: Speed, ua: FloatArray, ub: FloatArray) -> FloatArray:
    """Arc length of the source from ua to ub, per interval, by Gauss-Legendre [m]."""
    half = 0.5 * (ub - ua)
    u = (0.5 * (ua + ub))[:, None] + half[:, None] * _GL_X
    speed = speed_fn(u.ravel()).reshape(u.shape)
    return half * (speed @ _GL_W)


def _quintic_rows(p: FloatArray, v: FloatArray, a: FloatArray, h: FloatArray) -> FloatArray:
    """Hermite quintic per piece matching (p, v, a) at both ends; (N, 30) in Horner order.

    Columns: position x5 y5 x4 y4 ... x0 y0, first derivative dx4 dy4 ... dx0 dy0, second
    derivative ddx3 ddy3 ... ddx0 ddy0 (coefficients of tau = s - s_k).
    """
    hh = h[:, None]
    p0, p1, v0, v1, a0, a1 = p[:-1], p[1:], v[:-1], v[1:], a[:-1], a[1:]
    d0 = p1 - p0 - v0 * hh - 0.5 * a0 * hh**2
    d1 = v1 - v0 - a0 * hh
    d2 = a1 - a0
    c = [
        p0,
        v0,
        0.5 * a0,
        (20 * d0 - 8 * d1 * hh + d2 * hh**2) / (2 * hh**3),
        (-30 * d0 + 14 * d1 * hh - 2 * d2 * hh**2) / (2 * hh**4),
        (12 * d0 - 6 * d1 * hh + d2 * hh**2) / (2 * hh**5),
    ]
    pos = [c[j] for j in range(5, -1, -1)]
    der = [j * c[j] for j in range(5, 0, -1)]
    acc = [j * (j - 1) * c[j] for j in range(5, 1, -1)]
    return np.hstack(pos + der + acc)


def horner(coef: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, first and second derivative, each (2, M), of columns ``coef`` (30, M) at tau."""
    p = coef[0:2] * tau + coef[2:4]
    for j in range(4, 12, 2):
        p = p * tau + coef[j : j + 2]
    d = coef[12:14] * tau + coef[14:16]
    for j in range(16, 22, 2):
        d = d * tau + coef[j : j + 2]
    dd = coef[22:24] * tau + coef[24:26]
    for j in range(26, 30, 2):
        dd = dd * tau + coef[j : j + 2]
    return p, d, dd


class Curve:
    """Simple open generating curve c(s), s in [0, L] [m], with straight end extensions.

    Build with ``from_function``, ``sine``, ``from_waypoints`` or ``from_samples``.
    ``description`` says where it came from.
    """

    def __init__(
        self, source: Source, breaks: ArrayLike, description: str, speed: Speed | None = None
    ) -> None:
        """``speed``: the source's |dc/du| alone (bit for bit np.hypot of its dc/du), for the
        Gauss-Legendre lengths; None: from ``source``."""
        self.description = description
        u_breaks = np.asarray(breaks, dtype=float)
        if u_breaks.ndim != 1 or len(u_breaks) < 2 or np.any(np.diff(u_breaks) <= 0):
            raise TubeError(f"{description}: parameter break points must increase")
        speed_fn = _speed_of(source) if speed is None else speed
        s, coef, c, t, self._source_breaks = self._fit(source, speed_fn, u_breaks)
        self.length = float(s[-1])  # L [m]
        self._breaks = s
        # Extension pieces: row 0 for s < 0 (origin 0), row N + 1 for s > L (origin L):
        # c(end) + tau t_c(end), in the column layout of _quintic_rows.
        ends = np.zeros((2, 30))
        ends[:, 8:10], ends[:, 10:12], ends[:, 20:22] = t[[0, -1]], c[[0, -1]], t[[0, -1]]
        self._coef = np.vstack([ends[:1], coef, ends[1:]])
        self._columns = np.ascontiguousarray(self._coef.T)  # (30, N + 2), for numpy gathers
        self.origin = np.concatenate(([0.0], s[:-1], [s[-1]]))
        # Piece lookup in O(1): bins no longer than the shortest piece, then at most
        # ``_passes`` steps up; equal to searchsorted(s_k, s, "right").
        n_bins = int(min(np.ceil(self.length / np.diff(s).min()), 8 * len(s)))
        self._bin_scale = n_bins / self.length
        bin_start = np.arange(n_bins) / self._bin_scale
        self._bin_row = np.searchsorted(s, bin_start, side="right")
        self._last_bin = float(n_bins - 1)
        last = np.searchsorted(s, np.append(bin_start[1:], np.inf), side="left")
        self._passes = int(np.max(last - self._bin_row)) + 1
        self._upper = np.append(s, np.inf)  # upper end of each row's interval
        self.breaks_py: list[float] = s.tolist()

    def row_table(self) -> FloatArray:
        """The rows of ``rows_py`` as one (N + 2, 33) array: lo, hi, origin, 30 coefficients."""
        lo = np.concatenate(([-math.inf], self._breaks))
        hi = np.concatenate((self._breaks, [math.inf]))
        return np.column_stack([lo, hi, self.origin, self._coef])

    def table(self) -> CurveTable:
        """The pieces and their lookup as data (``tube.tables``; what ``rows`` reads)."""
        return CurveTable(
            rows=frozen(self.row_table()),
            bin_row=frozen(self._bin_row, np.intp),
            bin_scale=float(self._bin_scale),
            last_bin=float(self._last_bin),
            passes=int(self._passes),
        )

    @functools.cached_property
    def rows_py(self) -> list[tuple[float, ...]]:
        """The pieces as Python floats, for the scalar (per-robot) path: per row (lo, hi,
        origin, 30 coefficients); row k holds lo <= s < hi. Built on first use (at 10^5
        robots the list holds ~10^7 floats, which a compiled run never reads)."""
        return [tuple(row) for row in self.row_table().tolist()]

    @staticmethod
    def _fit(
        source: Source, speed_fn: Speed, u_breaks: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Knots s_k, quintic rows, c and t_c at the knots, and s of the source's breaks.

        Pieces are halved until every midpoint is within MIDPOINT_TOL of the source (plus
        the rounding of the coordinates' magnitude).
        """
        pieces = len(u_breaks) - 1
        grid = u_breaks[:-1, None] + np.diff(u_breaks)[:, None] * np.linspace(0, 1, 17)
        chords = np.hypot(*np.diff(source(grid.ravel())[0].reshape(pieces, 17, 2), axis=1).T)
        n_sub = np.maximum(1, np.ceil(chords.sum(axis=0) / KNOT_SPACING)).astype(int)
        for _ in range(_REFINEMENTS):
            piece = np.repeat(np.arange(pieces), n_sub)
            first = np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
            frac = (np.arange(len(piece)) - first) / n_sub[piece]
            u = np.append(u_breaks[piece] + frac * np.diff(u_breaks)[piece], u_breaks[-1])
            c, c1, c2 = source(u)
            speed = np.hypot(*c1.T)
            if not np.all(np.isfinite(c) & np.isfinite(c1) & np.isfinite(c2)):
                raise TubeError("curve: the source is not finite everywhere")
            if speed.min() <= 1e-12 * max(1.0, float(speed.max())):
                k = int(np.argmin(speed))
                raise TubeError(f"curve: zero speed (a cusp) at ({c[k, 0]:.6g}, {c[k, 1]:.6g})")
            h = _gauss_length(speed_fn, u[:-1], u[1:])
            s = np.concatenate(([0.0], np.cumsum(h)))
            tangent = c1 / speed[:, None]
            normal_acc = c2 - np.sum(c2 * tangent, axis=1)[:, None] * tangent
            coef = _quintic_rows(c, tangent, normal_acc / speed[:, None] ** 2, h)
            u_mid = 0.5 * (u[:-1] + u[1:])
            tau = _gauss_length(speed_fn, u[:-1], u_mid)
            err = np.hypot(*(horner(coef.T, tau)[0] - source(u_mid)[0].T))
            bad = np.unique(piece[err > MIDPOINT_TOL + 8e-16 * float(np.abs(c).max())])
            if not bad.size:
                return s, coef, c, tangent, s[np.concatenate(([0], np.cumsum(n_sub)))]
            n_sub[bad] *= 2
        raise TubeError(f"curve: cannot represent the source to {MIDPOINT_TOL} m")

    # -- constructors ----------------------------------------------------------------
    @classmethod
    def from_function(
        cls,
        fn: Source,
        u_start: float,
        u_end: float,
        breaks: ArrayLike | None = None,
        description: str = "parametric curve",
        speed: Speed | None = None,
    ) -> Curve:
        """Curve u -> fn(u) for u in [u_start, u_end]; fn returns c, dc/du, d2c/du2 (N, 2).

        ``breaks``: interior parameters where d3c/du3 may jump (keeps the fit accurate).
        ``speed``: |dc/du| alone, the same bits as np.hypot of fn's dc/du (None: from fn).
        """
        if not (math.isfinite(u_start) and math.isfinite(u_end) and u_end > u_start):
            raise TubeError(f"{description}: need finite u_start < u_end, got {u_start}, {u_end}")
        inner = np.asarray([] if breaks is None else breaks, dtype=float)
        inner = inner[(inner > u_start) & (inner < u_end)]
        u_breaks = np.unique(np.concatenate(([u_start, u_end], inner)))
        return cls(fn, u_breaks, description, speed)

    @classmethod
    def sine(cls, amplitude: float, period: float, x_end: float, x_start: float = 0.0) -> Curve:
        """y = A sin(2 pi x / P) for x in [x_start, x_end] [m]."""
        values = (amplitude, period, x_end, x_start)
        if not all(math.isfinite(v) for v in values) or period <= 0:
            raise TubeError(f"sine curve: need finite A, P > 0, x range; got {values}")
        w = 2.0 * math.pi / period

        def fn(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            sin, cos = np.sin(w * x), np.cos(w * x)
            c, c1, c2 = np.empty((len(x), 2)), np.empty((len(x), 2)), np.empty((len(x), 2))
            c[:, 0], c[:, 1] = x, amplitude * sin  # column_stack's values, without its copies
            c1[:, 0], c1[:, 1] = 1.0, amplitude * w * cos
            c2[:, 0], c2[:, 1] = 0.0, -amplitude * w * w * sin
            return c, c1, c2

        def speed(x: FloatArray) -> FloatArray:  # np.hypot(*c1.T) of fn: the same bits
            return np.hypot(1.0, amplitude * w * np.cos(w * x))

        text = f"sine y = {amplitude:g} sin(2 pi x / {period:g}), x in [{x_start:g}, {x_end:g}]"
        return cls.from_function(fn, x_start, x_end, description=text, speed=speed)

    @classmethod
    def from_waypoints(cls, waypoints: ArrayLike) -> Curve:
        """Natural cubic spline through the waypoints, chord-length parameter [m].

        This is scipy's ``CubicSpline(u, waypoints, bc_type="natural")`` exactly.
        """
        pts = as_points(waypoints, "waypoints", minimum=2, wording=PAIRS)
        u = _chord_parameter(pts, "waypoints")
        spline = CubicSpline(u, pts, bc_type="natural")
        return cls(_spline_source(spline), u, f"natural cubic spline through {len(pts)} waypoints")

    @classmethod
    def from_samples(cls, samples: ArrayLike, smoothing: float = 0.0) -> Curve:
        """Cubic spline through a sampled polyline, chord-length parameter.

        ``smoothing`` = 0 interpolates (a natural cubic spline, as ``from_waypoints``);
        > 0 is scipy ``make_splprep``'s bound on the summed squared residuals [m^2].
        """
        pts = as_points(samples, "samples", minimum=2, wording=PAIRS)
        u = _chord_parameter(pts, "samples")
        if not (math.isfinite(smoothing) and smoothing >= 0):
            raise TubeError(f"samples: smoothing must be >= 0, got {smoothing}")
        if smoothing == 0:
            spline = CubicSpline(u, pts, bc_type="natural")
            return cls(_spline_source(spline), u, f"cubic spline through {len(pts)} samples")
        if len(pts) < 4:
            raise TubeError(f"samples: a smoothing spline needs at least 4 points, got {len(pts)}")
        bspline, _ = make_splprep(pts.T, u=u, s=smoothing)
        knots = np.unique(bspline.t)
        text = f"smoothing spline (s = {smoothing:g} m^2) through {len(pts)} samples"
        return cls(_bspline_source(bspline), knots, text)

    # -- evaluation -------------------------------------------------------------------
    def rows(self, s: FloatArray) -> NDArray[np.intp]:
        """Piece index of each s: 0 before the start, k for s_(k-1) <= s < s_k, N + 1 past L."""
        b = np.minimum(np.maximum(s * self._bin_scale, 0.0), self._last_bin).astype(np.intp)
        row = self._bin_row[b]
        for _ in range(self._passes):
            row += s >= self._upper[row]
        return np.where(s < 0.0, 0, row)

    def eval_t(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """c(s), dc/ds, d2c/ds2 at arc lengths s (M,) [m]; each (2, M) (x row, y row)."""
        k = self.rows(s)
        return horner(self.columns(k), s - self.origin[k])

    def columns(self, rows: NDArray[np.intp]) -> FloatArray:
        """Coefficients of the given rows, (30, M), for ``horner``."""
        return np.take(self._columns, rows, axis=1)

    def eval(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """c(s), dc/ds, d2c/ds2 at arc lengths s (M,) [m]; each (M, 2)."""
        s_arr = np.asarray(s, dtype=float).reshape(-1)
        kernel = _compiled(len(s_arr))
        if kernel is not None:  # the same bits (tube.curve_kernel)
            return kernel.evaluate(
                np.ascontiguousarray(s_arr), self._breaks, self.origin, self._coef
            )
        p, d, dd = self.eval_t(s_arr)
        return p.T, d.T, dd.T

    def eval_one(self, s: float) -> tuple[float, float, float, float, float, float]:
        """(x, y, dx/ds, dy/ds, d2x/ds2, d2y/ds2) at one arc length s [m]; plain floats."""
        row = self.rows_py[bisect_right(self.breaks_py, s)]
        t = s - row[2]
        px, py, dx, dy, ddx, ddy = row[3], row[4], row[15], row[16], row[25], row[26]
        for j in range(5, 15, 2):
            px, py = px * t + row[j], py * t + row[j + 1]
        for j in range(17, 25, 2):
            dx, dy = dx * t + row[j], dy * t + row[j + 1]
        for j in range(27, 33, 2):
            ddx, ddy = ddx * t + row[j], ddy * t + row[j + 1]
        return px, py, dx, dy, ddx, ddy

    def point(self, s: ArrayLike) -> FloatArray:
        """c(s), (M, 2) [m]."""
        return self.eval(s)[0]

    def frame(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """c(s), unit tangent t_c, left normal n_c (each (M, 2)) and signed curvature [1/m]."""
        s_arr = np.asarray(s, dtype=float).reshape(-1)
        kernel = _compiled(len(s_arr))
        if kernel is not None:  # the same bits (tube.curve_kernel)
            return kernel.frame(np.ascontiguousarray(s_arr), self._breaks, self.origin, self._coef)
        p, d, dd = self.eval(s_arr)
        speed = np.hypot(d[:, 0], d[:, 1])
        t = d / speed[:, None]
        kappa = (d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / speed**3
        return p, t, np.column_stack((-t[:, 1], t[:, 0])), kappa

    def kappa(self, s: ArrayLike) -> FloatArray:
        """Signed curvature at s [1/m]: > 0 where the curve turns left, 0 beyond the ends."""
        return self.frame(s)[3]

    def breaks(self) -> FloatArray:
        """Arc lengths of the source's break points (spline knots), 0 and L included [m]."""
        return self._source_breaks.copy()

    def knots(self) -> FloatArray:
        """Arc lengths of the knots, 0 = s_0 < ... < s_N = L [m]."""
        return self._breaks.copy()

    def __repr__(self) -> str:
        return f"Curve({self.description}, L = {self.length:.6g} m)"


def _spline_source(spline: CubicSpline) -> Source:
    def fn(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return spline(u), spline(u, 1), spline(u, 2)

    return fn


def _bspline_source(bspline: Any) -> Source:
    def fn(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return bspline(u).T, bspline(u, 1).T, bspline(u, 2).T

    return fn
