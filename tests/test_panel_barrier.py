"""controllers.panel_barrier: eq. PanelPF in closed form against quadrature, its gradient
against finite differences, and the two calls against each other."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from controllers import panel_barrier as pb

D = 0.4  # r_s [m]
LOG_D = math.log(12.0)


def panel(angle=0.7, anchor=(0.3, -0.2), back=3.0, front=0.2):
    t = (math.cos(angle), math.sin(angle))
    n = (-t[1], t[0])
    return (anchor[0], anchor[1], t[0], t[1], n[0], n[1], back, front)


def point(pan, xi, eta):
    """The point xi along and eta across (inward) from the panel's anchor."""
    ax, ay, tx, ty, nx, ny, _, _ = pan
    return ax + xi * tx + eta * nx, ay + xi * ty + eta * ny


def psi(rho):
    delta = pb.GAP * D
    gap = rho - D
    if gap >= delta:
        return LOG_D - math.log(gap)
    return LOG_D - math.log(delta) + (delta - gap) / delta


def by_quadrature(pan, xi, eta):
    """int psi(rho) dx over the panel, split at the kinks of the integrand."""
    back, front = pan[6], pan[7]
    a, b = -back - xi, front - xi
    h = abs(eta)
    cuts = [0.0]
    if h * h < (D + pb.GAP * D) ** 2:
        xs = math.sqrt((D + pb.GAP * D) ** 2 - h * h)
        cuts += [-xs, xs]
    pts = [a, *sorted(c for c in cuts if a < c < b), b]
    return sum(
        quad(lambda x: psi(math.hypot(x, h)), lo, hi, epsabs=1e-14, epsrel=1e-13, limit=400)[0]
        for lo, hi in zip(pts[:-1], pts[1:], strict=False)
    )


def value(pan, px, py):
    return float(pb.panel_value(np.array(px), np.array(py), tuple(map(np.array, pan)), D, LOG_D))


def push(pan, px, py):
    gx, gy = pb.panel_push(np.array(px), np.array(py), tuple(map(np.array, pan)), D, LOG_D)
    return np.array([float(gx), float(gy)])


CASES = [  # (xi, eta) [m]: regular, near the wall, on the cap, on and across the line
    (-1.0, 2.0),
    (0.1, 0.9),
    (-2.9, 0.41),
    (-1.5, D * (1 + 1e-4)),
    (-0.2, D * (1 + 1e-8)),
    (-1.0, D * 0.5),
    (0.5, 1e-3),
    (-4.0, 0.3),
    (1.2, -0.7),
    (-1.0, 1e-12),
    (2.0, 0.0),
    (-1.0, D * (1 + 2e-6)),
    (-3.2, 0.39),
]


@pytest.mark.parametrize(("xi", "eta"), CASES)
def test_closed_form_matches_quadrature(xi, eta):
    pan = panel()
    px, py = point(pan, xi, eta)
    ref = by_quadrature(pan, xi, eta)
    assert value(pan, px, py) == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_closed_form_on_random_panels():
    rng = np.random.default_rng(7)
    for _ in range(200):
        pan = panel(rng.uniform(0, 2 * math.pi), rng.normal(size=2), *rng.uniform(0.05, 6, 2))
        xi, eta = (
            rng.uniform(-pan[6] - 2, pan[7] + 2),
            rng.choice([-1, 1]) * 10 ** rng.uniform(-3, 0.6),
        )
        ref = by_quadrature(pan, xi, eta)
        assert value(pan, *point(pan, xi, eta)) == pytest.approx(ref, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize(("xi", "eta"), [c for c in CASES if c[1] > D * 1.01])
def test_push_is_minus_gradient(xi, eta):
    pan = panel()
    px, py = point(pan, xi, eta)
    h = 1e-6
    fd = -np.array(
        [
            value(pan, px + h, py) - value(pan, px - h, py),
            value(pan, px, py + h) - value(pan, px, py - h),
        ]
    ) / (2 * h)
    np.testing.assert_allclose(push(pan, px, py), fd, rtol=1e-6, atol=1e-7)


def test_across_the_line_pushes_inward():
    """The across part always points along n_in (a robot past the line is pushed back)."""
    pan = panel()
    n_in = np.array(pan[4:6])
    for eta in (0.5, 0.1, 1e-3, -1e-3, -0.1, -0.5):
        g = push(pan, *point(pan, -1.0, eta))  # beside the middle of the panel: no along part
        t = np.array(pan[2:4])
        assert g @ n_in > 0
        assert abs(g @ t) < 1e-9 * np.linalg.norm(g) + abs(push(pan, *point(pan, -1.0, 0.0)) @ t)


def test_barrier_reading():
    """psi > 0 below D, Phi > 0; Phi stays bounded as the disc reaches the panel (the log
    is integrable along the panel) while |grad Phi| grows like gap^(-1/2)."""
    pan = panel(back=3.0, front=0.2)
    gaps = [1e-1, 1e-2, 1e-3, 1e-4, 1e-5]
    vals = [value(pan, *point(pan, -1.0, D + g)) for g in gaps]
    norms = [np.linalg.norm(push(pan, *point(pan, -1.0, D + g))) for g in gaps]
    assert all(v > 0 for v in vals) and np.all(np.diff(vals) > 0)
    steps = np.diff(vals)  # shrink like gap^(1/2): a geometric series, so Phi stays bounded
    np.testing.assert_allclose(steps[2:] / steps[1:-1], 1 / math.sqrt(10), rtol=0.05)
    ratios = np.array(norms[1:]) / np.array(norms[:-1])
    np.testing.assert_allclose(ratios[2:], math.sqrt(10), rtol=0.02)


# Subnormal inputs are left out: a panel direction of 1e-309 rad puts a point on the wall
# line at a subnormal distance h, where 1 / h overflows in both calls alike (both give
# inf); no geometry of the presets comes near it.
NORMAL = {"allow_subnormal": False}


@settings(max_examples=300, deadline=None)
@given(
    xi=st.floats(-8, 3, **NORMAL),
    eta=st.one_of(
        st.floats(-3, 3, **NORMAL), st.floats(0.399, 0.401), st.floats(-1e-9, 1e-9, **NORMAL)
    ),
    back=st.floats(0.05, 8),
    front=st.floats(0.01, 2),
    angle=st.floats(0, 6.3, **NORMAL),
)
def test_both_calls_agree(xi, eta, back, front, angle):
    pan = panel(angle, (1.5, -0.5), back, front)
    px, py = point(pan, xi, eta)
    vec = push(pan, px, py)
    one = np.array(pb.panel_push_one(px, py, pan, D, LOG_D))
    assert np.all(np.isfinite(vec))
    np.testing.assert_allclose(one, vec, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(vec).max()))
