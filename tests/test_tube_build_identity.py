"""A built tube is the same to the bit as before the build was made faster (METHODS.md 2.8).
The digests below were first recorded from the tube code before its build was reworked
(tube/projection.py: the single-block search, the seed grid written in place), on the
2-core AMD EPYC development machine: every array of ``Tube.tables()``, the build's other
arrays, and a seeded batch of queries (``tests/tube_fingerprint.py``). Two parts were
recorded again when the seedless blocks' cells were left at seed 0 (``tables.projection``
and ``projector``, the seed table itself; every query's digest was the same before and
after, on that machine, with and without numpy's AVX-512 paths), and the Makefile's
platform was recorded then, so that ``make test`` checks the build on that machine kind
too. They depend on numpy's elementary functions to the last bit, so on another numeric
platform (a ``platform()`` digest other than those recorded) the test is skipped. They
depend on BLAS's thread count too (the curve's Gauss-Legendre lengths are a matrix-vector
product, whose last bits differ between one and two OpenBLAS threads at M = 20,000): the
tubes are built, and were recorded, with one thread, as everywhere in the harness
(METHODS.md 5).
"""

from __future__ import annotations

import pytest
import tube_fingerprint
from threadpoolctl import threadpool_limits

from tube import presets

# tube_fingerprint.platform() -> the digests recorded there: numpy with its AVX-512 paths
# (a plain `pytest`), and without them, as the Makefile runs it (NPY_DISABLE_CPU_FEATURES)
DIGESTS = {
    "7f614b059a7f86fa": {
        "paper-sine": {
            "tables.projection": "9414e82dbd350e32",
            "tables.walls": "22ef563d1d5c96f0",
            "projector": "e2fe2fea7c346d85",
            "walls": "24ef49ed30709e20",
            "curve": "e256dae21c7edc92",
            "project": "9f9ac5f5e55ecdff",
            "project_one": "bf053850dd2a2be8",
            "boundary_distance": "b465e730725b5eea",
            "walls.distance": "a0ce4627c82014cf",
            "r_s'": "b56ccd608d776393",
        },
        "gazebo-waypoints": {
            "tables.projection": "83ca8834bea67f85",
            "tables.walls": "65f57fbec6c70c8b",
            "projector": "9dde77fe78398be6",
            "walls": "bba5623e0b79ec37",
            "curve": "c392817369bafa2a",
            "project": "a73aa2579e3467a1",
            "project_one": "168ff5b1a0139de2",
            "boundary_distance": "5af0e60bb368df95",
            "walls.distance": "caee820522fbdcdd",
            "r_s'": "613f15b538235080",
        },
        "tello-lab": {
            "tables.projection": "59d76e4f04199177",
            "tables.walls": "929e0cea1b612d38",
            "projector": "747f77927d3e924b",
            "walls": "fdda505eafd51efc",
            "curve": "bbcdd6f2e80bd931",
            "project": "42e990d0b5ea30a7",
            "project_one": "c1cae059e9be503a",
            "boundary_distance": "522c8b95a08f630a",
            "walls.distance": "84d25ab3810b9def",
            "r_s'": "9a7e758aafaae419",
        },
        "dense M=2000": {
            "tables.projection": "4fcc30cf0db4ea94",
            "tables.walls": "f58ecf840b1c9fb6",
            "projector": "c0a08c23201e746d",
            "walls": "d8efaa67e23fde38",
            "curve": "4150f990d630f6ac",
            "project": "ee5f39c91bc1992e",
            "project_one": "4a7fc1012f9d199f",
            "boundary_distance": "cac62059575a9676",
            "walls.distance": "acfa8f2644e0ccc8",
            "r_s'": "613f15b538235080",
        },
        "dense M=20000": {
            "tables.projection": "65c83db4af18b86e",
            "tables.walls": "1f600514f8f1b2dc",
            "projector": "a0cad56baf6a85ac",
            "walls": "e2b825b99f678219",
            "curve": "4792b4be4f004191",
            "project": "b9bd65ab28405515",
            "project_one": "7ddc191f4a10017d",
            "boundary_distance": "6a77b32f06910495",
            "walls.distance": "bd16d9278fe2e8db",
            "r_s'": "76ac2cde7665454a",
        },
    },
    "d2fe51b290975401": {
        "paper-sine": {
            "tables.projection": "2abc4bb1017c85ee",
            "tables.walls": "f56443b3c2fe4093",
            "projector": "eeea529b19d02bfc",
            "walls": "ef82e6e279321d18",
            "curve": "2aa051d566441139",
            "project": "6d0e1445dd36dec2",
            "project_one": "bf053850dd2a2be8",
            "boundary_distance": "b465e730725b5eea",
            "walls.distance": "a0ce4627c82014cf",
            "r_s'": "b56ccd608d776393",
        },
        "gazebo-waypoints": {
            "tables.projection": "463bb02d44aa9628",
            "tables.walls": "8c00967369e4c8db",
            "projector": "300b1553fd5e5ae0",
            "walls": "68f17b13e9649a83",
            "curve": "56509c48a0d0f71f",
            "project": "d397a3e1cb4143b1",
            "project_one": "168ff5b1a0139de2",
            "boundary_distance": "5af0e60bb368df95",
            "walls.distance": "caee820522fbdcdd",
            "r_s'": "613f15b538235080",
        },
        "tello-lab": {
            "tables.projection": "9d95beb87c596238",
            "tables.walls": "929e0cea1b612d38",
            "projector": "46eb178e2e445d7c",
            "walls": "fdda505eafd51efc",
            "curve": "01e99cd4966f38c5",
            "project": "22c36552b1aa2db2",
            "project_one": "c1cae059e9be503a",
            "boundary_distance": "522c8b95a08f630a",
            "walls.distance": "84d25ab3810b9def",
            "r_s'": "9a7e758aafaae419",
        },
        "dense M=2000": {
            "tables.projection": "391a507370aef44e",
            "tables.walls": "1d89aab4010efc90",
            "projector": "72bc6e68decce5d0",
            "walls": "e9fa60e1807bd083",
            "curve": "18f8bcf4c279c788",
            "project": "4c6ab9001b58576a",
            "project_one": "4a7fc1012f9d199f",
            "boundary_distance": "cac62059575a9676",
            "walls.distance": "acfa8f2644e0ccc8",
            "r_s'": "613f15b538235080",
        },
        "dense M=20000": {
            "tables.projection": "0f3a7690afa9f7b7",
            "tables.walls": "6586d4636b63b44c",
            "projector": "15d4451fc853e852",
            "walls": "b5b4f050e0353f3d",
            "curve": "3030d149950dc683",
            "project": "28c2bb3a2d772cde",
            "project_one": "7ddc191f4a10017d",
            "boundary_distance": "1745bf7e802426b3",
            "walls.distance": "db3909c7713ffcd0",
            "r_s'": "76ac2cde7665454a",
        },
    },
}
NAMES = list(DIGESTS["7f614b059a7f86fa"])


def _tube(name: str):
    if name.startswith("dense M="):
        from bench.sim.scenarios import dense_layout

        return presets.dense_tube(dense_layout(int(name.split("=")[1])).length)
    return presets.get(name)


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n == "dense M=20000" else n for n in NAMES],
)
def test_tube_build_is_bit_for_bit_the_recorded_one(name: str) -> None:
    recorded = DIGESTS.get(tube_fingerprint.platform())
    if recorded is None:
        pytest.skip("digests recorded on another numeric platform (numpy, CPU kind)")
    with threadpool_limits(1):
        built = _tube(name)
    assert tube_fingerprint.parts(built) == recorded[name]
