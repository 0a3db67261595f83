"""The exact decomposition of cbf-central's QP (``controllers.decompose``, METHODS.md 4.3).

Components against a union-find; each dense block against the full QP's rows and
columns; the decomposed optimum against the undecomposed one and the independent cvxpy
formulation (objective to 1e-6 relative, every row held to the solver tolerance) on
seeded states: many singletons, one giant component, a mix, hard and relaxed, an
infeasible component recovered; counts; bit-for-bit repeatability; component sizes of
recorded ``dense`` states.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import controllers
from bench.sim import scenarios
from bench.tables.settings import controller_settings
from bench.timing.states import record_states
from controllers import ControllerError, decompose, solvers
from controllers.neighbours import find_neighbours
from controllers.qp_rows import CentralBuilder, RowParams, row_violation

R_S, R_A = 0.4, 0.8
RELAX = ["none", "quadratic", "l1"]
ROW_TOL = 1e-6  # osqp and daqp at tol 1e-6 (tests/test_solvers.py)
OBJ_RTOL = 1e-6

Make = Callable[..., Any]


@pytest.fixture
def make(make_straight_tube: Callable[..., Any]) -> Make:
    """cbf-central in the channel 0 <= x <= 30, |y| <= 2 [m] (conftest.StraightTube)."""
    tube = make_straight_tube(length=30.0, half_width=2.0)
    return lambda **kw: controllers.create("cbf-central", tube=tube, r_s=R_S, r_a=R_A, **kw)


# -- states ------------------------------------------------------------------------------
def singletons(seed: int, m: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Robots more than 1.2 m apart (no pair rows); a third close to a wall, some past
    r_s' (d_t in (0.3, 0.4): their tube row binds, feasibly)."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while len(pts) < m:
        y = rng.choice([rng.uniform(-1.5, 1.5), rng.choice([-1, 1]) * rng.uniform(1.3, 1.7)])
        c = np.array([rng.uniform(0.5, 28.0), y])
        if all(np.hypot(*(c - q)) > 1.25 for q in pts):
            pts.append(c)
    return np.array(pts), rng.uniform(0.5, 3.0, m)


def giant(seed: int, cols: int = 8, rows: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A lattice 0.85 m apart (every neighbour within 1.2 m: one component), jittered,
    fast robots behind slow ones so that pair rows bind."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(1.0 + 0.85 * np.arange(cols), 0.85 * (np.arange(rows) - (rows - 1) / 2))
    p = np.stack([x.ravel(), y.ravel()], axis=1) + rng.uniform(-0.01, 0.01, (cols * rows, 2))
    v_max = np.where(x.ravel() < 1.0 + 0.85 * cols / 2, 3.0, 0.8) * rng.uniform(0.9, 1.0, len(p))
    return p, v_max


def mixed(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Clusters of 1 to 9 robots 0.85 m apart, 2.5 m between clusters, random speeds."""
    rng = np.random.default_rng(seed)
    pts, x0 = [], 0.5
    while x0 < 27.0:
        n_x, n_y = rng.integers(1, 4), rng.integers(1, 4)
        for i in range(n_x):
            for j in range(n_y):
                pts.append([x0 + 0.85 * i, 0.85 * (j - (n_y - 1) / 2)])
        x0 += 0.85 * (n_x - 1) + 2.5
    p = np.array(pts) + rng.uniform(-0.02, 0.02, (len(pts), 2))
    return p, rng.uniform(0.5, 3.0, len(p))


STATES = {"singletons": singletons, "giant": giant, "mixed": mixed}


def reference(qp: Any) -> float:
    """The optimum of the full QP by the independent cvxpy formulation (Clarabel, 1e-10)."""
    ref = solvers.create("cvxpy").solve(qp)
    assert ref.found and ref.x is not None, ref.status
    return qp.objective(ref.x)


