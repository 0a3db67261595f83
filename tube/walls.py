"""The tube boundary (paper: the boundary of T_V): walls w(s) = c(s) + lam(s) n_c(s).

Two walls, lam = lam_min (right) and lam = lam_max (left), each continued straight beyond
the ends with the end cross sections. A wall is sampled every WALL_DS of arc length, at
the curve's and the profile's break points, and on both sides of 0 and L (where |w'| jumps),
with exact w and w' = (1 - kappa lam) t_c + lam' n_c; between samples it is the cubic Hermite
through them (error ~ WALL_DS^4 |w''''| / 384, < 1e-9 m on the presets), and its outermost
pieces, straight, extend without end.

Distance (``distance``, any point): the WALL_K nearest samples (KD-tree) each give their
two adjacent pieces; clamped Newton minimizes |p - w| on each; the smallest is the true
Euclidean distance. Its sign says on which side of that wall point p lies (+ toward the
tube's interior).

Distance from a foot point (``distance_near``, a point p in its cross section s): Newton on
each wall's parameter from s, across pieces, stopping below NEAR_TOL (the last step applied
by Taylor). The result is *certified* when it must be the global minimum:

- The ball around p of radius d* (the true distance) lies inside the tube, so the segment
  from p to the nearest wall point w(s*) crosses sections continuously, with
  |ds/dl| <= (G + kappa_max |s - s*|) / c_min along it (G = max |lam'| / |w'|, the wall's
  tilt against the section; c_min = min 1 - kappa lam). Hence |s* - s| <= window =
  (G / kappa_max) (exp(kappa_max d / c_min) - 1) for any d >= d*, plus NEAR_SLACK for the
  cubic pieces. For a constant width (G = 0) the nearest wall point is the section's end.
- Per wall, Newton's minimum is the only one in the window if its distance function is
  convex there: |w - p| K < 1, with |w - p| <= dist + 2 max|w'| window and K the max of
  |w''| / |w'|^2 over the wall's pieces in the window (infinite at a corner, where w'
  turns between pieces); or that wall is too far: its distance at s minus
  max|w'| window is not below the best. (G = 0 needs no convexity: the minimum is at s
  up to the pieces' error.)
- Where a straight end extension comes back near another part of the tube, a point may
  lie in two cross sections: pieces within 3 reach of such places, and the outermost
  pieces, are never certified.

On the presets, all inside points within [0, L] are certified except about a third of
tello-lab's (central points of its tight bends, where the bound is loose); the others take
``distance``. ``Tube.boundary_distance`` does the dispatch. ``table`` and ``search_table``
give both searches' data to compiled code (``tube.tables``; METHODS.md 2.5).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve import Curve
from tube.tables import WallSearchTable, WallTable, frozen
from tube.width import Width

FloatArray = NDArray[np.float64]

WALL_DS = 0.025  # sample spacing along the curve [m]
WALL_K = 2  # nearest samples whose pieces are searched
_NEWTON_ITER = 12
_NEWTON_TOL = 1e-10  # ... until no tau step is this large (tau is ~WALL_DS of arc)
NEAR_ITER = 8  # Newton iterations of distance_near
NEAR_TOL = 1e-7  # ... which stops below this step [m] (the last one applied by Taylor)
NEAR_STEP = 1.0  # largest step [m]
NEAR_SLACK = WALL_DS  # room for the cubic pieces' error in the certificate's window [m]
NEAR_LEVELS = 16  # window radii NEAR_SLACK 2^j of the local convexity bound, to ~800 m
_FAR = 1e30  # the distance of a wall whose search did not converge [m]
NEAR_ROW = 9  # a piece of the near table: b3x b3y b2x b2y b1x b1y b0x b0y, s_j


def _range_max(values: FloatArray, first: NDArray[np.intp], last: NDArray[np.intp]) -> FloatArray:
    """max(values[first : last + 1]) for each pair (first <= last), by a sparse table."""
    table = [values]
    while 2 ** len(table) <= len(values):
        prev, half = table[-1], 2 ** (len(table) - 1)
        table.append(np.concatenate([np.maximum(prev[:-half], prev[half:]), prev[-half:]]))
    span = last - first + 1
    q = np.frexp(span)[1] - 1  # floor(log2(span))
    rows = np.array(table)
    return np.maximum(rows[q, first], rows[q, last - (1 << q) + 1])


def _bends(a3: FloatArray, a2: FloatArray, a1: FloatArray, h: FloatArray, n: int) -> FloatArray:
    """K >= |w''| / |w'|^2 [1/m] over each cubic piece (2, 2K coefficients, lengths h [m]);
    inf on both sides of a corner (w' turns between pieces: at 0 or L if lam' != 0 there).
    The first n pieces are one wall, the others the other."""
    acc = np.maximum(np.hypot(*(2.0 * a2)), np.hypot(*(6.0 * a3 + 2.0 * a2))) / (h * h)
    slow = np.minimum(np.hypot(*a1), np.hypot(*(3.0 * a3 + 2.0 * a2 + a1))) / h
    slow -= 0.5 * h * acc  # |w'| >= this over the piece
    bend = np.where(slow > 0.0, acc / np.maximum(slow, 1e-300) ** 2, np.inf)
    u, v = (3.0 * a3 + 2.0 * a2 + a1)[:, :-1], a1[:, 1:]  # w' at a piece's end, the next start
    cross, dot = u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]
    turn = (np.abs(cross) > 1e-9 * np.hypot(*u) * np.hypot(*v)) | (dot <= 0.0)
    turn[n - 1] = False  # the two walls' tables meet there
    corner = np.flatnonzero(turn)
    bend[corner] = bend[corner + 1] = np.inf
    return bend


COMPILED_PIECES = 1 << 17  # from this many pieces on, the near table is filled compiled


@functools.cache
def _kernel_module() -> Any:
    """``tube.walls_kernel`` if numba can be imported, else None."""
    try:
        from tube import walls_kernel
    except ImportError:  # no numba: the numpy path
        return None
    return walls_kernel


def _compiled_near(pieces: int) -> Any:
    """The compiled near table for this many pieces, or None (numpy then)."""
    return _kernel_module() if pieces >= COMPILED_PIECES else None


def _near_table(
    pieces: FloatArray, h: FloatArray, s: FloatArray, both: NDArray[np.intp]
) -> FloatArray:
    """The table of ``distance_near`` for the pieces ``both``: (NEAR_ROW, 2K), per piece
    the cubic in u = s - s_j [m], b3 b2 b1 b0 (u^3 first; x, y each), then its start s_j
    [m]; the transpose of a (2K, NEAR_ROW) array, whose rows ``distance_near`` gathers."""
    rows = np.ascontiguousarray(pieces[both].T)  # (8, 2K): a3x a3y ... a0x a0y
    a3, a2, a1, a0 = (rows[2 * i : 2 * i + 2] for i in range(4))
    hb = h[both]
    b3, b2, b1 = a3 / hb**3, a2 / hb**2, a1 / hb  # in u = s - s_j [m] instead of tau
    table = np.empty((len(both), NEAR_ROW))  # a piece's entries in one row: fast gathers
    for level, part in enumerate((b3, b2, b1, a0)):
        table[:, 2 * level : 2 * level + 2] = part.T
    table[:, 8] = s[both]
    return table.T  # (NEAR_ROW, 2K), a view of the rows, as ``walls_kernel.near_table``


def _horner(b: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """w, w' and w'' of the cubics b (4 levels b3 b2 b1 b0, then any shape) at u [m], in the
    operations and order of the compiled search (``controllers.compiled.walls``)."""
    w = b[0] * u
    w += b[1]
    w *= u
    w += b[2]
    w *= u
    w += b[3]
    d = (3.0 * b[0]) * u
    d += 2.0 * b[1]
    d *= u
    d += b[2]
    dd = (6.0 * b[0]) * u
    dd += 2.0 * b[1]
    return w, d, dd


class Walls:
    """Both walls of a tube, sampled over s in [-extend, L + extend] [m]."""

    def __init__(self, curve: Curve, width: Width, extend: float) -> None:
        length = curve.length
        n = int(np.ceil((length + 2 * extend) / WALL_DS))
        s = np.linspace(-extend, length + extend, n + 1)
        s = np.union1d(np.union1d(s, width.knots()), curve.breaks())
        # Both one-sided samples at 0 and L, where the wall meets its straight extension
        # (the speed |w'| jumps there, and w' itself if lam' != 0 at an end).
        ends = [-1e-300, 0.0, np.nextafter(length, -np.inf), np.nextafter(length, np.inf)]
        s = np.union1d(s[(s != 0.0) & (s != length)], ends)
        p, t, nrm, kappa = curve.frame(s)
        lo, hi, dlo, dhi = width.bounds(s)
        pts, der = [], []
        for lam, dlam in ((lo, dlo), (hi, dhi)):
            pts.append(p + lam[:, None] * nrm)
            der.append((1.0 - kappa * lam)[:, None] * t + dlam[:, None] * nrm)
        self.s = np.concatenate([s, s])
        self.side = np.repeat([-1.0, 1.0], len(s))  # -1: lam_min wall, +1: lam_max wall
        self.points = np.vstack(pts)
        w, dw = self.points, np.vstack(der)
        h = np.diff(self.s)[:, None]
        # Cubic Hermite of piece j (samples j, j + 1), tau in [0, 1]: a3 tau^3 + ... + a0.
        kernel = _compiled_near(len(h))
        if kernel is not None:  # the same pieces, in one compiled pass (tube.walls_kernel)
            self._pieces = kernel.hermite_pieces(w, dw, h[:, 0])
        else:
            a1 = h * dw[:-1]
            a2 = 3.0 * (w[1:] - w[:-1]) - h * (2.0 * dw[:-1] + dw[1:])
            a3 = 2.0 * (w[:-1] - w[1:]) + h * (dw[:-1] + dw[1:])
            self._pieces = np.hstack([a3, a2, a1, w[:-1]])  # (N - 1, 8)
        m = len(s)
        # The pieces either side of each sample (-1: none). No piece joins the two walls;
        # a one-sided pair at 0 or L spans no length, so both of its samples share the
        # pieces either side of the pair.
        n_pieces = len(self._pieces)
        left, right = np.arange(-1, n_pieces), np.arange(n_pieces + 1)
        right[[m - 1, 2 * m - 1]], left[m] = -1, -1
        empty = np.flatnonzero(h[:, 0] < 1e-12)
        for k in empty:
            left[k + 1] = left[k]
        for k in empty[::-1]:
            right[k] = right[k + 1]
        self._sides = np.column_stack((left, right))
        # tau range per piece: the outermost pieces of each wall extend without end.
        self._lo = np.zeros(n_pieces)
        self._hi = np.ones(n_pieces)
        self._lo[[0, m]] = -np.inf
        self._hi[[m - 2, 2 * m - 2]] = np.inf
        self._build_near(p, h[:, 0], kappa, dw, lo, hi, dlo, dhi, length)

    def _build_near(
        self,
        p: FloatArray,
        h: FloatArray,
        kappa: FloatArray,
        dw: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        dlo: FloatArray,
        dhi: FloatArray,
        length: float,
    ) -> None:
        """Tables of ``distance_near``: the non-empty pieces of both walls in Horner form,
        which of them are clean, and the constants of its certificate (module docstring)."""
        m = len(p)
        full = np.flatnonzero(h[: m - 1] >= 1e-12)  # non-empty pieces of the lam_min wall
        both = np.concatenate([full, full + m])  # ... and the same pieces of the lam_max wall
        self._near_start = self.s[full[1:]]  # piece k: start_k <= s < start_(k+1), ends open
        self._near_wall = np.array([[0], [len(full)]])  # column offset of each wall
        kernel = _compiled_near(len(both))
        if kernel is not None:  # the same table, in one compiled pass (tube.walls_kernel)
            self._near_table = kernel.near_table(self._pieces, h, self.s, both)
        else:
            self._near_table = _near_table(self._pieces, h, self.s, both)
        s, reach = self.s[:m], float(np.abs(np.concatenate([lo, hi])).max())
        self._near_clean = ~self._end_conflicts(p, s, s[full], s[full + 1], reach, length)
        # Certificate constants: G = max |lam'| / |w'| (sin of the wall's tilt against the
        # section), the largest |kappa|, the smallest 1 - kappa lam, the largest |w'|, and
        # K = |w''| / |w'|^2 per piece, maxed over the pieces within NEAR_SLACK 2^j of each
        # piece (the last level: the whole wall), so that a point reads it for its window.
        speed = np.hypot(dw[:, 0], dw[:, 1])
        self._tilt = float(np.max(np.abs(np.concatenate([dlo, dhi])) / speed))
        self._kappa_max = float(np.max(np.abs(kappa)))
        self._stretch_min = float(min(np.min(1.0 - kappa * lo), np.min(1.0 - kappa * hi)))
        self._speed_max = float(speed.max()) * (1.0 + 1e-6)
        self._bend_radii = NEAR_SLACK * 2.0 ** np.arange(NEAR_LEVELS)
        if self._tilt == 0.0:  # constant width: no convexity bound needed
            self._bend_levels = np.zeros(0)
            return
        rows = np.ascontiguousarray(self._pieces[both].T)  # (8, 2K): a3x a3y ... a0x a0y
        a3, a2, a1 = (rows[2 * i : 2 * i + 2] for i in range(3))
        bend, n = _bends(a3, a2, a1, h[both], len(full)), len(full)
        lo_s, hi_s = s[full], s[full + 1]
        table = np.empty((NEAR_LEVELS + 1, 2 * n))
        for j, r in enumerate(self._bend_radii):
            first = np.searchsorted(hi_s, lo_s - r, "left")
            last = np.searchsorted(lo_s, hi_s + r, "right") - 1
            for wall in (slice(0, n), slice(n, 2 * n)):
                table[j, wall] = _range_max(bend[wall], first, last)
        table[-1] = np.repeat([bend[:n].max(), bend[n:].max()], n)
        self._bend_levels = table.ravel()  # level j, column c at j 2K + c

    def table(self) -> WallTable:
        """``distance_near``'s tables and constants as data (``tube.tables``)."""
        return WallTable(
            pieces=frozen(self._near_table),
            start=frozen(self._near_start),
            clean=frozen(self._near_clean, np.bool_),
            tilt=self._tilt,
            kappa_max=self._kappa_max,
            stretch_min=self._stretch_min,
            speed_max=self._speed_max,
            bend_radii=frozen(self._bend_radii),
            bend_levels=frozen(self._bend_levels),
            iterations=NEAR_ITER,
            tol=NEAR_TOL,
            max_step=NEAR_STEP,
            slack=NEAR_SLACK,
            far=_FAR,
        )

    def search_table(self) -> WallSearchTable:
        """``distance``'s samples, pieces and settings as data (``tube.tables``)."""
        return WallSearchTable(
            points=frozen(self.points),
            side=frozen(self.side),
            sides=frozen(self._sides, np.intp),
            pieces=frozen(self._pieces),
            lo=frozen(self._lo),
            hi=frozen(self._hi),
            nearest=WALL_K,
            iterations=_NEWTON_ITER,
            tol=_NEWTON_TOL,
        )

    @staticmethod
    def _end_conflicts(
        p: FloatArray,
        s: FloatArray,
        start: FloatArray,
        end: FloatArray,
        reach: float,
        length: float,
    ) -> NDArray[np.bool_]:
        """Pieces [start, end) (K,) near a place where a straight end extension comes back
        to another part of the tube (there a point may lie in two cross sections). The
        outermost pieces, extended without end, count too. p: curve samples at s (m, 2)."""
        near = 3.0 * reach + 2.0 * WALL_DS  # a wall point within reach of a point within reach
        dirty = []
        for k, ext_s in ((0, -1.0), (-1, 1.0)):  # the start (outward -t_c) and the end (+t_c)
            origin = p[np.searchsorted(s, 0.0 if k == 0 else length)]
            ahead = np.flatnonzero(s < 0.0) if k == 0 else np.flatnonzero(s > length)
            if not ahead.size:
                continue
            direction = p[ahead[k]] - origin
            ext = float(np.hypot(*direction))
            u_dir = direction / ext
            rel = p - origin
            u = rel @ u_dir
            v = rel @ np.array([-u_dir[1], u_dir[0]])
            uc = np.clip(u, 0.0, ext)
            s_ext = (0.0 if k == 0 else length) + ext_s * uc
            bad = (np.hypot(u - uc, v) <= near) & (np.abs(s - s_ext) > 2.0 * near)
            dirty.extend([s[bad], s_ext[bad]])
        flagged = np.sort(np.concatenate(dirty)) if dirty else np.zeros(0)
        hit = np.searchsorted(flagged, end + near, "right") > np.searchsorted(
            flagged, start - near, "left"
        )
        hit[[0, -1]] = True
        return hit

    def distance_near(self, pts: FloatArray, s: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Distance of points (M, 2) lying in their cross sections s (M,) to the walls [m],
        and whether it is certified (bool, (M,)); uncertified rows need ``distance``.

        Newton on each wall's arc-length parameter from the section's s (module docstring).
        """
        xy = np.ascontiguousarray(pts.T)[:, None, :]  # (2, 1, M)
        start, table, wall = self._near_start, self._near_table, self._near_wall
        m = len(s)
        sw = s[None, :]  # (wall, point): both walls from s, then apart
        for it in range(NEAR_ITER):
            cols = np.searchsorted(start, sw, "right") + wall  # (wall, point) pieces
            # the pieces' rows (the table is the transpose of its (2K, NEAR_ROW) rows: a
            # gather along its own axis 1 would first copy all of it), as (9, wall, point)
            c = np.moveaxis(np.take(table.T, cols, axis=0), -1, 0)
            e, d, dd = _horner(c[:8].reshape(4, 2, 2, m), sw - c[8])  # w, w', w'' (d/ds)
            e -= xy  # w - p
            if it == 0:
                cols0, e0 = cols, e
            de, d2, edd = d * e, d * d, e * dd
            sp2 = d2[0] + d2[1]
            gp = sp2 + (edd[0] + edd[1])
            ds = -(de[0] + de[1]) / np.maximum(gp, 0.05 * sp2)
            ds = np.maximum(np.minimum(ds, NEAR_STEP), -NEAR_STEP)
            sw = sw + ds
            size = np.abs(ds)
            if size.max(initial=0.0) < NEAR_TOL:
                break
        e = e + (d + 0.5 * ds * dd) * ds  # the last step by Taylor
        conv = size < NEAR_TOL
        dist = np.where(conv, np.hypot(e[0], e[1]), _FAR)  # (wall, point); attained only
        best = np.minimum(dist[0], dist[1])
        # The certificate (module docstring): the nearest wall point lies within `window`
        # of s; per wall, Newton's minimum is the only one there, or none is nearer there.
        if self._tilt == 0.0:  # constant width: the foot points are the section's
            window: FloatArray | float = NEAR_SLACK
            ok = conv & (np.abs(sw - s) <= window)
        else:
            k, c_min = self._kappa_max, self._stretch_min
            grow = best * (k / c_min)
            if k:
                window = (self._tilt / k) * np.expm1(np.minimum(grow, 50.0)) + NEAR_SLACK
            else:
                window = best * (self._tilt / c_min) + NEAR_SLACK
            ok = conv & (np.abs(sw - s) <= window) & (grow < 50.0)
            radius = np.searchsorted(self._bend_radii, window)  # the first radius >= window
            bend = self._bend_levels[radius * table.shape[1] + cols0]
            ok &= (dist + (2.0 * self._speed_max) * window) * bend < 1.0
        if not ok.all():  # a wall with no certified minimum: is it too far anyway?
            ok |= np.hypot(e0[0], e0[1]) - self._speed_max * window >= best
        return best, ok[0] & ok[1] & self._near_clean[cols0[0]]

    @functools.cached_property
    def _tree(self) -> cKDTree:
        """KD-tree of the wall samples, for ``distance``; built on its first call (a
        tube whose queries all stay certified never builds it)."""
        return cKDTree(self.points)

    def distance(self, pts: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Distance of each point (M, 2) to the nearest wall [m], and +-1: + on its inner side."""
        _, j = self._tree.query(pts, k=WALL_K)
        j = j.reshape(len(pts), WALL_K)
        # A local minimum lies on a piece next to its nearest sample; a further sample only
        # adds pieces if it is not a neighbour of a nearer one (another local minimum).
        new = np.ones(j.shape, dtype=bool)
        for k in range(1, WALL_K):
            apart = np.abs(j[:, k : k + 1] - j[:, :k]) > 1
            apart |= self.side[j[:, k : k + 1]] != self.side[j[:, :k]]
            new[:, k] = np.all(apart, axis=1)
        piece = np.concatenate([self._sides[j, 0], self._sides[j, 1]], axis=1)
        ok = np.concatenate([new, new], axis=1) & (piece >= 0)
        row, col = np.nonzero(ok)
        dist = np.full(piece.shape, np.inf)
        sign = np.ones(piece.shape)
        dist[row, col], sign[row, col] = self._on_pieces(pts[row], piece[row, col])
        best = np.argmin(dist, axis=1)
        rows = np.arange(len(pts))
        return dist[rows, best], sign[rows, best]

    def _on_pieces(self, q: FloatArray, piece: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """Clamped Newton for min |q - w(tau)| on each piece; distance and inner-side sign."""
        c = self._pieces[piece].T  # rows: a3x a3y a2x a2y a1x a1y a0x a0y
        qx, qy = q[:, 0], q[:, 1]
        lo, hi = self._lo[piece], self._hi[piece]
        cx, cy = c[0] + c[2] + c[4], c[1] + c[3] + c[5]  # chord w(1) - w(0)
        tau = ((qx - c[6]) * cx + (qy - c[7]) * cy) / (cx * cx + cy * cy)
        tau = np.clip(tau, np.maximum(lo, -1.0), np.minimum(hi, 2.0))
        for _ in range(_NEWTON_ITER):
            ex = ((c[0] * tau + c[2]) * tau + c[4]) * tau + c[6] - qx
            ey = ((c[1] * tau + c[3]) * tau + c[5]) * tau + c[7] - qy
            dx = (3.0 * c[0] * tau + 2.0 * c[2]) * tau + c[4]
            dy = (3.0 * c[1] * tau + 2.0 * c[3]) * tau + c[5]
            speed2 = dx * dx + dy * dy
            ddx, ddy = 6.0 * c[0] * tau + 2.0 * c[2], 6.0 * c[1] * tau + 2.0 * c[3]
            gp = speed2 + ex * ddx + ey * ddy
            step = -(ex * dx + ey * dy) / np.maximum(gp, 0.05 * speed2)
            new = np.clip(tau + step, lo, hi)
            done = np.abs(new - tau).max(initial=0.0) < _NEWTON_TOL
            tau = new
            if done:
                break
        ex = qx - (((c[0] * tau + c[2]) * tau + c[4]) * tau + c[6])
        ey = qy - (((c[1] * tau + c[3]) * tau + c[5]) * tau + c[7])
        dx = (3.0 * c[0] * tau + 2.0 * c[2]) * tau + c[4]
        dy = (3.0 * c[1] * tau + 2.0 * c[3]) * tau + c[5]
        # Inner side: right of a lam_max wall's direction, left of a lam_min wall's.
        inner = self.side[piece] * (ex * dy - ey * dx)
        return np.hypot(ex, ey), np.where(inner >= 0.0, 1.0, -1.0)
