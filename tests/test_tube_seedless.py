"""Seedless blocks of the seed grid (``tube.blocks``, METHODS.md 2.3): their cells' seed
models are not computed, so they must be blocks where no seed matters.

- The flag is true geometry: every point of a seedless block is farther than ``reach``
  from the whole curve, its straight extensions included (checked against the curve
  sampled every centimetre and continued to the far side of the grid), on every preset,
  a 200 m ``dense`` tube and a hook whose end extension runs back across the grid; on
  the hook the blocks the extension passes are not seedless.
- The answers do not depend on those cells: junk seed models written into every
  seedless cell leave ``frames`` and ``frame_one`` the same to the bit, at points spread
  over the whole grid and inside the seedless blocks.
- The seedless blocks are a real share of the grid (else the test above tests nothing).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tube import ConstantWidth, Curve, blocks, presets
from tube.projection import BLOCK, Projector


def _hook() -> tuple[Curve, Any]:
    """Out along x, up, back and down, then a short leg whose extension points back into
    the loop: the straight continuation beyond the end crosses the grid's interior."""
    curve = Curve.from_waypoints(
        [(0.0, 0.0), (40.0, 0.0), (40.0, 24.0), (0.0, 24.0), (0.0, 12.0), (8.0, 12.0)]
    )
    return curve, ConstantWidth.symmetric(1.0, curve.length)


def _case(name: str) -> Projector:
    if name == "hook":
        return Projector(*_hook())
    t = presets.dense_tube(200.0) if name == "dense 200 m" else presets.get(name)
    return Projector(t.curve, t.width)


CASES = [*(n for n in presets.names() if n != "dense"), "dense 200 m", "hook"]


def _blocks(p: Projector) -> tuple[tuple[float, float, float, int, int], int]:
    x0, y0, inv, nx, ny = p._grid
    block = max(1, round(BLOCK * inv))
    return (x0, y0, block / inv, nx // block, ny // block), block


def _centres(grid: tuple[float, float, float, int, int]) -> np.ndarray:
    x0, y0, size, bx, by = grid
    gx, gy = x0 + (np.arange(bx) + 0.5) * size, y0 + (np.arange(by) + 0.5) * size
    return np.column_stack([np.tile(gx, by), np.repeat(gy, bx)])


@pytest.mark.parametrize("name", CASES)
def test_a_seedless_block_lies_beyond_reach_of_the_curve(name: str) -> None:
    p = _case(name)
    grid, _ = _blocks(p)
    flags = p._block_flags(grid)
    centres = _centres(grid)
    span = math.hypot(grid[2] * grid[3], grid[2] * grid[4])  # the grid's diagonal [m]
    length = p.curve.length
    s = np.arange(-span - 1.0, length + span + 1.0, 0.01)
    tree = cKDTree(p.curve.point(s))  # the curve and its straight extensions, every cm
    seedless = flags.seedless.ravel()
    assert seedless.any()
    gap, _ = tree.query(centres[seedless])
    half_diagonal = grid[2] * math.sqrt(0.5)
    assert gap.min() - half_diagonal - 0.005 > p.reach  # 0.005: half the sampling


def test_the_hooks_end_extension_keeps_its_blocks_seeded() -> None:
    p = _case("hook")
    grid, _ = _blocks(p)
    flags = p._block_flags(grid)
    centres = _centres(grid)
    ray = p.curve.point(np.linspace(p.curve.length, p.curve.length + 30.0, 3001))
    near_ray, _ = cKDTree(ray).query(centres)
    on_ray = near_ray < p.reach
    assert on_ray.sum() > 20
    assert not flags.seedless.ravel()[on_ray].any()
    # ... and with the extension ignored (samples alone), some of them would have been
    samples = cKDTree(p._samples)
    alone, _ = samples.query(centres[on_ray])
    assert (alone > p.reach + 2.0).any()


def _points(p: Projector, seeded_cells: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    x0, y0, inv, nx, ny = p._grid
    spread = np.column_stack(
        [x0 + rng.uniform(-1.0, nx + 1.0, 3000) / inv, y0 + rng.uniform(-1.0, ny + 1.0, 3000) / inv]
    )
    rows, cols = np.nonzero(~seeded_cells)
    pick = rng.integers(0, len(rows), 2000)
    inside = np.column_stack(
        [x0 + (cols[pick] + rng.random(2000)) / inv, y0 + (rows[pick] + rng.random(2000)) / inv]
    )
    return np.vstack([spread, inside])


@pytest.mark.parametrize("name", CASES)
def test_junk_in_seedless_cells_changes_no_answer(name: str) -> None:
    p = _case(name)
    grid, block = _blocks(p)
    seedless = blocks.per_cell(p._block_flags(grid).seedless, block)
    assert seedless.mean() > (0.05 if name in ("tello-lab", "hook") else 0.2)
    rng = np.random.default_rng(5)
    pts = _points(p, ~seedless, rng)
    before = p.frames(pts)
    before_one = [tuple(p.frame_one(x, y)) for x, y in pts[::10].tolist()]
    seeds = p._seeds()  # a view of the table: a, b_x, b_y per cell
    n = int(seedless.sum())
    seeds[0][seedless] = rng.uniform(-50.0, p.curve.length + 50.0, n)
    seeds[1][seedless], seeds[2][seedless] = rng.normal(0.0, 3.0, (2, n))
    p.__dict__.pop("_seed_py", None)  # the scalar path's copy, made again from the table
    after = p.frames(pts)
    for field in dataclasses.fields(before):
        want, got = getattr(before, field.name), getattr(after, field.name)
        assert np.asarray(want).tobytes() == np.asarray(got).tobytes(), field.name
    assert [tuple(p.frame_one(x, y)) for x, y in pts[::10].tolist()] == before_one
