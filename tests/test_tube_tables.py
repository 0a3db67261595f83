"""tube.tables: Tube.tables(), the tube's numbers as data for compiled code."""

from __future__ import annotations

import math
import pickle
from typing import Any

import numpy as np
import pytest

from tube import (
    ConstantWidth,
    CosineWidth,
    Curve,
    SampledWidth,
    Tube,
    TubeError,
    TubeTables,
    Width,
    WidthKind,
    presets,
)


def test_tables_are_built_once_and_read_only() -> None:
    t = presets.get("tello-lab")
    tables = t.tables()
    assert isinstance(tables, TubeTables) and t.tables() is tables
    proj, walls = tables.projection, tables.walls
    for arr in (proj.curve.rows, proj.seeds, proj.single, proj.samples, walls.pieces):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr.flat[0] = 0
    n_cells = proj.nx * proj.ny
    assert proj.seeds.shape == (n_cells, 3) and proj.single.shape == (n_cells,)
    assert proj.samples.shape == (len(proj.sample_s), 2)
    assert proj.curve.rows.shape[1] == 33 and walls.pieces.shape[0] == 9
    k = walls.pieces.shape[1] // 2
    assert walls.clean.shape == (k,) and walls.start.shape == (k - 1,)


def test_a_pickled_tube_leaves_its_tables_behind() -> None:
    curve = Curve.sine(1.0, 8.0, 16.0)
    t = Tube(curve, CosineWidth(1.2, 0.3, curve.length))
    size = len(pickle.dumps(t))
    tables = t.tables()
    assert len(pickle.dumps(t)) == size  # rebuilt where it is needed
    copy = pickle.loads(pickle.dumps(t))
    again = copy.tables()
    assert again is not tables and again is copy.tables()
    np.testing.assert_array_equal(again.walls.pieces, tables.walls.pieces)


def test_curve_rows_look_up_as_the_curve() -> None:
    # The lookup in the table (bins, then steps up) finds the row Curve.rows finds.
    t = presets.get("gazebo-waypoints")
    c = t.tables().projection.curve
    s = np.random.default_rng(1).uniform(-3.0, t.length + 3.0, 500)
    b = np.minimum(np.maximum(s * c.bin_scale, 0.0), c.last_bin).astype(np.intp)
    row = c.bin_row[b].copy()
    for _ in range(c.passes):
        row += s >= c.rows[row, 1]
    row = np.where(s < 0.0, 0, row)
    np.testing.assert_array_equal(row, t.curve.rows(s))
    lo, hi = c.rows[row, 0], c.rows[row, 1]
    assert np.all((lo <= s) & (s < hi))


@pytest.mark.parametrize(
    "width",
    [
        ConstantWidth(-0.5, 1.5, 10.0),
        CosineWidth(1.0, 0.3, 10.0, mu=0.2),
        SampledWidth([0.0, 4.0, 10.0], [-1.0, -0.6, -1.2], [1.0, 0.5, 1.1]),
    ],
    ids=repr,
)
def test_width_table_describes_the_profile(width: Width) -> None:
    # The profile's section_one, evaluated from its table alone.
    table = width.table()
    assert table is not None and table.length == pytest.approx(10.0)
    for s in (-1.0, 0.0, 2.5, 4.0, 7.3, 10.0, 11.0):
        mu, r = table.mu, table.r_t
        if table.kind == WidthKind.COSINE and 0.0 <= s <= table.length:
            r = table.a + table.b * math.cos(table.omega * s)
        elif table.kind == WidthKind.SAMPLED:
            sc = min(max(s, 0.0), table.length)
            k = min(int(np.searchsorted(table.breaks, sc, "right")), len(table.breaks) - 1) - 1
            u, c = sc - table.breaks[k], table.pieces[k]
            mu = ((c[0] * u + c[1]) * u + c[2]) * u + c[3]
            r = ((c[4] * u + c[5]) * u + c[6]) * u + c[7]
        assert (mu, r) == width.section_one(s)[:2]


def test_a_profile_without_a_table() -> None:
    class Bulge(Width):  # a profile only its methods describe
        length = 10.0

        def section(self, s: Any) -> Any:
            s = np.asarray(s, dtype=float).reshape(-1)
            return np.zeros_like(s), np.full_like(s, 1.0), np.zeros_like(s), np.zeros_like(s)

        def section_one(self, s: float) -> tuple[float, float, float, float]:
            return 0.0, 1.0, 0.0, 0.0

    width = Bulge()
    assert width.table() is None
    t = Tube(Curve.from_waypoints([(0.0, 0.0), (10.0, 0.0)]), width)
    t.project([[1.0, 0.5]])  # the python path needs no table
    with pytest.raises(TubeError, match="Bulge profile has no table"):
        t.tables()
