"""cbf-distributed's free check (``free_check``, METHODS.md 4.4): a robot whose rows all hold
at x0 = (v_hat_i, 0) to ``FREE_TOL`` takes x0 without a solve.

Against the solved QP (free_check off): the same velocities to the solver tolerance (a free
robot's DAQP answer is x0 up to its tolerance), bit for bit for the robots that are not free
(the same rows, the same solve), and the free robots' solves missing from the counts; on
seeded and recorded states, 2-D and 3-D, python and compiled, every relaxation, order 2.
Compiled against python: the same free robots and velocities within 1e-12 m/s (the frames
agree to the last bits; a free robot's x0 is v_m t_c in both). A state built so that some
robots are free and others not (counts exact); a row violated at x0 by 2 FREE_TOL is not
free, by FREE_TOL / 2 it is. The free answers against cvxpy's optimum of the robot's QP.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import controllers
from bench.sim import scenarios
from bench.timing.states import record_states
from controllers import ControllerError, solvers
from controllers.cbf_distributed import free_point
from controllers.defaults import FREE_TOL
from controllers.neighbours import find_neighbours
from controllers.qp_rows import row_violation
from tube import ConstantWidth, Curve, Tube

RELAX = ["quadratic", "none", "l1"]
SOLVER_TOL = 1e-6  # DAQP at tol 1e-6: a solved free robot's answer is x0 to this [m/s]
COMPILED_TOL = 1e-12  # compiled vs python with the free check [m/s]
COUNTS = ("infeasible", "infeasible_pair", "failed", "recoveries", "brakes")


def seeded(sc: Any, seed: int, scale: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = np.asarray(sc.positions, dtype=float) + rng.normal(scale=scale, size=sc.positions.shape)
    return p, np.asarray(sc.v_max, dtype=float)


def recorded(name: str, k: int = 2, horizon_s: float = 1.0, **kw: Any) -> list[Any]:
    sc = scenarios.get(name, **kw)
    return [(sc, s.positions, s.v_max) for s in record_states(sc, k=k, horizon_s=horizon_s)]


def per_robot(ctrl: Any, p: np.ndarray, v: np.ndarray, nb: Any) -> tuple[np.ndarray, list[Any]]:
    """Each robot's own call: velocities (M, dim) and each call's CallInfo."""
    out, infos = np.empty_like(p), []
    for i in range(len(p)):
        out[i] = ctrl.velocity_one(p[i], v[i], p[nb.of(i)])
        infos.append(ctrl.last)
    return out, infos


def check_against_solved(sc: Any, p: np.ndarray, v: np.ndarray, relax: str, impl: str) -> int:
    """free_check on vs off on one state: returns the free robots."""
    off = sc.controller("cbf-distributed", relax=relax, impl=impl)
    on = sc.controller("cbf-distributed", relax=relax, impl=impl, free_check=True)
    nb = find_neighbours(p, off.sense_radius)
    v_off, i_off = per_robot(off, p, v, nb)
    v_on, i_on = per_robot(on, p, v, nb)
    free = np.array([i.free for i in i_on])
    assert set(free.tolist()) <= {0, 1} and all(i.free == 0 for i in i_off)
    busy = free == 0
    np.testing.assert_array_equal(v_on[busy], v_off[busy])  # the same rows, the same solve
    assert np.abs(v_on - v_off).max(initial=0.0) <= SOLVER_TOL
    for f in COUNTS:
        assert sum(getattr(i, f) for i in i_on) == sum(getattr(i, f) for i in i_off), f
    assert all(
        i.solves == 0 and i.iterations == 0 and i.solve_ns == 0
        for i, b in zip(i_on, free, strict=True)
        if b
    )
    assert sum(i.solves for i in i_on) == sum(i.solves for i in i_off) - int(free.sum())
    # a free robot's answer is x0 = v_m t_c (its own QP's, held in ctrl.qp for python)
    all_on = on.velocities(p, v, nb)  # the all-robots call sums the robots' figures
    np.testing.assert_array_equal(all_on, v_on)
    assert on.last.free == int(free.sum())
    return int(free.sum())


# -- 2-D -------------------------------------------------------------------------------------
@pytest.mark.parametrize("impl", ["python", "compiled"])
@pytest.mark.parametrize("relax", RELAX)
def test_free_answers_equal_the_solved_ones_on_seeded_states(relax: str, impl: str) -> None:
    free = total = 0
    for name, seed in (("dense", 0), ("squeeze", 1), ("paper-sine", 2)):
        sc = scenarios.get(name, robots=100) if name == "dense" else scenarios.get(name)
        p, v = seeded(sc, seed)
        free += check_against_solved(sc, p, v, relax, impl)
        total += len(p)
    assert 0 < free < total  # both kinds met


@pytest.mark.parametrize("impl", ["python", "compiled"])
@pytest.mark.parametrize("relax", RELAX)
def test_free_answers_equal_the_solved_ones_on_recorded_states(relax: str, impl: str) -> None:
    free = total = 0
    for sc, p, v in recorded("dense", robots=100):
        free += check_against_solved(sc, p, v, relax, impl)
        total += len(p)
    assert free > total // 2  # the APF's states: most robots are free


@pytest.mark.parametrize("relax", RELAX)
def test_compiled_equals_python(relax: str) -> None:
    states = recorded("dense", robots=100)
    sc = states[0][0]
    states += [(sc, *seeded(sc, 7, scale=0.2))]
    py = sc.controller("cbf-distributed", relax=relax, free_check=True)
    cc = sc.controller("cbf-distributed", relax=relax, free_check=True, impl="compiled")
    assert cc.describe() == {**py.describe(), "impl": "compiled"}
    for _, p, v in states:
        nb = find_neighbours(p, py.sense_radius)
        vp, vc = py.velocities(p, v, nb), cc.velocities(p, v, nb)
        assert np.abs(vp - vc).max() <= COMPILED_TOL
        for f in ("free", "solves", "iterations", *COUNTS):
            assert getattr(py.last, f) == getattr(cc.last, f), f
        _, t = cc.compiled.timed_distributed(p, v, nb)
        assert int(t.free.sum()) == cc.last.free and (t.solve_ns[t.free == 1] == 0).all()


# -- a built state ---------------------------------------------------------------------------
def straight(length: float = 30.0, half_width: float = 2.0) -> Tube:
    curve = Curve.from_waypoints([(0.0, 0.0), (length, 0.0)])
    return Tube(curve, ConstantWidth(-half_width, half_width, curve.length), name="straight")


R_S, R_A = 0.2, 0.4


def make(impl: str = "python", **kw: Any) -> Any:
    return controllers.create(
        "cbf-distributed", tube=straight(), r_s=R_S, r_a=R_A, impl=impl, free_check=True, **kw
    )


@pytest.mark.parametrize("impl", ["python", "compiled"])
@pytest.mark.parametrize("relax", RELAX)
def test_some_robots_free_and_others_not(relax: str, impl: str) -> None:
    """Alone on the centre line: free. A pair 0.5 m apart in line (sensed: 0.6 m), both at
    1 m/s: the follower's row 2 d v = 1 > (gamma_m / 2)(d^2 - 4 r_s^2) = 0.225 binds (busy),
    the leader's -1 < 0.225 holds (free). Near the wall (d_t = 0.15 < r_s' = 0.2): its tube
    row 0 <= gamma_t (d_t - r_s') < 0 fails (busy). Two of four free."""
    ctrl = make(impl, relax=relax)
    p = np.array([[3.0, 0.0], [10.0, 0.0], [10.5, 0.0], [20.0, 1.85]])
    v = np.ones(4)
    nb = find_neighbours(p, ctrl.sense_radius)
    assert [list(nb.of(i)) for i in range(4)] == [[], [2], [1], []]
    got = ctrl.velocities(p, v, nb)
    assert ctrl.last.free == 2 and ctrl.last.solves == 2
    flags = []
    for i in range(4):
        ctrl.velocity_one(p[i], v[i], p[nb.of(i)])
        flags.append(ctrl.last.free)
    assert flags == [1, 0, 1, 0]
    np.testing.assert_array_equal(got[[0, 2]], [[1.0, 0.0], [1.0, 0.0]])  # x0 = v_m t_c
    assert got[1, 0] < 0.5 and got[3, 1] < 0.0  # the follower slows, the wall robot turns away


def violated_by(excess: float, gamma_m: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Robot 0 behind robot 1 (d = 0.5 m in line) at the speed v_m whose pair row is violated
    at x0 = (v_m, 0) by ``excess``: 2 d v_m - (gamma_m / 2)(d^2 - 4 r_s^2) = excess."""
    d = 0.5
    v0 = ((0.5 * gamma_m) * (d * d - 4.0 * R_S * R_S) + excess) / (2.0 * d)
    return np.array([[10.0, 0.0], [10.0 + d, 0.0]]), np.array([v0, 1.0])


@pytest.mark.parametrize("impl", ["python", "compiled"])
@pytest.mark.parametrize("relax", RELAX)
def test_a_row_violated_by_twice_free_tol_is_not_free(relax: str, impl: str) -> None:
    for excess, free in ((2.0 * FREE_TOL, 0), (0.5 * FREE_TOL, 1), (-0.5 * FREE_TOL, 1)):
        ctrl = make(impl, relax=relax)
        p, v = violated_by(excess)
        if impl == "python":  # the built row is violated by the excess, to round-off
            ctrl.velocity_one(p[0], v[0], p[1:])
            qp = ctrl.qp
            x0 = np.zeros(len(qp.q))
            x0[:2] = (v[0], 0.0)
            assert abs(float((qp.G @ x0 - qp.h).max()) - max(excess, 0.0)) < 1e-13
        out = ctrl.velocity_one(p[0], v[0], p[1:])
        assert ctrl.last.free == free and ctrl.last.solves == 1 - free, excess
        if free:
            np.testing.assert_array_equal(out, [v[0], 0.0])
        else:  # solved: within the solver tolerance of x0
            assert np.abs(out - [v[0], 0.0]).max() <= SOLVER_TOL


def test_free_point_needs_every_row() -> None:
    ctrl = make()
    p, v = violated_by(2.0 * FREE_TOL)
    ctrl.velocity_one(p[0], v[0], p[1:])
    qp = ctrl.qp
    assert free_point(qp, FREE_TOL) is None and free_point(qp, 3.0 * FREE_TOL) is not None
    h = qp.h.copy()
    qp.h[:] = np.nan  # NaN rows are not free
    assert free_point(qp, FREE_TOL) is None
    qp.h[:] = h


# -- cvxpy -----------------------------------------------------------------------------------
@pytest.mark.parametrize("relax", RELAX)
def test_free_answers_are_cvxpy_optima(relax: str) -> None:
    """For a few robots of a recorded state, free or not, the answer with the free check
    solves the robot's QP: its rows hold, its objective is cvxpy's optimum (Clarabel)."""
    sc, p, v = recorded("dense", k=1, robots=100)[0]
    ctrl = sc.controller("cbf-distributed", relax=relax, free_check=True)
    ref = solvers.create("cvxpy")
    checked = {0: 0, 1: 0}  # solved, free
    for p_k, v_k in ((p, v), seeded(sc, 5, scale=0.2)):
        nb = find_neighbours(p_k, ctrl.sense_radius)
        for i in range(len(p_k)):
            ctrl.velocity_one(p_k[i], v_k[i], p_k[nb.of(i)])
            kind = ctrl.last.free
            if checked[kind] >= 6:
                continue
            checked[kind] += 1
            qp, x = ctrl.qp, ctrl.x
            res = ref.solve(qp)
            assert res.found and res.x is not None
            assert row_violation(qp.G, qp.h, x) <= SOLVER_TOL
            f, f_ref = qp.objective(x), qp.objective(res.x)
            assert abs(f - f_ref) <= 1e-6 * max(1.0, abs(f_ref)), (i, f, f_ref)
    assert checked == {0: 6, 1: 6}


# -- 3-D -------------------------------------------------------------------------------------
def states_3d() -> list[Any]:
    sc = scenarios.get("helix-3d")
    out = [(sc, np.asarray(sc.positions, dtype=float), np.asarray(sc.v_max, dtype=float))]
    out += [(sc, *seeded(sc, seed, scale=0.1)) for seed in range(2)]
    return out + recorded("helix-3d", k=1, horizon_s=2.0)


@pytest.mark.parametrize("impl", ["python", "compiled"])
@pytest.mark.parametrize("relax", RELAX)
def test_free_check_in_3d(relax: str, impl: str) -> None:
    free = total = 0
    for sc, p, v in states_3d():
        free += check_against_solved(sc, p, v, relax, impl)
        total += len(p)
    assert 0 < free < total


@pytest.mark.parametrize("relax", RELAX)
def test_compiled_equals_python_in_3d(relax: str) -> None:
    """The 3-D rows differ in the last bits (``cbf3d_kernel``): velocities within 1e-12 m/s
    and the same free robots."""
    for sc, p, v in states_3d():
        py = sc.controller("cbf-distributed", relax=relax, free_check=True)
        cc = sc.controller("cbf-distributed", relax=relax, free_check=True, impl="compiled")
        nb = find_neighbours(p, py.sense_radius)
        vp, vc = py.velocities(p, v, nb), cc.velocities(p, v, nb)
        assert np.abs(vp - vc).max() <= COMPILED_TOL
        for f in ("free", "solves", *COUNTS):
            assert getattr(py.last, f) == getattr(cc.last, f), f


# -- order 2 ---------------------------------------------------------------------------------
@pytest.mark.parametrize("relax", RELAX)
def test_order2_free_check(relax: str) -> None:
    """order=2: x0 is the nominal acceleration a_hat (the order-2 rows checked there)."""
    sc = scenarios.get("squeeze")
    kw = {"order": 2, "a_max": 5.0, "period": 0.01, "relax": relax}
    off = sc.controller("cbf-distributed", **kw)
    on = sc.controller("cbf-distributed", free_check=True, **kw)
    rng = np.random.default_rng(3)
    p, vm = seeded(sc, 3)
    vel = vm[:, None] * np.array([1.0, 0.0]) * rng.uniform(0.6, 1.0, (len(p), 1))
    a_off = off.velocities(p, vm, robot_velocities=vel)
    a_on = on.velocities(p, vm, robot_velocities=vel)
    assert 0 < on.last.free < len(p)
    assert np.abs(a_on - a_off).max() <= 1e-5  # accelerations [m/s^2], DAQP at tol 1e-6
    assert on.last.solves == off.last.solves - on.last.free


# -- the parameter ---------------------------------------------------------------------------
def test_parameter_is_checked_and_described() -> None:
    with pytest.raises(ControllerError, match="free_check"):
        controllers.create("cbf-distributed", tube=straight(), r_s=R_S, r_a=R_A, free_check="yes")
    plain = controllers.create("cbf-distributed", tube=straight(), r_s=R_S, r_a=R_A)
    assert "free_check" not in plain.describe()  # so that rows made before it match
    assert make().describe()["free_check"] is True
    with pytest.raises(ControllerError, match="unknown parameter"):
        controllers.create("cbf-central", tube=straight(), r_s=R_S, r_a=R_A, free_check=True)


def test_compiled_closed_loop_counts_free_robots() -> None:
    """The compiled closed loop takes the setting through CBFParams: the same run as the
    python loop with the compiled controller, each step's robots free or solved."""
    from bench.sim import runner

    sc = scenarios.get("dense", robots=30)
    runs = {
        loop: runner.run(
            sc,
            sc.controller("cbf-distributed", impl="compiled", free_check=True),
            t_max=0.3,
            closed_loop=loop,
        )
        for loop in ("python", "compiled")
    }
    a, b = runs["python"], runs["compiled"]
    assert [i.free for i in a.call_infos] == [i.free for i in b.call_infos]
    assert sum(i.free for i in b.call_infos) > 0
    active = b.steps["active"].to_numpy()[1:]
    for info, m in zip(b.call_infos, active, strict=False):
        assert info.free + info.solves - info.recoveries - info.brakes == m
    assert math.isfinite(float(b.steps["active"].sum()))
