"""``cbf-central`` and ``cbf-distributed`` (METHODS.md 4.3-4.5), on a straight-channel
test double of the tube (``conftest.StraightTube``, 8 m x 4 m), with every installed solver;
the real presets at the end."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import controllers
from bench.sim import runner, scenarios
from controllers import CallInfo, ControllerError, solvers
from controllers.neighbours import find_neighbours
from controllers.qp_rows import row_violation
from controllers.solvers import SolveResult

SOLVERS = [s for s in solvers.installed() if s != "cvxpy"]
ROW_TOL = {name: 1e-6 for name in SOLVERS} | {"proxqp": 1e-5}  # as in test_solvers
RELAX = ["none", "quadratic", "l1"]
R_S, R_A = 0.4, 0.8


Make = Callable[..., controllers.Controller]  # the make fixture: (name, **params) -> controller


@pytest.fixture
def make(make_straight_tube: Callable[..., Any]) -> Make:
    """Controllers by name in the channel 0 <= x <= 8, |y| <= 2 [m] (conftest.StraightTube):
    swarm() keeps every robot inside with d_t > r_s."""
    tube = make_straight_tube(length=8.0, half_width=2.0)
    return lambda name, **kw: controllers.create(name, tube=tube, r_s=R_S, r_a=R_A, **kw)


def swarm(seed: int, m: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Robots in the channel, pairwise > 2 r_s apart, d_t > r_s (every h >= 0)."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while len(pts) < m:
        c = np.array([rng.uniform(0.5, 0.5 + 0.35 * m), rng.uniform(-1.55, 1.55)])
        if all(np.hypot(*(c - q)) > 0.82 for q in pts):
            pts.append(c)
    return np.array(pts), rng.uniform(0.5, 3.0, m)


def reference_objective(qp: Any) -> float:
    ref = solvers.create("cvxpy").solve(qp)
    assert ref.found and ref.x is not None
    return qp.objective(ref.x) - qp.const


def check_solution(ctrl: Any, qp: Any, x: Any, v: np.ndarray, v_max: Any, name: str) -> None:
    assert x is not None, ctrl.last
    assert row_violation(qp.G, qp.h, x) <= ROW_TOL[name]
    f, f_ref = qp.objective(x) - qp.const, reference_objective(qp)
    assert abs(f - f_ref) <= 1e-5 * max(1.0, abs(f_ref)), (name, f, f_ref)
    assert np.all(np.hypot(*np.atleast_2d(v).T) <= v_max)


# -- construction ----------------------------------------------------------------------
def test_registered_with_modes(make: Make) -> None:
    assert {"cbf-central", "cbf-distributed"} <= set(controllers.available())
    assert make("cbf-central").modes == (controllers.CENTRALIZED,)
    assert make("cbf-distributed").modes == (controllers.DISTRIBUTED,)


def test_describe(make: Make) -> None:
    d = make("cbf-central").describe()
    assert d == {
        "controller": "cbf-central",
        "solver": "osqp",
        "warm": True,
        "relax": "none",
        "gamma_m": 5.0,
        "gamma_t": 5.0,
        "tol": 1e-6,
        "cbf_sense": R_A + R_S,
        "speed_sides": 8,
        "recovery_solver": "clarabel",
        "margin": 0.0,
        "pairs": "neighbours",
    }
    d = make("cbf-distributed", cbf_sense=2.0, gamma_m=2.0).describe()
    assert (d["solver"], d["relax"], d["warm"], d["cbf_sense"], d["gamma_m"]) == (
        "daqp",
        "quadratic",
        False,
        2.0,
        2.0,
    )


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"gamma": 1.0}, "unknown parameter"),
        ({"relax": "soft"}, "relax must be one of"),
        ({"gamma_m": -1.0}, "gamma_m must be a positive"),
        ({"speed_sides": 2}, "speed_sides"),
        ({"cbf_sense": 0.5}, "cbf_sense must exceed"),
        ({"solver": "nope"}, "unknown solver 'nope'"),
    ],
)
def test_bad_parameters(make: Make, kw: dict[str, Any], match: str) -> None:
    for name in ("cbf-central", "cbf-distributed"):
        with pytest.raises(ControllerError, match=match):
            make(name, **kw)


def test_cbf_sense_widens_neighbour_sets(make: Make) -> None:
    assert make("cbf-central").sense_radius == pytest.approx(1.2)
    assert make("cbf-central", cbf_sense=2.0).sense_radius == 2.0


# -- solutions: rows hold and the objective matches the reference, every solver ---------
@pytest.mark.solver
@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("name", SOLVERS)
def test_central_matches_reference(make: Make, name: str, relax: str) -> None:
    ctrl = make("cbf-central", solver=name, relax=relax)
    for seed in range(2):
        p, vm = swarm(seed)
        v = ctrl.velocities(p, vm)
        assert ctrl.last.infeasible == 0 and ctrl.last.solves == 1
        check_solution(ctrl, ctrl.qp, ctrl.x, v, vm, name)
        np.testing.assert_allclose(v, ctrl.qp.velocities(ctrl.x), atol=1e-9)


@pytest.mark.solver
@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("name", SOLVERS)
def test_distributed_matches_reference(make: Make, name: str, relax: str) -> None:
    ctrl = make("cbf-distributed", solver=name, relax=relax)
    p, vm = swarm(3)
    nb = find_neighbours(p, ctrl.sense_radius)
    for i in range(0, len(p), 2):
        v = ctrl.velocity_one(p[i], vm[i], p[nb.of(i)])
        assert ctrl.last.infeasible == 0
        check_solution(ctrl, ctrl.qp, ctrl.x, v, vm[i], name)


def test_distributed_all_robots_call_is_each_robots_call(make: Make) -> None:
    ctrl = make("cbf-distributed")
    p, vm = swarm(4, m=14)
    nb = find_neighbours(p, ctrl.sense_radius)
    v = ctrl.velocities(p, vm, nb)
    assert ctrl.last.solves == len(p) and len(ctrl.last.extra["robot_ns"]) == len(p)
    for i in range(len(p)):
        np.testing.assert_array_equal(v[i], ctrl.velocity_one(p[i], vm[i], p[nb.of(i)]))


def test_free_flight_reaches_full_speed(make: Make) -> None:
    """The rotated polygon has a vertex on v_hat: a lone robot flies at v_m t_c."""
    for name in ("cbf-central", "cbf-distributed"):
        v = make(name).velocities(np.array([[1.0, 0.0]]), np.array([2.5]))
        np.testing.assert_allclose(v, [[2.5, 0.0]], atol=1e-6)


def test_hard_qps_feasible_when_every_h_nonnegative(make: Make) -> None:
    """With every h >= 0, v = 0 is feasible: no hard solve fails, for any solver."""
    for name in SOLVERS:
        central = make("cbf-central", solver=name, relax="none")
        dist = make("cbf-distributed", solver=name, relax="none")
        for seed in range(3):
            p, vm = swarm(10 + seed)
            central.velocities(p, vm)
            dist.velocities(p, vm)
            assert central.last.infeasible == 0 and dist.last.infeasible == 0, name


def test_half_split_soundness_on_solved_velocities(make: Make) -> None:
    """Hard distributed velocities satisfy every centralized pair row."""
    ctrl = make("cbf-distributed", relax="none")
    for seed in range(5):
        p, vm = swarm(20 + seed, m=14)
        nb = find_neighbours(p, ctrl.sense_radius)
        v = ctrl.velocities(p, vm, nb)
        i, j = nb.pairs.T
        d = p[i] - p[j]
        lhs = -2.0 * np.einsum("ij,ij->i", d, v[i] - v[j])
        rhs = 5.0 * ((d * d).sum(1) - 4 * R_S**2)
        assert np.all(lhs <= rhs + 1e-6)


# -- failures: counted, recovered by l1, else brake --------------------------------------
OVERLAP = np.array([[1.0, 0.0], [1.05, 0.02], [3.0, 1.0]])  # robots 0 and 1 after a push
OVERLAP_VM = np.array([1.0, 1.0, 1.0])


def test_infeasible_state_recovered_by_l1(make: Make) -> None:
    central = make("cbf-central", relax="none")
    v = central.velocities(OVERLAP, OVERLAP_VM)
    info = central.last
    assert (info.infeasible, info.failed, info.recoveries, info.brakes) == (1, 0, 1, 0)
    assert info.infeasible_pair == 1 and info.solves == 2  # the overlapping pair's h < 0
    assert info.max_slack > 0.1
    assert np.all(np.hypot(*v.T) <= OVERLAP_VM)
    dist = make("cbf-distributed", relax="none")
    dist.velocities(OVERLAP, OVERLAP_VM)
    info = dist.last
    assert (info.infeasible, info.failed, info.recoveries) == (2, 0, 2)  # robots 0 and 1
    assert info.infeasible_pair == 2 and info.brakes == 0
    # the default quadratic relaxation is feasible there, using slack
    dist = make("cbf-distributed")
    dist.velocities(OVERLAP, OVERLAP_VM)
    assert dist.last.infeasible == 0 and dist.last.max_slack > 0.1


def test_euler_keeps_pair_barriers_nonnegative(make: Make) -> None:
    """METHODS.md 9.d: with the pair rows held, h_ij(t + dt) >= (1 - gamma_m dt) h_ij, so a
    hard closed loop from h >= 0 keeps every pair barrier >= 0 and every QP feasible."""
    ctrl: Any = make("cbf-central", relax="none")
    dt = 0.05  # coarse: gamma_m dt = 0.25
    for seed in range(2):
        p, vm = swarm(seed, m=12)
        for _ in range(20):
            v = ctrl.velocities(p, vm)
            assert ctrl.last.infeasible == ctrl.last.failed == 0
            pairs = find_neighbours(p, ctrl.sense_radius).pairs
            i, j = pairs[:, 0], pairs[:, 1]
            h0 = ((p[i] - p[j]) ** 2).sum(axis=1) - 4 * R_S**2
            p = p + v * dt
            h1 = ((p[i] - p[j]) ** 2).sum(axis=1) - 4 * R_S**2
            # the rows hold to solver tolerance 1e-6 [m^2/s]: dt times that of slack
            assert np.all(h1 >= (1 - 5.0 * dt) * h0 - 1e-6 * dt)
            assert np.all(h1 >= -1e-6 * dt)


def _raise(*_: Any, **__: Any) -> SolveResult:
    raise RuntimeError("solver exploded")


def _nan(qp: Any, **_: Any) -> SolveResult:
    return SolveResult(np.full(len(qp.q), np.nan), True, "solved (but NaN)")


@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
@pytest.mark.parametrize("failure", [_raise, _nan])
def test_failing_solver_recovered(
    make: Make, name: str, failure: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    ctrl: Any = make(name)
    p, vm = swarm(1, m=6)
    monkeypatch.setattr(ctrl.backend, "solve", failure)
    v = ctrl.velocities(p, vm)
    robots = 1 if name == "cbf-central" else len(p)
    info = ctrl.last
    assert (info.failed, info.recoveries, info.brakes) == (robots, robots, 0)
    assert info.infeasible == 0  # a solver error or NaN is a failure, not infeasibility
    assert np.all(np.isfinite(v)) and np.all(np.hypot(*v.T) <= vm)


def _false_certificate(qp: Any, **_: Any) -> SolveResult:
    return SolveResult(None, False, "primal infeasible", infeasible=True)


@pytest.mark.parametrize("relax", ["none", "l1"])
def test_certificate_for_a_feasible_qp_is_a_failure(
    make: Make, relax: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every h >= 0 (or slack): x = 0 is feasible, so a certificate is the solver's error."""
    ctrl: Any = make("cbf-central", relax=relax)
    p, vm = swarm(1, m=6)
    monkeypatch.setattr(ctrl.backend, "solve", _false_certificate)
    ctrl.velocities(p, vm)
    assert (ctrl.last.infeasible, ctrl.last.failed, ctrl.last.recoveries) == (0, 1, 1)
    assert ctrl.last.extra["outcome"] == "solved"  # the recovery's


