"""impl="compiled" (controllers.compiled): the same numbers as the python paths.

The foot point is held to ``Tube.project_one`` bit for bit; the compiled APF's two calls
to each other bit for bit; compiled and python velocities to 1e-9 m/s on seeded states of
every preset scenario and of ``dense``, singular cases included (coincident robots,
robots on or outside the wall). Kernels compile once per test session (numba's disk
cache makes later sessions load them).
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np
import pytest
from conftest import StraightTube

import controllers
from bench.sim import scenarios
from controllers import ControllerError
from controllers.compiled import geometry, walls
from controllers.neighbours import find_neighbours
from tube import ConstantWidth, Curve, Frame, Tube, presets

V_TOL = 1e-9  # compiled vs python velocities [m/s]
SCENARIOS = [*scenarios.names()]


def scenario(name: str) -> Any:
    return scenarios.get(name, robots=300) if name == "dense" else scenarios.get(name)


def seeded_state(name: str, seed: int = 0) -> tuple[Any, np.ndarray, np.ndarray]:
    """A scenario's start, jittered, with singular cases: two coincident robots, one robot
    on the wall (d_t = 0) and one outside the tube (d_t < 0)."""
    sc = scenario(name)
    rng = np.random.default_rng(seed)
    p = sc.positions + rng.normal(scale=0.25, size=sc.positions.shape)
    p[1] = p[0]
    f = sc.tube.project(p[2:4])
    p[2] = f.m[0] + (f.r_t[0] + 0.3) * f.n[0]  # outside
    p[3] = f.m[1] - f.r_t[1] * f.n[1]  # on the wall (to rounding)
    return sc, p, np.asarray(sc.v_max, dtype=float)


# -- the foot point ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "name", ["paper-sine", "gazebo-waypoints", "tello-lab", "dense", "squeeze"]
)
def test_frames_equal_project_one_bit_for_bit(name: str) -> None:
    # every kind of width profile: cosine, constant, sampled (squeeze)
    tube = scenarios.get(name).tube if name == "squeeze" else presets.get(name)
    F, T = geometry.tube_tables(tube)
    rng = np.random.default_rng(3)
    s = rng.uniform(-2.0, tube.length + 2.0, 1500)
    lam = rng.uniform(-1.5, 1.5, len(s)) * tube.project(tube.point_at(s, 0.0 * s)).r_t
    pts = np.vstack([tube.point_at(s, lam), rng.uniform(-15.0, 45.0, (300, 2))])  # far ones
    out = np.empty((len(pts), 16))
    geometry.frames(F, T, pts, out)
    ref = np.array([tube.project_one(x, y) for x, y in pts.tolist()])
    np.testing.assert_array_equal(out, ref)
    f, g = geometry.project(tube, pts), tube.project(pts)  # the runner's per-step frames
    for field in Frame.__dataclass_fields__:
        if name == "squeeze":  # tube.project evaluates scipy's PCHIP, to 1e-12 (METHODS.md 2)
            np.testing.assert_allclose(getattr(f, field), getattr(g, field), rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(getattr(f, field), getattr(g, field), err_msg=field)


WALL_TOL = 1e-9  # compiled vs python wall distance [m] (METHODS.md 2.5's accuracy)


@pytest.mark.parametrize("name", ["paper-sine", "gazebo-waypoints", "tello-lab", "squeeze"])
def test_wall_distance_compiled_matches_python(name: str) -> None:
    # Points around the centre line and both walls, inside and outside; the squeeze tube
    # has a varying width (the certificate's bend levels), tello-lab uncertified points.
    tube = scenario(name).tube
    rng = np.random.default_rng(5)
    o = tube.outline(0.05)
    pts = np.concatenate([o["center"], o["wall_min"], o["wall_max"]])
    pts = pts[rng.integers(0, len(pts), 2000)] + rng.normal(0.0, 0.7, (2000, 2))
    f = tube.project(pts)
    W, C = walls.wall_tables(tube)
    dist, ok = np.empty(len(pts)), np.empty(len(pts), dtype=bool)
    walls.near_distances(W, C, pts, f.s, dist, ok)
    ref, ref_ok = tube.walls.distance_near(pts, f.s)
    np.testing.assert_array_equal(ok, ref_ok)
    np.testing.assert_allclose(dist[ok], ref[ok], rtol=0.0, atol=WALL_TOL)
    full, ref_full = walls.boundary_distance(tube, pts, f), tube.boundary_distance(pts, f)
    assert (f.d_t < 0).any() and (full < 0).any()  # outside points took the general search
    np.testing.assert_allclose(full, ref_full, rtol=0.0, atol=WALL_TOL)


@pytest.mark.parametrize("name", ["paper-sine", "squeeze", "tello-lab"])
def test_wall_piece_lookup_is_bisect_right(name: str) -> None:
    """The near search's piece lookup (one bin, then a walk) gives ``bisect_right`` of s on
    the pieces' starts exactly: at every start, half-way between, just below and above
    each start by an ulp, beyond both ends, and at random s (the pieces are not uniform:
    break points add starts)."""
    W, C = walls.wall_tables(scenario(name).tube)
    start = W[C.start : C.start + C.n_start]
    rng = np.random.default_rng(3)
    probes = np.concatenate(
        [
            start,
            0.5 * (start[1:] + start[:-1]),
            np.nextafter(start, -np.inf),
            np.nextafter(start, np.inf),
            [start[0] - 10.0, start[0] - 1e-9, start[-1] + 1e-9, start[-1] + 50.0, -1e6, 1e6],
            rng.uniform(start[0] - 1.0, start[-1] + 1.0, 5000),
        ]
    )
    got = [walls._lookup(W, C, float(x)) for x in probes]
    assert got == [bisect.bisect_right(start.tolist(), float(x)) for x in probes]


def test_needs_a_real_tube() -> None:
    # A plug-in tube without tables() (controllers.CompiledTubeLike) runs python only.
    assert not isinstance(StraightTube(), controllers.CompiledTubeLike)
    assert isinstance(presets.get("tello-lab"), controllers.CompiledTubeLike)
    with pytest.raises(ControllerError, match="needs a tube.Tube"):
        controllers.create("apf", tube=StraightTube(), r_s=0.2, r_a=0.4, impl="compiled")


def test_needs_a_profile_with_a_table() -> None:
    class Plain(ConstantWidth):  # the same profile, but no table
        def table(self) -> None:
            return None

    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    tube = Tube(curve, Plain(-1.0, 1.0, curve.length), name="plain")
    controllers.create("apf", tube=tube, r_s=0.2, r_a=0.4)  # python: fine
    with pytest.raises(ControllerError, match="tube 'plain': the Plain profile has no table"):
        controllers.create("cbf-distributed", tube=tube, r_s=0.2, r_a=0.4, impl="compiled")


def test_unknown_impl_lists_the_choices() -> None:
    tube = presets.get("tello-lab")
    with pytest.raises(ControllerError, match="impl must be one of python, compiled"):
        controllers.create("apf", tube=tube, r_s=0.2, r_a=0.4, impl="fast")
    with pytest.raises(ControllerError, match="impl=compiled solves the decomposed QP"):
        controllers.create(
            "cbf-central", tube=tube, r_s=0.2, r_a=0.4, impl="compiled", decompose=False
        )
    with pytest.raises(ControllerError, match="solves with DAQP"):
        controllers.create(
            "cbf-distributed", tube=tube, r_s=0.2, r_a=0.4, impl="compiled", solver="osqp"
        )


# -- apf ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_apf_compiled_matches_python(name: str) -> None:
    sc, p, v = seeded_state(name)
    py = sc.controller("apf")
    cc = sc.controller("apf", impl="compiled")
    assert cc.describe() == {**py.describe(), "impl": "compiled"}
    nb = find_neighbours(p, py.sense_radius)
    got = cc.velocities(p, v, nb)
    np.testing.assert_allclose(got, py.velocities(p, v, nb), rtol=0, atol=V_TOL)
    ids = [
        cc.velocity_one(p[i], v[i], p[nb.of(i)], index=i, neighbour_indices=nb.of(i))
        for i in range(len(p))
    ]
    np.testing.assert_array_equal(np.array(ids), got)  # the two compiled calls: bit for bit
    first = min(8, len(p))
    py_one = [py.velocity_one(p[i], v[i], p[nb.of(i)]) for i in range(first)]
    cc_one = [cc.velocity_one(p[i], v[i], p[nb.of(i)]) for i in range(first)]  # without ids
    np.testing.assert_allclose(cc_one, py_one, rtol=0, atol=V_TOL)
    assert cc.last.geometry_ns > 0 and cc.last.build_ns > 0
    # the singular robots: coincident ones split along n_c, outside ones head inward
    f = sc.tube.project(p[:3])
    np.testing.assert_allclose(got[0], v[0] * f.n[0], atol=1e-9)
    np.testing.assert_allclose(got[1], -v[1] * f.n[1], atol=1e-9)
    np.testing.assert_allclose(got[2], -v[2] * f.u[2], atol=1e-9)
    timed_v, times = cc.compiled.timed_distributed(p, v, nb)
    np.testing.assert_allclose(timed_v[:first], py_one, rtol=0, atol=V_TOL)  # without ids
    assert np.all(times.total_ns >= times.geometry_ns) and np.all(times.geometry_ns > 0)


# -- cbf-distributed ----------------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("relax", ["quadratic", "none", "l1"])
def test_cbf_distributed_compiled_matches_python(name: str, relax: str) -> None:
    sc, p, v = seeded_state(name, seed=1)
    py = sc.controller("cbf-distributed", relax=relax)
    cc = sc.controller("cbf-distributed", relax=relax, impl="compiled")
    assert cc.describe() == {**py.describe(), "impl": "compiled"}
    nb = find_neighbours(p, py.sense_radius)
    got = cc.velocities(p, v, nb)
    np.testing.assert_allclose(got, py.velocities(p, v, nb), rtol=0, atol=V_TOL)
    a, b = cc.last, py.last
    assert (a.solves, a.infeasible, a.recoveries, a.brakes) == (
        b.solves,
        b.infeasible,
        b.recoveries,
        b.brakes,
    )
    assert a.iterations == b.iterations and a.max_slack == pytest.approx(b.max_slack, abs=1e-9)
    assert len(a.extra["robot_ns"]) == len(p) and a.solve_ns > 0
    for i in range(0, len(p), max(1, len(p) // 10)):  # the distributed call, robot by robot
        one = cc.velocity_one(p[i], v[i], p[nb.of(i)])
        np.testing.assert_array_equal(one, got[i])
        ref = py.velocity_one(p[i], v[i], p[nb.of(i)])
        assert (cc.last.solves, cc.last.iterations) == (py.last.solves, py.last.iterations)
        np.testing.assert_allclose(one, ref, rtol=0, atol=V_TOL)


def test_cbf_infeasible_state_recovered_by_l1() -> None:
    sc = scenarios.get("tello-lab")
    p = sc.positions[:3].copy()
    p[1] = p[0] + [0.05, 0.02]  # within 2 r_s: the hard rows have no solution
    v = np.ones(3)
    cc = sc.controller("cbf-distributed", relax="none", impl="compiled")
    py = sc.controller("cbf-distributed", relax="none")
    got = cc.velocities(p, v)
    np.testing.assert_allclose(got, py.velocities(p, v), rtol=0, atol=V_TOL)
    info = cc.last
    assert (info.infeasible, info.recoveries, info.brakes) == (2, 2, 0)
    assert info.max_slack > 0.01 and info.max_slack == pytest.approx(py.last.max_slack)


def test_cached_kernels_dropped_when_a_source_changed(tmp_path: Any) -> None:
    # numba checks a cached kernel against its own file only; the package's hash decides.
    from controllers.compiled import drop_stale_cache

    (tmp_path / "apf_kernel.velocities-1.py311.nbi").write_text("old")
    (tmp_path / "apf_kernel.velocities-1.py311.1.nbc").write_text("old")
    assert drop_stale_cache(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kernels.sha256"]
    (tmp_path / "geometry.frames-2.py311.nbi").write_text("current")
    assert not drop_stale_cache(tmp_path)  # the same sources: the cache stays
    (tmp_path / "kernels.sha256").write_text("another version")
    assert drop_stale_cache(tmp_path)
    assert not (tmp_path / "geometry.frames-2.py311.nbi").exists()


def test_compiled_run_measures_the_wall_distance_within_tolerance() -> None:
    # The runner of a compiled controller measures each step with the compiled wall
    # search: the same per-step minima as Tube.boundary_distance on its trajectory.
    from bench.sim import runner

    sc = scenarios.get("tello-lab").perturbed(2)
    res = runner.run(sc, sc.controller("apf", impl="compiled"), t_max=2.0, record_trajectory=True)
    assert res.trajectory is not None
    ref = []
    for p in res.trajectory:
        here = p[~np.isnan(p[:, 0])]
        ref.append(np.min(sc.tube.boundary_distance(here)) if len(here) else np.nan)
    got = res.steps["min_boundary_distance_m"].to_numpy()
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=WALL_TOL)
