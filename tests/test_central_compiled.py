"""cbf-central impl="compiled" (controllers.compiled.central_kernel, METHODS.md 4.3, 4.6).

The compiled decomposed call against the python decomposed call (the same algorithm:
equal velocities to round-off, equal counts) and against the independent cvxpy
formulation of the full QP (objective to 1e-6 relative, every row held to the solver
tolerance), on seeded states: many singletons, one giant component (above dense_max:
the sparse rest), a mix, ``dense`` lattices at three densities and several M; hard,
quadratic and l1; an infeasible component certified, counted and recovered alone, a
failed recovery braking that component only; the union-find against scipy's
components; the parameters; the timing sweep's impl axis and a replay pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_decompose import OVERLAP, OVERLAP_VM, STATES, roll_out

import controllers
from bench.sim import runner, scenarios
from bench.tables.sweep import with_impls
from bench.timing.protocol import time_replay
from bench.timing.states import record_states
from controllers import ControllerError, decompose, solvers
from controllers.neighbours import find_neighbours
from controllers.qp_rows import row_violation
from tube import ConstantWidth, Curve, Tube

R_S, R_A = 0.4, 0.8
ROW_TOL = 1e-6  # osqp and daqp at tol 1e-6 (tests/test_solvers.py)
OBJ_RTOL = 1e-6
V_TOL = 1e-9  # compiled vs python decomposed velocities [m/s]: round-off
COUNTS = ("solves", "infeasible", "infeasible_pair", "failed", "recoveries", "brakes")
# "clipped" is left out: a speed within round-off of v_m is a tie either path may clip
PARTS = ("components", "free", "dense", "rest", "largest", "rows")


@pytest.fixture(scope="module")
def channel() -> Tube:
    """The channel 0 <= x <= 30, |y| <= 2 [m] of tests/test_decompose.py, as a real tube."""
    curve = Curve.from_waypoints([(0.0, 0.0), (30.0, 0.0)])
    return Tube(curve, ConstantWidth(-2.0, 2.0, curve.length), name="channel")


def pair(tube: Any, **kw: Any) -> tuple[Any, Any]:
    """(python decomposed, compiled) cbf-central with the same parameters."""
    make = lambda **o: controllers.create("cbf-central", tube=tube, r_s=R_S, r_a=R_A, **o)  # noqa: E731
    return make(decompose=True, **kw), make(impl="compiled", **kw)


def counts(info: Any) -> tuple[Any, ...]:
    return (*(getattr(info, c) for c in COUNTS), *(info.extra[k] for k in PARTS))


def check(py: Any, co: Any, p: np.ndarray, v_max: np.ndarray, nb: Any = None) -> Any:
    """Both calls at one state: equal velocities and counts; the compiled x solves the full
    QP (rows to ROW_TOL, objective = cvxpy's). Returns the compiled call's CallInfo."""
    v0 = py.velocities(p, v_max, nb)
    v1 = co.velocities(p, v_max, nb)
    np.testing.assert_allclose(v1, v0, rtol=0, atol=V_TOL)
    assert counts(co.last) == counts(py.last)
    assert co.last.max_slack == pytest.approx(py.last.max_slack, abs=1e-9)
    qp = co.compiled.full_qp()
    assert co.qp is None and qp.relax == py.qp.relax and len(qp.h) == co.last.extra["rows"]
    # a recovered part: the recovery solver's (Clarabel's) tolerance, as accepted
    tol = ROW_TOL if co.last.recoveries == 0 else co.options["row_check_tol"]
    assert row_violation(qp.G, qp.h, co.x) <= tol
    ref = solvers.create("cvxpy").solve(qp)
    assert ref.found and ref.x is not None, ref.status
    f, f_ref = qp.objective(co.x), qp.objective(ref.x)
    assert abs(f - f_ref) <= OBJ_RTOL * max(1.0, abs(f_ref)), (f, f_ref)
    return co.last


# -- the optimum -----------------------------------------------------------------------------
@pytest.mark.parametrize("relax", ["none", "quadratic", "l1"])
@pytest.mark.parametrize("kind", list(STATES))
@pytest.mark.parametrize("dense_max", [0, 16, 32])
def test_same_optimum_as_python_and_cvxpy(
    channel: Tube, kind: str, relax: str, dense_max: int
) -> None:
    """dense_max 0: every busy component in the sparse rest; 16: the 32-robot giant in the
    rest, the others by DAQP; 32: all by DAQP."""
    py, co = pair(channel, relax=relax, dense_max=dense_max)
    for seed in range(2):
        p, v_max = STATES[kind](seed)
        info = check(py, co, p, v_max)
        assert info.infeasible == info.failed == info.recoveries == 0
        e = info.extra
        if kind == "giant":
            assert e["components"] == 1 and e["rest"] == (len(p) if dense_max < len(p) else 0)
        if kind == "mixed" and dense_max == 16:
            assert e["dense"] > 0 and e["free"] > 0


@pytest.mark.parametrize(("robots", "density"), [(20, 2.0), (100, 1.0), (100, 2.0), (300, 0.2)])
def test_recorded_dense_states(robots: int, density: float) -> None:
    """The APF's states of ``dense`` (the timing sweep's), and the same states with the
    robots pushed together (every spacing x 0.7: pair rows bind, components above
    dense_max at density 2), on the preset's own tube."""
    sc = scenarios.get("dense", robots=robots, density=density)
    py, co = pair(sc.tube)
    for state in record_states(sc, k=2, horizon_s=2.0):
        p = state.positions
        for q in (p, p.mean(axis=0) + 0.7 * (p - p.mean(axis=0))):
            nb = find_neighbours(q, py.sense_radius)
            check(py, co, q, state.v_max, nb)
    if density == 2.0 and robots > co.dense_max:
        assert co.last.extra["largest"] > co.dense_max and co.last.extra["rest"] > 0


