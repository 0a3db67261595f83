"""controllers.smooth: sigma, s, V_m, V_t against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import smooth
from controllers.smooth import (
    EPS_S_MAX,
    V_m,
    V_t,
    dsigma,
    dsmooth_sat,
    dV_m,
    dV_t,
    sat_knots,
    sigma,
    smooth_sat,
)

R_S, R_A = 0.4, 0.8
H = 1e-7  # finite-difference step [m]


def fd(f, x, h=H):
    return (f(x + h) - f(x - h)) / (2 * h)


def sigma_paper(x, d1, d2):
    """eq. zerofunction literally, with the paper's A, B, C, D."""
    den = (d1 - d2) ** 3
    A, B, C, D = -2 / den, 3 * (d1 + d2) / den, -6 * d1 * d2 / den, d2**2 * (3 * d1 - d2) / den
    cubic = A * x**3 + B * x**2 + C * x + D
    return np.where(x <= d1, 1.0, np.where(x >= d2, 0.0, cubic)), 3 * A * x**2 + 2 * B * x + C


# -- sigma, eq. zerofunction ---------------------------------------------------------
@pytest.mark.parametrize(("d1", "d2"), [(0.8, 1.2), (0.4, 0.8), (1.0, 3.0)])
def test_sigma_matches_paper_cubic(d1, d2):
    x = np.linspace(d1 - 0.5, d2 + 0.5, 2001)
    value, slope = sigma_paper(x, d1, d2)
    np.testing.assert_allclose(sigma(x, d1, d2), value, rtol=0, atol=1e-12)
    inside = (x > d1) & (x < d2)
    np.testing.assert_allclose(dsigma(x, d1, d2)[inside], slope[inside], rtol=0, atol=1e-11)
    assert np.all(dsigma(x, d1, d2)[~inside] == 0.0)
    assert sigma(d1, d1, d2) == 1.0 and sigma(d2, d1, d2) == 0.0
    assert np.all(np.diff(sigma(x, d1, d2)) <= 0) and np.all(dsigma(x, d1, d2) <= 0)


def test_dsigma_matches_finite_differences():
    x = np.linspace(0.3, 1.5, 997)
    np.testing.assert_allclose(dsigma(x, 0.8, 1.2), fd(lambda z: sigma(z, 0.8, 1.2), x), atol=1e-6)


@pytest.mark.parametrize(("d1", "d2"), [(0.8, 1.2), (0.4, 0.8)])
def test_sigma_is_c1_not_c2(d1, d2):
    """METHODS.md 8: sigma' is continuous at d1 and d2, sigma'' jumps there by -+6 / (d2 - d1)^2."""
    h, w = 1e-6, d2 - d1
    for knot in (d1, d2):
        assert abs(dsigma(knot - 1e-10, d1, d2) - dsigma(knot + 1e-10, d1, d2)) < 1e-8

    def second(a, b):  # one-sided second derivative from dsigma on [a, b]
        return (dsigma(b, d1, d2) - dsigma(a, d1, d2)) / (b - a)

    assert second(d1 - 2 * h, d1 - h) == 0.0
    assert second(d1 + h, d1 + 2 * h) == pytest.approx(-6 / w**2, rel=1e-4)
    assert second(d2 - 2 * h, d2 - h) == pytest.approx(6 / w**2, rel=1e-4)
    assert second(d2 + h, d2 + 2 * h) == 0.0


# -- s, eq. sat --------------------------------------------------------------------
def test_sat_knots():
    x1, x2 = sat_knots(0.1)
    assert x2 == pytest.approx(1 + 0.1 / math.tan(math.radians(67.5)), abs=1e-15)
    assert x1 == pytest.approx(x2 - math.sin(math.radians(45)) * 0.1, abs=1e-15)
    assert sat_knots(EPS_S_MAX)[0] == pytest.approx(0.0, abs=1e-12)  # x1 > 0 needs eps_s < max


