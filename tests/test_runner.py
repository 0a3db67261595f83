"""The closed loop (bench.sim.runner) and its metrics (bench.sim.metrics), on doubles, presets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from doubles import Forward, Still
from scipy.spatial import cKDTree

import controllers
from bench import files
from bench.sim import metrics, runner, scenarios
from bench.sim.scenarios import Scenario


class Collide(Still):
    """Robots 0 and 1 (of the active set) head for each other at full speed, then stop."""

    name = "test-collide"

    def _velocities(self, positions, v_max, neighbours):
        v = np.zeros_like(positions)
        gap = positions[1] - positions[0]
        d = float(np.hypot(*gap))
        if d > 1e-12:
            step = min(v_max[0], 0.5 * d / 0.01)  # never overshoot within a step of 0.01 s
            v[0], v[1] = step * gap / d, -step * gap / d
        return v


class Overspeed(Forward):
    name = "test-overspeed"

    def _velocities(self, positions, v_max, neighbours):
        v = super()._velocities(positions, v_max, neighbours)
        v[-1] *= 1.0 + 1e-6
        return v


def make(cls, sc: Scenario) -> controllers.Controller:
    return cls(sc.tube, sc.r_s, sc.r_a)


# -- tiny cases in a straight 6 m channel -------------------------------------
def test_arrival_removes_robots_at_the_finishing_line(tiny):
    sc = tiny(v_max=[1.0, 2.0, 0.5])  # x0 = 1, 1, 2 -> 5, 2.5, 8 s to x = 6
    res = runner.run(sc, make(Forward, sc), record_trajectory=True)
    m = res.metrics
    assert m["arrived"] == 3 and not m["timeout"] and not m["stalled"]
    # l(p) >= -eps_0 first holds at the step where x >= 6 - 1e-3 (dt = 0.01 s; tolerance 1e-9 s)
    assert res.arrival_s == pytest.approx([5.0, 2.5, 8.0], abs=1e-9)
    assert m["last_arrival_s"] == pytest.approx(8.0) and m["steps"] == 800
    assert m["throughput_robots_per_s"] == pytest.approx(3 / 8.0)
    assert m["solves"] == sum(i.solves for i in res.call_infos) == 250 + 500 + 800
    traj = res.trajectory
    assert traj.shape == (801, 3, 2)
    k = 250  # robot 1 arrives at 2.5 s: recorded at arrival, NaN after it
    assert not np.isnan(traj[k, 1]).any() and np.isnan(traj[k + 1 :, 1]).all()
    assert list(res.steps["active"][[0, 250, 251, 500, 501]]) == [3, 3, 2, 2, 1]
    assert m["path_length_m"] == pytest.approx(np.mean([5.0, 5.0, 4.0]), abs=1e-9)
    assert m["chatter_mps2"] == 0.0 and m["reversal_share"] == 0.0 and m["mean_speed_mps"] > 0
    # every robot gains 5, 5, 4 m of arc length in 5, 2.5, 8 s of being commanded
    assert m["progress_speed_mps"] == pytest.approx(14.0 / 15.5, abs=1e-9)
    assert len(res.call_ns) == len(res.sense_ns) == len(res.call_infos) == 800


def test_single_robot_has_no_pair_distance(tiny):
    sc = tiny(positions=[(5.5, 0.0)])
    res = runner.run(sc, make(Forward, sc))
    assert np.isnan(res.steps["min_pair_distance_m"]).all()
    assert res.metrics["violation_steps"] == 0
    assert json.loads(files.dumps_json(res.metrics))["min_pair_distance_m"] is None


def test_timeout(tiny):
    sc = tiny(v_max=0.1)
    res = runner.run(sc, make(Forward, sc), t_max=2.0)
    m = res.metrics
    assert m["timeout"] and not m["stalled"] and m["arrived"] == 0
    assert m["steps"] == 200 and len(res.steps) == 201
    assert math.isnan(m["last_arrival_s"])
    assert m["throughput_robots_per_s"] == 0.0


def test_stall_detected_after_five_seconds(tiny):
    sc = tiny()
    res = runner.run(sc, make(Still, sc), t_max=60.0)
    m = res.metrics
    assert m["stalled"] and not m["timeout"] and m["arrived"] == 0
    assert m["steps"] == round(runner.STALL_WINDOW_S / sc.dt)


def test_violation_counting(tiny):
    # Two robots 1.2 m apart (2 r_s = 0.4 m) driven together until they meet.
    sc = tiny(positions=[(1.0, -0.6), (1.0, 0.6)], v_max=1.0)
    res = runner.run(sc, make(Collide, sc), t_max=1.5)
    d = res.steps["min_pair_distance_m"].to_numpy()
    expected = int(np.sum(d < 2 * sc.r_s - metrics.PAIR_TOL_M))
    m = res.metrics
    assert expected > 0 and m["violation_steps"] == expected
    assert m["min_pair_distance_m"] == pytest.approx(0.0, abs=1e-9)  # they meet
    assert m["max_penetration_m"] == pytest.approx(2 * sc.r_s, abs=1e-9)


def test_coincident_robots_count_as_a_violation(tiny):
    pair = np.array([0.0])
    bound = np.array([1.0])
    violated, depth = metrics.penetration(pair, bound, r_s=0.2)
    assert violated.tolist() == [True] and depth.tolist() == [0.4]
    assert metrics.min_pair_distance(np.array([[1.0, 1.0], [1.0, 1.0], [3.0, 0.0]])) == 0.0


def test_boundary_violation_and_tolerance(tiny):
    r_s = 0.2
    bound = np.array([r_s - 0.5e-6, r_s - 2e-6, 1.0])  # inside the 1e-6 tolerance, beyond, clear
    violated, depth = metrics.penetration(np.full(3, 1.0), bound, r_s)
    assert violated.tolist() == [False, True, False]
    assert depth[1] == pytest.approx(2e-6)


def test_motion_log_chatter_rate_reversals_and_progress():
    """Closed forms: a robot whose command flips (1, 0) <-> (-1, 0) every step, one turning by
    60 deg per step, one commanded at one step only, and arc lengths given per state."""
    dt = 0.01
    log = metrics.MotionLog(3)
    log.arc(np.arange(3), np.array([0.0, 0.0, 5.0]), 0.0)
    for k in range(4):
        flip = np.array([[1.0 if k % 2 == 0 else -1.0, 0.0]])
        turn = 2.0 * np.array([[np.cos(np.pi / 3 * k), np.sin(np.pi / 3 * k)]])
        idx = np.array([0, 1, 2]) if k == 0 else np.array([0, 1])
        v = np.vstack([flip, turn, [[0.0, 0.5]]])[: len(idx)]
        log.record(idx, v, dt)
        log.arc(idx, np.array([0.0, 0.02 * (k + 1), 5.001])[: len(idx)], dt)
    out = log.summary()
    # 3 step pairs per moving robot: |dv| = 2 (flip) and 2 (chord of 60 deg on |v| = 2)
    assert out["chatter_mps2"] == pytest.approx(2.0 / dt)
    assert out["reversal_share"] == pytest.approx(3 / 6)  # the flips reverse, the turns do not
    # arc gained: 0 + 0.08 + 0.001 m over 4 + 4 + 1 robot-steps of dt
    assert out["progress_speed_mps"] == pytest.approx(0.081 / (9 * dt))
    assert out["mean_speed_mps"] == pytest.approx((4 * 1.0 + 4 * 2.0 + 0.5) / 9)


def test_velocity_bound_violation_names_controller_step_and_robot(tiny):
    sc = tiny()
    with pytest.raises(runner.VelocityBoundError, match=r"'test-overspeed' at step 1 .*robot 2"):
        runner.run(sc, make(Overspeed, sc))


@pytest.mark.parametrize("m", [2, 20, metrics.PAIR_BRUTE_MAX, 300])  # all pairs, KD-tree
def test_min_pair_distance_matches_brute_force(m):
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 10, size=(m, 2))
    brute = min(np.hypot(*(p[i] - p[j])) for i in range(m) for j in range(i))
    assert metrics.min_pair_distance(p) == pytest.approx(brute, rel=1e-15)


@pytest.mark.parametrize("case", ["uniform", "clustered", "coincident", "lattice"])
def test_min_pair_distance_is_the_kd_tree_nearest_neighbour_bit_for_bit(case):
    # The probe's bound and query_pairs give the all-points k = 2 query's minimum exactly,
    # also when the probed robots are far from the closest pair (a dense cluster elsewhere).
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 400, size=(3000, 2))
    if case == "clustered":
        p[1001:1011] = p[1000] + rng.uniform(0, 1e-3, size=(10, 2))
    elif case == "coincident":
        p[2999] = p[17]
    elif case == "lattice":
        p = np.stack(np.meshgrid(np.arange(60.0), np.arange(50.0)), -1).reshape(-1, 2) * 1.25
    expected = float(cKDTree(p).query(p, k=2)[0][:, 1].min())
    assert metrics.min_pair_distance(p) == expected


def test_one_projection_per_step_serves_metrics_and_arrivals(tiny, monkeypatch):
    sc = tiny(v_max=[1.0, 2.0, 0.5])
    tube = sc.tube
    calls: list[int] = []
    seen: list[bool] = []
    project, distance = tube.project, tube.boundary_distance

    def counting_project(points):
        calls.append(len(points))
        return project(points)

    def checked_distance(points, frame=None):
        seen.append(frame is not None and len(frame.s) == len(points))
        return distance(points, frame)

    monkeypatch.setattr(tube, "project", counting_project)
    monkeypatch.setattr(tube, "boundary_distance", checked_distance)
    res = runner.run(sc, make(Forward, sc))
    assert len(calls) == res.metrics["steps"] + 1 == len(seen)  # t = 0, then once per step
    assert all(seen)
    assert res.arrival_s == pytest.approx([5.0, 2.5, 8.0], abs=1e-9)


def test_step_metrics_match_the_tube_on_the_trajectory():
    """The frame-seeded per-step minima are the tube's own queries on the recorded states."""
    sc = scenarios.get("paper-sine")
    res = runner.run(sc, "apf", t_max=1.0, record_trajectory=True)
    steps = res.steps
    for k, pos in enumerate(res.trajectory):
        q = pos[~np.isnan(pos[:, 0])]
        bd = steps["min_boundary_distance_m"].iloc[k]
        assert abs(bd - float(sc.tube.boundary_distance(q).min())) < 1e-12
        assert steps["min_pair_distance_m"].iloc[k] == metrics.min_pair_distance(q)


