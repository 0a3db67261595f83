"""Cross-section profiles: lam_min(s) <= lam <= lam_max(s) along the left normal n_c.

The paper writes lam_l <= lam <= lam_r with n_c pointing left, so its "l" wall is on the
right (METHODS.md 2); here the bounds are the signed offsets ``lam_min`` and ``lam_max``. Derived:
half width r_t = (lam_max - lam_min) / 2 and midpoint offset mu = (lam_min + lam_max) / 2.

A profile is defined on [0, L] (derivatives at 0 and L are the one-sided ones from inside);
beyond the ends it is held at its end values (derivatives 0), matching the straight
extension of the end cross sections.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from bisect import bisect_right

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from tube.errors import TubeError
from tube.tables import WidthKind, WidthTable, frozen

FloatArray = NDArray[np.float64]
Section = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not (isinstance(v, int | float) and math.isfinite(v)):
            raise TubeError(f"width: {name} must be a finite number, got {v!r}")


class Width(ABC):
    """Profile of the cross sections over s in [0, L] [m]."""

    length: float  # L [m]

    @abstractmethod
    def section(self, s: ArrayLike) -> Section:
        """mu, r_t, dmu/ds, dr_t/ds at arc lengths s (M,) [m, m, -, -]; held beyond the ends."""

    @abstractmethod
    def section_one(self, s: float) -> tuple[float, float, float, float]:
        """``section`` for one s, plain floats (the per-robot path)."""

    def knots(self) -> FloatArray:
        """Arc lengths where the profile's derivative may jump (for validation sampling) [m]."""
        return np.array([0.0, self.length])

    def table(self) -> WidthTable | None:
        """The profile as data (``tube.tables``), or None: a profile that only its methods
        describe (the compiled path cannot use it)."""
        return None

    def bounds(self, s: ArrayLike) -> Section:
        """lam_min, lam_max, dlam_min/ds, dlam_max/ds at s (M,) [m, m, -, -]."""
        mu, r, dmu, dr = self.section(s)
        return mu - r, mu + r, dmu - dr, dmu + dr

    def lam_min(self, s: ArrayLike) -> FloatArray:
        """Signed offset of the right wall (min side) along n_c [m]."""
        return self.bounds(s)[0]

    def lam_max(self, s: ArrayLike) -> FloatArray:
        """Signed offset of the left wall (max side) along n_c [m]."""
        return self.bounds(s)[1]

    def reach(self) -> float:
        """max over s of max(|lam_min|, |lam_max|) [m]: no wall is farther from the curve."""
        s = np.union1d(np.linspace(0.0, self.length, 2001), self.knots())
        lo, hi, _, _ = self.bounds(s)
        return float(max(np.abs(lo).max(), np.abs(hi).max()))


class ConstantWidth(Width):
    """lam_min, lam_max constant [m]; ``ConstantWidth.symmetric(r_t, L)`` for -r_t..r_t."""

    def __init__(self, lam_min: float, lam_max: float, length: float) -> None:
        _finite("lam_min, lam_max, L", lam_min, lam_max, length)
        self.lam_min_value, self.lam_max_value, self.length = lam_min, lam_max, length
        self._mu, self._r = 0.5 * (lam_min + lam_max), 0.5 * (lam_max - lam_min)

    @classmethod
    def symmetric(cls, half_width: float, length: float) -> ConstantWidth:
        """lam = -half_width .. half_width [m]."""
        _finite("half_width", half_width)
        return cls(-half_width, half_width, length)

    def section(self, s: ArrayLike) -> Section:
        n = np.asarray(s, dtype=float).reshape(-1).shape
        zero = np.zeros(n)
        return np.full(n, self._mu), np.full(n, self._r), zero, zero.copy()

    def section_one(self, s: float) -> tuple[float, float, float, float]:
        return self._mu, self._r, 0.0, 0.0

    def table(self) -> WidthTable:
        return WidthTable(
            WidthKind.CONSTANT, float(self.length), mu=float(self._mu), r_t=float(self._r)
        )

    def __repr__(self) -> str:
        return f"ConstantWidth(lam_min={self.lam_min_value:g}, lam_max={self.lam_max_value:g})"