def check_optimum(ctrl: Any) -> None:
    """ctrl's last x solves its last (full) QP: rows hold, objective = the reference's."""
    qp, x = ctrl.qp, ctrl.x
    assert row_violation(qp.G, qp.h, x) <= ROW_TOL
    f, f_ref = qp.objective(x), reference(qp)
    assert abs(f - f_ref) <= OBJ_RTOL * max(1.0, abs(f_ref)), (f, f_ref)


# -- components ----------------------------------------------------------------------------
def union_find(m: int, pairs: np.ndarray) -> np.ndarray:
    root = list(range(m))

    def find(a: int) -> int:
        while root[a] != a:
            a = root[a]
        return a

    for i, j in pairs.tolist():
        root[find(i)] = find(j)
    return np.array([find(i) for i in range(m)])


def test_components_closed_forms() -> None:
    c = decompose.components(5, np.array([[1, 3], [3, 4]]))
    assert c.labels.tolist() == [0, 1, 2, 1, 1] and c.sizes.tolist() == [1, 3, 1]
    c = decompose.components(3, np.empty((0, 2), dtype=np.intp))
    assert c.labels.tolist() == [0, 1, 2] and c.count == 3
    c = decompose.components(4, np.array([[2, 3]]))  # numbered by smallest robot
    assert c.labels.tolist() == [0, 1, 2, 2]


@pytest.mark.parametrize("seed", range(5))
def test_components_match_union_find(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 12, (200, 2))
    pairs = find_neighbours(p, 1.0).pairs
    c = decompose.components(len(p), pairs)
    roots = union_find(len(p), pairs)
    same = roots[:, None] == roots[None, :]
    np.testing.assert_array_equal(c.labels[:, None] == c.labels[None, :], same)
    first = [int(np.flatnonzero(c.labels == k)[0]) for k in range(c.count)]
    assert first == sorted(first)  # numbered in the order of their smallest robot


@pytest.mark.parametrize("relax", RELAX)
def test_dense_blocks_are_the_full_qps_rows(relax: str) -> None:
    """Each block is the full QP restricted to its component's rows and columns, in order."""
    p, v_max = mixed(0)
    m = len(p)
    t = np.tile([1.0, 0.0], (m, 1))
    d_t = 2.0 - np.abs(p[:, 1])
    g = np.stack([np.zeros(m), -np.sign(p[:, 1])], axis=1)
    pairs = find_neighbours(p, R_A + R_S).pairs
    qp = CentralBuilder(RowParams(R_S, R_S, R_A, relax=relax)).build(p, v_max, t, d_t, g, pairs)
    comps = decompose.components(m, pairs)
    part = decompose.split(qp, comps, dense_max=m, free_tol=-1.0)  # every component dense
    assert part.free == 0 and part.dense == comps.count and len(part.rest) == 0
    G = qp.G.toarray()
    covered_rows = 0
    for b in part.blocks:
        rows = np.flatnonzero(np.abs(G[:, b.columns]).sum(axis=1) > 0)
        np.testing.assert_array_equal(b.G, G[np.ix_(rows, b.columns)])
        np.testing.assert_array_equal(b.h, qp.h[rows])
        np.testing.assert_array_equal(b.q, qp.q[b.columns])
        np.testing.assert_array_equal(np.diag(b.P), qp.P.diagonal()[b.columns])
        assert (b.rows["pair"].stop, len(b.h)) == (
            int(np.isin(qp.pairs[:, 0], b.robots).sum()),
            b.rows["slack"].stop,
        )
        covered_rows += len(rows)
    assert covered_rows == len(qp.h)


