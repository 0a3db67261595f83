"""Solver back ends by name against the cvxpy + Clarabel reference (METHODS.md 4.5).

For every installed solver, on seeded random swarm states (no tube needed: the
rows take synthetic frames), hard and relaxed, centralized and per-robot QPs:
the solution satisfies every row and its objective matches the reference.
Objective error is measured on the QP as the solver sees it,
|f - f*| <= 1e-5 max(1, |f*|) with f = 0.5 x'Px + q'x.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from controllers import ControllerError, solvers
from controllers.neighbours import find_neighbours
from controllers.qp_rows import CentralBuilder, OneBuilder, RowParams, row_violation
from controllers.solvers import Solver
from controllers.solvers.via_qpsolvers import QpsolversBackend
from tube.frame import FramePoint

SOLVERS = [s for s in solvers.installed() if s != "cvxpy"]
# rows must hold to this per back end: ProxQP's primal residual is measured on the
# Ruiz-equilibrated problem, so its 1e-6 becomes a few 1e-6 unscaled
# (solution rows are checked at 1e-5, METHODS.md 4.5)
ROW_TOL = {name: 1e-6 for name in SOLVERS} | {"proxqp": 1e-5}
OBJ_RTOL = 1e-5
RELAX = ["none", "quadratic", "l1"]


def random_state(seed: int, m: int = 12, box: float = 3.5, min_dist: float = 0.82):
    """M robots with pairwise distance > 2 r_s (all h >= 0), random frames."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while len(pts) < m:
        c = rng.uniform(0.0, box, 2)
        if all(np.hypot(*(c - q)) > min_dist for q in pts):
            pts.append(c)
    p = np.array(pts)
    ang = rng.uniform(-0.6, 0.6, m)
    t = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    g = rng.normal(size=(m, 2))
    g /= np.linalg.norm(g, axis=1)[:, None]
    d_t = rng.uniform(0.41, 1.0, m)
    v_max = rng.uniform(0.5, 3.0, m)
    return p, v_max, t, d_t, g


def central_qp(seed: int, relax: str):
    p, v_max, t, d_t, g = random_state(seed)
    rows = RowParams(r_s=0.4, r_s_prime=0.4, r_a=0.8, relax=relax)
    return CentralBuilder(rows).build(p, v_max, t, d_t, g, find_neighbours(p, 1.2).pairs)


def one_qps(seed: int, relax: str):
    p, v_max, t, d_t, g = random_state(seed)
    b = OneBuilder(RowParams(r_s=0.4, r_s_prime=0.4, r_a=0.8, relax=relax))
    nb = find_neighbours(p, 1.2)
    out = []
    for i in range(len(p)):
        fp = FramePoint(0, t[i, 0], t[i, 1], 0, 0, 0, 0, 1, 0, 0, 0, d_t[i], g[i, 0], g[i, 1], 0, 0)
        qp = b.build(p[i], fp, v_max[i], p[nb.of(i)])
        out.append(replace(qp, q=qp.q.copy(), G=qp.G.copy(), h=qp.h.copy()))  # own buffers
    return out


def solver_objective(qp, x) -> float:
    return float(0.5 * x @ (qp.P @ x) + qp.q @ x)


def check_against_reference(name: str, qp) -> None:
    ref = solvers.create("cvxpy").solve(qp)
    assert ref.found, ref.status
    res = solvers.create(name).solve(qp)
    assert res.found, f"{name}: {res.status}"
    assert res.x is not None
    assert row_violation(qp.G, qp.h, res.x) <= ROW_TOL[name]
    f, f_ref = solver_objective(qp, res.x), solver_objective(qp, ref.x)
    assert abs(f - f_ref) <= OBJ_RTOL * max(1.0, abs(f_ref)), (name, f, f_ref)
    assert res.solve_ns > 0


@pytest.mark.solver
@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("name", SOLVERS)
def test_central_qp_matches_reference(name: str, relax: str) -> None:
    for seed in range(3):
        check_against_reference(name, central_qp(seed, relax))


@pytest.mark.solver
@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("name", SOLVERS)
def test_per_robot_qp_matches_reference(name: str, relax: str) -> None:
    for qp in one_qps(7, relax)[:6]:
        check_against_reference(name, qp)


def test_all_required_solvers_installed() -> None:
    assert list(solvers.REGISTRY) == solvers.installed()


def test_registry_entries_complete() -> None:
    for name, entry in solvers.REGISTRY.items():
        assert entry.name == name and entry.package and entry.solve_time, name
        backend = solvers.create(name, tol=1e-7)
        assert isinstance(backend, entry.backend) and backend.settings == entry.settings(1e-7)


@pytest.fixture
def fresh_installed():
    """``installed()`` is cached: forget it around a test that edits the registry."""
    solvers._installed.cache_clear()
    solvers.is_installed.cache_clear()
    yield
    solvers._installed.cache_clear()
    solvers.is_installed.cache_clear()


