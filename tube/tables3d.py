"""A three-dimensional tube's numbers as plain data (``Tube3D.tables()``), for compiled code.

The compiled 3-D kernels (``controllers.compiled.geometry3d``, METHODS.md 4.6) run the
foot-point search of ``tube.projection3d`` step for step on these tables: the curve's
pieces (:class:`CurveTable3D`: the Horner columns ``Curve3D.evaluate_rows`` reads, the
knots its piece lookup bisects, the frame at each piece's origin that ``frame_rows``
reflects), the cross-section profile (``tube.tables.WidthTable``) and the search's curve
samples and settings (:class:`ProjectionTable3D`). Every array is a read-only view of
what the python path itself reads. Each part is built by its owner (``Curve3D.table``,
``Projector3D.table``); ``Tube3D.tables`` builds them once and keeps them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tube.tables import WidthTable

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CurveTable3D:
    """The space curve's pieces (``tube.curve3d``).

    columns (55, N + 2): per piece (column) 6 Horner levels (tau^5 first) x (c, c', c''
    in x, y, z), then its origin s_k [m] (row 54; pieces 0 and N + 1 are the straight
    extensions). knots (N + 1,): s_0 = 0 < ... < s_N = L [m]; the piece of s is
    ``searchsorted(knots, s, "right")``. frame_t, frame_n (3, N + 2): t_c and the
    rotation-minimizing n1 at each piece's origin (``tube.rmf.reflect_twice``'s t0, r0).
    """

    columns: FloatArray
    knots: FloatArray
    frame_t: FloatArray
    frame_n: FloatArray


@dataclass(frozen=True, eq=False)
class ProjectionTable3D:
    """The foot-point search of ``tube.projection3d`` (its steps 1-4) as data.

    samples (n, 3) [m] at arc lengths sample_s (n,) [m]: the seed's and the fallback's
    curve samples (the python path's KD-tree holds these points); reach [m]: the
    fallback's search radius. Newton's settings: the constants of ``tube.projection``.
    """

    curve: CurveTable3D
    width: WidthTable
    samples: FloatArray
    sample_s: FloatArray
    reach: float
    step_tol: float
    step_max: float
    fprime_min: float
    denom_min: float
    fast_iter: int
    fallback_iter: int


@dataclass(frozen=True, eq=False)
class TubeTables3D:
    """``Tube3D.tables()``: the foot-point search of one three-dimensional tube."""

    projection: ProjectionTable3D