# -- the optimum ------------------------------------------------------------------------------
@pytest.mark.parametrize("relax", RELAX)
@pytest.mark.parametrize("kind", list(STATES))
@pytest.mark.parametrize("dense_max", [0, 16])
def test_same_optimum_as_undecomposed_and_cvxpy(
    make: Make, kind: str, relax: str, dense_max: int
) -> None:
    """dense_max 0: every busy component in the sparse rest; 16: most by DAQP."""
    whole = make(relax=relax)
    parts = make(relax=relax, decompose=True, dense_max=dense_max)
    for seed in range(2):
        p, v_max = STATES[kind](seed)
        v0 = whole.velocities(p, v_max)
        v1 = parts.velocities(p, v_max)
        info = parts.last
        assert info.infeasible == info.failed == info.recoveries == 0
        check_optimum(parts)
        np.testing.assert_allclose(v1, v0, atol=1e-4)
        assert abs(whole.qp.objective(whole.x) - parts.qp.objective(parts.x)) <= OBJ_RTOL * max(
            1.0, abs(whole.qp.objective(whole.x))
        )
        e = info.extra
        assert e["free"] + e["dense"] + (e["rest"] > 0) <= e["components"]
        if kind == "giant":
            assert e["components"] == 1 and e["largest"] == len(p)
            assert e["rest"] == (len(p) if dense_max < len(p) else 0)
        if kind == "singletons":
            assert e["components"] == len(p) and e["dense"] + e["free"] >= (dense_max > 0) * 30
            assert e["free"] < len(p)  # some tube rows bind


