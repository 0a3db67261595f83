"""``impl="compiled"`` on three-dimensional tubes (METHODS.md 4.6): the compiled foot point
against ``Projector3D``, the compiled 3-D apf and cbf-distributed against their python calls,
the runner and the commands."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

import controllers
from bench import cli, files
from bench.sim import compiled_loop, runner, scenarios
from bench.sim.robots import RobotModel
from bench.sim.scenario_checks import ScenarioError
from controllers import ControllerError
from controllers.compiled import geometry3d as g3
from controllers.neighbours import find_neighbours
from tube import ConstantWidth, CosineWidth, Curve3D, Tube3D, presets3d
from tube.tables3d import TubeTables3D

R_S, R_A = 0.4, 0.8
TOL = 1e-12
FIELDS = ("s", "t", "n1", "n2", "offset", "rho", "kappa", "c2", "r_t", "m", "d_t", "grad_d_t", "u")


def _tilted_basis() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e1 = np.array([1.0, 2.0, 2.0]) / 3.0
    e2 = np.cross(e1, [0.0, 0.0, 1.0])
    e2 /= np.linalg.norm(e2)
    return e1, e2, np.cross(e1, e2)


def _straight() -> Tube3D:
    e1, _, _ = _tilted_basis()
    a = np.array([1.0, -2.0, 0.5])
    return Tube3D(Curve3D.from_waypoints([a, a + 20.0 * e1]), CosineWidth(1.2, 0.4, 20.0))


def _arc() -> Tube3D:
    e1, e2, _ = _tilted_basis()
    origin, big = np.array([0.5, 1.0, -2.0]), 4.0

    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cos, sin = np.cos(u)[:, None], np.sin(u)[:, None]
        return (
            origin + big * (cos * e1 + sin * e2),
            big * (-sin * e1 + cos * e2),
            -big * (cos * e1 + sin * e2),
        )

    curve = Curve3D.from_function(fn, 0.0, 2.0)
    return Tube3D(curve, ConstantWidth.symmetric(1.3, curve.length))


TUBES: dict[str, Any] = {
    "helix-3d": lambda: presets3d.get("helix-3d"),
    "window-3d": lambda: presets3d.get("window-3d"),
    "straight": _straight,
    "arc": _arc,
}


@pytest.fixture(scope="module", params=list(TUBES))
def tube3d(request: Any) -> Tube3D:
    return TUBES[request.param]()


def _points(tube: Tube3D, n: int, seed: int) -> np.ndarray:
    """Points inside (most), outside up to twice the radius, near and on the centre line,
    and beyond the ends (n of them, seeded)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-3.0, tube.length + 3.0, n)
    r = tube.width.section(np.clip(s, 0.0, tube.length))[1]
    rad = r * rng.uniform(0.0, 2.0, n)
    k = n // 8
    rad[:k] = r[:k] * 10.0 ** rng.uniform(-9.0, -2.0, k)  # near the centre line
    rad[k : k + 4] = 0.0  # on it
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    pts = tube.point_at(s, np.column_stack((rad * np.cos(phi), rad * np.sin(phi))))
    far = rng.normal(size=(8, 3))
    return np.vstack([pts, 30.0 * far / np.linalg.norm(far, axis=1)[:, None]])


# -- the foot point ---------------------------------------------------------------------------
def test_tables_are_read_only_views_of_what_the_python_path_reads() -> None:
    t = presets3d.get("helix-3d")
    tab = t.tables()
    assert isinstance(tab, TubeTables3D) and t.tables() is tab
    proj = tab.projection
    for arr in (proj.samples, proj.sample_s, proj.curve.columns, proj.curve.knots):
        assert not arr.flags.writeable
    np.testing.assert_array_equal(proj.samples, t._projector.samples)
    np.testing.assert_array_equal(proj.curve.knots, t.curve.knots())


def test_compiled_frames_agree_with_the_python_ones(tube3d: Tube3D) -> None:
    pts = _points(tube3d, 2400, 1)
    fp, fc = tube3d.project(pts), g3.project(tube3d, pts)
    for name in FIELDS:
        a, b = getattr(fp, name), getattr(fc, name)
        assert a.shape == b.shape, name
        assert np.abs(a - b).max() <= TOL, (name, np.abs(a - b).max())
    d_t = fp.d_t
    assert (d_t < 0.0).sum() > 200 and (d_t > 0.0).sum() > 1000  # both sides were tried


