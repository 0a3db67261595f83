"""Robot and sensing models (bench.sim.robots, .sensing) and the runner's disturbed loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from doubles import Forward, ForwardCentral
from scipy.integrate import solve_ivp

import controllers
from bench import files
from bench.errors import UsageError
from bench.sim import robots, runner, scenarios, sensing
from bench.sim.robots import RobotModel

IDENTITY_T_MAX = 2.5  # s of tello-lab per controller: pair and tube terms act by then


def _deterministic(m: dict) -> str:
    return files.dumps_json({k: v for k, v in m.items() if k not in runner.TIMING_KEYS})


# -- zero disturbances are today's runs ---------------------------------------------------
@pytest.mark.parametrize("name", controllers.available())
def test_zero_disturbances_reproduce_the_ideal_run_bit_for_bit(name, monkeypatch):
    sc = scenarios.get("tello-lab")
    ideal = runner.run(sc, name, t_max=IDENTITY_T_MAX)
    with monkeypatch.context() as mp:
        mp.setattr(RobotModel, "ideal", property(lambda self: False))
        forced = runner.run(sc, name, t_max=IDENTITY_T_MAX, robot=RobotModel())
    lag0 = runner.run(sc, name, t_max=IDENTITY_T_MAX, robot=RobotModel(robot_model="first-order"))
    assert _deterministic(forced.metrics) == _deterministic(ideal.metrics)
    assert forced.steps.equals(ideal.steps) and lag0.steps.equals(ideal.steps)
    lag_metrics = {**lag0.metrics, "robot_model": "single"}
    assert _deterministic(lag_metrics) == _deterministic(ideal.metrics)
    assert ideal.metrics["robot_model"] == "single" and ideal.metrics["sensing_noise_m"] == 0.0
    assert math.isnan(ideal.metrics["control_period_s"])  # every step


def test_same_seed_repeats_a_disturbed_run_and_another_seed_does_not():
    sc = scenarios.get("tello-lab")
    model = RobotModel(sensing_noise_m=0.02, latency_s=0.02, dropout=0.2, control_period_s=0.02)
    a, b = (runner.run(sc, "apf", t_max=2.0, robot=model) for _ in range(2))
    assert _deterministic(a.metrics) == _deterministic(b.metrics) and a.steps.equals(b.steps)
    other = runner.run(sc.perturbed(1), "apf", t_max=2.0, robot=model)
    assert not other.steps.equals(a.steps)


# -- actuation ----------------------------------------------------------------------------
def _ode(v0, v_cmd, dt, tau, a_max):
    def rhs(_, y):
        e = v_cmd - y[2:]
        a = e / tau if tau > 0 else e * np.inf
        n = np.hypot(*a) if np.isfinite(a).all() else np.inf
        if n > a_max:
            a = a_max * e / np.hypot(*e)
        return np.concatenate([y[2:], a])

    sol = solve_ivp(rhs, (0, dt), np.concatenate([[0.0, 0.0], v0]), rtol=1e-11, atol=1e-13)
    return sol.y[2:, -1], sol.y[:2, -1] / dt


@pytest.mark.parametrize(("tau", "a_max"), [(0.1, math.inf), (0.05, 5.0), (0.2, 1.0), (0.3, 40.0)])
def test_lag_step_is_the_exact_solution_of_the_lag(tau, a_max):
    rng = np.random.default_rng(4)
    v0, v_cmd = rng.normal(size=(6, 2)), rng.normal(size=(6, 2)) * 2
    dt = 0.07
    v_end, v_mean = robots.lag_step(v0, v_cmd, dt, tau, a_max)
    for i in range(len(v0)):
        ref_end, ref_mean = _ode(v0[i], v_cmd[i], dt, tau, a_max)
        assert v_end[i] == pytest.approx(ref_end, abs=1e-8)
        assert v_mean[i] == pytest.approx(ref_mean, abs=1e-8)


def test_lag_step_closed_forms():
    v0, v_cmd = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    v_end, v_mean = robots.lag_step(v0, v_cmd, 0.01, 0.1, math.inf)  # 1 - exp(-dt/tau)
    assert v_end[0, 0] == pytest.approx(1 - math.exp(-0.1), rel=1e-14)
    assert v_mean[0, 0] == pytest.approx(1 - 0.1 / 0.01 * (1 - math.exp(-0.1)), rel=1e-12)
    v_end, v_mean = robots.lag_step(v0, v_cmd, 0.5, 0.0, 4.0)  # pure limit: reached at 0.25 s
    assert v_end[0, 0] == 1.0 and v_mean[0, 0] == pytest.approx(0.75)
    v_end, _ = robots.lag_step(v0, v_cmd, 0.1, 0.0, 4.0)
    assert v_end[0, 0] == pytest.approx(0.4)
    same, _ = robots.lag_step(v_cmd, v_cmd, 0.1, 0.1, 1.0)
    assert same.tolist() == v_cmd.tolist()


def test_lag_never_exceeds_the_larger_speed():
    rng = np.random.default_rng(9)
    v0, v_cmd = rng.normal(size=(200, 2)), rng.normal(size=(200, 2))
    v_end, v_mean = robots.lag_step(v0, v_cmd, 0.01, 0.05, 3.0)
    bound = np.maximum(np.hypot(*v0.T), np.hypot(*v_cmd.T)) * (1 + 1e-12)
    assert (np.hypot(*v_end.T) <= bound).all() and (np.hypot(*v_mean.T) <= bound).all()


def test_double_integrator_starts_at_rest_and_respects_a_max(tiny):
    sc = tiny(positions=[(1.0, 0.0)], v_max=2.0)
    model = RobotModel(robot_model="double", tau_s=0.0, a_max_mps2=1.0)
    res = runner.run(sc, Forward(sc.tube, sc.r_s, sc.r_a), robot=model, record_trajectory=True)
    x = res.trajectory[:, 0, 0]
    # from rest at 1 m/s^2 up to 2 m/s: x(t) = 1 + t^2 / 2 for t <= 2 s
    assert x[100] == pytest.approx(1.0 + 0.5, abs=1e-12)
    assert x[200] == pytest.approx(1.0 + 2.0, abs=1e-12)
    assert res.arrival_s[0] == pytest.approx(2.0 + 3.0 / 2.0, abs=0.011)


# -- perception -----------------------------------------------------------------------------
def test_latency_perceives_the_state_tau_d_old(tiny):
    sc = tiny(v_max=[1.0, 2.0, 0.5])
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    delay = 3
    res = runner.run(
        sc, ctrl, robot=RobotModel(latency_s=delay * sc.dt), record_trajectory=True, t_max=4.0
    )
    traj, arrival_step = res.trajectory, np.round(res.arrival_s / sc.dt)
    assert len(ctrl.calls) == res.metrics["steps"] > 300
    for k, seen in enumerate(ctrl.calls, start=1):  # call k at time (k - 1) dt
        j = max(k - 1 - delay, 0)
        in_tube = ~(arrival_step <= j)  # a robot that arrives at step j leaves after it
        assert np.array_equal(seen, traj[j][in_tube])


def test_an_arrived_robot_stays_visible_until_its_arrival_is_perceived(tiny):
    sc = tiny(positions=[(5.0, 0.0), (1.0, 0.0)], v_max=1.0)  # robot 0 arrives at 1 s
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    res = runner.run(sc, ctrl, robot=RobotModel(latency_s=0.2), t_max=1.5)
    arrival_step = round(res.arrival_s[0] / sc.dt)
    sizes = [len(c) for c in ctrl.calls]
    last_seen = max(k for k, n in enumerate(sizes, start=1) if n == 2)
    assert last_seen == arrival_step + 20  # perceived in the tube for 0.2 s more
    assert res.metrics["arrived"] == 1


def test_control_period_holds_the_command(tiny):
    sc = tiny(v_max=[1.0, 2.0, 0.5])
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    res = runner.run(sc, ctrl, robot=RobotModel(control_period_s=0.05), t_max=1.0)
    assert len(ctrl.calls) == 20 == len(res.call_ns) == len(res.call_infos)
    assert res.metrics["steps"] == 100 and res.metrics["control_period_s"] == 0.05


def test_shared_noise_is_one_gaussian_error_per_robot_per_step(tiny):
    sc = tiny(v_max=[1.0, 2.0, 0.5])
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    sigma = 0.01
    res = runner.run(
        sc, ctrl, robot=RobotModel(sensing_noise_m=sigma), record_trajectory=True, t_max=2.0
    )
    err = np.concatenate([c - res.trajectory[k][: len(c)] for k, c in enumerate(ctrl.calls)])
    assert len(err) > 500
    assert abs(err.mean()) < 4 * sigma / math.sqrt(err.size)
    assert err.std() == pytest.approx(sigma, rel=0.1)
    # metrics use the true positions: this controller ignores them, so they equal the ideal's
    ideal = runner.run(sc, Forward(sc.tube, sc.r_s, sc.r_a), t_max=2.0)
    assert res.steps.equals(ideal.steps)


def test_per_observer_noise_gives_each_robot_its_own_view(tiny):
    sc = tiny(positions=[(1.0, -0.3), (1.0, 0.3), (1.45, 0.0)], v_max=0.5)  # all neighbours
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    model = RobotModel(sensing_noise_m=0.01, noise_model="per-observer")
    runner.run(sc, ctrl, robot=model, t_max=0.05)
    first = ctrl.seen[:3]  # step 1: robots 0, 1, 2 in turn
    assert [i for i, _, _ in first] == [0, 1, 2]
    pos_of_2 = [nb[list(ids).index(2)] for i, nb, ids in first if 2 in ids]
    assert len(pos_of_2) == 2 and not np.array_equal(pos_of_2[0], pos_of_2[1])
    with pytest.raises(UsageError, match="per-observer needs a distributed call"):
        runner.run(sc, ForwardCentral(sc.tube, sc.r_s, sc.r_a), robot=model, t_max=0.05)


def test_dropouts_miss_links_and_cbf_central_keeps_mutual_pairs_only(tiny):
    sc = tiny(positions=[(1.0, -0.3), (1.0, 0.3), (1.4, 0.0)], v_max=0.5)  # all neighbours
    ctrl = Forward(sc.tube, sc.r_s, sc.r_a)
    runner.run(sc, ctrl, robot=RobotModel(dropout=0.5), t_max=2.0)
    links = sum(len(ids) for _, _, ids in ctrl.seen)
    assert links / (2 * len(ctrl.seen)) == pytest.approx(0.5, abs=0.06)  # 2 neighbours each
    none = Forward(sc.tube, sc.r_s, sc.r_a)
    runner.run(sc, none, robot=RobotModel(dropout=1.0), t_max=0.5)
    assert all(len(ids) == 0 for _, _, ids in none.seen)
    central = ForwardCentral(sc.tube, sc.r_s, sc.r_a)
    runner.run(sc, central, robot=RobotModel(dropout=0.5), t_max=2.0)
    kept = np.mean([len(p) for p in central.pairs]) / 3
    assert kept == pytest.approx(0.25, abs=0.06)  # both links of a pair: (1 - p)^2


def test_mutual_pairs_of_a_view():
    view = sensing.View(
        ids=np.arange(3),
        positions=np.zeros((3, 2)),
        links_ptr=np.array([0, 2, 3, 4]),
        links_to=np.array([1, 2, 0, 1]),
        links_pos=np.zeros((4, 2)),
    )
    assert view.mutual_pairs().pairs.tolist() == [[0, 1]]


# -- settings ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kw", "option"),
    [
        ({"sensing_noise_m": -0.01}, "--sensing-noise"),
        ({"dropout": 1.5}, "--dropout"),
        ({"dropout": -0.1}, "--dropout"),
        ({"latency_s": -1.0}, "--latency"),
        ({"control_period_s": 0.0}, "--control-period"),
        ({"robot_model": "first-order", "tau_s": -0.1}, "--tau"),
        ({"robot_model": "double", "a_max_mps2": 0.0}, "--a-max"),
        ({"robot_model": "double", "a_max_mps2": -2.0}, "--a-max"),
        ({"tau_s": 0.1}, "--tau"),
        ({"robot_model": "first-order", "a_max_mps2": 2.0}, "--a-max"),
        ({"noise_model": "each"}, "--noise-model"),
        ({"robot_model": "triple"}, "--robot-model"),
    ],
)
def test_bad_settings_name_the_option(kw, option):
    with pytest.raises(UsageError, match=option):
        RobotModel(**kw)


@pytest.mark.parametrize(
    ("kw", "option"),
    [({"control_period_s": 0.015}, "--control-period"), ({"latency_s": 0.025}, "--latency")],
)
def test_periods_must_be_multiples_of_dt(kw, option, tiny):
    sc = tiny()
    with pytest.raises(UsageError, match=f"{option} .* not a multiple of .* dt = 0.01"):
        runner.run(sc, Forward(sc.tube, sc.r_s, sc.r_a), robot=RobotModel(**kw))
    RobotModel(control_period_s=0.03, latency_s=0.07).check(0.01)  # rounding is not an error


def test_settings_round_trip():
    model = RobotModel(
        sensing_noise_m=0.02, latency_s=0.05, robot_model="double", tau_s=0.1, a_max_mps2=3.0
    )
    row = model.settings(0.01)
    assert math.isnan(row["control_period_s"]) and tuple(row) == robots.SETTINGS
    assert RobotModel.from_settings(row) == model
    slow = RobotModel(control_period_s=0.05)
    assert RobotModel.from_settings(slow.settings(0.01)) == slow
    assert math.isnan(RobotModel(control_period_s=0.01).settings(0.01)["control_period_s"])
    json_row = json.loads(files.dumps_json(robots.IDEAL.settings(0.01)))  # a_max inf -> null
    assert json_row["a_max_mps2"] is None
    assert json_row["control_period_s"] is None
    assert RobotModel.from_settings(json_row) == robots.IDEAL
