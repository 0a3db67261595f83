"""A built tube is the same to the bit as before the build was made faster (METHODS.md 2.8).
The digests below were recorded from the tube code before its build was reworked
(tube/projection.py: the single-block search, the seed grid written in place), on the
2-core AMD EPYC development machine: every array of ``Tube.tables()``, the build's other
arrays, and a seeded batch of queries (``tests/tube_fingerprint.py``). They depend on
numpy's elementary functions to the last bit, so on another numeric platform (a
``platform()`` digest other than the one recorded) the test is skipped. They depend on
BLAS's thread count too (the curve's Gauss-Legendre lengths are a matrix-vector product,
whose last bits differ between one and two OpenBLAS threads at M = 20,000): the tubes are
built, and were recorded, with one thread, as everywhere in the harness (METHODS.md 5).
"""

from __future__ import annotations

import pytest
import tube_fingerprint
from threadpoolctl import threadpool_limits

from tube import presets

RECORDED_ON = "7f614b059a7f86fa"  # tube_fingerprint.platform() where the digests were recorded

DIGESTS = {
    "paper-sine": {
        "tables.projection": "39529dbf834ca1d4",
        "tables.walls": "22ef563d1d5c96f0",
        "projector": "c932ef98fc2eeeab",
        "walls": "24ef49ed30709e20",
        "curve": "e256dae21c7edc92",
        "project": "9f9ac5f5e55ecdff",
        "project_one": "bf053850dd2a2be8",
        "boundary_distance": "b465e730725b5eea",
        "walls.distance": "a0ce4627c82014cf",
        "r_s'": "b56ccd608d776393",
    },
    "gazebo-waypoints": {
        "tables.projection": "f9c7721b7ff8b29b",
        "tables.walls": "65f57fbec6c70c8b",
        "projector": "f0fb5d3ec350bfca",
        "walls": "bba5623e0b79ec37",
        "curve": "c392817369bafa2a",
        "project": "a73aa2579e3467a1",
        "project_one": "168ff5b1a0139de2",
        "boundary_distance": "5af0e60bb368df95",
        "walls.distance": "caee820522fbdcdd",
        "r_s'": "613f15b538235080",
    },
    "tello-lab": {
        "tables.projection": "f94f696a01d9500d",
        "tables.walls": "929e0cea1b612d38",
        "projector": "1595b7dd5c79c72c",
        "walls": "fdda505eafd51efc",
        "curve": "bbcdd6f2e80bd931",
        "project": "42e990d0b5ea30a7",
        "project_one": "c1cae059e9be503a",
        "boundary_distance": "522c8b95a08f630a",
        "walls.distance": "84d25ab3810b9def",
        "r_s'": "9a7e758aafaae419",
    },
    "dense M=2000": {
        "tables.projection": "1ab125b80ff96339",
        "tables.walls": "f58ecf840b1c9fb6",
        "projector": "6fcf1f63b0f0ca11",
        "walls": "d8efaa67e23fde38",
        "curve": "4150f990d630f6ac",
        "project": "ee5f39c91bc1992e",
        "project_one": "4a7fc1012f9d199f",
        "boundary_distance": "cac62059575a9676",
        "walls.distance": "acfa8f2644e0ccc8",
        "r_s'": "613f15b538235080",
    },
    "dense M=20000": {
        "tables.projection": "4cb5c4593e6f75a9",
        "tables.walls": "1f600514f8f1b2dc",
        "projector": "74b6b12d77b9a741",
        "walls": "e2b825b99f678219",
        "curve": "4792b4be4f004191",
        "project": "b9bd65ab28405515",
        "project_one": "7ddc191f4a10017d",
        "boundary_distance": "6a77b32f06910495",
        "walls.distance": "bd16d9278fe2e8db",
        "r_s'": "76ac2cde7665454a",
    },
}


def _tube(name: str):
    if name.startswith("dense M="):
        from bench.sim.scenarios import dense_layout

        return presets.dense_tube(dense_layout(int(name.split("=")[1])).length)
    return presets.get(name)


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n == "dense M=20000" else n for n in DIGESTS],
)
def test_tube_build_is_bit_for_bit_the_recorded_one(name: str) -> None:
    if tube_fingerprint.platform() != RECORDED_ON:
        pytest.skip("digests recorded on another numeric platform (numpy, CPU kind)")
    with threadpool_limits(1):
        built = _tube(name)
    assert tube_fingerprint.parts(built) == DIGESTS[name]