def test_solver_added_by_one_registry_entry(
    monkeypatch: pytest.MonkeyPatch, fresh_installed: None
) -> None:
    """SCS (a cvxpy dependency, known to qpsolvers): one entry makes it a solver here."""
    entry = Solver(
        name="scs",
        package="scs",
        backend=QpsolversBackend,
        settings=lambda tol: {"eps_abs": tol, "eps_rel": tol},
        solve_time="qpsolvers wall clock around scs",
    )
    monkeypatch.setitem(solvers.REGISTRY, "scs", entry)
    assert "scs" in solvers.installed()
    backend = solvers.create("scs", tol=1e-9)
    assert backend.settings == {"eps_abs": 1e-9, "eps_rel": 1e-9}
    for relax in RELAX:
        qp = central_qp(0, relax)
        res, ref = backend.solve(qp), solvers.create("cvxpy").solve(qp)
        assert res.found and res.x is not None and ref.x is not None
        assert row_violation(qp.G, qp.h, res.x) <= 1e-6 and res.solve_ns > 0
        f, f_ref = solver_objective(qp, res.x), solver_objective(qp, ref.x)
        assert abs(f - f_ref) <= OBJ_RTOL * max(1.0, abs(f_ref))


def test_highs_direct_equals_highs_through_qpsolvers(capfd: pytest.CaptureFixture[str]) -> None:
    """The direct call gives HiGHS the problem qpsolvers does (the lower triangle of a
    symmetric P is all HiGHS reads): the same x to round-off; and it prints nothing."""
    entry = solvers.REGISTRY["highs"]
    direct = solvers.create("highs")
    via = QpsolversBackend(replace(entry, backend=QpsolversBackend), tol=1e-6)
    capfd.readouterr()
    for relax in RELAX:
        qp = central_qp(2, relax)
        a = direct.solve(qp)
        assert a.found and a.status.endswith("kOptimal")
        assert capfd.readouterr().out == ""
        b = via.solve(qp)
        assert b.found
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)


