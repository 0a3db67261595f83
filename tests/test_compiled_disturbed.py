"""The compiled closed loop under robot and sensing models (METHODS.md 3.1, 3.3:
controllers.compiled.perception, disturbed, disturbed_loop, actuation) against the python
runner's ``_DisturbedLoop``, with the same compiled controllers and the same random streams.

The compiled loop runs the python loop's arithmetic, so every figure is asserted bit for
bit; the tolerances of the agreement asked for (1e-12 m/s for one step from identical
states, 1e-9 m over the first 200 steps of a seeded run) are asserted too, as the weaker
statements.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_compiled_loop import COMPILED, assert_same_run, both

from bench.sim import compiled_loop, runner, scenarios, step_checks
from bench.sim.robots import RobotModel, lag_step
from bench.sim.scenario_checks import ScenarioError
from bench.sim.state_sampler import StateSampler
from controllers.compiled import closed_loop, disturbed_loop
from controllers.compiled.actuation import lag_rows

MODELS = {
    "noise": RobotModel(sensing_noise_m=0.02),
    "latency": RobotModel(latency_s=0.05),
    "dropout": RobotModel(dropout=0.3),
    "period": RobotModel(control_period_s=0.05),
    "first-order": RobotModel(robot_model="first-order", tau_s=0.1),
    "first-order-0": RobotModel(robot_model="first-order"),
    "double": RobotModel(robot_model="double", a_max_mps2=5.0),
    "acceleration": RobotModel(robot_model="acceleration", a_max_mps2=5.0),
    "per-observer": RobotModel(sensing_noise_m=0.02, noise_model="per-observer"),
    "all": RobotModel(
        sensing_noise_m=0.01,
        latency_s=0.03,
        dropout=0.2,
        control_period_s=0.02,
        robot_model="double",
        tau_s=0.05,
        a_max_mps2=4.0,
    ),
    "all-per-observer": RobotModel(
        sensing_noise_m=0.03, noise_model="per-observer", latency_s=0.02, dropout=0.1
    ),
}


def test_the_compiled_lag_step_is_the_python_step_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    for tau in (0.0, 0.01, 0.1, 0.5):
        for a_max in (math.inf, 0.5, 2.0, 20.0):
            if tau == 0 and math.isinf(a_max):
                continue  # the instant robot: no lag step
            for dt in (0.001, 0.01, 0.05):
                v, cmd = rng.normal(0, 1.5, (500, 2)), rng.normal(0, 1.5, (500, 2))
                cmd[:5] = v[:5]  # no velocity error
                cmd[5:10] = v[5:10] + 1e-3 * rng.normal(size=(5, 2))  # below the knee
                want, got = lag_step(v, cmd, dt, tau, a_max), lag_rows(v, cmd, dt, tau, a_max)
                for x, y in zip(want, got, strict=True):
                    assert x.tobytes() == y.tobytes(), (tau, a_max, dt)


def test_buffered_draws_are_the_python_loop_s_stream() -> None:
    """The premise of the random buffers: values drawn in one call are those drawn in
    several calls, in order (normals and uniforms of numpy's Generator)."""
    seq = np.random.SeedSequence(7, spawn_key=(1,))
    a, b = np.random.default_rng(seq), np.random.default_rng(seq)
    parts = [a.standard_normal((20, 2)).ravel(), a.standard_normal(13), a.standard_normal(1)]
    np.testing.assert_array_equal(np.concatenate(parts), b.standard_normal(54))
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    np.testing.assert_array_equal(np.concatenate([a.random(5), a.random(70)]), b.random(75))


def start_at(sc, name: str, step: int):
    sampler = StateSampler([step], 0.0)
    runner.run(sc, sc.controller(name, impl="compiled"), t_max=step * sc.dt, sampler=sampler)
    return dataclasses.replace(sc, positions=sampler.rows[step])


@pytest.mark.parametrize("name", COMPILED)
@pytest.mark.parametrize("model", ["noise", "dropout", "first-order", "per-observer", "all"])
def test_one_step_from_identical_states_agrees(name: str, model: str) -> None:
    sc = start_at(scenarios.get("tello-lab").perturbed(2), name, 300)
    a, b = both(sc, name, t_max=sc.dt, record_trajectory=True, robot=MODELS[model])
    va = (a.trajectory[1] - a.trajectory[0]) / sc.dt
    vb = (b.trajectory[1] - b.trajectory[0]) / sc.dt
    assert np.nanmax(np.abs(va - vb)) <= 1e-12
    assert_same_run(a, b)  # and bit for bit


@pytest.mark.parametrize("name", COMPILED)
@pytest.mark.parametrize("model", list(MODELS))
def test_first_200_steps_of_a_seeded_run_agree(name: str, model: str) -> None:
    sc = scenarios.get("paper-sine").perturbed(3)
    a, b = both(sc, name, t_max=200 * sc.dt, record_trajectory=True, robot=MODELS[model])
    assert a.metrics["steps"] == 200
    assert np.nanmax(np.abs(a.trajectory - b.trajectory)) <= 1e-9
    assert_same_run(a, b)


@pytest.mark.parametrize("name", COMPILED)
def test_a_dense_swarm_under_every_disturbance_agrees(name: str) -> None:
    sc = scenarios.get("dense", robots=300).perturbed(1)
    for model in ("all", "all-per-observer"):
        a, b = both(sc, name, t_max=100 * sc.dt, record_trajectory=True, robot=MODELS[model])
        assert np.nanmax(np.abs(a.trajectory - b.trajectory)) <= 1e-9
        assert_same_run(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["apf", "cbf-distributed"])
@pytest.mark.parametrize("model", ["all", "latency"])
def test_whole_seeded_runs_agree(name: str, model: str) -> None:
    """Whole runs on paper-sine (arrivals, the robots that stay visible after arriving
    under latency): the python loop's every figure."""
    sc = scenarios.get("paper-sine").perturbed(4)
    a, b = both(sc, name, robot=MODELS[model])
    assert a.metrics["arrived"] > 0
    assert_same_run(a, b)


def test_sampled_states_keep_their_velocities() -> None:
    sc = scenarios.get("paper-sine").perturbed(1)
    out = []
    for loop in ("python", "compiled"):
        sampler = StateSampler([0, 7, 49, 50, 120], 1e4)
        ctrl = sc.controller("apf", impl="compiled")
        runner.run(sc, ctrl, t_max=1.5, sampler=sampler, closed_loop=loop, robot=MODELS["all"])
        out.append(sampler)
    a, b = out
    assert sorted(a.rows) == sorted(b.rows) and sorted(a.velocity_rows) == sorted(b.rows)
    for k in a.rows:
        np.testing.assert_array_equal(a.rows[k], b.rows[k])
        np.testing.assert_array_equal(a.velocity_rows[k], b.velocity_rows[k])


@pytest.mark.parametrize("name", COMPILED)
def test_small_buffers_grow_and_change_nothing(name: str, monkeypatch) -> None:
    sc = scenarios.get("dense", robots=400).perturbed(1)
    model = MODELS["all-per-observer"]
    kw = {"t_max": 0.3, "closed_loop": "compiled", "robot": model}
    a = runner.run(sc, sc.controller(name, impl="compiled"), **kw)
    monkeypatch.setattr(closed_loop, "NEIGHBOURS_PER_ROBOT", 0)  # the lists: 64 entries
    monkeypatch.setattr(disturbed_loop, "FIRST_DRAWS", 1)  # random buffers topped up by calls
    ctrl = sc.controller(name, impl="compiled")
    if name == "cbf-distributed":
        ctrl.compiled._grow(1)  # a workspace for robots of one neighbour
    b = runner.run(sc, ctrl, **kw)
    assert_same_run(a, b)


def test_a_velocity_beyond_its_bound_is_the_runner_s_error(monkeypatch) -> None:
    sc = scenarios.get("tello-lab")
    monkeypatch.setattr(step_checks, "SPEED_RTOL", -0.5)  # only half of v_m allowed
    monkeypatch.setattr(compiled_loop, "SPEED_RTOL", -0.5)
    errors = []
    for loop in ("python", "compiled"):
        with pytest.raises(runner.VelocityBoundError) as exc:
            ctrl = sc.controller("apf", impl="compiled")
            runner.run(sc, ctrl, closed_loop=loop, robot=MODELS["all"])
        errors.append(str(exc.value))
    assert errors[0] == errors[1] and "'apf' at step" in errors[0]


def test_disturbed_runs_take_the_compiled_loop_and_order_2_does_not() -> None:
    sc = scenarios.get("tello-lab")
    res = runner.run(sc, sc.controller("apf", impl="compiled"), t_max=0.1, robot=MODELS["all"])
    assert res.metrics["loop"] == "compiled" and res.loop_note == ""
    ctrl = sc.controller("cbf-distributed", impl="compiled")
    assert compiled_loop.unsupported(ctrl, MODELS["all"]) is None
    ctrl.needs_velocities = True  # as an order-2 controller: the python loop only
    assert "order=2 runs in the python loop" in str(compiled_loop.unsupported(ctrl, MODELS["all"]))
    accel = RobotModel(robot_model="acceleration", a_max_mps2=5.0)
    order2 = sc.controller("cbf-distributed", order=2)
    with pytest.raises(ScenarioError, match="impl=python"):
        runner.run(sc, order2, t_max=0.1, robot=accel, closed_loop="compiled")


@pytest.mark.parametrize("name", COMPILED)
def test_the_warm_up_runs_two_disturbed_steps(name: str) -> None:
    from controllers.compiled import loop

    sc = scenarios.get("tello-lab")
    ctrl = sc.controller(name, impl="compiled")
    p = np.asarray(sc.positions, dtype=float)
    status = disturbed_loop.warm_up(ctrl, p, np.asarray(sc.v_max, dtype=float))
    assert status in (loop.BLOCK_END, loop.ALL_DONE, loop.STALLED)


def test_leaving_the_tube_under_a_robot_model_agrees() -> None:
    """100 s steps carry robots out of the walls (Python's general wall search, then the
    removals the latency ring perceives one step later)."""
    sc = scenarios.get("tello-lab")
    for model in (
        RobotModel(sensing_noise_m=0.05, latency_s=100.0),
        RobotModel(robot_model="first-order", tau_s=10.0, dropout=0.5),
    ):
        a, b = both(sc, "apf", dt=100.0, t_max=300.0, robot=model)
        assert b.metrics["left_tube"] > 0
        assert_same_run(a, b)
