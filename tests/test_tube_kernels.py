"""The tube build's compiled kernels against the numpy paths, to the bit (METHODS.md 2.8).

``tube.curve_kernel``: ``Curve.eval`` and ``Curve.frame`` of every preset curve and a long
``dense`` one, at arc lengths across the pieces, at the knots themselves, before the start
and past the end, equal the numpy path's in values and array layouts.

``tube.seed_grid``:
Every preset's projector, and a 200 m ``dense`` tube, built with the grid in compiled code
(``projection.COMPILED_CELLS`` lowered to 0) holds the same seed table, to the bit, as
with the numpy path (the default below that many cells); cells whose nearest coarse
sample is tied go to the numpy path; the tie test itself flags equidistant samples. The
grid on numba's threads is the one-thread grid, and threads run on a threadsafe layer only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from tube import ConstantWidth, Curve, TubeError, curve, presets, projection, validate, walls
from tube.projection import Projector

pytest.importorskip("numba")
from tube import crossings_kernel, seed_grid  # noqa: E402  (need numba)

CASES = [*(n for n in presets.names() if n != "dense"), "dense 200 m"]


def _curve_width(name: str) -> tuple[Any, Any]:
    t = presets.dense_tube(200.0) if name == "dense 200 m" else presets.get(name)
    return t.curve, t.width


def _grid(p: Projector) -> tuple[np.ndarray, list[bytes], bytes]:
    return p._seed_table, [bytes(a) for a in p._seed_py], p._single_py


def _build(name: str, monkeypatch: pytest.MonkeyPatch, cells: int) -> Projector:
    curve, width = _curve_width(name)
    with monkeypatch.context() as m, threadpool_limits(1):
        m.setattr(projection, "COMPILED_CELLS", cells)
        return Projector(curve, width)


@pytest.mark.parametrize("name", CASES)
def test_compiled_grid_is_the_numpy_grid_to_the_bit(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    numpy_path = _build(name, monkeypatch, 1 << 62)
    compiled = _build(name, monkeypatch, 0)
    a, b = _grid(numpy_path), _grid(compiled)
    assert a[0].tobytes() == b[0].tobytes()
    assert a[1:] == b[1:]


def test_tied_cells_take_the_numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Cells flagged tied are recomputed by ``_seed_model``, whatever the kernel wrote."""
    real = seed_grid.seed_models
    flagged: list[int] = []

    def tie_some(*args: Any) -> np.ndarray:
        tie = real(*args)
        out = args[-1]
        rng = np.random.default_rng(3)
        pick = (rng.random(tie.shape) < 0.05) & args[2]  # seeded cells (args[2]) only
        out[:3, 1:-1, 1:-1][:, pick] = np.nan  # what the fix-up must overwrite
        flagged.append(int(pick.sum()))
        return tie | pick

    monkeypatch.setattr(seed_grid, "seed_models", tie_some)
    numpy_path = _build("tello-lab", monkeypatch, 1 << 62)
    compiled = _build("tello-lab", monkeypatch, 0)
    assert flagged and flagged[0] > 100
    assert numpy_path._seed_table.tobytes() == compiled._seed_table.tobytes()