def test_creating_a_solver_imports_no_other_solver() -> None:
    """``create`` checks the asked solver alone: building osqp imports neither cvxpy nor
    qpsolvers (seconds in each worker process of a sweep)."""
    code = (
        "import sys; from controllers import solvers; solvers.create('osqp'); "
        "print(sorted({'cvxpy', 'qpsolvers', 'proxsuite'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_unknown_solver_lists_installed() -> None:
    with pytest.raises(ControllerError, match="unknown solver 'gurobo'.*installed: osqp"):
        solvers.create("gurobo")


def test_missing_solver_names_pip_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(solvers, "installed", lambda: ["osqp", "daqp"])
    monkeypatch.setattr(solvers, "is_installed", lambda name: name in ("osqp", "daqp"))
    with pytest.raises(ControllerError, match=r"pip install proxsuite.*installed: osqp, daqp"):
        solvers.create("proxqp")


def test_solver_missing_here_is_not_installed(
    monkeypatch: pytest.MonkeyPatch, fresh_installed: None
) -> None:
    """A registered solver whose back end does not find it is known but not installed."""
    entry = Solver("nosuch", "nosuch-pkg", QpsolversBackend, lambda tol: {}, "none")
    monkeypatch.setitem(solvers.REGISTRY, "nosuch", entry)
    assert "nosuch" not in solvers.installed()
    with pytest.raises(
        ControllerError, match=r"'nosuch' is not installed \(pip install nosuch-pkg"
    ):
        solvers.create("nosuch")


@pytest.mark.parametrize("name", SOLVERS)
def test_tolerances_recorded(name: str) -> None:
    b = solvers.create(name, tol=1e-6)
    assert b.tol == 1e-6
    if name != "quadprog":  # quadprog takes no tolerance
        assert 1e-6 in b.settings.values()


def test_osqp_defaults_tight_and_polished() -> None:
    s = solvers.create("osqp").settings
    assert s["eps_abs"] == s["eps_rel"] == 1e-6 and s["polishing"] is True


def test_osqp_workspace_update_equals_cold_setup() -> None:
    """Same pattern, new values: the updated, warm-started workspace gives the cold answer."""
    p, v_max, t, d_t, g = random_state(3)
    rows = RowParams(r_s=0.4, r_s_prime=0.4, r_a=0.8)
    builder = CentralBuilder(rows)
    pairs = find_neighbours(p, 1.2).pairs
    warm = solvers.create("osqp")
    first = warm.solve(builder.build(p, v_max, t, d_t, g, pairs))
    assert first.setup
    rng = np.random.default_rng(0)
    for _ in range(3):
        p = p + rng.uniform(-0.005, 0.005, p.shape)
        qp = builder.build(p, v_max, t, d_t, g, pairs)
        assert not qp.pattern_changed
        res = warm.solve(qp, reuse=True)
        cold = solvers.create("osqp").solve(qp)
        assert not res.setup and cold.setup
        assert res.x is not None and cold.x is not None
        np.testing.assert_allclose(res.x, cold.x, atol=1e-6)


def test_osqp_shape_change_sets_up_anew() -> None:
    osqp_b = solvers.create("osqp")
    osqp_b.solve(central_qp(0, "none"))
    res = osqp_b.solve(central_qp(0, "quadratic"), reuse=True)  # other shape: reuse refused
    assert res.setup and res.found


@pytest.mark.solver
@pytest.mark.parametrize("name", ["osqp", "clarabel", "proxqp", "piqp", "highs"])
def test_iterative_solvers_report_their_iterations(name: str) -> None:
    """An interior-point or ADMM solve takes at least one iteration: 0 would be a count
    that was never read."""
    res = solvers.create(name).solve(central_qp(1, "quadratic"))
    assert res.found and res.iterations >= 1, (name, res.iterations)


def test_clarabel_direct_equals_clarabel_through_qpsolvers() -> None:
    """The direct call gives Clarabel the same problem qpsolvers does (upper triangle of
    a symmetric P is all Clarabel reads): the same x to round-off."""
    entry = solvers.REGISTRY["clarabel"]
    via = QpsolversBackend(replace(entry, backend=QpsolversBackend), tol=1e-6)
    for relax in RELAX:
        qp = central_qp(2, relax)
        a, b = solvers.create("clarabel").solve(qp), via.solve(qp)
        assert a.found and b.found
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_infeasible_qp_reported_not_raised() -> None:
    """Two coincident robots: 0 <= gamma h < 0 cannot hold."""
    p = np.array([[0.0, 0.0], [0.0, 0.0]])
    t = np.array([[1.0, 0.0], [1.0, 0.0]])
    rows = RowParams(r_s=0.4, r_s_prime=0.4, r_a=0.8)
    qp = CentralBuilder(rows).build(
        p, np.ones(2), t, np.ones(2), np.zeros((2, 2)), np.array([[0, 1]])
    )
    for name in SOLVERS:
        res = solvers.create(name).solve(qp)
        assert not res.found and res.infeasible, name  # certified, not merely failed


def test_iteration_limit_is_a_failure_not_infeasibility() -> None:
    backend = solvers.create("osqp")
    backend.settings = {**backend.settings, "max_iter": 1, "polishing": False}
    res = backend.solve(central_qp(0, "none"))
    assert not res.found and not res.infeasible and "maximum iterations" in res.status


# A paper-sine state of cbf-central with relax=l1 (positions rounded to 1e-6 m) where OSQP,
# given the slack in its own units (linear cost w1 = 1e4), needed 19,225 ADMM iterations.
L1_STATE = [
    (5.179252, -0.179305),
    (4.786992, 1.039669),
    (4.62766, 2.057564),
    (4.170751, 2.791838),
    (3.977083, 4.201915),
    (5.820632, -0.657784),
    (5.45001, 0.590697),
    (5.349426, 1.711934),
    (4.970231, 2.822294),
    (4.448846, 3.554623),
    (6.081813, 0.09844),
    (5.967301, 1.201037),
    (5.677458, 2.441657),
    (5.267462, 3.565154),
    (4.861154, 4.266754),
    (6.778064, -0.295605),
    (6.599145, 0.710282),
    (6.295228, 1.933234),
    (5.973656, 3.189025),
    (5.661289, 4.268301),
]


def test_osqp_solves_the_l1_qp_with_the_slack_in_cost_units() -> None:
    """The slack scaled by 1 / w1 (osqp_direct.slack_scale): OSQP converges in < 2000
    iterations and agrees with the cvxpy reference on the unscaled QP."""
    from bench.sim import scenarios

    sc = scenarios.get("paper-sine")
    ctrl = sc.controller("cbf-central", relax="l1", warm=False)
    ctrl.velocities(np.array(L1_STATE), sc.v_max)
    assert ctrl.last.failed == ctrl.last.infeasible == 0
    assert 0 < ctrl.last.iterations < 2000
    qp = ctrl.qp
    assert qp.q[qp.slack_columns].min() == 1e4  # w1: the scaling is the back end's only
    check_against_reference("osqp", qp)


def test_osqp_silent_without_active_set(capfd: pytest.CaptureFixture[str]) -> None:
    """A lone robot in free flight has no active row: OSQP must still print nothing."""
    rows = RowParams(r_s=0.4, r_s_prime=0.4, r_a=0.8)
    qp = CentralBuilder(rows).build(
        np.array([[0.0, 0.0]]),
        np.ones(1),
        np.array([[1.0, 0.0]]),
        np.ones(1),
        np.zeros((1, 2)),
        np.empty((0, 2), dtype=np.intp),
    )
    res = solvers.create("osqp").solve(qp)
    assert res.found and res.x is not None
    np.testing.assert_allclose(res.x, [1.0, 0.0], atol=1e-9)
    assert capfd.readouterr().out == ""
