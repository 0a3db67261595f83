"""``apf`` on a three-dimensional tube (controllers.apf3d, METHODS.md 4.1, 2.10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers
from bench.sim import runner, scenarios
from controllers import ControllerError
from controllers.apf3d import normal_of
from controllers.neighbours import find_neighbours
from controllers.pair_term import PairTerm
from controllers.smooth import dbarrier
from tube import CosineWidth, Curve3D, Tube3D, presets3d


@pytest.fixture(scope="module")
def cosine_helix() -> Tube3D:
    curve = Curve3D.helix(5.0, 1.0, 2.0 * math.pi)
    return Tube3D(curve, CosineWidth(1.4, 0.2, curve.length), name="cosine helix")


def _state(t: Tube3D, seed: int, m: int = 60) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = rng.uniform(1.0, t.length - 1.0, m)
    off = rng.uniform(-1.3, 1.3, (m, 2))
    return t.point_at(s, off)


def test_both_calls_agree_and_respect_the_speed(cosine_helix: Tube3D) -> None:
    ctrl = controllers.create("apf", tube=cosine_helix, r_s=0.4, r_a=0.8)
    p = _state(cosine_helix, 1)
    p[0] = p[1] = cosine_helix.point_at([10.0], [[0.3, 0.0]])[0]  # a coincident pair inside
    v_max = np.linspace(0.9, 3.0, len(p))
    nb = find_neighbours(p, ctrl.sense_radius)
    v = ctrl.velocities(p, v_max, nb)
    assert v.shape == (len(p), 3)
    assert np.all(np.linalg.norm(v, axis=1) <= v_max * (1 + 1e-12))
    one = np.array(
        [
            ctrl.velocity_one(p[i], v_max[i], p[nb.of(i)], index=i, neighbour_indices=nb.of(i))
            for i in range(len(p))
        ]
    )
    assert np.abs(one - v).max() < 1e-12
    assert v[0] @ v[1] < -0.5  # the coincident pair is pushed apart


def test_terms_against_their_definitions(cosine_helix: Tube3D) -> None:
    """sat(v_m t_c + sum_j b_ij (p_i - p_j) - (I - t t^T) c_i, v_m), c_i = dV_t/dd grad d_t
    (eq. modifiedcontroller), from the frame's grad d_t and the barrier derivative."""
    ctrl = controllers.create("apf", tube=cosine_helix, r_s=0.4, r_a=0.8, k2=1e-4, k3=1e-4)
    # robots well inside (d_t >= 0.5 m > r_s') and pairs beyond 2 r_s, some within r_a + r_s
    rng = np.random.default_rng(2)
    s = np.repeat(np.arange(2.0, 30.0, 0.9), 2)
    phi = rng.uniform(0.0, 2.0 * math.pi, len(s))
    rho = rng.uniform(0.0, 0.7, len(s))
    p = cosine_helix.point_at(s, np.column_stack((rho * np.cos(phi), rho * np.sin(phi))))
    keep = [0]
    for i in range(1, len(p)):
        if np.linalg.norm(p[keep] - p[i], axis=1).min() > 0.85:
            keep.append(i)
    p = p[keep]
    v_max = np.full(len(p), 2.0)
    nb = find_neighbours(p, ctrl.sense_radius)
    v = ctrl.velocities(p, v_max, nb)
    f = cosine_helix.project(p)
    w = dbarrier(f.d_t, ctrl.r_s_prime, 0.8, 1e-4, 1e-6, 1e-6)
    c = w[:, None] * f.grad_d_t
    tube_term = -(c - np.sum(c * f.t, axis=1)[:, None] * f.t)
    assert np.abs(np.sum(f.grad_d_t * f.t, axis=1)).max() > 0.01  # r_t' matters here
    pair = np.zeros_like(p)
    for i, j in nb.pairs:
        d = p[i] - p[j]
        x = float(np.linalg.norm(d))
        b = -float(dbarrier(x, 0.8, 1.2, 1e-4, 1e-6, 1e-6)) / x
        pair[i] += b * d
        pair[j] -= b * d
    expect = 2.0 * f.t + pair + tube_term
    expect *= np.minimum(1.0, 2.0 / np.linalg.norm(expect, axis=1))[:, None]
    assert np.abs(pair).max() > 1e-3 and np.abs(tube_term).max() > 1e-3  # both terms act
    assert np.abs(v - expect).max() < 1e-12