@pytest.mark.parametrize("name", ["tello-lab", "dense 200 m"])
def test_threaded_grid_is_the_one_thread_grid(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The grid on numba's threads (a row a task) is the one-thread grid to the bit, and
    both kernels ran (the threaded one only where numba has two threads or more)."""
    import numba

    ran: list[str] = []

    def logged(name: str) -> Any:
        real = getattr(seed_grid, name)

        def call(*args: Any) -> None:
            ran.append(name)
            real(*args)

        return call

    for kernel in ("_kernel", "_kernel_threads"):
        monkeypatch.setattr(seed_grid, kernel, logged(kernel))
    monkeypatch.setattr(seed_grid, "_THREADS_OK", [False])
    one = _build(name, monkeypatch, 0)
    monkeypatch.setattr(seed_grid, "_THREADS_OK", [True])
    threaded = _build(name, monkeypatch, 0)
    assert _grid(one)[0].tobytes() == _grid(threaded)[0].tobytes()
    assert ran[0] == "_kernel"
    assert ran[-1] == ("_kernel_threads" if numba.get_num_threads() > 1 else "_kernel")


@pytest.mark.parametrize(
    ("chosen", "usable"), [("default", True), ("omp", True), ("tbb", True), ("workqueue", False)]
)
def test_threads_only_on_a_threadsafe_layer(
    chosen: str, usable: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The threaded kernel is used on tbb or omp only: numba's workqueue must not be entered
    by two Python threads at once. "default" is narrowed to the threadsafe layers."""
    import numba
    from numba.core import config

    def not_launched() -> str:
        raise ValueError("Threading layer is not initialized.")

    monkeypatch.setattr(numba, "threading_layer", not_launched)
    monkeypatch.setattr(config, "THREADING_LAYER", chosen)
    monkeypatch.setattr(seed_grid, "_THREADS_OK", [])
    assert seed_grid._threads_usable() is usable
    assert ("threadsafe" if chosen == "default" else chosen) == config.THREADING_LAYER  # type: ignore[attr-defined]
    monkeypatch.setattr(numba, "threading_layer", lambda: "workqueue")  # launched by others
    monkeypatch.setattr(seed_grid, "_THREADS_OK", [])
    assert seed_grid._threads_usable() is False


def test_equidistant_samples_are_flagged() -> None:
    """Two samples at exactly the same distance from a cell centre: the cell is tied."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    gx, gy = np.array([0.5, 0.75, 1.5]), np.array([0.0])
    out = np.zeros((3, 3, 5))
    table = np.zeros((37, 3))
    table[24, :] = table[32, :] = 1.0  # c(s) = (s, 0): the curve along x
    everywhere = np.ones((1, 3), dtype=bool)
    tie = seed_grid.seed_models(
        gx, gy, everywhere, pts, np.arange(3.0), np.array([0.0, 2.0]), table,
        (1e-7, 0.5, 0.05, 8), out,
    )  # fmt: skip
    assert tie.tolist() == [[True, False, True]]


def test_bad_output_array_is_rejected() -> None:
    line = np.linspace(0.0, 1.0, 4)
    with pytest.raises(ValueError, match="out has shape"):
        seed_grid.seed_models(
            line, line, np.ones((4, 4), bool), np.column_stack([line, line]), line, np.array([0.0]),
            np.zeros((37, 3)), (1e-7, 0.5, 0.05, 8), np.zeros((3, 4, 4)),
        )  # fmt: skip


@pytest.mark.parametrize("name", [*(n for n in presets.names() if n != "dense"), "dense 2 km"])
def test_compiled_curve_eval_and_frame_are_numpy_s(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    t = presets.dense_tube(2000.0) if name == "dense 2 km" else presets.get(name)
    c = t.curve
    rng = np.random.default_rng(11)
    knots = c.knots()
    s = np.concatenate(
        [
            rng.uniform(-3.0, c.length + 3.0, 20_000),
            knots,
            np.nextafter(knots, -np.inf),
            [-0.0, 0.0, -1e-300, c.length, -50.0, c.length + 50.0],
            np.sort(rng.uniform(0.0, c.length, 5_000)),  # walks from piece to piece
        ]
    )
    with monkeypatch.context() as m:
        m.setattr(curve, "COMPILED_POINTS", 1 << 62)
        want_eval, want_frame = c.eval(s), c.frame(s)
    with monkeypatch.context() as m:
        m.setattr(curve, "COMPILED_POINTS", 0)
        got_eval, got_frame = c.eval(s), c.frame(s)
    for want, got in zip([*want_eval, *want_frame], [*got_eval, *got_frame], strict=True):
        assert want.shape == got.shape
        assert want.flags.c_contiguous == got.flags.c_contiguous
        assert want.tobytes(order="A") == got.tobytes(order="A")


@pytest.mark.parametrize("name", [*(n for n in presets.names() if n != "dense"), "dense 2 km"])
def test_compiled_near_table_is_numpy_s(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """``tube.walls_kernel``: the walls' pieces and near table, to the bit (and the KD-tree of the
    general search, built on first use, answers as before)."""
    t = presets.dense_tube(2000.0) if name == "dense 2 km" else presets.get(name)
    built = {}
    for cells in (1 << 62, 0):
        with monkeypatch.context() as m:
            m.setattr(walls, "COMPILED_PIECES", cells)
            built[cells] = walls.Walls(t.curve, t.width, extend=2.0 * t._projector.reach + 1.0)
    a, b = built[1 << 62], built[0]
    assert a._pieces.tobytes() == b._pieces.tobytes()
    assert a._near_table.shape == b._near_table.shape
    assert a._near_table.tobytes() == b._near_table.tobytes()
    # both the transpose of (2K, 9) rows, the layout distance_near gathers without a copy
    assert a._near_table.T.flags.c_contiguous and b._near_table.T.flags.c_contiguous
    assert a._bend_levels.tobytes() == b._bend_levels.tobytes()
    assert "_tree" not in b.__dict__  # not built yet
    pts = t.point_at(np.linspace(0.0, t.length, 50), np.full(50, 3.0))
    assert [x.tobytes() for x in a.distance(pts)] == [x.tobytes() for x in t.walls.distance(pts)]


def test_blocks_at_the_radius_take_the_kd_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    """``seed_grid.block_runs``: a sample at the radius flags its block; flagged blocks are
    recounted from the KD-trees' pairs, whatever the kernel counted."""
    pts = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
    count, lo, hi, unsure = seed_grid.block_runs(np.array([0.0, 0.6]), np.array([0.4]), 0.5, pts)
    assert count.tolist() == [1, 1] and lo.tolist() == [0, 2] and hi.tolist() == [0, 2]
    assert unsure.tolist() == [True, True]  # (0.3, 0) lies 0.5 m from both centres

    real = seed_grid.block_runs

    def unsure_some(*args: Any) -> tuple[np.ndarray, ...]:
        count, lo, hi, unsure = real(*args)
        pick = np.random.default_rng(5).random(len(count)) < 0.2
        count[pick], lo[pick], hi[pick] = 7, 3, 1  # what the KD-trees must overwrite
        return count, lo, hi, unsure | pick

    monkeypatch.setattr(seed_grid, "block_runs", unsure_some)
    numpy_path = _build("gazebo-waypoints", monkeypatch, 1 << 62)
    compiled = _build("gazebo-waypoints", monkeypatch, 0)
    assert numpy_path._single_py == compiled._single_py


