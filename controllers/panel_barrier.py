"""The single-panel barrier of eq. PanelPF, in closed form, with its analytic gradient.

A panel is the segment a + x t, x in [-back, front] (t a unit vector, back, front > 0 [m];
the paper's [p_l + l_r t_l, p_l + l_l t_l] with l_l = -back, l_r = front). At a point p,
with rho(x) = |p - (a + x t)| and d = r_s, eq. PanelPF as typeset integrates
ln(rho - d) from g1 = l_r down to g2 = l_l, which is -int_{l_l}^{l_r} ln(rho - d) dx: it
grows without bound as the safety disc reaches the panel, but is negative where
rho - d > 1 m. The proof of Theorem 1 needs V_tl, V_tr > 0, so the barrier here is
(METHODS.md 4.2)

    Phi(p) = int_{-back}^{front} psi(rho(x)) dx,   psi(rho) = ln D - ln(rho - d),

with D [m] a bound on rho - d over the places the barrier is used (``PanelSet.log_D``):
Phi > 0 there, and ln D does not change the gradient, so the controller is the typeset
one. Below rho - d = delta (``GAP``) psi continues linearly with its slope there,
psi = psi(d + delta) + (d + delta - rho) / delta: finite, C^1, and still decreasing, so a
robot whose disc reaches a panel (possible on the inner side of a bend, METHODS.md 4.2)
is pushed away hard instead of meeting a log of a negative number.

Closed form. With xi = (p - a)^T t, X = x - xi in [A, B] = [-back - xi, front - xi],
h = |p - a - xi t| and c^2 = h^2 - d^2 (either sign):

- along t: dPhi/dxi = psi(rho_A) - psi(rho_B) (the integrand at the ends);
- across: dPhi/dh = -h Q, Q = int (-psi'(rho)) / rho dX, with
  int dX / (rho (rho - d)) = P1 + d P2, P1 = int dX / (X^2 + c^2),
  P2 = int dX / (rho (X^2 + c^2)) on the log pieces (atan for c^2 > 0, artanh for
  c^2 < 0, through :func:`_tfun` without cancellation), and int dX / (delta rho) on the
  linear piece |X| < sqrt((d + delta)^2 - h^2) (an asinh).

The push -grad Phi = (psi_B - psi_A) t + Q h n_in uses the panel's inward normal n_in
(toward the tube) for the across part: the typeset barrier is two-sided, so a robot that
had crossed the panel's line would be pushed further out. Q h vanishes on the line, so
this is continuous, and equals -grad Phi wherever p is on the inner side.

Both calls side by side: :func:`panel_push`, :func:`panel_value` (numpy, any shape) and
:func:`panel_push_one` (plain floats), with the same operations in the same order.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

GAP = 1e-6
"""delta / d: psi is the log down to rho - d = GAP d, then linear [-]."""
_SERIES = 1e-4  # |z| below which S(z) = atan(sqrt z) / sqrt z is summed as a series


def _s_fun(z: F64) -> F64:
    """S(z) = atan(sqrt z) / sqrt z (z > 0), artanh(sqrt -z) / sqrt -z (z < 0), 1 at 0."""
    r = np.sqrt(np.abs(z))
    small = np.abs(z) < _SERIES
    rr = np.where(small, 1.0, r)
    with np.errstate(divide="ignore", invalid="ignore"):
        big = np.where(z > 0, np.arctan(rr), np.arctanh(np.minimum(rr, 1.0 - 1e-16))) / rr
    series = 1.0 - z * (1 / 3 - z * (1 / 5 - z * (1 / 7 - z / 9)))
    return np.where(small, series, big)


def _s_fun_one(z: float) -> float:
    """Scalar :func:`_s_fun`."""
    if abs(z) < _SERIES:
        return 1.0 - z * (1 / 3 - z * (1 / 5 - z * (1 / 7 - z / 9)))
    r = math.sqrt(abs(z))
    if z > 0:
        return math.atan(r) / r
    return math.atanh(min(r, 1.0 - 1e-16)) / r


def _tfun(c2: F64, w: F64) -> F64:
    """atan(c w) / c for c^2 > 0, artanh(|c| w) / |c| for c^2 < 0, w at c^2 = 0."""
    return w * _s_fun(c2 * w * w)


def _kint(a: F64, b: F64, h: F64, c2: F64, d: float) -> F64:
    """int_a^b dX / (rho (rho - d)) = P1 + d P2, rho = sqrt(X^2 + h^2) > d on [a, b], a b >= 0."""
    ra, rb = np.hypot(a, h), np.hypot(b, h)
    ab, rr = a * b, ra * rb
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        p1 = _tfun(c2, (b - a) / (c2 + ab))
        # d P2 = T(c2, w2), w2 = d (b ra - a rb) / (c2 ra rb + d^2 ab) with h^2 cancelled
        m2 = rr - d * d * (a * a + b * b + h * h) / (rr + ab)
        w2 = d * (b * b - a * a) / ((b * ra + a * rb) * m2)
        k = p1 + _tfun(c2, w2)
    return np.where(a == b, 0.0, k)


def _asinh_diff(a: F64, b: F64, h: F64) -> F64:
    """asinh(b / h) - asinh(a / h) for a <= b, without cancellation (-inf-free for h > 0)."""
    ra, rb = np.hypot(a, h), np.hypot(b, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        same = np.where(b <= 0.0, np.log((np.abs(a) + ra) / (np.abs(b) + rb)), 0.0)
        same = np.where(a >= 0.0, np.log((b + rb) / (a + ra)), same)
        cross = np.log(b + rb) + np.log(np.abs(a) + ra) - 2.0 * np.log(h)
    return np.where(a == b, 0.0, np.where((a < 0.0) & (b > 0.0), cross, same))


Panel = tuple[F64, F64, F64, F64, F64, F64, F64, F64 | float]
"""A panel as arrays (broadcast): anchor a = (ax, ay) on the wall [m], unit direction
t = (tx, ty), unit inward normal n_in = (nx, ny), back and front extents [m]."""


def _geometry(px: F64, py: F64, panel: Panel) -> tuple[F64, F64, F64]:
    """(A, B, eta): the panel's ends relative to p's foot on its line, and the signed
    distance eta = (p - a)^T n_in [m]."""
    ax, ay, tx, ty, nx, ny, back, front = panel
    qx, qy = px - ax, py - ay
    xi = qx * tx + qy * ty
    eta = qx * nx + qy * ny
    return -back - xi, front - xi, eta


def _split(
    a: F64, b: F64, h: F64, d: float, delta: float
) -> tuple[tuple[F64, F64], tuple[F64, F64], tuple[F64, F64]]:
    """[a, b] cut into left log piece, linear piece |X| < Xs and right log piece."""
    lim = (d + delta) ** 2 - h * h
    xs = np.sqrt(np.maximum(lim, 0.0))  # 0 when rho > d + delta everywhere: cut at X = 0
    left = (np.minimum(a, -xs), np.minimum(b, -xs))
    mid = (np.clip(a, -xs, xs), np.clip(b, -xs, xs))
    right = (np.maximum(a, xs), np.maximum(b, xs))
    return left, mid, right


def _psi(rho: F64, d: float, delta: float, log_d: float) -> F64:
    """psi(rho) = ln D - ln(rho - d), linear below rho - d = delta."""
    gap = rho - d
    with np.errstate(divide="ignore", invalid="ignore"):
        log_part = log_d - np.log(np.maximum(gap, delta))
    return np.where(gap >= delta, log_part, log_d - math.log(delta) + (delta - gap) / delta)


def panel_push(px: F64, py: F64, panel: Panel, d: float, log_d: float) -> tuple[F64, F64]:
    """-grad Phi of one panel per element [-], as (x, y) (module docstring; broadcasts).

    p = (px, py): the point [m]; panel: see ``Panel``; d: r_s [m]; log_d: ln D.
    """
    delta = GAP * d
    a, b, eta = _geometry(px, py, panel)
    h = np.abs(eta)
    c2 = h * h - d * d
    left, mid, right = _split(a, b, h, d, delta)
    k_log = _kint(*left, h, c2, d) + _kint(*right, h, c2, d)
    with np.errstate(invalid="ignore"):  # h = 0: the linear piece adds 0 (its h asinh -> 0)
        qh = h * k_log + np.where(h > 0.0, h * _asinh_diff(*mid, h) / delta, 0.0)
    along = _psi(np.hypot(b, h), d, delta, log_d) - _psi(np.hypot(a, h), d, delta, log_d)
    _, _, tx, ty, nx, ny, _, _ = panel
    return along * tx + qh * nx, along * ty + qh * ny


def panel_value(px: F64, py: F64, panel: Panel, d: float, log_d: float) -> F64:
    """Phi of one panel per element [m] (arguments as :func:`panel_push`)."""
    delta = GAP * d
    a, b, eta = _geometry(px, py, panel)
    h = np.abs(eta)
    c2 = h * h - d * d
    left, mid, right = _split(a, b, h, d, delta)
    out = np.zeros(np.broadcast(a, b).shape)
    for lo, hi in (left, right):  # (hi - lo) ln D - int ln(rho - d)
        rl, rh = np.hypot(lo, h), np.hypot(hi, h)
        with np.errstate(divide="ignore", invalid="ignore"):
            xlog = hi * np.log(rh - d) - lo * np.log(rl - d)
        i_log = xlog - (hi - lo) - d * _asinh_diff(lo, hi, h) + c2 * _kint(lo, hi, h, c2, d)
        out = out + np.where(lo == hi, 0.0, (hi - lo) * log_d - i_log)
    lo, hi = mid  # int psi(d + delta) + (d + delta - rho) / delta
    top = log_d - math.log(delta) + (d + delta) / delta
    with np.errstate(invalid="ignore"):
        h2_asinh = np.where(h > 0.0, h * h * _asinh_diff(lo, hi, h), 0.0)
    rho_int = 0.5 * (hi * np.hypot(hi, h) - lo * np.hypot(lo, h) + h2_asinh)
    return out + np.where(lo == hi, 0.0, top * (hi - lo) - rho_int / delta)


# -- one robot, plain floats ---------------------------------------------------------------
def _kint_one(a: float, b: float, h: float, c2: float, d: float) -> float:
    """Scalar :func:`_kint`."""
    if a == b:
        return 0.0
    ra, rb = math.hypot(a, h), math.hypot(b, h)
    ab, rr = a * b, ra * rb
    w = (b - a) / (c2 + ab)
    m2 = rr - d * d * (a * a + b * b + h * h) / (rr + ab)
    w2 = d * (b * b - a * a) / ((b * ra + a * rb) * m2)
    return w * _s_fun_one(c2 * w * w) + w2 * _s_fun_one(c2 * w2 * w2)


def _asinh_diff_one(a: float, b: float, h: float) -> float:
    """Scalar :func:`_asinh_diff`."""
    if a == b:
        return 0.0
    ra, rb = math.hypot(a, h), math.hypot(b, h)
    if a >= 0.0:
        return math.log((b + rb) / (a + ra))
    if b <= 0.0:
        return math.log((abs(a) + ra) / (abs(b) + rb))
    return math.log(b + rb) + math.log(abs(a) + ra) - 2.0 * math.log(h)


def _psi_one(rho: float, d: float, delta: float, log_d: float) -> float:
    """Scalar :func:`_psi`."""
    gap = rho - d
    if gap >= delta:
        return log_d - math.log(gap)
    return log_d - math.log(delta) + (delta - gap) / delta


def panel_push_one(
    px: float, py: float, panel: tuple[float, ...], d: float, log_d: float
) -> tuple[float, float]:
    """Scalar :func:`panel_push`."""
    ax, ay, tx, ty, nx, ny, back, front = panel
    delta = GAP * d
    qx, qy = px - ax, py - ay
    xi = qx * tx + qy * ty
    a, b = -back - xi, front - xi
    h = abs(qx * nx + qy * ny)
    c2 = h * h - d * d
    lim = (d + delta) ** 2 - h * h
    xs = math.sqrt(lim) if lim > 0.0 else 0.0
    qh = h * (
        _kint_one(min(a, -xs), min(b, -xs), h, c2, d) + _kint_one(max(a, xs), max(b, xs), h, c2, d)
    )
    lo, hi = min(max(a, -xs), xs), min(max(b, -xs), xs)
    if lo != hi and h > 0.0:
        qh += h * _asinh_diff_one(lo, hi, h) / delta
    along = _psi_one(math.hypot(b, h), d, delta, log_d) - _psi_one(
        math.hypot(a, h), d, delta, log_d
    )
    return along * tx + qh * nx, along * ty + qh * ny