def test_progress_bar_runs(tiny, capsys):
    sc = tiny()
    res = runner.run(sc, make(Forward, sc), progress=True)
    assert res.metrics["arrived"] == 3


# -- the paper's scenarios with the APF (MUST HOLD) ---------------------------
PAPER = ["paper-sine", "gazebo-waypoints", "tello-lab"]


@pytest.fixture(scope="module")
def apf_runs():
    return {name: runner.run(scenarios.get(name), "apf") for name in PAPER}


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER)
def test_paper_scenarios_with_apf_are_safe(apf_runs, name):
    """Every robot arrives; at every step min pair distance > 2 r_s and boundary distance > r_s.

    Strict inequalities, no tolerance: these are the paper's claims (Figs.
    simulation_diff2, Gazebocurve, experiment3) for the APF controller.
    """
    res = apf_runs[name]
    sc = scenarios.get(name)
    m = res.metrics
    assert m["arrived"] == sc.robots and not m["timeout"] and not m["stalled"]
    assert (res.steps["min_pair_distance_m"].dropna() > 2 * sc.r_s).all()
    assert (res.steps["min_boundary_distance_m"] > sc.r_s).all()
    assert m["violation_steps"] == 0 and m["max_penetration_m"] == 0.0


@pytest.mark.slow
def test_runs_are_deterministic(tmp_path):
    """Same scenario, controller and seed: identical metrics.json apart from wall-clock keys."""
    sc = scenarios.get("tello-lab").perturbed(seed=7)
    a = runner.run(sc, "apf", t_max=6.0)
    b = runner.run(scenarios.get("tello-lab").perturbed(seed=7), "apf", t_max=6.0)
    for res, name in ((a, "a.json"), (b, "b.json")):
        for key in runner.TIMING_KEYS:
            res.metrics.pop(key)
        files.write_json(tmp_path / name, res.metrics)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert a.steps.equals(b.steps)
    assert a.metrics["seed"] == 7


