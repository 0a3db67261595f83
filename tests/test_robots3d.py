"""Robot and sensing models on three-dimensional tubes (bench.sim.robots, .sensing, the
runner's disturbed loop; METHODS.md 3.1, 2.10): each model against its closed form on a
straight 3-D tube, the limits on Euclidean lengths (a ball, not a box), the perception of an
(M, 3) swarm, and whole helix-3d runs under a robot model with noise."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from doubles import Forward, ForwardCentral
from scipy.integrate import solve_ivp

from bench import cli
from bench.errors import UsageError
from bench.sim import robots, runner, scenarios
from bench.sim.robots import RobotModel
from bench.sim.scenario import Scenario
from controllers import ACCELERATION, CallInfo
from tube import ConstantWidth, Curve3D, Tube3D

DIAG = np.ones(3) / math.sqrt(3.0)  # the test tube's axis: a per-component clip shows there
ORIGIN = np.array([0.5, -1.0, 2.0])
LENGTH = 6.0


class Forward3D(Forward):
    """:class:`doubles.Forward` on a 3-D tube: v_i = v_m,i along the tube's axis ``DIAG``."""

    name = "test-forward-3d"
    dims = (2, 3)

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        super()._velocities(positions, v_max, neighbours)
        return v_max[:, None] * DIAG

    def _velocity_one(self, position: Any, v_max: float, neighbour_positions: Any) -> Any:
        return v_max * DIAG


class ForwardCentral3D(Forward3D):
    name = "test-forward-central-3d"
    modes = ForwardCentral.modes


class Thrust3D(Forward3D):
    """Commands the acceleration a = ``A`` DIAG [m/s^2] (an acceleration-level controller)."""

    name = "test-thrust-3d"
    command = ACCELERATION
    A = 1.5

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        self.last = CallInfo(solves=len(positions))
        return np.tile(self.A * DIAG, (len(positions), 1))


@pytest.fixture(scope="module")
def straight3d() -> Tube3D:
    curve = Curve3D.from_waypoints([ORIGIN, ORIGIN + LENGTH * DIAG])
    return Tube3D(curve, ConstantWidth.symmetric(1.5, curve.length), name="straight-3d")


