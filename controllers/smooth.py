"""The smooth functions of the APF barriers (paper section "Two Smooth Functions").

sigma (eq. zerofunction), the smooth saturation s (eq. sat), the robot-avoidance
barrier V_m (eq. Vmij), the tube-keeping barrier V_t (eq. Vti) and their
derivatives. Each comes twice, side by side: a numpy version (any array shape, the
centralized path) and a ``*_one`` version on plain floats with ``math`` (the
per-robot path). Both run the same floating-point operations in the same order,
so they return the same numbers.

V_m and V_t have one form, the *barrier*

    V(x) = k sigma(x, r, d2) / ((1 + eps) x - r s(x / r, eps_s)),

with (r, d2, k, eps) = (2 r_s, r_a + r_s, k2, eps_m) for V_m and
(r_s', r_a, k3, eps_t) for V_t; d1 = r in both. The denominator is evaluated as
eps x + r (y - s(y)), y = x / r: the same number without the cancellation of
(1 + eps) x - x, and exactly eps x for y <= x1 (property (iii): V = k / (eps x)).
It is positive for x > 0 because s(y) <= y. Domain x > 0: V(0) = inf and
dV/dx(0) = -inf; x < 0 gives the formula's value, which is no barrier.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]

COT_67_5 = 1.0 / math.tan(math.radians(67.5))
"""1 / tan 67.5 deg, of the knot x2 = 1 + eps_s / tan 67.5 deg of eq. sat."""
SIN_45 = math.sin(math.radians(45.0))
"""sin 45 deg, of the knot x1 = x2 - eps_s sin 45 deg of eq. sat."""
EPS_S_MAX = math.tan(math.radians(67.5)) / (math.tan(math.radians(67.5)) * SIN_45 - 1.0)
"""Upper bound of eps_s in eq. sat (x1 > 0 requires eps_s < EPS_S_MAX ~ 3.414)."""


def sat_knots(eps_s: float) -> tuple[float, float]:
    """Knots (x1, x2) of eq. sat: x2 = 1 + eps_s / tan 67.5 deg, x1 = x2 - eps_s sin 45 deg [-]."""
    x2 = 1.0 + eps_s * COT_67_5
    return x2 - SIN_45 * eps_s, x2


# -- sigma, eq. zerofunction -------------------------------------------------------------
def sigma(x: ArrayLike, d1: float, d2: float) -> F64:
    """Bump sigma(x, d1, d2) of eq. zerofunction [-], d1 < d2 [units of x].

    1 for x <= d1, 0 for x >= d2, and between them the paper's cubic
    A x^3 + B x^2 + C x + D, evaluated as 1 - t^2 (3 - 2 t) with
    t = (x - d1) / (d2 - d1) (the same polynomial, better conditioned).
    sigma is C^1 but not C^2: sigma'' jumps by -+6 / (d2 - d1)^2 at d1 and d2.
    """
    t = np.clip((np.asarray(x, dtype=float) - d1) / (d2 - d1), 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def sigma_one(x: float, d1: float, d2: float) -> float:
    """Scalar :func:`sigma`."""
    t = (x - d1) / (d2 - d1)
    if t <= 0.0:
        return 1.0
    if t >= 1.0:
        return 0.0
    return 1.0 - t * t * (3.0 - 2.0 * t)


def dsigma(x: ArrayLike, d1: float, d2: float) -> F64:
    """d sigma / dx [1/units of x]: 3 A x^2 + 2 B x + C between d1 and d2, else 0."""
    w = d2 - d1
    t = np.clip((np.asarray(x, dtype=float) - d1) / w, 0.0, 1.0)
    return -6.0 * t * (1.0 - t) / w


def dsigma_one(x: float, d1: float, d2: float) -> float:
    """Scalar :func:`dsigma`."""
    w = d2 - d1
    t = (x - d1) / w
    if t <= 0.0 or t >= 1.0:
        return 0.0
    return -6.0 * t * (1.0 - t) / w


# -- s, eq. sat --------------------------------------------------------------------------
def smooth_sat(x: ArrayLike, eps_s: float) -> F64:
    """Smooth saturation s(x, eps_s) of eq. sat [-], 0 < eps_s < EPS_S_MAX.

    x for x <= x1 (negative x included: s stays x there, so eps x keeps its sign
    in the barriers), the arc (1 - eps_s) + sqrt(eps_s^2 - (x - x2)^2) on
    [x1, x2], and 1 for x >= x2. C^1, s(x) <= min(x, 1), 0 <= s' <= 1.
    """
    x = np.asarray(x, dtype=float)
    x1, x2 = sat_knots(eps_s)
    xa = np.clip(x, x1, x2) - x2  # the arc evaluated on its own interval only
    arc = (1.0 - eps_s) + np.sqrt(eps_s * eps_s - xa * xa)
    return np.where(x <= x1, x, np.where(x >= x2, 1.0, arc))


def smooth_sat_one(x: float, eps_s: float) -> float:
    """Scalar :func:`smooth_sat`."""
    x2 = 1.0 + eps_s * COT_67_5
    if x <= x2 - SIN_45 * eps_s:
        return x
    if x >= x2:
        return 1.0
    xa = x - x2
    return (1.0 - eps_s) + math.sqrt(eps_s * eps_s - xa * xa)


def dsmooth_sat(x: ArrayLike, eps_s: float) -> F64:
    """ds/dx of eq. sat [-]: 1, (x2 - x) / sqrt(eps_s^2 - (x - x2)^2), 0 on the three pieces."""
    x = np.asarray(x, dtype=float)
    x1, x2 = sat_knots(eps_s)
    xa = np.clip(x, x1, x2) - x2
    arc = -xa / np.sqrt(eps_s * eps_s - xa * xa)
    return np.where(x <= x1, 1.0, np.where(x >= x2, 0.0, arc))


def dsmooth_sat_one(x: float, eps_s: float) -> float:
    """Scalar :func:`dsmooth_sat`."""
    x2 = 1.0 + eps_s * COT_67_5
    if x <= x2 - SIN_45 * eps_s:
        return 1.0
    if x >= x2:
        return 0.0
    xa = x - x2
    return -xa / math.sqrt(eps_s * eps_s - xa * xa)


# -- the barrier form shared by eqs. Vmij and Vti ----------------------------------------
def _deficit(y: F64, eps_s: float) -> tuple[F64, F64]:
    """(y - s(y), 1 - s'(y)): exactly (0, 0) on the linear piece y <= x1."""
    lin = y <= sat_knots(eps_s)[0]
    return np.where(lin, 0.0, y - smooth_sat(y, eps_s)), 1.0 - dsmooth_sat(y, eps_s)


def _deficit_one(y: float, eps_s: float) -> tuple[float, float]:
    """Scalar :func:`_deficit`, one branch per piece of eq. sat."""
    x2 = 1.0 + eps_s * COT_67_5
    if y <= x2 - SIN_45 * eps_s:
        return 0.0, 0.0
    if y >= x2:
        return y - 1.0, 1.0
    return y - smooth_sat_one(y, eps_s), 1.0 - dsmooth_sat_one(y, eps_s)


def _sigma_both_one(x: float, d1: float, d2: float) -> tuple[float, float]:
    """(sigma, d sigma / dx) on floats, as :func:`sigma_one` and :func:`dsigma_one`."""
    w = d2 - d1
    t = (x - d1) / w
    if t <= 0.0:
        return 1.0, 0.0
    if t >= 1.0:
        return 0.0, 0.0
    return 1.0 - t * t * (3.0 - 2.0 * t), -6.0 * t * (1.0 - t) / w


def barrier(x: ArrayLike, r: float, d2: float, k: float, eps: float, eps_s: float) -> F64:
    """k sigma(x, r, d2) / ((1 + eps) x - r s(x / r, eps_s)) [units of k / units of x]."""
    x = np.asarray(x, dtype=float)
    e = _deficit(x / r, eps_s)[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return k * sigma(x, r, d2) / (eps * x + r * e)


def barrier_one(x: float, r: float, d2: float, k: float, eps: float, eps_s: float) -> float:
    """Scalar :func:`barrier`."""
    den = eps * x + r * _deficit_one(x / r, eps_s)[0]
    return k * sigma_one(x, r, d2) / den if den != 0.0 else math.inf


def dbarrier(x: ArrayLike, r: float, d2: float, k: float, eps: float, eps_s: float) -> F64:
    """d barrier / dx = k (sigma' D - sigma D') / D^2 [units of k / units of x^2].

    D = eps x + r (y - s(y)) and D' = eps + 1 - s'(y), y = x / r.
    """
    x = np.asarray(x, dtype=float)
    e, de = _deficit(x / r, eps_s)
    den = eps * x + r * e
    with np.errstate(divide="ignore", invalid="ignore"):
        return k * (dsigma(x, r, d2) * den - sigma(x, r, d2) * (eps + de)) / (den * den)


def dbarrier_one(x: float, r: float, d2: float, k: float, eps: float, eps_s: float) -> float:
    """Scalar :func:`dbarrier` (the per-neighbour hot path: two helper calls)."""
    if x >= d2:
        return 0.0
    e, de = _deficit_one(x / r, eps_s)
    den = eps * x + r * e
    den2 = den * den
    if den2 == 0.0:  # x = 0 or den^2 underflows: the pole
        return -math.inf
    sg, dsg = _sigma_both_one(x, r, d2)
    return k * (dsg * den - sg * (eps + de)) / den2


# -- V_m, eq. Vmij and V_t, eq. Vti --------------------------------------------------------
def V_m(x: ArrayLike, r_s: float, r_a: float, k2: float, eps_m: float, eps_s: float) -> F64:
    """Robot-avoidance barrier V_m,ij of eq. Vmij [m^2/s] at distance x = |p_i - p_j| [m].

    sigma_m = sigma(x, 2 r_s, r_a + r_s); k2 [m^3/s]. V_m = 0 exactly for
    x >= r_a + r_s (at equality too), V_m = k2 / (eps_m x) for x < 2 r_s x1.
    """
    return barrier(x, 2.0 * r_s, r_a + r_s, k2, eps_m, eps_s)


def V_m_one(x: float, r_s: float, r_a: float, k2: float, eps_m: float, eps_s: float) -> float:
    """Scalar :func:`V_m`."""
    return barrier_one(x, 2.0 * r_s, r_a + r_s, k2, eps_m, eps_s)


def dV_m(x: ArrayLike, r_s: float, r_a: float, k2: float, eps_m: float, eps_s: float) -> F64:
    """dV_m,ij / dx of eq. Vmij [m/s], <= 0; b_ij = -dV_m/dx / x (eq. modifiedcontroller)."""
    return dbarrier(x, 2.0 * r_s, r_a + r_s, k2, eps_m, eps_s)


def dV_m_one(x: float, r_s: float, r_a: float, k2: float, eps_m: float, eps_s: float) -> float:
    """Scalar :func:`dV_m`."""
    return dbarrier_one(x, 2.0 * r_s, r_a + r_s, k2, eps_m, eps_s)


def V_t(d: ArrayLike, r_s_prime: float, r_a: float, k3: float, eps_t: float, eps_s: float) -> F64:
    """Tube-keeping barrier V_t,i of eq. Vti [m^2/s] at margin d = d_t,i [m].

    sigma_t = sigma(d, r_s', r_a), r_s_prime = r_s' < r_a [m]; k3 [m^3/s]. V_t = 0 for
    d >= r_a, V_t = k3 / (eps_t d) for 0 < d < r_s' x1 (property (iii) with k3).
    """
    return barrier(d, r_s_prime, r_a, k3, eps_t, eps_s)


def V_t_one(d: float, r_s_prime: float, r_a: float, k3: float, eps_t: float, eps_s: float) -> float:
    """Scalar :func:`V_t`."""
    return barrier_one(d, r_s_prime, r_a, k3, eps_t, eps_s)


def dV_t(d: ArrayLike, r_s_prime: float, r_a: float, k3: float, eps_t: float, eps_s: float) -> F64:
    """dV_t,i / dd of eq. Vti [m/s], <= 0; eq. modifiedcontroller's tube term is dV_t/dd u_i."""
    return dbarrier(d, r_s_prime, r_a, k3, eps_t, eps_s)


def dV_t_one(
    d: float, r_s_prime: float, r_a: float, k3: float, eps_t: float, eps_s: float
) -> float:
    """Scalar :func:`dV_t`."""
    return dbarrier_one(d, r_s_prime, r_a, k3, eps_t, eps_s)
