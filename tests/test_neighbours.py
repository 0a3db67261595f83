"""Neighbour sets by KD-tree against a brute-force search (paper section II-C)."""

import numpy as np
import pytest

from controllers.base import ControllerError, check_swarm
from controllers.neighbours import find_neighbours


def brute_force_pairs(p: np.ndarray, radius: float) -> set[tuple[int, int]]:
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    i, j = np.nonzero(np.triu(d <= radius, k=1))
    return set(zip(i.tolist(), j.tolist(), strict=True))


@pytest.mark.parametrize("seed", range(5))
def test_pairs_match_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 10, size=(200, 2))
    nb = find_neighbours(p, 1.2)
    assert set(map(tuple, nb.pairs.tolist())) == brute_force_pairs(p, 1.2)
    assert np.all(nb.pairs[:, 0] < nb.pairs[:, 1])
    # the CSR layout lists each pair in both directions, sorted per robot
    for i in range(len(p)):
        expected = sorted({j for a, b in nb.pairs.tolist() for j in (a, b) if i in (a, b)} - {i})
        assert nb.of(i).tolist() == expected


def test_radius_is_inclusive() -> None:
    p = np.array([[0.0, 0.0], [1.2, 0.0], [5.0, 0.0]])
    nb = find_neighbours(p, 1.2)
    assert nb.pairs.tolist() == [[0, 1]]
    assert nb.of(2).size == 0


def test_single_robot_has_no_pairs() -> None:
    nb = find_neighbours(np.zeros((1, 2)), 1.0)
    assert nb.pairs.shape == (0, 2)
    assert nb.indptr.tolist() == [0, 0]


@pytest.mark.parametrize(
    ("positions", "v_max", "message"),
    [
        (np.zeros((3,)), 1.0, "shape"),
        ([[0.0, 0.0], [1.0]], 1.0, "array of numbers"),
        (np.zeros((0, 2)), 1.0, "empty"),
        (np.array([[0.0, 0.0], [np.nan, 1.0]]), 1.0, "robot 1"),
        (np.array([[0.0, 0.0], [1.0, 1.0]]), [1.0, -2.0], "robot 1"),
    ],
)
def test_check_swarm_names_the_problem(positions, v_max, message: str) -> None:
    with pytest.raises(ControllerError, match=message):
        check_swarm(positions, v_max)


def test_check_swarm_gives_writable_contiguous_arrays() -> None:
    """A read-only start (a scenario's frozen arrays) and a scalar v_max come back as
    writable C-contiguous float64 copies, so the kernels see one array type; a writable
    contiguous input is passed through without a copy."""
    frozen = np.array([[0.0, 0.0], [1.0, 1.0]])
    frozen.flags.writeable = False
    for given_v in (2.0, np.array([1.0, 2.0])):
        p, v = check_swarm(frozen, given_v)
        for a in (p, v):
            assert a.flags.writeable and a.flags.c_contiguous and a.dtype == np.float64
        assert np.array_equal(p, frozen) and np.array_equal(v, np.broadcast_to(given_v, (2,)))
    own, speeds = np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([1.0, 2.0])
    p, v = check_swarm(own, speeds)
    assert p is own  # no copy of a writable float64 array