@pytest.mark.parametrize("pairs", ["certified", "all"])
def test_pair_forms(channel: Tube, pairs: str) -> None:
    """The call's own pairs (R*-certified, every pair): found in Python, passed in."""
    py, co = pair(channel, pairs=pairs)
    p, v_max = STATES["mixed"](3)
    info = check(py, co, p[:40], v_max[:40])
    if pairs == "all":
        assert info.extra["components"] == 1


# -- failures, per component -----------------------------------------------------------------
@pytest.mark.parametrize("dense_max", [0, 16])
def test_infeasible_component_recovered_alone(channel: Tube, dense_max: int) -> None:
    """The overlapping pair's component certified infeasible (by DAQP in the kernel, or by
    OSQP in the rest), counted, recovered by l1 alone: the python path's counts, and
    cvxpy's l1 optimum of the whole swarm."""
    py, co = pair(channel, relax="none", dense_max=dense_max)
    info = check(py, co, OVERLAP, OVERLAP_VM)
    assert (info.infeasible, info.infeasible_pair, info.failed) == (1, 1, 0)
    assert (info.recoveries, info.brakes) == (1, 0)
    assert info.solves == (3 if dense_max else 2)
    assert co.compiled.full_qp().relax == "l1" and info.max_slack > 0.1


def _raise(*_: Any, **__: Any) -> Any:
    raise RuntimeError("solver exploded")


def test_failed_recovery_brakes_only_its_component(
    channel: Tube, monkeypatch: pytest.MonkeyPatch
) -> None:
    py, co = pair(channel, relax="none")
    for ctrl in (py, co):
        monkeypatch.setattr(ctrl.recovery_backend, "solve", _raise)
    v0, v1 = py.velocities(OVERLAP, OVERLAP_VM), co.velocities(OVERLAP, OVERLAP_VM)
    np.testing.assert_allclose(v1, v0, atol=V_TOL)
    assert counts(co.last) == counts(py.last)
    info = co.last
    assert (info.infeasible, info.recoveries, info.brakes) == (1, 0, 2)
    assert np.all(v1[:2] == 0.0) and v1[2].tolist() == [1.0, 0.0] and v1[4, 0] > 0.0


# -- components, closed loop, parameters -------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_union_find_matches_decompose(seed: int) -> None:
    from controllers.compiled.central_kernel import components

    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 60))
    p = rng.uniform(0.0, [12.0, 3.0], (m, 2))
    pairs = np.ascontiguousarray(find_neighbours(p, 1.2).pairs, dtype=np.intp).reshape(-1, 2)
    labels = np.empty(m, dtype=np.intp)
    want = decompose.components(m, pairs)
    assert components(m, pairs, labels) == want.count
    np.testing.assert_array_equal(labels, want.labels)


@pytest.mark.parametrize("relax", ["none", "quadratic"])
def test_closed_loop_repeatable_and_equal(channel: Tube, relax: str) -> None:
    """Bit for bit from run to run (after reset()); the python decomposed loop's velocities
    within round-off."""
    py, co = pair(channel, relax=relax, dense_max=4)
    first = roll_out(co)
    np.testing.assert_array_equal(first, roll_out(co))
    np.testing.assert_allclose(first, roll_out(py), rtol=0, atol=1e-8)


