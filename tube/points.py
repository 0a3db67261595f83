"""Arrays of points checked once: ``value`` as a finite (M, 2) float array, or (M, 3) in 3D.

The one check behind the tube's queries (``Tube.project`` and the others), the curve's
waypoints and samples (``tube.curve``) and the controllers' swarm states
(``controllers.base.check_swarm``). Each caller keeps its own wording (a
:class:`Wording`; their messages name what and where, METHODS.md 2), the checks and
their order are these: numbers, shape (M, 2), at least ``minimum`` rows, finite rows.
Three-dimensional tubes (``tube.tube3d``) check (M, 3) with ``dim=3`` and their own
wordings (``QUERY_3D``, ``TRIPLES``); the 2-D defaults and messages are unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tube.errors import TubeError

FloatArray = NDArray[np.float64]
NameRows = Callable[[NDArray[np.intp], FloatArray], str]


class Wording(NamedTuple):
    """The messages of :func:`as_points`, ``str.format`` templates. Fields they may use:
    ``what`` (the name of the value), ``exc`` (numpy's complaint), ``shape``, ``minimum``,
    ``count`` (rows given), ``first`` (the first row not finite), ``x``, ``y`` and
    ``pair`` (its coordinates, as floats and as a list; ``z`` too for ``dim=3``), ``rows``
    (the rows not finite, named by the caller's ``name_rows``)."""

    numbers: str  # not an array of numbers
    shape: str  # not (M, 2)
    too_few: str  # fewer than ``minimum`` rows
    finite: str  # a row not finite


QUERY = Wording(  # the tube's queries
    numbers="{what} must be an (M, 2) array of numbers ({exc})",
    shape="{what} must have shape (M, 2), got {shape}",
    too_few="{what} must have at least {minimum} rows, got {count}",
    finite="point {first} is not finite: ({x}, {y})",
)
PAIRS = Wording(  # a curve's input points (waypoints, samples; also from TOML)
    numbers="{what}: expected a list of [x, y] pairs ({exc})",
    shape="{what}: expected a list of [x, y] pairs, got shape {shape}",
    too_few="{what}: need at least {minimum} points, got {count}",
    finite="{what}: point {first} is not finite: {pair}",
)
QUERY_3D = Wording(  # the queries of a three-dimensional tube
    numbers="{what} must be an (M, 3) array of numbers ({exc})",
    shape="{what} must have shape (M, 3), got {shape}",
    too_few="{what} must have at least {minimum} rows, got {count}",
    finite="point {first} is not finite: ({x}, {y}, {z})",
)
TRIPLES = Wording(  # a 3-D curve's input points (waypoints, samples)
    numbers="{what}: expected a list of [x, y, z] triples ({exc})",
    shape="{what}: expected a list of [x, y, z] triples, got shape {shape}",
    too_few="{what}: need at least {minimum} points, got {count}",
    finite="{what}: point {first} is not finite: {pair}",
)


def as_points(
    value: ArrayLike,
    what: str = "points",
    *,
    minimum: int = 0,
    wording: Wording = QUERY,
    error: type[ValueError] = TubeError,
    name_rows: NameRows | None = None,
    dim: int = 2,
) -> FloatArray:
    """``value`` as a finite (M, dim) float array with M >= minimum; else ``error`` with the
    message of ``wording`` (module docstring). name_rows: names the rows not finite for
    the ``rows`` field (none: it is empty). dim: 2, or 3 for a three-dimensional tube."""
    try:
        pts = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(wording.numbers.format(what=what, exc=exc)) from None
    if pts.ndim != 2 or pts.shape[1] != dim:
        raise error(wording.shape.format(what=what, shape=pts.shape))
    if len(pts) < minimum:
        raise error(wording.too_few.format(what=what, minimum=minimum, count=len(pts)))
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if bad.size:
        k = int(bad[0])
        rows = name_rows(bad, pts) if name_rows is not None else ""
        z = pts[k, 2] if dim == 3 else None
        raise error(
            wording.finite.format(
                what=what, first=k, x=pts[k, 0], y=pts[k, 1], z=z, pair=pts[k].tolist(), rows=rows
            )
        )
    return pts