class CosineWidth(Width):
    """r_t(s) = a + b cos(2 pi s / L), centred at offset mu [m] (symmetric for mu = 0)."""

    def __init__(self, a: float, b: float, length: float, mu: float = 0.0) -> None:
        _finite("a, b, L, mu", a, b, length, mu)
        if length <= 0:
            raise TubeError(f"width: L must be > 0, got {length}")
        self.a, self.b, self.length, self.mu = a, b, length, mu
        self._w = 2.0 * math.pi / length
        self._r_end = a + b  # r_t at both ends (cos 0 = cos 2 pi = 1)

    def section(self, s: ArrayLike) -> Section:
        s = np.asarray(s, dtype=float).reshape(-1)
        arg = self._w * s
        r = self.a + self.b * np.cos(arg)
        dr = (-self.b * self._w) * np.sin(arg)
        if len(s) and not (s.min() >= 0.0 and s.max() <= self.length):  # held beyond the ends
            inside = (s >= 0.0) & (s <= self.length)
            r, dr = np.where(inside, r, self._r_end), np.where(inside, dr, 0.0)
        return np.full(s.shape, self.mu), r, np.zeros(s.shape), dr

    def section_one(self, s: float) -> tuple[float, float, float, float]:
        if 0.0 <= s <= self.length:
            arg = self._w * s
            return (
                self.mu,
                self.a + self.b * math.cos(arg),
                0.0,
                (-self.b * self._w) * math.sin(arg),
            )
        return self.mu, self._r_end, 0.0, 0.0

    def table(self) -> WidthTable:
        return WidthTable(
            WidthKind.COSINE,
            float(self.length),
            mu=float(self.mu),
            r_t=float(self._r_end),
            a=float(self.a),
            b=float(self.b),
            omega=self._w,
        )

    def __repr__(self) -> str:
        return f"CosineWidth(r_t = {self.a:g} + {self.b:g} cos(2 pi s / L), mu = {self.mu:g})"


class SampledWidth(Width):
    """lam_min, lam_max sampled at arc lengths s, joined by monotone cubics (PCHIP, C1).

    PCHIP does not overshoot the samples, so a positive sampled width stays positive.
    """

    def __init__(self, s: ArrayLike, lam_min: ArrayLike, lam_max: ArrayLike) -> None:
        arrays = []
        for name, value in (("s", s), ("lam_min", lam_min), ("lam_max", lam_max)):
            try:
                a = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise TubeError(f"width: {name} must be a list of numbers") from None
            if a.ndim != 1 or len(a) < 2:
                raise TubeError(f"width: {name} must be a list of at least 2 numbers")
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise TubeError(f"width: {name}[{bad[0]}] is not finite: {a[bad[0]]}")
            arrays.append(a)
        s_arr, lo, hi = arrays
        if not len(s_arr) == len(lo) == len(hi):
            raise TubeError(
                f"width: s, lam_min, lam_max need equal lengths, got "
                f"{len(s_arr)}, {len(lo)}, {len(hi)}"
            )
        if s_arr[0] != 0.0 or np.any(np.diff(s_arr) <= 0):
            raise TubeError("width: sample arc lengths s must start at 0 and increase")
        self.length = float(s_arr[-1])
        self._s = s_arr
        self._mu = PchipInterpolator(s_arr, 0.5 * (lo + hi))
        self._r = PchipInterpolator(s_arr, 0.5 * (hi - lo))
        # PPoly tables as floats for section_one: per piece (mu c3..c0, r c3..c0).
        self._breaks_py: list[float] = s_arr.tolist()
        self._rows_py = np.vstack([self._mu.c, self._r.c]).T.tolist()

    def knots(self) -> FloatArray:
        return self._s.copy()

    def section(self, s: ArrayLike) -> Section:
        s = np.asarray(s, dtype=float).reshape(-1)
        inside = (s >= 0.0) & (s <= self.length)
        sc = np.clip(s, 0.0, self.length)
        mu, r = self._mu(sc), self._r(sc)
        dmu, dr = np.where(inside, self._mu(sc, 1), 0.0), np.where(inside, self._r(sc, 1), 0.0)
        return mu, r, dmu, dr

    def section_one(self, s: float) -> tuple[float, float, float, float]:
        inside = 0.0 <= s <= self.length
        sc = min(max(s, 0.0), self.length)
        k = min(bisect_right(self._breaks_py, sc), len(self._breaks_py) - 1) - 1
        m3, m2, m1, m0, r3, r2, r1, r0 = self._rows_py[k]
        t = sc - self._breaks_py[k]
        mu = ((m3 * t + m2) * t + m1) * t + m0
        r = ((r3 * t + r2) * t + r1) * t + r0
        if not inside:
            return mu, r, 0.0, 0.0
        return mu, r, (3.0 * m3 * t + 2.0 * m2) * t + m1, (3.0 * r3 * t + 2.0 * r2) * t + r1

    def table(self) -> WidthTable:
        return WidthTable(
            WidthKind.SAMPLED,
            self.length,
            breaks=frozen(self._breaks_py),
            pieces=frozen(self._rows_py).reshape(-1, 8),
        )

    def __repr__(self) -> str:
        return f"SampledWidth({len(self._s)} samples over L = {self.length:g} m)"
