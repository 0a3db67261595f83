"""The wall of a three-dimensional tube and the true distance to it (METHODS.md 2.10).

The wall is the union of the section circles C(s) = {c(s) + r_t(s) v : v a unit normal},
continued straight beyond the ends. The point of C(s) nearest p lies along the part of
q = p - c(s) normal to t_c, so with a = q^T t_c and b = |q - a t_c|

    D(s)^2 = (b - r_t(s))^2 + a^2,    distance(p) = min over s of D(s).

Candidates. For p inside its section s_p (d_t >= 0), the segment from p to its nearest
wall point lies in the tube, and along it |grad s| = 1 / (1 - (p - c)^T c'') <=
1 / c_min, c_min = min (1 - kappa r_t) > 0 (Assumption 1); so the nearest wall point's
s is within d_t / c_min of s_p. The curve samples of that window (every WALL_STRIDE
samples of the foot-point search, 10 cm, with one sample of slack each side) are the
candidates. For a point outside (d_t < 0) the nearest wall point w lies within |d_t| of
p (the wall of its own section is that far) and |w - c(s_w)| = r_t(s_w), so the samples
within |d_t| + r_t max + 10 cm of p (KD-tree of the same samples) are.

Each local minimum of D over a point's candidate samples is refined by the Illinois
method on g(s) = d/ds D^2 / 2 = -a - r_t' b + r_t a (q^T c'') / b + r_t r_t' between its
two neighbours (where g changes sign there; else the sample value stands). Three more
circles bound the distance from above and close the gaps of the samples: the point's own
section, and on each straight end extension (D convex there, least where a = 0) the
circle of p's projection on the end line, clamped to the extension. The smallest D wins;
the sign is that of d_t: > 0 inside, < 0 outside.

Constant radius (``ConstantWidth``: r_t' = 0). Then the wall is the set of points at
distance r_t from the (extended) curve, Assumption 1 making every section disc disjoint;
a point p inside its section s_p is at distance rho = |p - c(s_p)| from the curve (its
nearest curve point q has p in the disc of q's section, which is s_p's), and since the
distance to the curve is 1-Lipschitz every wall point is at least r_t - rho = d_t from p,
which the point of C(s_p) along u attains. So d_t is the distance, and the search runs only
for the points outside (tests/test_tube3d.py holds the two to 1e-12 m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.projection3d import Projector3D
from tube.width import ConstantWidth

FloatArray = NDArray[np.float64]

WALL_STRIDE = 2  # the candidates are every 2nd sample of the foot-point search (10 cm)
CHUNK = 2048  # points per batch (bounds the memory of the candidate pairs)
ROOT_ITER = 40  # Illinois iterations at most
ROOT_TOL = 1e-12  # ... stopping when an iterate moves less than this [m]
_B_MIN = 1e-300  # b is clipped below at this (a point on the axis of a candidate section)


class Walls3D:
    """True distance to the wall of a three-dimensional tube (module docstring)."""

    def __init__(self, projector: Projector3D) -> None:
        self.projector = projector
        self.curve, self.width = projector.curve, projector.width
        s = projector.sample_s[::WALL_STRIDE]
        self._s = s
        self.ds = float(s[1] - s[0])
        p, t, _, _, kappa = self.curve.frame(s)
        r = self.width.section(s)[1]
        self._c, self._t, self._r = p, t, r
        inside = (s >= 0.0) & (s <= self.curve.length)
        self.c_min = float(np.min(1.0 - kappa[inside] * r[inside]))
        self.r_max = float(r.max())
        self.constant = isinstance(self.width, ConstantWidth)  # r_t' = 0: d_t inside
        self._tree = cKDTree(p)
        # the end tangents and c^T t_c there: p's projection on an end line is s = p^T t - a
        ends_c, ends_t, _, _, _ = self.curve.frame([0.0, self.curve.length])
        self._t0, self._t1 = ends_t
        self._a0, self._a1 = float(ends_c[0] @ self._t0), float(ends_c[1] @ self._t1)

    def _profile(self, p: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """D(s) and g(s) of points p (M, 3) at arc lengths s (M,) (module docstring)."""
        _, c, d, dd, _ = self.curve.evaluate_t(s)
        speed = np.sqrt(np.sum(d * d, axis=0))
        t = d / speed
        q = p.T - c
        a = np.sum(q * t, axis=0)
        b = np.sqrt(np.maximum(np.sum(q * q, axis=0) - a * a, 0.0))
        _, r, _, dr = self.width.section(s)
        k = dd / (speed * speed)
        g = -a - dr * b + r * a * np.sum(q * k, axis=0) / np.maximum(b, _B_MIN) + r * dr
        return np.sqrt((b - r) ** 2 + a * a), g

    def distance(self, pts: FloatArray, s: FloatArray, d_t: FloatArray) -> FloatArray:
        """Signed distance [m] of checked points (M, 3) with foot points s and margins d_t."""
        if self.constant:  # d_t is the distance inside (module docstring)
            out = np.array(d_t, dtype=float)
            away = np.flatnonzero(d_t < 0.0)
            if away.size:
                out[away] = self._search(pts[away], s[away], d_t[away])
            return out
        return self._search(pts, s, d_t)

    def _search(self, pts: FloatArray, s: FloatArray, d_t: FloatArray) -> FloatArray:
        out = np.empty(len(pts))
        for a in range(0, len(pts), CHUNK):
            z = slice(a, a + CHUNK)
            out[z] = self._distance(pts[z], s[z], d_t[z])
        return out

    def _candidates(self, pts: FloatArray, s: FloatArray, d_t: FloatArray) -> tuple[NDArray, ...]:
        """(owner, sample) pairs, sorted by owner then sample (module docstring)."""
        n = len(self._s)
        inside = d_t >= 0.0
        idx_in = np.flatnonzero(inside)
        s0 = self._s[0]
        half = d_t[idx_in] / self.c_min + self.ds
        lo = np.clip(np.floor((s[idx_in] - half - s0) / self.ds), 0, n - 1).astype(np.intp) - 1
        hi = np.clip(np.ceil((s[idx_in] + half - s0) / self.ds), 0, n - 1).astype(np.intp) + 1
        lo, hi = np.maximum(lo, 0), np.minimum(hi, n - 1)
        count = hi - lo + 1
        owner = np.repeat(idx_in, count)
        sample = np.repeat(lo - np.cumsum(count) + count, count) + np.arange(int(count.sum()))
        idx_out = np.flatnonzero(~inside)
        if idx_out.size:
            radius = -d_t[idx_out] + self.r_max + self.ds
            hits = self._tree.query_ball_point(pts[idx_out], radius)
            sizes = np.array([len(h) for h in hits], dtype=np.intp)
            owner = np.concatenate([owner, np.repeat(idx_out, sizes)])
            flat = [np.asarray(h, dtype=np.intp) for h in hits]
            sample = np.concatenate([sample, *flat]) if flat else sample
        order = np.lexsort((sample, owner))
        return owner[order], sample[order]

    def _distance(self, pts: FloatArray, s: FloatArray, d_t: FloatArray) -> FloatArray:
        owner, j = self._candidates(pts, s, d_t)
        q = pts[owner] - self._c[j]
        a = np.sum(q * self._t[j], axis=1)
        b = np.sqrt(np.maximum(np.sum(q * q, axis=1) - a * a, 0.0))
        dist = np.sqrt((b - self._r[j]) ** 2 + a * a)
        same_prev = np.zeros(len(j), dtype=bool)
        same_prev[1:] = (owner[1:] == owner[:-1]) & (j[1:] == j[:-1] + 1)
        same_next = np.zeros(len(j), dtype=bool)
        same_next[:-1] = same_prev[1:]
        prev = np.where(same_prev, np.roll(dist, 1), np.inf)
        nxt = np.where(same_next, np.roll(dist, -1), np.inf)
        local = np.flatnonzero((dist <= prev) & (dist <= nxt))
        best = np.full(len(pts), np.inf)
        np.minimum.at(best, owner[local], dist[local])
        # Refine each local minimum between its neighbours (Illinois on g).
        k = local[same_prev[local] & same_next[local]]
        if k.size:
            sample_s = self._s
            lo, hi = sample_s[j[k] - 1], sample_s[j[k] + 1]
            p = pts[owner[k]]
            d_lo, g_lo = self._profile(p, lo)
            d_hi, g_hi = self._profile(p, hi)
            ok = (g_lo <= 0.0) & (g_hi >= 0.0)
            value = self._illinois(p[ok], lo[ok], hi[ok], g_lo[ok], g_hi[ok])
            np.minimum.at(best, owner[k[ok]], value)
        # Three more circles, each an upper bound that the samples may miss: the point's own
        # section, and the nearest circle of each straight end extension (there D is
        # convex, least where a = 0) for the parts of the extensions beyond the samples.
        best = np.minimum(best, self._profile(pts, s)[0])
        best = np.minimum(best, self._profile(pts, np.minimum(pts @ self._t0 - self._a0, 0.0))[0])
        length = self.curve.length
        s_hi = np.maximum(length + pts @ self._t1 - self._a1, length)
        best = np.minimum(best, self._profile(pts, s_hi)[0])
        return np.where(d_t >= 0.0, best, -best)

    def _illinois(
        self, p: FloatArray, lo: FloatArray, hi: FloatArray, g_lo: FloatArray, g_hi: FloatArray
    ) -> FloatArray:
        """min D over [lo, hi] where g(lo) <= 0 <= g(hi): the root of g by Illinois, each
        root until its iterate moves less than ROOT_TOL (or ROOT_ITER steps)."""
        value = np.full(len(lo), np.inf)
        side = np.zeros(len(lo))
        x_old = np.full(len(lo), np.inf)
        act = np.arange(len(lo))
        for _ in range(ROOT_ITER):
            if not act.size:
                break
            den = g_hi - g_lo
            x = np.where(den > 0.0, (lo * g_hi - hi * g_lo) / np.where(den > 0.0, den, 1.0), lo)
            x = np.minimum(np.maximum(x, lo), hi)
            d_x, g_x = self._profile(p[act], x)
            value[act] = np.minimum(value[act], d_x)
            left = g_x < 0.0  # the root is right of x
            lo, g_lo = np.where(left, x, lo), np.where(left, g_x, g_lo)
            hi, g_hi = np.where(left, hi, x), np.where(left, g_hi, g_x)
            # Illinois: halve the end value kept twice in a row
            g_hi = np.where(left & (side > 0), 0.5 * g_hi, g_hi)
            g_lo = np.where(~left & (side < 0), 0.5 * g_lo, g_lo)
            side = np.where(left, 1.0, -1.0)
            go = (np.abs(x - x_old) >= ROOT_TOL) & (g_x != 0.0)
            act, x_old = act[go], x[go]
            lo, hi, g_lo, g_hi, side = lo[go], hi[go], g_lo[go], g_hi[go], side[go]
        return value
