"""The compiled closed loop (bench.sim.compiled_loop, controllers.compiled.loop) against the
python runner, and its cell-list neighbour search against controllers.find_neighbours.

The compiled loop runs the python loop's steps with the same compiled controller, so
every figure is asserted bit for bit; the tolerances the brief asks for (1e-12 m/s for
one step, 1e-9 m over 200 steps) are asserted too, as the weaker statements.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import controllers
from bench.sim import compiled_loop, metrics, runner, scenarios, step_checks
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import ScenarioError
from bench.sim.state_sampler import StateSampler
from controllers.compiled import closed_loop
from controllers.compiled.cells import cell_capacity, closest_pair, neighbours
from controllers.compiled.loop import pairwise_sum

COMPILED = ("apf", "apf-panel", "cbf-distributed")


# -- the cell list ---------------------------------------------------------------------------
def cell_neighbours(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``cells.neighbours`` as (indptr, indices), the list grown until it fits."""
    m = len(pos)
    pos = np.ascontiguousarray(pos, dtype=float)
    start = np.zeros(cell_capacity(m) + 1, dtype=np.int64)
    order, cell = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    indptr, indices = np.zeros(m + 1, dtype=np.int64), np.zeros(1, dtype=np.int64)
    w = neighbours(pos, m, radius, start, order, cell, indptr, indices)
    if w < 0:
        indices = np.zeros(-w, dtype=np.int64)
        w = neighbours(pos, m, radius, start, order, cell, indptr, indices)
    return indptr, indices[:w]


def cell_closest(pos: np.ndarray, h: float) -> float:
    m = len(pos)
    start = np.zeros(cell_capacity(m) + 1, dtype=np.int64)
    order, cell = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    return float(np.sqrt(closest_pair(np.ascontiguousarray(pos), m, h, start, order, cell)))


def assert_same_neighbours(pos: np.ndarray, radius: float) -> int:
    want = controllers.find_neighbours(pos, radius)
    indptr, indices = cell_neighbours(pos, radius)
    np.testing.assert_array_equal(indptr, want.indptr)
    np.testing.assert_array_equal(indices, want.indices)
    return len(indices)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("m", [0, 1, 2, 7, 60, 400, 3000])