def _validation_error(curve_: Any, width: Any) -> str:
    try:
        validate.validate(curve_, width)
    except TubeError as exc:
        return str(exc)
    return ""


@pytest.mark.parametrize(
    "case", ["self-intersecting", "u-turn overlap", "u-turn proper", "paper-sine", "gazebo"]
)
def test_compiled_crossing_check_decides_as_the_numpy_one(
    case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``tube.crossings_kernel``: the same tubes pass, the same errors name the same place."""
    u_turn = [(0, 0), (10, 0), (16, 5), (10, 10), (5, 8), (0, 2.0)]
    curve_, half = {
        "self-intersecting": (Curve.from_waypoints([(0, 0), (10, 0), (10, 5), (5, -3)]), 0.1),
        "u-turn overlap": (Curve.from_waypoints(u_turn), 1.5),
        "u-turn proper": (Curve.from_waypoints(u_turn), 0.5),
        "paper-sine": (presets.get("paper-sine").curve, 2.5),
        "gazebo": (presets.get("gazebo-waypoints").curve, 2.2),
    }[case]
    width = ConstantWidth.symmetric(half, curve_.length)
    calls: list[bool] = []
    real = crossings_kernel.any_crossing

    def counted(*args: Any) -> bool:
        calls.append(real(*args))
        return calls[-1]

    monkeypatch.setattr(crossings_kernel, "any_crossing", counted)
    with monkeypatch.context() as m:
        m.setattr(validate, "COMPILED_SEGMENTS", 1 << 62)
        want = _validation_error(curve_, width)
    assert not calls
    with monkeypatch.context() as m:
        m.setattr(validate, "COMPILED_SEGMENTS", 0)
        got = _validation_error(curve_, width)
    assert calls and got == want
    assert bool(want) == ("proper" not in case and case in ("self-intersecting", "u-turn overlap"))


def test_crossing_kernel_finds_a_crossing_of_two_segments() -> None:
    a = np.array([[0.0, 0.0], [0.0, 1.0]])
    b = np.array([[1.0, 1.0], [1.0, 0.0]])
    args = (np.array([0, 1]), np.array([0, 0]), np.hypot(*(b - a).T))
    assert crossings_kernel.any_crossing(a, b, *args, 1.5)
    assert not crossings_kernel.any_crossing(a, b + [[0.0, -2.0], [0.0, 2.0]], *args, 1.5)
