"""cbf-central's pair forms (controllers.pair_forms, METHODS.md 4.3): neighbours, all pairs,
and the R*-sparse ``certified`` form, which must give the all-pairs optimum."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import controllers
from controllers import ControllerError
from controllers.pair_forms import all_pairs, binding_radius, certified_pairs
from controllers.qp_rows import pair_rows

R_S, R_A, GAMMA = 0.4, 0.8, 5.0


@pytest.fixture
def make(make_straight_tube: Callable[..., Any]) -> Callable[..., controllers.Controller]:
    tube = make_straight_tube(length=40.0, half_width=2.5)
    return lambda **kw: controllers.create("cbf-central", tube=tube, r_s=R_S, r_a=R_A, **kw)


def crowd(seed: int, m: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """m robots in a 40 m x 5 m channel, pairwise > 2 r_s apart and inside by > r_s."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while len(pts) < m:
        c = np.array([rng.uniform(0.5, 0.5 + 0.45 * m), rng.uniform(-2.0, 2.0)])
        if all(np.hypot(*(c - q)) > 0.85 for q in pts):
            pts.append(c)
    return np.array(pts), rng.uniform(0.9, 3.0, m)


def test_binding_radius_is_where_the_worst_case_row_meets_its_bound() -> None:
    v = 6.0  # two 3 m/s robots
    r = float(binding_radius(v, R_S, GAMMA))
    assert r == pytest.approx((6 + np.sqrt(36 + 4 * 25 * 0.16)) / 5)  # 2.642 m
    assert GAMMA * (r * r - 4 * R_S * R_S) == pytest.approx(2 * r * v)  # equality at R*
    assert GAMMA * (1.01 * r) ** 2 - 4 * GAMMA * R_S**2 > 2 * 1.01 * r * v  # implied beyond


def test_certified_pairs_are_the_pairs_within_their_own_radius() -> None:
    p, vm = crowd(0)
    pairs = certified_pairs(p, vm, R_S, GAMMA)
    every = all_pairs(len(p))
    assert len(every) == len(p) * (len(p) - 1) // 2
    d = np.hypot(*(p[every[:, 0]] - p[every[:, 1]]).T)
    keep = d <= binding_radius(vm[every[:, 0]] + vm[every[:, 1]], R_S, GAMMA)
    np.testing.assert_array_equal(pairs, every[keep])  # same pairs, same (sorted) order
    assert 0 < len(pairs) < len(every) / 4


@pytest.mark.parametrize("relax", ["none", "quadratic"])
def test_certified_gives_the_all_pairs_optimum(make: Any, relax: str) -> None:
    """Same velocities and objective within solver tolerance; the rows it leaves out hold."""
    cert, full = make(pairs="certified", relax=relax), make(pairs="all", relax=relax)
    for seed in range(3):
        p, vm = crowd(seed)
        v_c, v_a = cert.velocities(p, vm), full.velocities(p, vm)
        assert cert.last.infeasible == full.last.infeasible == 0
        np.testing.assert_allclose(v_c, v_a, atol=1e-4)
        f_c, f_a = cert.qp.objective(cert.x), full.qp.objective(full.x)
        assert f_c == pytest.approx(f_a, rel=1e-5, abs=1e-6)
        assert len(cert.qp.pairs) < len(full.qp.pairs)
        every = all_pairs(len(p))
        a, b = pair_rows(p[every[:, 0]], p[every[:, 1]], R_S, GAMMA)
        lhs = (a * (v_c[every[:, 0]] - v_c[every[:, 1]])).sum(axis=1)
        if relax != "none":  # a relaxed pair row is relaxed by delta_i + delta_j
            delta = cert.qp.slack(cert.x)
            lhs = lhs - delta[every[:, 0]] - delta[every[:, 1]]
        assert (lhs - b).max() <= 1e-5  # every all-pairs row holds at the certified optimum


def test_the_neighbour_form_is_another_controller(make: Any) -> None:
    """A fast robot 1.3 m behind a slow one: beyond r_a + r_s = 1.2 m, so no neighbour row,
    while the all-pairs row binds (2 x 1.3 x 2.5 = 6.5 > 5 x (1.3^2 - 0.8^2) = 5.25)."""
    p, vm = np.array([[5.0, 0.0], [6.3, 0.0]]), np.array([3.0, 0.5])
    v_n = make().velocities(p, vm)
    v_c = make(pairs="certified").velocities(p, vm)
    v_a = make(pairs="all").velocities(p, vm)
    assert v_n[0, 0] == pytest.approx(3.0, abs=1e-4)
    assert v_a[0, 0] < 2.9
    np.testing.assert_allclose(v_c, v_a, atol=1e-5)


def test_pairs_parameter(make: Any) -> None:
    assert make().describe()["pairs"] == "neighbours"
    assert make(pairs="all").describe()["pairs"] == "all"
    with pytest.raises(ControllerError, match="pairs must be one of neighbours, all, certified"):
        make(pairs="every")
    with pytest.raises(ControllerError, match="cbf_sense sets the neighbour radius"):
        make(pairs="certified", cbf_sense=3.0)
    one = make(pairs="certified").velocities(np.array([[5.0, 0.0]]), np.array([1.0]))
    assert one[0, 0] == pytest.approx(1.0, abs=1e-4)  # one robot: no pair at all
