"""The robust margin of the CBF-QPs (METHODS.md 4.3): barriers built on r_s + delta."""

from __future__ import annotations

import numpy as np
import pytest

import controllers
from bench.sim import runner, scenarios
from controllers import ControllerError
from controllers.neighbours import find_neighbours

R_S, R_A = 0.4, 0.8


@pytest.fixture
def make(make_straight_tube):
    tube = make_straight_tube(length=8.0, half_width=2.0)
    return lambda name, **kw: controllers.create(name, tube=tube, r_s=R_S, r_a=R_A, **kw)


P = np.array([[1.0, 0.0], [1.0, 1.0], [2.0, -1.3]])  # robot 2 within r_a of the wall
V = np.full(3, 1.0)


@pytest.mark.parametrize("delta", [0.0, 0.05])
def test_central_rows_use_r_s_plus_delta(make, delta):
    ctrl = make("cbf-central", margin=delta)
    ctrl.velocities(P, V, find_neighbours(P, ctrl.sense_radius))
    qp = ctrl.qp
    r_b = R_S + delta
    i, j = qp.pairs[0]
    d2 = float(((P[i] - P[j]) ** 2).sum())
    assert qp.h[qp.rows["pair"]][0] == pytest.approx(5.0 * (d2 - 4 * r_b**2), rel=1e-14)
    d_t = 2.0 - 1.3  # the test tube: r_s'(r) = r
    assert qp.h[qp.rows["tube"]].tolist() == pytest.approx([5.0 * (d_t - r_b)], rel=1e-14)
    assert ctrl.describe()["margin"] == delta and ctrl.r_s == R_S


def test_distributed_rows_use_r_s_plus_delta(make):
    ctrl = make("cbf-distributed", margin=0.05)
    ctrl.velocity_one(P[0], 1.0, P[1:2])
    qp = ctrl.qp
    h_pair = qp.h[qp.rows["pair"]]
    assert h_pair.tolist() == pytest.approx([2.5 * (1.0 - 4 * 0.45**2)], rel=1e-14)


@pytest.mark.parametrize(
    ("delta", "match"),
    [(-0.01, "margin must be a number >= 0"), (float("nan"), ">= 0"), (0.2, "too large")],
)
def test_bad_margins(make, delta, match):
    with pytest.raises(ControllerError, match=match):
        make("cbf-central", margin=delta)


def test_a_margin_keeps_delta_of_clearance_in_the_closed_loop():
    sc = scenarios.get("tello-lab")
    delta = 0.03
    m = runner.run(sc, sc.controller("cbf-central", margin=delta), t_max=8.0).metrics
    assert m["min_pair_margin_m"] >= 2 * delta - 1e-5
    assert m["min_boundary_margin_m"] >= delta - 1e-5