def test_free_components_take_v_hat(make: Make) -> None:
    """Singletons far from the walls: x0 = v_hat is the optimum, no solve at all."""
    p = np.array([[1.0, 0.0], [3.0, 0.5], [6.0, -0.5]])
    ctrl = make(decompose=True)
    v = ctrl.velocities(p, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(v, [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], rtol=1e-15)
    info = ctrl.last
    assert (info.solves, info.iterations, info.solve_ns) == (0, 0, 0)
    assert info.extra["free"] == 3 and info.extra["dense"] == 0


@pytest.mark.parametrize("pairs", ["certified", "all"])
def test_pair_forms(make: Make, pairs: str) -> None:
    whole, parts = make(pairs=pairs), make(pairs=pairs, decompose=True)
    p, v_max = mixed(3)
    p, v_max = p[:40], v_max[:40]
    np.testing.assert_allclose(parts.velocities(p, v_max), whole.velocities(p, v_max), atol=1e-4)
    check_optimum(parts)
    if pairs == "all":
        assert parts.last.extra["components"] == 1


# -- failures: per component --------------------------------------------------------------------
OVERLAP = np.array([[1.0, 0.0], [1.05, 0.02], [3.0, 1.0], [8.0, 0.0], [8.9, 0.0]])
OVERLAP_VM = np.array([1.0, 1.0, 1.0, 3.0, 1.0])  # robot 3 catches up with 4: its row binds


@pytest.mark.parametrize("dense_max", [0, 16])
def test_infeasible_component_recovered_alone(make: Make, dense_max: int) -> None:
    """The overlapping pair's component is certified infeasible (by DAQP, or by OSQP in
    the rest with dense_max 0) and recovered by l1 on its own; the rest is solved hard.
    By the exact penalty that is the l1 optimum of the whole swarm (cvxpy's)."""
    parts = make(relax="none", decompose=True, dense_max=dense_max)
    v = parts.velocities(OVERLAP, OVERLAP_VM)
    info = parts.last
    assert (info.infeasible, info.infeasible_pair, info.failed) == (1, 1, 0)
    assert (info.recoveries, info.brakes) == (1, 0)
    # dense: the pair, its recovery, the pair 3-4; rest: both pairs together, recovered
    assert info.solves == (3 if dense_max else 2)
    assert parts.qp.relax == "l1" and info.max_slack > 0.1
    check_optimum(parts)  # the full l1 QP, with every robot's slack
    ref = solvers.create("cvxpy").solve(parts.qp)
    assert ref.x is not None
    # the objective is ~1e3 (w1 = 1e4 times the slack): 1e-10 of it is 3e-4 m/s in v
    np.testing.assert_allclose(v, parts.qp.velocities(ref.x), atol=1e-3)
    assert v[2].tolist() == [1.0, 0.0]  # alone and free: v_hat exactly
    if dense_max:
        np.testing.assert_array_equal(parts.qp.slack(parts.x)[2:], 0.0)


def _raise(*_: Any, **__: Any) -> Any:
    raise RuntimeError("solver exploded")


def test_brake_only_the_failing_component(make: Make, monkeypatch: pytest.MonkeyPatch) -> None:
    ctrl = make(relax="none", decompose=True)
    monkeypatch.setattr(ctrl.dense_backend, "solve", _raise)
    monkeypatch.setattr(ctrl.recovery_backend, "solve", _raise)
    v = ctrl.velocities(OVERLAP, OVERLAP_VM)
    info = ctrl.last
    # components {0, 1} and {3, 4} are busy, {2} is free
    assert (info.failed, info.recoveries, info.brakes, info.solves) == (2, 0, 4, 4)
    assert np.all(v[[0, 1, 3, 4]] == 0.0) and v[2, 0] == pytest.approx(1.0)


# -- counts and repeatability ---------------------------------------------------------------------
def test_counts_sum_over_solves(make: Make) -> None:
    ctrl = make(decompose=True, dense_max=4)
    p, v_max = mixed(5)
    ctrl.velocities(p, v_max)
    info, e = ctrl.last, ctrl.last.extra
    assert e["dense"] > 0 and e["rest"] > 0
    assert info.solves == e["dense"] + 1  # each dense component, the rest once
    assert info.iterations >= info.solves and info.solve_ns > 0
    assert e["components"] == decompose.components(len(p), find_neighbours(p, 1.2).pairs).count


def roll_out(ctrl: Any, steps: int = 60, dt: float = 0.03) -> np.ndarray:
    p, v_max = mixed(7)
    ctrl.reset()
    out = []
    for _ in range(steps):
        v = ctrl.velocities(p, v_max)
        out.append(v.copy())
        p = p + v * dt
    return np.array(out)


@pytest.mark.parametrize("relax", ["none", "quadratic"])
def test_closed_loop_repeatable_and_equal(make: Make, relax: str) -> None:
    """Bit for bit from run to run (a fresh controller, and after reset()); the
    undecomposed controller's velocities within solver tolerance."""
    a = make(relax=relax, decompose=True, dense_max=4)
    first = roll_out(a)
    np.testing.assert_array_equal(first, roll_out(a))
    np.testing.assert_array_equal(first, roll_out(make(relax=relax, decompose=True, dense_max=4)))
    np.testing.assert_allclose(first, roll_out(make(relax=relax)), atol=1e-4)


def test_parameters(make: Make) -> None:
    d = make().describe()
    assert "decompose" not in d and "dense_max" not in d  # off: the rows of before match
    held = controller_settings(make(), {})  # nor a dense back end's settings
    assert not any(k.startswith("dense") for k in held), sorted(held)
    assert "dense_backend_settings" in controller_settings(make(decompose=True), {})
    d = make(decompose=True, dense_max=8).describe()
    assert (d["decompose"], d["dense_max"]) == (True, 8)
    for kw, match in [
        ({"decompose": "yes"}, "decompose must be true or false"),
        ({"dense_max": -1}, "dense_max must be an integer"),
        ({"dense_max": 2.5}, "dense_max must be an integer"),
    ]:
        with pytest.raises(ControllerError, match=match):
            make(**kw)


# -- component sizes of recorded states (the table of METHODS.md 4.3) -----------------------------
@pytest.mark.parametrize(("density", "alone", "largest"), [(0.2, 1.0, None), (2.0, None, 1.0)])
def test_size_distribution_of_recorded_states(
    density: float, alone: float | None, largest: float | None
) -> None:
    """At density 0.2 (spacing 2.8 m) robots start alone; at 2 (0.88 m) the sensing graph
    of the lattice is connected: one component."""
    sc = scenarios.get("dense", robots=20, density=density)
    states = record_states(sc, k=2, horizon_s=0.05)
    radius = sc.r_a + sc.r_s
    dist = decompose.size_distribution(
        [s.positions for s in states], lambda p: find_neighbours(p, radius).pairs
    )
    assert dist["states"] == 2 and dist["robots"] == 20
    if alone is not None:
        assert dist["alone"] == alone and dist["components"] == 20
    if largest is not None:
        assert dist["largest_mean"] == largest and dist["median"] == 20