def test_parameters(channel: Tube) -> None:
    make = lambda **o: controllers.create("cbf-central", tube=channel, r_s=R_S, r_a=R_A, **o)  # noqa: E731
    d = make(impl="compiled").describe()
    assert (d["impl"], d["decompose"], d["dense_max"]) == ("compiled", True, 48)
    assert "impl" not in make().describe()  # python: the rows of before match
    assert "impl" not in make(impl="python").describe()
    assert make(impl="compiled", decompose=True, dense_max=4).describe()["dense_max"] == 4
    with pytest.raises(ControllerError, match="impl=compiled solves the decomposed QP"):
        make(impl="compiled", decompose=False)
    with pytest.raises(ControllerError, match="impl must be one of python, compiled"):
        make(impl="fortran")
    sc = scenarios.get("helix-3d")  # 3-D: the same call, the tube rows' hold guard on
    d3 = sc.controller("cbf-central", impl="compiled").describe()
    assert (d3["impl"], d3["decompose"], d3["hold_s"]) == ("compiled", True, 0.01)


# -- three-dimensional tubes (METHODS.md 4.7) ------------------------------------------------
@pytest.mark.parametrize("relax", ["none", "quadratic", "l1"])
@pytest.mark.parametrize("dense_max", [0, 32])
def test_3d_same_optimum_as_python_and_cvxpy(relax: str, dense_max: int) -> None:
    """On perturbed dense-3d lattices (M = 100): the compiled 3-D call against the python
    decomposed call and cvxpy (``check``); dense_max = 0 sends every busy component to the
    sparse rest, 32 solves them dense with DAQP in the kernel."""
    sc = scenarios.get("dense-3d", robots=100)
    py, co = pair(sc.tube, relax=relax, dense_max=dense_max)
    rng = np.random.default_rng(7)
    busy = 0
    for _ in range(2):
        p = sc.positions + rng.normal(scale=0.15, size=sc.positions.shape)
        info = check(py, co, p, sc.v_max)
        assert co.x is not None and len(co.x) >= 3 * len(p)
        busy += info.extra["dense"] + info.extra["rest"]
    assert busy > 0 and info.solves > 0  # rows bind: not free flight


def test_3d_closed_loop_agrees_with_the_python_call() -> None:
    """helix-3d, 2 s (200 steps, the swarm at its densest), python runner: the compiled call
    and the python decomposed call give the same trajectory to 1e-9 m and the same counts."""
    sc = scenarios.get("helix-3d")
    runs = [
        runner.run(sc, sc.controller("cbf-central", **kw), t_max=2.0, record_trajectory=True)
        for kw in ({"decompose": True}, {"impl": "compiled"})
    ]
    a, b = (r.trajectory for r in runs)
    assert a is not None and b is not None and a.shape == b.shape == (201, 20, 3)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    for key in ("solves", "infeasible", "failed", "recoveries", "brakes"):
        assert runs[0].metrics[key] == runs[1].metrics[key], key
    assert runs[1].metrics["solves"] > 0


def test_timing_impl_axis_and_replay() -> None:
    """``--impl python,compiled`` gives cbf-central a cell per impl; a compiled replay pass
    times its centralized call and counts its solves."""
    assert with_impls(["cbf-central"], ["python", "compiled"]) == [
        ("cbf-central", "python"),
        ("cbf-central", "compiled"),
    ]
    sc = scenarios.get("dense", robots=20, density=2.0)
    states = record_states(sc, k=3, horizon_s=1.0)
    ctrl = sc.controller("cbf-central", impl="compiled")
    samples = time_replay(ctrl, states, controllers.CENTRALIZED, warmup=1)
    assert len(samples.total_ns) == 3 and samples.total_ns.min() > 0


def test_simulate_runs_it_in_the_compiled_loop(tmp_path: Any) -> None:
    """``simulate --impl compiled``: the compiled closed loop runs it (METHODS.md 3.3;
    tests/test_compiled_central_loop.py), and metrics.json says so."""
    from bench import cli, files

    out = tmp_path / "s"
    argv = ["simulate", "--scenario", "tello-lab", "--t-max", "0.3", "--no-figures"]
    assert (
        cli.main([*argv, "--controller", "cbf-central", "--impl", "compiled", "--out", str(out)])
        == 0
    )
    metrics = files.read_json(out / "metrics.json")
    assert (metrics["controller"], metrics["impl"], metrics["loop"]) == (
        "cbf-central",
        "compiled",
        "compiled",
    )