def test_frame_one_is_project_one(tube3d: Tube3D) -> None:
    F, T = g3.tube_tables3d(tube3d)
    for x, y, z in _points(tube3d, 60, 2).tolist():
        c = g3.frame_one(F, T, x, y, z)
        p = tube3d.project_one(x, y, z)
        mine = (c[g3.S], c[g3.TX], c[g3.TY], c[g3.TZ], c[g3.KAPPA], c[g3.RT], c[g3.MX],
                c[g3.MY], c[g3.MZ], c[g3.DT], c[g3.GX], c[g3.GY], c[g3.GZ], c[g3.UX],
                c[g3.UY], c[g3.UZ])  # fmt: skip
        assert np.abs(np.subtract(mine, tuple(p))).max() <= TOL


def test_the_seed_is_the_kd_trees_nearest_sample(tube3d: Tube3D) -> None:
    """Step 1 through the seed grid's runs: the nearest sample exactly (distances equal)."""
    F, T = g3.tube_tables3d(tube3d)
    samples = tube3d.tables().projection.samples
    pts = _points(tube3d, 1500, 3)
    want, _ = cKDTree(samples).query(pts)
    got = np.array([g3.nearest(F, T, *p) for p in pts.tolist()])
    dist = np.linalg.norm(samples[got] - pts, axis=1)
    np.testing.assert_allclose(dist, want, rtol=0, atol=1e-13)


def test_a_tube_without_tables_is_refused_in_one_line() -> None:
    class Bare:
        name = "bare"

    with pytest.raises(ControllerError, match=r"impl=compiled in 3D needs a tube.Tube3D") as info:
        g3.tube_tables3d(Bare())
    assert "\n" not in str(info.value)