def test_pair_term_is_the_plane_one_in_a_plane() -> None:
    """In the plane z = 0 the pair sums in R^3 are the plane controller's, z = 0."""
    rng = np.random.default_rng(3)
    p2 = rng.uniform(0.0, 4.0, (50, 2))
    p3 = np.column_stack((p2, np.zeros(50)))
    pairs = PairTerm(0.4, 0.8, 1.0, 1e-6, 1e-6)
    nb = find_neighbours(p2, 1.2)
    sx, sy, _ = pairs.sums(p2, nb)
    s3, _ = pairs.sums_3d(p3, find_neighbours(p3, 1.2))
    assert np.abs(s3[:, 0] - sx).max() <= 1e-9 * max(1.0, np.abs(sx).max())
    assert np.abs(s3[:, 1] - sy).max() <= 1e-9 * max(1.0, np.abs(sy).max())
    assert np.all(s3[:, 2] == 0.0)


def test_line_and_wall_cases() -> None:
    t = presets3d.get("helix-3d")
    ctrl = controllers.create("apf", tube=t, r_s=0.4, r_a=0.8)
    c, tan, n1, _, _ = t.curve.frame([10.0])
    lone = ctrl.velocities(c, [2.0])  # on the centre line, d_t = 1.6 > r_a: the line term
    assert np.abs(lone[0] - 2.0 * tan[0]).max() < 1e-12
    outside = c + 1.7 * n1  # beyond the wall: full speed back toward the centre line
    v = ctrl.velocities(outside, [2.0])[0]
    assert v @ -n1[0] == pytest.approx(2.0, abs=1e-9)
    near = c + 1.15 * n1  # within r_a of the wall: pushed inward
    assert ctrl.velocities(near, [2.0])[0] @ n1[0] < 0.0


def test_normal_of_is_a_unit_normal() -> None:
    t = np.random.default_rng(4).normal(size=(100, 3))
    t /= np.linalg.norm(t, axis=1)[:, None]
    n = normal_of(t)
    assert np.abs(np.sum(n * t, axis=1)).max() < 1e-15
    assert np.abs(np.linalg.norm(n, axis=1) - 1.0).max() < 1e-15


@pytest.mark.parametrize("name", ["apf-panel"])  # the CBFs run in 3D: tests/test_cbf3d.py
def test_other_controllers_refuse_a_3d_tube(name: str) -> None:
    with pytest.raises(ControllerError, match=r"is not yet available in 3D") as info:
        scenarios.get("helix-3d").controller(name)
    assert "\n" not in str(info.value)


def test_swarm_shape_is_checked() -> None:
    ctrl = scenarios.get("helix-3d").controller("apf")
    with pytest.raises(ControllerError, match=r"shape \(M, 3\) for a three-dimensional tube"):
        ctrl.velocities(np.zeros((3, 2)), 1.0)


@pytest.mark.slow
def test_helix_3d_closed_loop() -> None:
    """Issue's done-when for apf (python) on helix-3d: all arrive, pairs > 2 r_s, walls > r_s."""
    sc = scenarios.get("helix-3d")
    res = runner.run(sc, "apf")
    m = res.metrics
    assert m["status"] == "arrived" and m["arrived"] == 20
    assert m["min_pair_distance_m"] > 2 * sc.r_s
    assert m["min_boundary_distance_m"] > sc.r_s
    assert m["violation_steps"] == 0


def test_3d_closed_loop_short() -> None:
    """A few seconds of helix-3d: (M, 3) through the runner and its metrics."""
    sc = scenarios.get("helix-3d")
    res = runner.run(sc, "apf", t_max=1.0, record_trajectory=True)
    assert res.trajectory is not None and res.trajectory.shape == (101, 20, 3)
    assert res.metrics["min_pair_distance_m"] > 2 * sc.r_s
    assert res.metrics["path_length_m"] > 0.5


def test_simulate_command_in_3d(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from bench import cli

    out = tmp_path / "run"
    args = ["simulate", "--scenario", "helix-3d", "--controller", "apf", "--t-max", "0.5"]
    assert cli.main([*args, "--save-trajectory", "--out", str(out)]) == 0
    assert (out / "metrics.json").exists() and (out / "figures" / "snapshots.png").exists()
    with np.load(out / "trajectory.npz") as z:
        assert z["positions"].shape == (51, 20, 3)
    base = ["simulate", "--scenario", "helix-3d", "--out", str(tmp_path / "x")]
    for bad in (["--controller", "apf-panel"],):
        assert cli.main([*base, *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "not yet available in 3D" in err[0], err
