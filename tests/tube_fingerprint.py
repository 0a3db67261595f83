"""A digest of everything a built tube holds and answers, to pin its build bit for bit.

``fingerprint(tube)`` hashes the arrays and numbers of ``Tube.tables()``, the build's other
arrays that the numpy and scalar paths read, and a seeded batch of queries (``project``,
``project_one``, ``boundary_distance``, the walls' general search, r_s'). Two tubes with
the same digest were built to the same bits and answer the same queries with the same bits.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
from typing import Any

import numpy as np

from tube import Tube


def _feed(h: Any, value: Any) -> None:
    if isinstance(value, np.ndarray):
        h.update(str((value.dtype.str, value.shape)).encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            h.update(f.name.encode())
            _feed(h, getattr(value, f.name))
    elif isinstance(value, enum.Enum):
        h.update(repr(value.value).encode())
    elif isinstance(value, (tuple, list)):
        for v in value:
            _feed(h, v)
    elif isinstance(value, (bytes, bytearray)):
        h.update(bytes(value))
    elif isinstance(value, float):
        h.update(np.float64(value).tobytes())
    else:
        h.update(repr(value).encode())


def recorded_near_layout(table: np.ndarray) -> np.ndarray:
    """The walls' near table (9, 2K) in the layout the digests were recorded from (25, 2K):
    per piece 4 Horner levels (u^3 first) x (w, w', w'') x (x, y), then s_j, the derivative
    levels being 3 b3, 2 b2 and 6 b3 (as that table held them: the same products) or 0."""
    b3, b2, b1, b0, s = table[0:2], table[2:4], table[4:6], table[6:8], table[8:9]
    zero = np.zeros_like(b3)
    levels = [(b3, zero, zero), (b2, 3.0 * b3, zero), (b1, 2.0 * b2, 6.0 * b3), (b0, b1, 2.0 * b2)]
    return np.vstack([part for level in levels for part in level] + [s])


def parts(tube: Tube, queries: int = 4000) -> dict[str, str]:
    """The digest of each part (tables, build arrays, queries), by name."""
    out: dict[str, str] = {}

    def digest(name: str, *values: Any) -> None:
        h = hashlib.sha256()
        for v in values:
            _feed(h, v)
        out[name] = h.hexdigest()[:16]

    proj, walls, curve = tube._projector, tube.walls, tube.curve
    tables = tube.tables()
    digest("tables.projection", tables.projection)
    digest(
        "tables.walls",
        dataclasses.replace(tables.walls, pieces=recorded_near_layout(tables.walls.pieces)),
    )
    digest(
        "projector",
        proj._seed_table,
        [np.frombuffer(a) for a in proj._seed_py],
        proj._single_py,
        proj._grid,
        proj._samples,
        proj._sample_s,
        proj._table,
        proj._knots,
        proj._grid_origin,
        proj._grid_last,
        proj.reach,
    )
    digest(
        "walls",
        walls.s,
        walls.side,
        walls.points,
        walls._pieces,
        walls._sides,
        walls._lo,
        walls._hi,
        recorded_near_layout(walls._near_table),
        walls._near_start,
        walls._near_clean,
        walls._bend_levels,
    )
    digest("curve", curve.row_table(), curve._bin_row, curve._bin_scale, curve._passes)
    rng = np.random.default_rng(20261223)
    s = rng.uniform(-5.0, tube.length + 5.0, queries)
    lam = rng.uniform(-3.5, 3.5, queries)  # inside and outside the 2.5 m half width
    pts = tube.point_at(s, lam) + rng.normal(0.0, 0.05, (queries, 2))
    f = tube.project(pts)
    digest("project", f)
    digest("project_one", [tuple(tube.project_one(*p)) for p in pts[:200].tolist()])
    digest("boundary_distance", tube.boundary_distance(pts, f))
    digest("walls.distance", *walls.distance(pts))
    digest("r_s'", tube.modified_safety_radius(0.4))
    return out


def platform() -> str:
    """A digest of the numeric platform the digests above depend on: numpy's version and
    the last bits of its elementary functions (SIMD paths differ between CPU kinds)."""
    h = hashlib.sha256(np.__version__.encode())
    x = np.random.default_rng(7).uniform(-40.0, 40.0, 4096)
    for f in (np.sin, np.cos, np.sqrt, np.exp, np.log1p, np.arctan2):
        y = f(x, x[::-1]) if f is np.arctan2 else f(np.abs(x) * 0.1 if f is not np.sin else x)
        _feed(h, y)
    _feed(h, np.hypot(x, x[::-1]))
    _feed(h, np.power(np.abs(x), 3.0))
    return h.hexdigest()[:16]