# -- the compiled 3-D apf -----------------------------------------------------------------------
def _swarm(tube: Tube3D, m: int, seed: int, spread: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """m robots over the first metres of the tube (some within r_a of each other, of the
    wall, outside it), a coincident pair, one on the centre line."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.5, 0.5 + 0.15 * m, m)
    r = tube.width.section(s)[1]
    rad = r * rng.uniform(0.0, spread, m)
    phi = rng.uniform(0.0, 2.0 * math.pi, m)
    p = tube.point_at(s, np.column_stack((rad * np.cos(phi), rad * np.sin(phi))))
    p[1] = p[0]  # coincident
    p[2] = tube.curve.point([s[2]])[0]  # on the centre line
    return p, rng.uniform(0.9, 3.0, m)


@pytest.mark.parametrize("name", ["helix-3d", "window-3d"])
def test_compiled_apf_agrees_with_python(name: str) -> None:
    tube = presets3d.get(name)
    py = controllers.create("apf", tube=tube, r_s=R_S, r_a=R_A)
    cc = controllers.create("apf", tube=tube, r_s=R_S, r_a=R_A, impl="compiled")
    assert cc.describe()["impl"] == "compiled"
    for seed in range(3):
        p, vm = _swarm(tube, 60, seed, spread=1.15)
        nb = find_neighbours(p, py.sense_radius)
        central = cc.velocities(p, vm, nb)
        assert np.abs(central - py.velocities(p, vm, nb)).max() <= TOL
        one = np.empty_like(central)
        for i in range(len(p)):
            ids = nb.of(i)
            one[i] = cc.velocity_one(p[i], vm[i], p[ids], index=i, neighbour_indices=ids)
            ref = py.velocity_one(p[i], vm[i], p[ids], index=i, neighbour_indices=ids)
            assert np.abs(one[i] - ref).max() <= TOL
        np.testing.assert_array_equal(one, central)  # bit for bit, as in 2-D
        assert cc.last.geometry_ns > 0
        # timed: each robot's call without ids (coincident neighbours count as higher ids)
        v_t, times = cc.compiled.timed_distributed(p, vm, nb)
        no_ids = np.array([cc.velocity_one(p[i], vm[i], p[nb.of(i)]) for i in range(len(p))])
        np.testing.assert_array_equal(v_t, no_ids)
        assert (times.total_ns >= times.geometry_ns).all() and len(times.total_ns) == len(p)


# -- the compiled 3-D cbf-distributed -----------------------------------------------------------
COUNTS = ("solves", "infeasible", "infeasible_pair", "failed", "recoveries", "brakes")


@pytest.mark.parametrize("relax", ["quadratic", "none", "l1"])
@pytest.mark.parametrize("name", ["helix-3d", "window-3d"])
def test_compiled_cbf_agrees_with_python(name: str, relax: str) -> None:
    """The same rows to the last bit but the turned polytope faces (numpy's matmul goes
    through BLAS), the same DAQP routine, equal counts: velocities within 1e-12 m/s on the
    scenario's start, 1e-11 m/s on seeded states whose pairs are already closer than 2 r_s
    (hard QPs infeasible and recovered with the l1 weight 1e4, slack ~1 m^2/s: the last-bit
    differences of the rows grow to ~2e-12 there)."""
    tube = presets3d.get(name)
    kw = {"relax": relax}
    py = controllers.create("cbf-distributed", tube=tube, r_s=R_S, r_a=R_A, **kw)
    cc = controllers.create("cbf-distributed", tube=tube, r_s=R_S, r_a=R_A, impl="compiled", **kw)
    sc = scenarios.get(name)
    states = [(np.asarray(sc.positions, dtype=float), np.asarray(sc.v_max, dtype=float))]
    states += [_swarm(tube, 40, seed, spread=0.9) for seed in range(3)]
    for k, (p, vm) in enumerate(states):
        nb = find_neighbours(p, py.sense_radius)
        vp, vc = py.velocities(p, vm, nb), cc.velocities(p, vm, nb)
        assert np.abs(vp - vc).max() <= (TOL if k == 0 else 10 * TOL), (k, np.abs(vp - vc).max())
        for f in COUNTS:
            assert getattr(py.last, f) == getattr(cc.last, f), f
        assert cc.last.max_slack == pytest.approx(py.last.max_slack, abs=1e-11)
        assert len(cc.last.extra["robot_ns"]) == len(p)
        i = 3
        one = cc.velocity_one(p[i], vm[i], p[nb.of(i)])
        np.testing.assert_array_equal(one, vc[i])
    assert py.last.recoveries > 0 or relax != "none"  # the close pairs were infeasible


def test_compiled_cbf_needs_daqp() -> None:
    with pytest.raises(ControllerError, match=r"impl=compiled solves with DAQP") as info:
        scenarios.get("helix-3d").controller("cbf-distributed", impl="compiled", solver="osqp")
    assert "\n" not in str(info.value)


# -- the runner and the commands ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["apf", "cbf-distributed"])
def test_runner_runs_the_compiled_3d_controllers(name: str) -> None:
    sc = scenarios.get("helix-3d")
    res = runner.run(sc, sc.controller(name, impl="compiled"), t_max=1.0)
    ref = runner.run(sc, name, t_max=1.0)
    for key in ("min_pair_distance_m", "min_boundary_distance_m", "path_length_m"):
        assert res.metrics[key] == pytest.approx(ref.metrics[key], abs=1e-9), key
    assert res.metrics["min_pair_distance_m"] > 2 * sc.r_s - 1e-3


def test_the_compiled_closed_loop_on_3d_tubes_and_what_it_refuses() -> None:
    helix = scenarios.get("helix-3d")
    ctrl = helix.controller("apf", impl="compiled")
    assert compiled_loop.unsupported(ctrl, RobotModel()) is None
    assert compiled_loop.choose("auto", ctrl, RobotModel())[0] == "compiled"
    refused = [
        (scenarios.get("window-3d").controller("apf", impl="compiled"), RobotModel(), "radius"),
        (ctrl, RobotModel(sensing_noise_m=0.01), "ideal robot"),
        (
            helix.controller("cbf-central", impl="compiled", pairs="certified"),
            RobotModel(),
            "certified",
        ),
    ]
    for c, model, why in refused:
        reason = compiled_loop.unsupported(c, model)
        assert reason is not None and why in reason
        assert compiled_loop.choose("auto", c, model)[0] == "python"
        with pytest.raises(ScenarioError, match=f"closed_loop=compiled cannot run this: .*{why}"):
            compiled_loop.choose("compiled", c, model)


def test_simulate_runs_compiled_controllers_in_3d(tmp_path: Any, capsys: Any) -> None:
    # no figures: a 3-D run's are drawn in tests/test_apf3d.py; here the loop's choice
    base = ["simulate", "--scenario", "helix-3d", "--t-max", "0.3", "--param", "impl=compiled"]
    base.append("--no-figures")
    for name in ("apf", "cbf-distributed"):
        assert cli.main([*base, "--controller", name, "--out", str(tmp_path / name)]) == 0
        err = capsys.readouterr().err
        assert "the python closed loop ran" not in err
        assert files.read_json(tmp_path / name / "metrics.json")["loop"] == "compiled"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["apf", "cbf-distributed"])
def test_helix_3d_whole_run_compiled(name: str) -> None:
    """The issue's done-when for impl=compiled: every robot arrives; APF keeps pairs above
    2 r_s and walls above r_s; the CBF its barriers within 1e-3 m (Euler: METHODS.md 4.7)."""
    sc = scenarios.get("helix-3d")
    m = runner.run(sc, sc.controller(name, impl="compiled")).metrics
    assert m["status"] == "arrived" and m["arrived"] == 20
    tol = 0.0 if name == "apf" else 1e-3
    assert m["min_pair_distance_m"] > 2 * sc.r_s - tol
    assert m["min_boundary_distance_m"] > sc.r_s - 2e-3 * (name != "apf")
