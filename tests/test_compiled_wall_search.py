"""The compiled general wall search (controllers.compiled.wall_search) against the python
one (``Walls.distance``), bit for bit, and the compiled loop's measurement that uses it
against ``Tube.settle_distance`` and ``step_checks.outside``."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sim import compiled_loop, runner, scenarios, step_checks
from controllers.compiled.geometry import DT, frame_of, frames, tube_tables
from controllers.compiled.wall_search import NEAREST, TIE_RTOL, nearest, settle
from controllers.compiled.walls import general_distance, near_distances, wall_tables
from tube import Curve, SampledWidth, Tube


def waypoint_tube() -> Tube:
    """A waypoint tube with a sharp turn and a width that varies (tilted walls)."""
    curve = Curve.from_waypoints([(0.0, 0.0), (3.0, 0.0), (4.5, 2.0), (4.0, 5.0), (7.0, 6.0)])
    s = np.linspace(0.0, curve.length, 6)
    return Tube(curve, SampledWidth(s, -0.6 + 0.2 * np.sin(s), 0.5 + 0.15 * np.cos(s)), name="wp")


def tube_of(name: str) -> Tube:
    return waypoint_tube() if name == "waypoints" else scenarios.get(name).tube


def query_points(tube: Tube, seed: int) -> dict[str, np.ndarray]:
    """Points inside, on and outside the walls, beyond both ends, and far away."""
    rng = np.random.default_rng(seed)
    walls, length = tube.walls, tube.length
    lo, hi = walls.points.min(axis=0), walls.points.max(axis=0)
    s = rng.uniform(0.0, length, 400)
    lam_lo, lam_hi = tube.width.bounds(s)[:2]
    frac = rng.uniform(0.0, 1.0, 400)
    inside = tube.point_at(s, lam_lo + frac * (lam_hi - lam_lo))
    near = walls.points[rng.integers(0, len(walls.points), 400)]
    before, after = rng.uniform(-4.0, 0.3, 200), rng.uniform(length - 0.3, length + 4.0, 200)
    ends = np.concatenate([before, after])
    lam_e = rng.uniform(-2.0, 2.0, 400) * np.abs(tube.width.bounds(np.clip(ends, 0, length))[0])
    return {
        "inside": inside,
        "near the walls": near + rng.normal(0.0, 0.05, near.shape),
        "at the samples": near,
        "beyond the ends": tube.point_at(ends, lam_e),
        "around": rng.uniform(lo - 2.0, hi + 2.0, (400, 2)),
        "far away": rng.uniform(lo - 1e4, hi + 1e4, (100, 2)),
    }


def nearest_d2(tube: Tube, p: np.ndarray) -> np.ndarray:
    """The squared distances of the NEAREST nearest wall samples of p, ascending."""
    W, C = wall_tables(tube)
    jj, dd = np.empty(NEAREST, dtype=np.int64), np.empty(NEAREST)
    nearest(W, C, float(p[0]), float(p[1]), jj, dd)
    d_all = np.sum((tube.walls.points - p) ** 2, axis=1)
    np.testing.assert_array_equal(dd, np.sort(d_all)[:NEAREST])  # the true nearest
    return dd


def unambiguous(tube: Tube, pts: np.ndarray) -> np.ndarray:
    """The rows whose own search is not ambiguous (a tie cKDTree may break either way)."""
    return np.array([not general_distance(tube, p[None])[2] for p in pts], dtype=bool)


@pytest.mark.parametrize("name", ["tello-lab", "squeeze", "gazebo-waypoints", "waypoints"])
def test_the_compiled_search_is_walls_distance_bit_for_bit(name: str) -> None:
    tube = tube_of(name)
    for where, pts in query_points(tube, 7).items():
        keep = unambiguous(tube, pts)
        # an ambiguous row is a true tie: two of the nearest samples at the second or the
        # first place within TIE_RTOL (here: the one-sided sample pairs at 0 and L)
        for p in pts[~keep]:
            d = nearest_d2(tube, p)
            assert d[2] <= d[1] * (1 + TIE_RTOL) or d[1] <= d[0] * (1 + TIE_RTOL), (where, p)
        for p in pts[keep][:20]:
            nearest_d2(tube, p)
        assert keep.mean() >= 0.97, (name, where, keep.mean())
        batch = pts[keep]  # one batch: Newton's lockstep over all of its pieces, as numpy
        far, side, amb = general_distance(tube, batch)
        assert not amb
        want_far, want_side = tube.walls.distance(batch)
        np.testing.assert_array_equal(far, want_far, err_msg=f"{name}: {where}")
        np.testing.assert_array_equal(side, want_side, err_msg=f"{name}: {where}")
        assert (side < 0).any() or where in ("inside", "at the samples")


def test_equidistant_walls_and_the_end_pairs() -> None:
    """A point on the centre line of a straight constant-width tube: its two nearest
    samples tie across the walls (either order gives the same answer); at the ends, the
    one-sided sample pair at 0 ties with itself and changes nothing either."""
    curve = Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)])
    s = np.linspace(0.0, curve.length, 3)
    tube = Tube(curve, SampledWidth(s, -np.ones(3), np.ones(3)), name="straight")
    pts = np.array([[5.0, 0.0], [2.5, 0.0], [0.0, 0.5], [0.0, -0.999], [10.0, 0.999]])
    for p in pts:
        d = nearest_d2(tube, p)
        assert d[0] == d[1]
        far, side, amb = general_distance(tube, p[None])
        assert not amb
        want = tube.walls.distance(p[None])
        np.testing.assert_array_equal(far, want[0])
        np.testing.assert_array_equal(side, want[1])


@pytest.mark.parametrize("name", ["tello-lab", "squeeze", "waypoints"])
def test_the_loop_s_settle_is_settle_distance_and_the_leaving_test(name: str) -> None:
    tube = tube_of(name)
    F, T = tube_tables(tube)
    W, C = wall_tables(tube)
    pts = np.vstack(list(query_points(tube, 3).values())[:5])
    pts = pts[unambiguous(tube, pts)]
    for b, rows in enumerate((pts, pts[::7], pts[:40])):  # the whole set, a part, the inside
        rows = np.ascontiguousarray(rows)
        fr = np.empty((len(rows), 16))
        frames(F, T, rows, fr)
        dist, ok = np.empty(len(rows)), np.empty(len(rows), dtype=np.bool_)
        near_distances(W, C, rows, np.ascontiguousarray(fr[:, 0]), dist, ok)
        frame = frame_of(fr)
        want = tube.settle_distance(rows, frame, dist.copy(), ok.copy())
        want_out = step_checks.outside(tube, rows, frame)
        out = np.zeros(len(rows), dtype=np.bool_)
        assert not settle(W, C, rows, fr, dist, ok, out)
        np.testing.assert_array_equal(dist, want)
        np.testing.assert_array_equal(out, want_out)
        assert (~ok | (fr[:, DT] < 0)).any() and (want_out.any() or b == 2)


def test_a_tello_lab_run_measures_in_the_block_and_agrees(monkeypatch) -> None:
    """Most of tello-lab's rows are not certified; the compiled loop settles them itself
    (Python only for an ambiguous tie) and its run is the python loop's, bit for bit."""
    sc = scenarios.get("tello-lab").perturbed(3)
    calls = {"settle": 0, "distance": 0}
    settle_py, distance_py = compiled_loop._settle, type(sc.tube.walls).distance

    def counted_settle(loop, kern):
        calls["settle"] += 1
        return settle_py(loop, kern)

    def counted_distance(self, pts):
        calls["distance"] += 1
        return distance_py(self, pts)

    monkeypatch.setattr(compiled_loop, "_settle", counted_settle)
    monkeypatch.setattr(type(sc.tube.walls), "distance", counted_distance)
    t_max = 4.0
    a = runner.run(sc, sc.controller("apf", impl="compiled"), t_max=t_max, closed_loop="compiled")
    in_compiled = dict(calls)
    calls.update(settle=0, distance=0)
    b = runner.run(sc, sc.controller("apf", impl="compiled"), t_max=t_max, closed_loop="python")
    assert calls["distance"] > 100  # the python loop searched on most steps
    assert in_compiled["settle"] <= 0.05 * calls["distance"]
    assert a.steps.equals(b.steps)
    np.testing.assert_array_equal(a.arrival_s, b.arrival_s)
    skip = {*runner.TIMING_KEYS, "loop"}
    assert {k: repr(v) for k, v in a.metrics.items() if k not in skip} == {
        k: repr(v) for k, v in b.metrics.items() if k not in skip
    }
