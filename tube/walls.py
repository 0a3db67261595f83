"""The tube boundary (paper: the boundary of T_V): walls w(s) = c(s) + lam(s) n_c(s).

Two walls, lam = lam_min (right) and lam = lam_max (left), each continued straight beyond
the ends with the end cross sections. A wall is sampled every WALL_DS of arc length, at
the curve's and the profile's break points, and on both sides of 0 and L (where |w'| jumps),
with exact w and w' = (1 - kappa lam) t_c + lam' n_c; between samples it is the cubic Hermite
through them (error ~ WALL_DS^4 |w''''| / 384, < 1e-9 m on the presets), and its outermost
pieces, straight, extend without end.

Distance: the WALL_K nearest samples (KD-tree) each give their two adjacent pieces; clamped
Newton minimizes |p - w| on each; the smallest is the true Euclidean distance. Its sign
says on which side of that wall point p lies (+ toward the tube's interior).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve import Curve
from tube.width import Width

FloatArray = NDArray[np.float64]

WALL_DS = 0.025  # sample spacing along the curve [m]
WALL_K = 2  # nearest samples whose pieces are searched
_NEWTON_ITER = 12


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
        self._tree = cKDTree(self.points)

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
            done = np.abs(new - tau).max(initial=0.0) < 1e-10  # tau is ~WALL_DS of arc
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
