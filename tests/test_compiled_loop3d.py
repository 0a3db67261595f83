"""The compiled closed loop on three-dimensional tubes (controllers.compiled.blocks3d,
METHODS.md 3.3) against the python loop, and its cell list in R^3 against
controllers.find_neighbours and the metrics' closest pair: every figure bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from test_compiled_loop import assert_same_neighbours, assert_same_run, both, cell_closest

from bench.sim import metrics, scenarios

COMPILED_3D = ("apf", "cbf-distributed", "cbf-central")


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("m", [2, 7, 60, 400, 3000])
def test_cell_list_in_3d_gives_find_neighbours_sets_and_order(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    side = np.cbrt(m) * rng.uniform(0.3, 2.0)
    pos = rng.uniform(-side, side, (m, 3)) + rng.uniform(-1e3, 1e3, 3)
    if m > 10:  # a column stacked in z over one x-y cell, and coincident robots
        pos[: m // 4, :2] = pos[0, :2]
        pos[-3:] = pos[-4]
    for radius in (0.3, 1.0, 2.5):
        assert_same_neighbours(pos, radius)
    for h in (0.05, 1.0, 50.0):
        assert cell_closest(pos, h) == metrics.min_pair_distance(pos)


@pytest.mark.parametrize("name", COMPILED_3D)
@pytest.mark.parametrize("case", ["helix-3d", "dense-3d"])
def test_first_200_steps_of_a_seeded_3d_run_agree(name: str, case: str) -> None:
    sc = scenarios.get(case, robots=300) if case == "dense-3d" else scenarios.get(case)
    sc = sc.perturbed(3)
    a, b = both(sc, name, t_max=200 * sc.dt, record_trajectory=True)
    assert a.metrics["steps"] == 200 and b.metrics["loop"] == "compiled"
    assert np.nanmax(np.abs(a.trajectory - b.trajectory)) <= 1e-9
    assert_same_run(a, b)


def test_robots_leaving_a_3d_tube_take_python_and_agree() -> None:
    sc = scenarios.get("helix-3d")  # a 100 s step carries every robot out of the wall
    a, b = both(sc, "apf", dt=100.0, t_max=100.0)
    assert b.metrics["left_tube"] == 20 and b.metrics["min_boundary_distance_m"] < 0
    assert_same_run(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("name", COMPILED_3D)
def test_whole_seeded_3d_runs_agree_bit_for_bit(name: str) -> None:
    sc = scenarios.get("helix-3d").perturbed(5)
    a, b = both(sc, name, record_trajectory=True)
    assert a.metrics["status"] == "arrived"
    assert_same_run(a, b)