@pytest.mark.parametrize("eps", [1e-6, 0.1, 0.5])
def test_smooth_sat_pieces(eps):
    x1, x2 = sat_knots(eps)
    low = np.array([-5.0, -1e-3, 0.0, 0.3, x1])  # x, negatives included
    assert np.array_equal(smooth_sat(low, eps), low)
    assert np.all(dsmooth_sat(low, eps) == 1.0)
    high = np.array([x2, x2 + 1e-9, 2.0, 1e6])
    assert np.all(smooth_sat(high, eps) == 1.0) and np.all(dsmooth_sat(high, eps) == 0.0)
    mid = np.linspace(x1, x2, 11)[1:-1]
    arc = (1 - eps) + np.sqrt(eps**2 - (mid - x2) ** 2)
    np.testing.assert_allclose(smooth_sat(mid, eps), arc, rtol=0, atol=1e-15)
    # the arc meets the line with slope 1 at x1 and the level 1 with slope 0 at x2
    assert (1 - eps) + math.sqrt(eps**2 - (x1 - x2) ** 2) == pytest.approx(x1, abs=1e-14)
    np.testing.assert_allclose(dsmooth_sat([x1 + 1e-12, x2 - 1e-12], eps), [1, 0], atol=1e-5)


def test_smooth_sat_bounds_and_limit():
    x = np.linspace(0.0, 3.0, 30001)
    for eps in (0.5, 0.1, 0.01, 1e-4):
        s = smooth_sat(x, eps)
        assert np.all(s <= np.minimum(x, 1.0) + 1e-15)
        assert np.max(np.minimum(x, 1.0) - s) <= eps  # sup |min(x, 1) - s| -> 0 with eps_s
        ds = dsmooth_sat(x, eps)
        assert np.all((ds >= 0) & (ds <= 1))


def test_dsmooth_sat_matches_finite_differences():
    x = np.linspace(0.5, 1.5, 1001)
    np.testing.assert_allclose(
        dsmooth_sat(x, 0.2), fd(lambda z: smooth_sat(z, 0.2), x, 1e-8), atol=2e-5
    )


# -- V_m, eq. Vmij --------------------------------------------------------------------
KW_M = {"r_s": R_S, "r_a": R_A, "k2": 1.7, "eps_m": 1e-3, "eps_s": 0.05}
KW_M_PAPER = {"r_s": R_S, "r_a": R_A, "k2": 1.0, "eps_m": 1e-6, "eps_s": 1e-6}


@pytest.mark.parametrize("kw", [KW_M, KW_M_PAPER])
def test_V_m_matches_the_paper_formula(kw):
    x = np.linspace(0.05, 1.3, 2001)
    r = 2 * kw["r_s"]
    den = (1 + kw["eps_m"]) * x - r * smooth_sat(x / r, kw["eps_s"])
    literal = kw["k2"] * sigma(x, r, kw["r_a"] + kw["r_s"]) / den
    # the literal denominator loses ~1e-16 / eps_m relative to cancellation; ours does not
    np.testing.assert_allclose(V_m(x, **kw), literal, rtol=1e-16 / kw["eps_m"] * 10)


@pytest.mark.parametrize("kw", [KW_M, KW_M_PAPER])
def test_V_m_properties(kw):
    x = np.linspace(1e-3, 1.5, 30001)
    v, dv = V_m(x, **kw), dV_m(x, **kw)
    d2 = R_A + R_S
    # (i) nonincreasing
    assert np.all(dv <= 0) and np.all(np.diff(v) <= 0)
    # (ii) the true statement: V_m = 0 exactly when x >= r_a + r_s, equality included (METHODS.md 8)
    assert V_m(d2, **kw) == 0.0 and dV_m(d2, **kw) == 0.0
    assert np.all(v[x >= d2] == 0) and np.all(dv[x >= d2] == 0) and np.all(v[x < d2] > 0)
    # (iii) V_m = k2 / (eps_m x) for x < 2 r_s x1 only, not on all of (0, 2 r_s)
    x1 = sat_knots(kw["eps_s"])[0]
    below = x < 2 * R_S * x1
    closed = kw["k2"] / (kw["eps_m"] * x)
    np.testing.assert_allclose(v[below], closed[below], rtol=1e-14)
    assert np.all(v[below] >= kw["k2"] / (2 * kw["eps_m"] * R_S))
    between = (x > 2 * R_S * x1) & (x < 2 * R_S)
    assert between.any() or kw["eps_s"] < 1e-5
    assert np.all(v[between] < closed[between])
    # poles: V(0) = inf, dV(0) = -inf
    assert V_m(0.0, **kw) == math.inf and dV_m(0.0, **kw) == -math.inf


def fd_off_knots(f, x, knots):
    """Central differences with the step kept inside one smooth piece (at most H)."""
    gap = np.min(np.abs(x[:, None] - np.asarray(knots)[None, :]), axis=1)
    keep = gap > 1e-9
    h = np.minimum(H, gap[keep] / 200)
    return keep, (f(x[keep] + h) - f(x[keep] - h)) / (2 * h)