def test_cell_list_gives_find_neighbours_sets_and_order(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    side = np.sqrt(max(m, 1)) * rng.uniform(0.2, 3.0)  # from sparse to dense swarms
    pos = rng.uniform(-side, side, (m, 2)) + rng.uniform(-1e3, 1e3, 2)
    if m > 10:  # a stretched swarm (a tube) and a cluster of coincident robots
        pos[: m // 2, 0] *= 20.0
        pos[-3:] = pos[-4]
    for radius in (0.3, 1.0, 2.5):
        assert_same_neighbours(pos, radius)


def test_cell_list_on_cell_borders_and_at_the_radius() -> None:
    # a lattice of spacing exactly R: every pair at distance R is a neighbour pair,
    # and the robots lie on the cell borders of the grid's origin
    radius = 0.8
    g = np.arange(12) * radius
    pos = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    assert assert_same_neighbours(pos, radius) > 2 * len(pos)
    # pairs at R (1 +- 1 ulp) along and across the axes, and diagonals
    rng = np.random.default_rng(3)
    base = rng.uniform(-5, 5, (200, 2))
    step = np.array([radius, 0.0])
    for f in (np.nextafter(1.0, 0.0), 1.0, np.nextafter(1.0, 2.0)):
        pos = np.concatenate([base, base + f * step, base + f * step[::-1]])
        assert_same_neighbours(pos, radius)
        diag = np.concatenate([base, base + f * radius * np.array([0.6, 0.8])])
        assert_same_neighbours(diag, radius)


def test_cell_list_on_dense_states_of_a_run() -> None:
    sc = scenarios.get("dense", robots=2000)
    ctrl = sc.controller("apf")
    assert_same_neighbours(sc.positions, ctrl.sense_radius)  # rows 1.25 m apart: none
    for f in (0.9, 0.5, 0.1):  # the rows pushed together: from a few to ~40 neighbours
        squeezed = sc.positions * f
        assert assert_same_neighbours(squeezed, ctrl.sense_radius) > len(squeezed)


@pytest.mark.parametrize("m", [2, 3, 50, 64, 65, 500, 5000])
def test_closest_pair_is_the_metrics_minimum_bit_for_bit(m: int) -> None:
    rng = np.random.default_rng(m)
    pos = rng.uniform(0, np.sqrt(m) * 2.0, (m, 2))
    for h in (0.0, 0.05, 1.0, 100.0):  # a start cell far below and far above the minimum
        assert cell_closest(pos, h) == metrics.min_pair_distance(pos)
    pos[m // 2] = pos[0]  # coincident robots
    assert cell_closest(pos, 1.0) == 0.0 == metrics.min_pair_distance(pos)
    far = np.array([[0.0, 0.0], [1e4, 0.0], [1e4, 3.0]])  # one pair far from the rest
    assert cell_closest(far, 0.5) == metrics.min_pair_distance(far) == 3.0


def test_pairwise_sum_is_numpys_sum_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    for n in [*range(300), 1000, 8191, 8192, 8193, 10_000, 100_003]:
        a = rng.standard_normal(n + 3) * 10.0 ** rng.integers(-6, 6, n + 3)
        for lo in (0, 3):
            want = a[lo : lo + n].sum()
            assert np.float64(pairwise_sum(a, lo, n)).tobytes() == want.tobytes(), (n, lo)


# -- the closed loop against the python loop -------------------------------------------------
def both(sc, name, **kw):
    """(python loop, compiled loop) runs of the compiled ``name`` on ``sc``."""
    out = []
    for loop in ("python", "compiled"):
        res = runner.run(sc, sc.controller(name, impl="compiled"), closed_loop=loop, **kw)
        assert res.metrics["loop"] == loop
        out.append(res)
    return out


def assert_same_run(a: runner.RunResult, b: runner.RunResult) -> None:
    """Identical but the loop's name and the wall-clock figures."""
    skip = {*runner.TIMING_KEYS, "loop"}
    ma = {k: ("nan" if v != v else v) for k, v in a.metrics.items() if k not in skip}
    mb = {k: ("nan" if v != v else v) for k, v in b.metrics.items() if k not in skip}
    assert ma == mb
    assert a.steps.equals(b.steps)
    np.testing.assert_array_equal(a.arrival_s, b.arrival_s)
    if a.trajectory is not None or b.trajectory is not None:
        assert a.trajectory is not None and b.trajectory is not None
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert len(a.call_infos) == len(b.call_infos) == len(a.call_ns) == len(b.sense_ns)
    for x, y in zip(a.call_infos, b.call_infos, strict=True):
        assert (x.solves, x.infeasible, x.recoveries, x.brakes) == (
            y.solves,
            y.infeasible,
            y.recoveries,
            y.brakes,
        )
        assert x.max_slack == y.max_slack
        assert ("robot_ns" in x.extra) == ("robot_ns" in y.extra)
        if "robot_ns" in x.extra:
            assert len(x.extra["robot_ns"]) == len(y.extra["robot_ns"])


def state_at(sc, name: str, step: int):
    """``sc`` started from the positions of step ``step`` of its compiled run."""
    sampler = StateSampler([step], 0.0)
    runner.run(sc, sc.controller(name, impl="compiled"), t_max=step * sc.dt, sampler=sampler)
    return dataclasses.replace(sc, positions=sampler.rows[step])


@pytest.mark.parametrize("name", COMPILED)
def test_one_step_from_identical_states_agrees(name: str) -> None:
    sc = scenarios.get("tello-lab").perturbed(2)
    for start in (0, 300):
        s = state_at(sc, name, start) if start else sc
        a, b = both(s, name, t_max=s.dt, record_trajectory=True)
        va = (a.trajectory[1] - a.trajectory[0]) / s.dt
        vb = (b.trajectory[1] - b.trajectory[0]) / s.dt
        assert np.nanmax(np.abs(va - vb)) <= 1e-12
        assert_same_run(a, b)  # and bit for bit
        # the commanded velocities are the controller's own all-robots call
        ctrl = s.controller(name, impl="compiled")
        p = np.asarray(s.positions, dtype=float)
        v = ctrl.velocities(p, s.v_max, controllers.find_neighbours(p, ctrl.sense_radius))
        np.testing.assert_array_equal(b.trajectory[1], p + v * s.dt)


@pytest.mark.parametrize("name", COMPILED)
@pytest.mark.parametrize("case", ["paper-sine", "tello-lab", "dense"])
def test_first_200_steps_of_a_seeded_run_agree(name: str, case: str) -> None:
    sc = scenarios.get(case, robots=300) if case == "dense" else scenarios.get(case)
    sc = sc.perturbed(3)
    a, b = both(sc, name, t_max=200 * sc.dt, record_trajectory=True)
    assert a.metrics["steps"] == 200
    assert np.nanmax(np.abs(a.trajectory - b.trajectory)) <= 1e-9
    assert_same_run(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("name", COMPILED)
def test_whole_seeded_runs_agree_bit_for_bit(name: str) -> None:
    sc = scenarios.get("tello-lab").perturbed(5)
    a, b = both(sc, name, record_trajectory=True)
    assert a.metrics["status"] == "arrived"
    assert_same_run(a, b)


def test_sampler_rows_and_the_default_loop() -> None:
    sc = scenarios.get("paper-sine").perturbed(1)
    rows = []
    for loop in ("python", "compiled"):
        sampler = StateSampler([0, 7, 49, 50, 51, 180], 1e4)
        ctrl = sc.controller("apf", impl="compiled")
        res = runner.run(sc, ctrl, t_max=2.0, sampler=sampler, closed_loop=loop)
        rows.append([sampler.rows[k] for k in (0, 7, 49, 50, 51, 180)])
    for x, y in zip(*rows, strict=True):
        np.testing.assert_array_equal(x, y)
    # auto: the compiled loop for a compiled controller, the python loop otherwise
    assert res.metrics["loop"] == "compiled"
    auto = runner.run(sc, sc.controller("apf", impl="compiled"), t_max=0.5)
    assert auto.metrics["loop"] == "compiled" and auto.loop_note == ""
    plain = runner.run(sc, "apf", t_max=0.5)
    assert plain.metrics["loop"] == "python" and plain.loop_note == ""


def test_leaving_the_tube_takes_python_and_agrees() -> None:
    sc = scenarios.get("tello-lab")  # a 100 s step carries five robots out of the walls
    a, b = both(sc, "apf", dt=100.0, t_max=100.0)
    assert b.metrics["left_tube"] == 5
    assert_same_run(a, b)


@pytest.mark.parametrize("name", COMPILED)
def test_small_buffers_grow_and_change_nothing(name: str, monkeypatch) -> None:
    sc = scenarios.get("dense", robots=400).perturbed(1)
    a = runner.run(sc, sc.controller(name, impl="compiled"), t_max=0.3, closed_loop="compiled")
    monkeypatch.setattr(closed_loop, "NEIGHBOURS_PER_ROBOT", 0)  # the neighbour list: 64
    ctrl = sc.controller(name, impl="compiled")
    if name == "cbf-distributed":
        ctrl.compiled._grow(1)  # a workspace for robots of one neighbour
    b = runner.run(sc, ctrl, t_max=0.3, closed_loop="compiled")
    assert_same_run(a, b)


def test_a_velocity_beyond_its_bound_is_the_runner_s_error(monkeypatch) -> None:
    sc = scenarios.get("tello-lab")
    monkeypatch.setattr(step_checks, "SPEED_RTOL", -0.5)  # only half of v_m allowed
    monkeypatch.setattr(compiled_loop, "SPEED_RTOL", -0.5)
    errors = []
    for loop in ("python", "compiled"):
        with pytest.raises(runner.VelocityBoundError) as exc:
            runner.run(sc, sc.controller("apf", impl="compiled"), closed_loop=loop)
        errors.append(str(exc.value))
    assert errors[0] == errors[1] and "'apf' at step" in errors[0]


def test_what_the_compiled_loop_cannot_run_is_said() -> None:
    sc = scenarios.get("tello-lab")
    with pytest.raises(ScenarioError, match="impl=python"):
        runner.run(sc, "apf", t_max=0.1, closed_loop="compiled")
    with pytest.raises(ScenarioError, match="closed_loop must be one of auto, python, compiled"):
        runner.run(sc, "apf", t_max=0.1, closed_loop="fast")
    plain = runner.run(sc, "apf", t_max=0.1, robot=RobotModel(sensing_noise_m=0.01))
    assert plain.metrics["loop"] == "python" and plain.loop_note == ""
    central = runner.run(sc, "cbf-central", t_max=0.1)
    assert central.metrics["loop"] == "python"


# -- simulate --closed-loop --------------------------------------------------------------------
def test_simulate_closed_loop_option(tmp_path, capsys) -> None:
    from bench import cli, files
    from bench.commands import simulate

    assert simulate.CLOSED_LOOPS == runner.LOOPS
    base = ["simulate", "--scenario", "tello-lab", "--controller", "apf", "--t-max", "0.5"]
    base += ["--no-figures", "--no-progress"]
    out = tmp_path / "c"
    argv = [*base, "--param", "impl=compiled", "--closed-loop", "compiled", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "(compiled loop; start-up" in capsys.readouterr().out
    assert files.read_json(out / "metrics.json")["loop"] == "compiled"
    assert cli.main([*base, "--closed-loop", "compiled", "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "closed_loop=compiled cannot run this: controller 'apf' runs impl=python" in err
    noisy = [*base, "--param", "impl=compiled", "--sensing-noise", "0.01", "--seed", "1"]
    assert cli.main([*noisy, "--out", str(tmp_path / "n")]) == 0  # disturbed: compiled too
    assert "note:" not in capsys.readouterr().err
    assert files.read_json(tmp_path / "n" / "metrics.json")["loop"] == "compiled"


# -- the sweeps ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", COMPILED)
def test_a_compiled_safety_cell_s_row_does_not_depend_on_the_loop(name: str, monkeypatch) -> None:
    """A sweep's impl=compiled cells run the compiled loop (auto) and record the python
    loop's row: the loop is no key of safety.csv because it changes no figure of it."""
    import functools

    from bench import safety

    cells = safety.safety_cells(
        scenarios_=["tello-lab"], controllers_=[name], seeds=2, impls=["compiled"], t_max=3.0
    )
    cell = next(c for c in cells if c.seed == 1)
    rows = []
    real = runner.run
    for loop in ("python", "compiled"):
        monkeypatch.setattr(runner, "run", functools.partial(real, closed_loop=loop))
        (row,) = safety.run_safety_cell(cell)
        rows.append({k: ("nan" if v != v else v) for k, v in row.items() if k != "timestamp"})
    monkeypatch.setattr(runner, "run", real)
    assert rows[0] == rows[1] and rows[0]["impl"] == "compiled" and rows[0]["seed"] == 1
