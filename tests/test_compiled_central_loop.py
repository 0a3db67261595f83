"""The compiled closed loop of a compiled cbf-central (controllers.compiled.central_loop)
against the python loop with the same compiled controller: bit for bit (trajectories,
steps, arrivals, metrics but the wall-clock ones, every CallInfo), through its compiled
steps, the steps whose rest (components above dense_max) or recovery Python finishes, and
the warm start it leaves."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from bench.sim import compiled_loop, runner, scenarios
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import ScenarioError
from controllers.compiled import closed_loop


def both(
    sc: Any, t_max: float, robot: RobotModel | None = None, **params: Any
) -> tuple[Any, Any, list[Any]]:
    """(python loop, compiled loop) runs of the compiled cbf-central, and the controllers."""
    out, ctrls = [], []
    for loop in ("python", "compiled"):
        ctrl = sc.controller("cbf-central", impl="compiled", **params)
        res = runner.run(
            sc, ctrl, closed_loop=loop, t_max=t_max, record_trajectory=True, robot=robot
        )
        assert res.metrics["loop"] == loop
        out.append(res)
        ctrls.append(ctrl)
    return out[0], out[1], ctrls


def figures(info: Any) -> dict[str, Any]:
    """A CallInfo's figures but its times."""
    return {k: v for k, v in vars(info).items() if not k.endswith("_ns")}


def assert_same_run(a: runner.RunResult, b: runner.RunResult) -> None:
    skip = {*runner.TIMING_KEYS, "loop"}
    ma = {k: ("nan" if v != v else v) for k, v in a.metrics.items() if k not in skip}
    mb = {k: ("nan" if v != v else v) for k, v in b.metrics.items() if k not in skip}
    assert ma == mb
    assert a.steps.equals(b.steps)
    np.testing.assert_array_equal(a.arrival_s, b.arrival_s)
    assert a.trajectory is not None and b.trajectory is not None
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert len(a.call_infos) == len(b.call_infos) == len(b.call_ns) == len(b.sense_ns)
    for x, y in zip(a.call_infos, b.call_infos, strict=True):
        assert figures(x) == figures(y)


CASES = [
    ("paper-sine", 1.0, {}),
    ("gazebo-waypoints", 2.0, {}),
    ("squeeze", 3.0, {"relax": "none"}),  # rows fight in the narrowing
    ("squeeze", 3.0, {"relax": "quadratic"}),
    ("squeeze", 3.0, {"relax": "l1"}),
    ("crowd", 1.0, {"dense_max": 32}),  # 40-robot components: the sparse rest on some steps
    ("tello-lab", 2.0, {"pairs": "all"}),
]


@pytest.mark.parametrize(("case", "t_max", "params"), CASES)
def test_seeded_runs_agree_bit_for_bit(case: str, t_max: float, params: dict[str, Any]) -> None:
    sc = scenarios.get(case).perturbed(2)
    a, b, ctrls = both(sc, t_max, **params)
    assert_same_run(a, b)
    if case == "crowd":
        assert any(i.extra["rest"] for i in a.call_infos)  # Python's steps were taken
    # the warm start and the last CallInfo are the python loop's
    np.testing.assert_array_equal(ctrls[0]._last_v, ctrls[1]._last_v)
    assert figures(ctrls[0].last) == figures(ctrls[1].last)


def test_every_step_s_rest_and_the_recoveries_agree() -> None:
    sc = scenarios.get("squeeze").perturbed(2)
    a, b, _ = both(sc, 2.0, dense_max=0)  # every busy component: the sparse rest
    assert sum(1 for i in a.call_infos if i.extra["rest"]) > 100
    assert_same_run(a, b)
    a, b, _ = both(sc, 2.0, row_check_tol=1e-14)  # a dense solve's row check fails
    assert a.metrics["failed"] >= 1 and a.metrics["recoveries"] >= 1
    assert_same_run(a, b)


def test_small_buffers_grow_and_change_nothing(monkeypatch) -> None:
    sc = scenarios.get("crowd").perturbed(1)
    ctrl = sc.controller("cbf-central", impl="compiled")
    a = runner.run(sc, ctrl, t_max=0.3, closed_loop="compiled", record_trajectory=True)
    monkeypatch.setattr(closed_loop, "NEIGHBOURS_PER_ROBOT", 0)  # the neighbour list: 64
    ctrl = sc.controller("cbf-central", impl="compiled")
    b = runner.run(sc, ctrl, t_max=0.3, closed_loop="compiled", record_trajectory=True)
    assert_same_run(a, b)


def test_what_the_compiled_loop_does_not_run_is_said() -> None:
    sc = scenarios.get("tello-lab")
    auto = runner.run(sc, sc.controller("cbf-central", impl="compiled"), t_max=0.2)
    assert auto.metrics["loop"] == "compiled" and auto.loop_note == ""
    certified = sc.controller("cbf-central", impl="compiled", pairs="certified")
    res = runner.run(sc, certified, t_max=0.2)
    assert res.metrics["loop"] == "python" and "pairs=certified" in res.loop_note
    noisy = RobotModel(sensing_noise_m=0.01)
    res = runner.run(sc, sc.controller("cbf-central", impl="compiled"), t_max=0.2, robot=noisy)
    assert res.metrics["loop"] == "compiled" and res.loop_note == ""
    with pytest.raises(ScenarioError, match="cannot run this: cbf-central's pairs=certified"):
        runner.run(sc, certified, t_max=0.2, closed_loop="compiled")
    model = RobotModel()
    assert compiled_loop.unsupported(sc.controller("cbf-central", impl="compiled"), model) is None


# -- under the robot and sensing models ------------------------------------------------------
MODELS = {
    "noise": RobotModel(sensing_noise_m=0.02),
    "latency": RobotModel(latency_s=0.05),
    "dropout": RobotModel(dropout=0.3),  # a directed view: the mutual pairs
    "period": RobotModel(control_period_s=0.05),
    "first-order": RobotModel(robot_model="first-order", tau_s=0.1),
    "double": RobotModel(robot_model="double", a_max_mps2=5.0),
    "all": RobotModel(
        sensing_noise_m=0.01,
        latency_s=0.03,
        dropout=0.2,
        control_period_s=0.02,
        robot_model="double",
        tau_s=0.05,
        a_max_mps2=4.0,
    ),
}


@pytest.mark.parametrize("model", sorted(MODELS))
def test_seeded_disturbed_runs_agree_bit_for_bit(model: str) -> None:
    sc = scenarios.get("paper-sine").perturbed(3)
    a, b, ctrls = both(sc, 1.5, robot=MODELS[model])
    assert_same_run(a, b)
    np.testing.assert_array_equal(ctrls[0]._last_v, ctrls[1]._last_v)


@pytest.mark.parametrize(
    ("case", "model", "params", "rest"),
    [
        ("crowd", "all", {"dense_max": 32}, True),  # some calls' rest (40-robot components)
        ("squeeze", "dropout", {"dense_max": 0}, True),  # every busy call's rest, mutual pairs
        ("squeeze", "all", {"relax": "l1"}, False),
        ("tello-lab", "all", {"pairs": "all"}, False),
    ],
)
def test_disturbed_python_calls_agree(
    case: str, model: str, params: dict[str, Any], rest: bool
) -> None:
    sc = scenarios.get(case).perturbed(3)
    a, b, _ = both(sc, 1.5, robot=MODELS[model], **params)
    assert any(i.extra["rest"] for i in a.call_infos) == rest  # Python's calls taken
    assert_same_run(a, b)