@pytest.mark.parametrize("kw", [KW_M, KW_M_PAPER])
def test_dV_m_matches_finite_differences(kw):
    x1, x2 = sat_knots(kw["eps_s"])
    knots = [0.8 * x1, 0.8, 0.8 * x2, R_A + R_S]
    arc = np.linspace(0.8 * x1, 0.8 * x2, 9)  # inside the (narrow) arc piece of s
    x = np.concatenate([np.linspace(0.1, 1.4, 1301), arc, np.array(knots) - 1e-7])
    keep, slope = fd_off_knots(lambda z: V_m(z, **kw), x, knots)
    np.testing.assert_allclose(dV_m(x[keep], **kw), slope, rtol=1e-4, atol=1e-6)
    for k in knots:  # C^1: no jump of dV_m at a knot (steep nearby with eps_s = 1e-6)
        below, above = dV_m([math.nextafter(k, 0.0), math.nextafter(k, 2.0)], **kw)
        assert abs(below - above) <= 1e-3 * max(1.0, abs(below))


# -- V_t, eq. Vti -------------------------------------------------------------------------
R_S_PRIME = 0.45
KW_T = {"r_s_prime": R_S_PRIME, "r_a": R_A, "k3": 2.3, "eps_t": 1e-3, "eps_s": 0.05}


def test_V_t_properties():
    d = np.linspace(1e-3, 1.2, 20001)
    v, dv = V_t(d, **KW_T), dV_t(d, **KW_T)
    assert np.all(dv <= 0) and np.all(np.diff(v) <= 0)
    assert V_t(R_A, **KW_T) == 0.0 and dV_t(R_A, **KW_T) == 0.0
    assert np.all(v[d >= R_A] == 0) and np.all(v[d < R_A] > 0)
    # (iii), read k3 for the paper's k2
    below = d < R_S_PRIME * sat_knots(KW_T["eps_s"])[0]
    np.testing.assert_allclose(v[below], KW_T["k3"] / (KW_T["eps_t"] * d[below]), rtol=1e-14)
    assert np.all(v[below] >= KW_T["k3"] / (KW_T["eps_t"] * R_S_PRIME))
    x1, x2 = sat_knots(KW_T["eps_s"])
    keep, slope = fd_off_knots(lambda z: V_t(z, **KW_T), d, [R_S_PRIME * x1, R_S_PRIME * x2, R_A])
    np.testing.assert_allclose(dv[keep], slope, rtol=1e-5, atol=1e-6)


# -- scalar == numpy --------------------------------------------------------------------
def grid(*knots):
    base = [-1.0, -1e-300, 0.0, 1e-300, 1e-9, 0.1, 0.5, 0.79, 0.8, 0.81, 1.0, 1.2, 1.21, 5.0]
    pts = list(base)
    for k in knots:
        pts += [k, math.nextafter(k, -math.inf), math.nextafter(k, math.inf), k - 1e-9, k + 1e-9]
    rng = np.random.default_rng(7)
    return np.concatenate([pts, rng.uniform(0.0, 1.5, 500)])


PAIRS = [
    ("sigma", (0.8, 1.2)),
    ("dsigma", (0.8, 1.2)),
    ("smooth_sat", (0.05,)),
    ("dsmooth_sat", (0.05,)),
    ("V_m", tuple(KW_M.values())),
    ("dV_m", tuple(KW_M.values())),
    ("V_m", tuple(KW_M_PAPER.values())),
    ("dV_m", tuple(KW_M_PAPER.values())),
    ("V_t", tuple(KW_T.values())),
    ("dV_t", tuple(KW_T.values())),
]


@pytest.mark.parametrize(("name", "args"), PAIRS)
def test_scalar_equals_numpy(name, args):
    x1, x2 = sat_knots(0.05)
    x = grid(0.8, 1.2, x1, x2, 0.8 * x1, 0.8 * x2, R_S_PRIME * x1, R_S_PRIME * x2, R_S_PRIME)
    vec = getattr(smooth, name)(x, *args)
    one = np.array([getattr(smooth, name + "_one")(xi, *args) for xi in x.tolist()])
    assert vec.shape == x.shape
    np.testing.assert_array_equal(vec, one)  # same operations, same bits
    assert np.ndim(getattr(smooth, name)(0.5, *args)) == 0  # scalars in, 0-d out