def _along(s: Any, off: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Points at arc lengths ``s`` of the test tube, offset by ``off`` [m] across it."""
    e2 = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    e3 = np.cross(DIAG, e2)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    return ORIGIN + s[:, None] * DIAG + off[0] * e2 + off[1] * e3


def _scenario(tube: Tube3D, positions: Any, v_max: Any = 1.0) -> Scenario:
    pos = np.asarray(positions, dtype=float)
    vm = np.broadcast_to(np.asarray(v_max, dtype=float), (len(pos),)).copy()
    return Scenario("tiny-3d", tube, pos, vm, r_s=0.2, r_a=0.4)  # type: ignore[arg-type]


def _progress(traj: np.ndarray, robot: int = 0) -> np.ndarray:
    """Distance flown along DIAG by ``robot`` at each recorded step [m], and checks that it
    never left the axis it started on."""
    d = traj[:, robot] - traj[0, robot]
    ok = ~np.isnan(d[:, 0])
    along = d[ok] @ DIAG
    assert np.abs(d[ok] - along[:, None] * DIAG).max() < 1e-12  # no sideways motion
    return along


# -- actuation: the closed forms in 3-D ---------------------------------------------------
def _ode(v0: np.ndarray, v_cmd: np.ndarray, dt: float, tau: float, a_max: float) -> Any:
    """dv/dt = clip((v_c - v) / tau, a_max) with the clip on |a| (a ball), by an ODE solver."""

    def rhs(_: float, y: np.ndarray) -> np.ndarray:
        e = v_cmd - y[3:]
        n = float(np.linalg.norm(e))
        linear = not (tau > 0 and n / tau <= a_max)  # the clip is on: |a| = a_max
        a = (a_max * e / n if n > 0 else 0.0 * e) if linear else e / tau
        return np.concatenate([y[3:], a])

    sol = solve_ivp(rhs, (0, dt), np.concatenate([np.zeros(3), v0]), rtol=1e-11, atol=1e-13)
    return sol.y[3:, -1], sol.y[:3, -1] / dt


@pytest.mark.parametrize(("tau", "a_max"), [(0.1, math.inf), (0.05, 5.0), (0.2, 1.0), (0.0, 3.0)])
def test_lag_step_in_3d_is_the_exact_solution_of_the_lag(tau: float, a_max: float) -> None:
    rng = np.random.default_rng(11)
    v0, v_cmd = rng.normal(size=(6, 3)), rng.normal(size=(6, 3)) * 2
    dt = 0.07
    v_end, v_mean = robots.lag_step(v0, v_cmd, dt, tau, a_max)
    assert v_end.shape == v_mean.shape == (6, 3)
    for i in range(len(v0)):
        ref_end, ref_mean = _ode(v0[i], v_cmd[i], dt, tau, a_max)
        assert v_end[i] == pytest.approx(ref_end, abs=1e-8)
        assert v_mean[i] == pytest.approx(ref_mean, abs=1e-8)


def test_lag_step_of_plane_vectors_in_3d_is_the_plane_step() -> None:
    """A 3-D error in the x-y plane takes the 2-D step (the formula is one, only the norm's
    summation differs: hypot in 2-D, so equal to rounding)."""
    rng = np.random.default_rng(5)
    v0, v_cmd = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    pad = np.zeros((50, 1))
    for tau, a_max in ((0.1, math.inf), (0.05, 4.0), (0.0, 2.0)):
        flat = robots.lag_step(v0, v_cmd, 0.02, tau, a_max)
        deep = robots.lag_step(np.hstack([v0, pad]), np.hstack([v_cmd, pad]), 0.02, tau, a_max)
        for a, b in zip(flat, deep, strict=True):
            assert np.abs(b[:, :2] - a).max() < 1e-14 and not b[:, 2].any()


def test_accel_step_in_3d_clips_on_the_ball() -> None:
    v = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]])
    a = np.array([[1.0, 2.0, 2.0], [0.5, 0.5, 0.5]])  # |a| = 3 and 0.866
    v_end, v_mean, used = robots.accel_step(v, a, 0.1, 1.5)
    assert used[0] == pytest.approx(a[0] * 0.5, abs=1e-15)  # scaled to |a| = 1.5, same way
    assert np.array_equal(used[1], a[1])  # inside the ball: as commanded (a box would agree)
    assert v_end == pytest.approx(v + used * 0.1, abs=1e-15)
    assert v_mean == pytest.approx(v + used * 0.05, abs=1e-15)


def test_first_order_step_response_in_3d(straight3d: Tube3D) -> None:
    """From rest, v_c = v_m DIAG held: s(t) = v_m (t - tau (1 - exp(-t / tau)))."""
    tau, vm = 0.2, 1.2
    sc = _scenario(straight3d, _along(1.0), vm)
    ctrl = Forward3D(sc.tube, sc.r_s, sc.r_a)
    model = RobotModel(robot_model="first-order", tau_s=tau)
    res = runner.run(sc, ctrl, robot=model, record_trajectory=True, t_max=3.0)
    assert res.trajectory is not None and res.trajectory.shape[2] == 3
    s = _progress(res.trajectory)
    t = np.arange(len(s)) * sc.dt
    exact = vm * (t - tau * -np.expm1(-t / tau))
    assert np.abs(s - exact).max() < 1e-12
    assert res.metrics["robot_model"] == "first-order" and res.metrics["loop"] == "python"


def test_acceleration_limit_in_3d_is_a_ball_not_a_box(straight3d: Tube3D) -> None:
    """double with tau = 0: |a| = a_max along the error until v = v_c, so along DIAG
    s(t) = a_max t^2 / 2 up to t = v_m / a_max (a per-component clip would fly sqrt(3)
    times that), then v_m t - v_m^2 / (2 a_max); the speed never exceeds v_m."""
    a_max, vm = 1.0, 2.0
    sc = _scenario(straight3d, _along(0.5), vm)
    model = RobotModel(robot_model="double", tau_s=0.0, a_max_mps2=a_max)
    res = runner.run(sc, Forward3D(sc.tube, sc.r_s, sc.r_a), robot=model, record_trajectory=True)
    assert res.trajectory is not None
    s = _progress(res.trajectory)
    t = np.arange(len(s)) * sc.dt
    knee = vm / a_max
    exact = np.where(t <= knee, 0.5 * a_max * t * t, vm * t - vm * vm / (2.0 * a_max))
    assert np.abs(s - exact).max() < 1e-12
    assert np.diff(s).max() <= vm * sc.dt * (1 + 1e-12)
    arrive = knee + (LENGTH - 0.5 - 0.5 * a_max * knee * knee) / vm
    assert res.arrival_s[0] == pytest.approx(arrive, abs=sc.dt + 1e-9)


def test_lag_with_knee_in_3d_matches_the_ode_over_a_run(straight3d: Tube3D) -> None:
    """double with tau > 0 and a_max: the closed-loop positions against an ODE solver."""
    tau, a_max, vm = 0.3, 2.0, 1.5
    sc = _scenario(straight3d, _along(1.0), vm)
    model = RobotModel(robot_model="double", tau_s=tau, a_max_mps2=a_max)
    res = runner.run(
        sc, Forward3D(sc.tube, sc.r_s, sc.r_a), robot=model, record_trajectory=True, t_max=1.5
    )
    assert res.trajectory is not None
    s = _progress(res.trajectory)
    t_end = (len(s) - 1) * sc.dt
    _, mean_v = _ode(np.zeros(3), vm * DIAG, t_end, tau, a_max)
    assert s[-1] == pytest.approx(float(mean_v @ DIAG) * t_end, abs=1e-8)


def test_acceleration_robot_in_3d_integrates_the_commanded_acceleration(
    straight3d: Tube3D,
) -> None:
    """An acceleration-commanding controller on the ``acceleration`` robot: s = A t^2 / 2
    exactly (v += a dt, p += v dt + a dt^2 / 2), and the velocity state is (M, 3)."""
    sc = _scenario(straight3d, _along(0.5), 3.0)
    ctrl = Thrust3D(sc.tube, sc.r_s, sc.r_a)
    model = RobotModel(robot_model="acceleration", a_max_mps2=2.0)
    res = runner.run(sc, ctrl, robot=model, record_trajectory=True, t_max=1.0)
    assert res.trajectory is not None
    s = _progress(res.trajectory)
    t = np.arange(len(s)) * sc.dt
    assert np.abs(s - 0.5 * Thrust3D.A * t * t).max() < 1e-12
    with pytest.raises(runner.VelocityBoundError, match=r"\|a\| = 1.5 m/s\^2\) beyond a_max"):
        runner.run(sc, ctrl, robot=RobotModel(robot_model="acceleration", a_max_mps2=1.0))


def test_actuator_keeps_a_velocity_per_coordinate() -> None:
    act = robots.Actuator(RobotModel(robot_model="first-order", tau_s=0.1), 4, dim=3)
    assert act.v.shape == (4, 3)
    p, v = act.advance(np.array([1, 3]), np.zeros((2, 3)), np.ones((2, 3)), 0.01)
    assert p.shape == v.shape == (2, 3) and not act.v[[0, 2]].any()
    assert act.v[1] == pytest.approx(np.full(3, -math.expm1(-0.1)), rel=1e-14)


# -- perception of an (M, 3) swarm --------------------------------------------------------
def test_latency_in_3d_perceives_the_state_tau_d_old(straight3d: Tube3D) -> None:
    pos = np.vstack([_along(1.0, (0.0, 0.5)), _along(1.0, (0.0, -0.5)), _along(2.0)])
    sc = _scenario(straight3d, pos, [1.0, 2.0, 0.5])
    ctrl = Forward3D(sc.tube, sc.r_s, sc.r_a)
    delay = 3
    model = RobotModel(latency_s=delay * sc.dt)
    res = runner.run(sc, ctrl, robot=model, record_trajectory=True, t_max=4.0)
    assert res.trajectory is not None
    traj, arrival_step = res.trajectory, np.round(res.arrival_s / sc.dt)
    assert len(ctrl.calls) == res.metrics["steps"] > 200
    for k, seen in enumerate(ctrl.calls, start=1):
        j = max(k - 1 - delay, 0)
        assert np.array_equal(seen, traj[j][~(arrival_step <= j)])


def test_shared_noise_in_3d_has_every_component(straight3d: Tube3D) -> None:
    pos = np.vstack([_along(1.0, (0.4, 0.0)), _along(1.0, (-0.4, 0.0)), _along(1.5)])
    sc = _scenario(straight3d, pos, [1.0, 0.8, 0.5])
    ctrl = Forward3D(sc.tube, sc.r_s, sc.r_a)
    sigma = 0.01
    res = runner.run(
        sc, ctrl, robot=RobotModel(sensing_noise_m=sigma), record_trajectory=True, t_max=2.0
    )
    assert res.trajectory is not None
    err = np.concatenate([c - res.trajectory[k][: len(c)] for k, c in enumerate(ctrl.calls)])
    assert err.shape[1] == 3 and len(err) > 500
    for comp in err.T:  # N(0, sigma^2) in each coordinate, z included
        assert abs(comp.mean()) < 4 * sigma / math.sqrt(comp.size)
        assert comp.std() == pytest.approx(sigma, rel=0.1)
    ideal = runner.run(sc, Forward3D(sc.tube, sc.r_s, sc.r_a), t_max=2.0)
    assert res.steps.equals(ideal.steps)  # metrics on the true positions


def test_per_observer_noise_and_dropouts_in_3d(straight3d: Tube3D) -> None:
    """Each observer its own 3-D view; links within the sensing ball; dropouts miss a
    fraction p of the links; cbf-central's kind keeps mutual pairs only."""
    pos = np.vstack([_along(1.0, (0.0, 0.25)), _along(1.0, (0.0, -0.25)), _along(1.4)])
    sc = _scenario(straight3d, pos, 0.5)
    ctrl = Forward3D(sc.tube, sc.r_s, sc.r_a)
    model = RobotModel(sensing_noise_m=0.01, noise_model="per-observer")
    runner.run(sc, ctrl, robot=model, t_max=0.05)
    first = ctrl.seen[:3]
    assert [i for i, _, _ in first] == [0, 1, 2]
    assert all(nb.shape == (2, 3) for _, nb, _ in first)  # everyone within R = 0.6 m
    of_2 = [nb[list(ids).index(2)] for _, nb, ids in first if 2 in ids]
    assert len(of_2) == 2 and not np.array_equal(of_2[0], of_2[1])
    with pytest.raises(UsageError, match="per-observer needs a distributed call"):
        runner.run(sc, ForwardCentral3D(sc.tube, sc.r_s, sc.r_a), robot=model, t_max=0.05)
    drops = Forward3D(sc.tube, sc.r_s, sc.r_a)
    runner.run(sc, drops, robot=RobotModel(dropout=0.5), t_max=2.0)
    links = sum(len(ids) for _, _, ids in drops.seen)
    assert links / (2 * len(drops.seen)) == pytest.approx(0.5, abs=0.06)
    central = ForwardCentral3D(sc.tube, sc.r_s, sc.r_a)
    runner.run(sc, central, robot=RobotModel(dropout=0.5), t_max=2.0)
    assert np.mean([len(p) for p in central.pairs]) / 3 == pytest.approx(0.25, abs=0.06)


def test_sensing_radius_in_3d_is_a_ball(straight3d: Tube3D) -> None:
    """Per-observer links within R = 0.6 m by the 3-D distance: pairs straight above one
    another (x-y distance 0, which a plane norm would take for a neighbour) 0.54 m and 0.66
    m apart, both KD-tree candidates (R + 12 sigma = 0.72 m): the first is seen, the
    second not (each 4 sigma of the perceived gap from R)."""
    base = _along(2.0)[0]
    near = base + np.array([0.0, 0.0, 0.54])
    far = base + np.array([0.0, 0.0, 0.66])
    for other, count in ((near, 1), (far, 0)):
        sc = _scenario(straight3d, np.vstack([base, other]), 0.5)
        ctrl = Forward3D(sc.tube, sc.r_s, sc.r_a)
        model = RobotModel(sensing_noise_m=0.01, noise_model="per-observer")
        runner.run(sc, ctrl, robot=model, t_max=0.01)
        assert [len(ids) for _, _, ids in ctrl.seen] == [count, count]


# -- the order-2 CBFs stay 2-D ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["cbf-central", "cbf-distributed"])
def test_order2_refuses_a_3d_tube_in_one_line(name: str, tmp_path: Any, capsys: Any) -> None:
    args = ["simulate", "--scenario", "helix-3d", "--controller", name, "--param", "order=2"]
    args += ["--robot-model", "acceleration", "--a-max", "5", "--out", str(tmp_path)]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "order=2 is not yet available in 3D" in err[0], err


# -- whole helix-3d runs ------------------------------------------------------------------------
HELIX_MODEL = RobotModel(sensing_noise_m=0.01, robot_model="double", tau_s=0.1, a_max_mps2=5.0)


def test_simulate_takes_robot_models_in_3d(tmp_path: Any, capsys: Any) -> None:
    args = ["simulate", "--scenario", "helix-3d", "--controller", "apf", "--t-max", "0.3"]
    args += ["--robot-model", "first-order", "--tau", "0.1", "--sensing-noise", "0.01"]
    args += ["--latency", "0.02", "--dropout", "0.1", "--no-figures", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "first-order" in out and "latency 0.02 s" in out


def test_compiled_3d_controllers_follow_the_python_ones_under_a_model() -> None:
    """The disturbed python loop with apf's compiled 3-D call against its python call: the
    same noise draws, the frames and sums within rounding, over 1 s of helix-3d."""
    sc = scenarios.get("helix-3d").perturbed(2)
    model = RobotModel(sensing_noise_m=0.01, dropout=0.1, robot_model="first-order", tau_s=0.1)
    py = runner.run(sc, "apf", robot=model, t_max=1.0, record_trajectory=True)
    co = runner.run(
        sc, sc.controller("apf", impl="compiled"), robot=model, t_max=1.0, record_trajectory=True
    )
    assert py.trajectory is not None and co.trajectory is not None
    assert np.nanmax(np.abs(py.trajectory - co.trajectory)) < 1e-9
    assert co.metrics["loop"] == "python" and co.metrics["impl"] == "compiled"


@pytest.mark.slow
@pytest.mark.parametrize(("name", "impl"), [("apf", "compiled"), ("cbf-distributed", "compiled")])
def test_helix_3d_under_a_robot_model_with_noise_every_robot_arrives(name: str, impl: str) -> None:
    """Seeded helix-3d, a lagged acceleration-limited robot with sensing noise: every robot
    arrives (what the disturbances cost in safety margin is the robustness sweep's). The
    controllers' compiled 3-D calls, in the python loop that applies the model: apf's
    python call is the same law (the disturbed loop of each within 1e-9 m,
    ``test_compiled_3d_controllers_follow_the_python_ones_under_a_model``; its whole
    undisturbed run, tests/test_apf3d.py), at some 4x the cost of the whole run."""
    sc = scenarios.get("helix-3d").perturbed(1)
    res = runner.run(sc, sc.controller(name, impl=impl), robot=HELIX_MODEL)
    m = res.metrics
    assert m["status"] == "arrived" and m["arrived"] == sc.robots == 20, m["status"]
    assert m["left_tube"] == 0 and m["robot_model"] == "double"
    assert m["min_pair_distance_m"] > sc.r_s  # disturbed: no pair comes near a collision