@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
def test_brake_when_recovery_fails_too(
    make: Make, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    ctrl: Any = make(name)
    p, vm = swarm(2, m=5)
    monkeypatch.setattr(ctrl.backend, "solve", _raise)
    monkeypatch.setattr(ctrl.recovery_backend, "solve", _raise)
    v = ctrl.velocities(p, vm)
    assert np.all(v == 0.0)
    calls = 1 if name == "cbf-central" else len(p)
    assert (ctrl.last.failed, ctrl.last.recoveries, ctrl.last.brakes) == (calls, 0, len(p))
    assert "solver exploded" in ctrl.last.extra.get("errors", ["solver exploded"])[0]
    monkeypatch.undo()  # the next step solves again: no sticky failure
    ctrl.velocities(p, vm)
    assert ctrl.last.infeasible == ctrl.last.failed == 0


def test_call_info_split_filled(make: Make) -> None:
    for name in ("cbf-central", "cbf-distributed"):
        ctrl = make(name)
        p, vm = swarm(5)
        ctrl.velocities(p, vm)
        info: CallInfo = ctrl.last
        assert info.geometry_ns > 0 and info.build_ns > 0 and info.solve_ns > 0
        assert info.iterations > 0 and info.setup


# -- warm start ---------------------------------------------------------------------------
def roll_out(ctrl: controllers.Controller, steps: int = 80, dt: float = 0.02) -> list[Any]:
    p, vm = swarm(6, m=12)
    out = []
    ctrl.reset()
    for _ in range(steps):
        v = ctrl.velocities(p, vm)
        out.append((v.copy(), ctrl.last.setup, ctrl.last.infeasible))
        p = p + v * dt
    return out


@pytest.mark.parametrize("relax", ["none", "quadratic"])
def test_warm_equals_cold(make: Make, relax: str) -> None:
    warm = roll_out(make("cbf-central", relax=relax, warm=True))
    cold = roll_out(make("cbf-central", relax=relax, warm=False))
    for (vw, _, iw), (vc, sc, ic) in zip(warm, cold, strict=True):
        np.testing.assert_allclose(vw, vc, atol=1e-5)
        assert sc and iw == ic == 0
    reused = sum(not s for _, s, _ in warm)
    assert reused > len(warm) // 2  # the workspace was updated, not set up, on most steps


# -- the real presets (closed loop) -------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
def test_tello_lab_closed_loop(name: str) -> None:
    sc = scenarios.get("tello-lab")
    res = runner.run(sc, sc.controller(name))
    m = res.metrics
    assert not m["stalled"] and m["brakes"] == 0
    assert np.all(np.isfinite(res.arrival_s))
    assert m["solves"] > 0 and math.isfinite(m["max_slack"])