@pytest.mark.parametrize("disturbed", [False, True])
@pytest.mark.parametrize("buffer_bytes", [0.0, 1e4, 32e6])
def test_sampler_keeps_the_trajectory_s_rows_bit_for_bit(disturbed, buffer_bytes):
    """A StateSampler keeps the rows of its steps (and the buffer's, while within its
    budget) exactly as the trajectory holds them, ideal and disturbed loops alike."""
    from bench.sim.robots import RobotModel
    from bench.sim.state_sampler import StateSampler

    sc = scenarios.get("tello-lab")
    model = RobotModel(sensing_noise_m=0.01, latency_s=0.02) if disturbed else None
    whole = runner.run(sc, "apf", t_max=0.5, record_trajectory=True, robot=model)
    sampler = StateSampler([0, 7, 50], buffer_bytes)
    kept = runner.run(sc, "apf", t_max=0.5, sampler=sampler, robot=model)
    assert kept.trajectory is None
    assert kept.steps.equals(whole.steps)
    rows = sc.robots * 2 * 8  # bytes of one row
    buffered = buffer_bytes >= rows * len(whole.trajectory)
    assert sampler.every == buffered
    want = range(len(whole.trajectory)) if buffered else [0, 7, 50]
    assert sorted(sampler.rows) == list(want)
    for k, row in sampler.rows.items():
        assert row.tobytes() == whole.trajectory[k].tobytes()
    assert sampler.has([0, 7, 50]) and not sampler.has([51])
