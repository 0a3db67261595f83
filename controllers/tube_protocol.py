"""What a controller needs of a tube (METHODS.md 2), as structural types.

``tube.Tube`` has these queries, and so may any test double or other tube model:
an object is a :class:`TubeLike` by having the methods, not by inheriting from a
class. The controllers call nothing else of their tube.

The compiled implementation (``impl="compiled"``, ``controllers.compiled``, METHODS.md
4.6) runs the tube's own algorithms in numba on the tube's numbers, so it needs a
:class:`CompiledTubeLike`: a ``TubeLike`` whose ``tables()`` gives a
``tube.TubeTables`` (the curve's quintic pieces, the width profile as a
``tube.WidthKind`` and parameters, the seed grid and samples of the foot-point search,
the walls' pieces and certificate), and whose ``settle_distance`` finishes a wall
distance from the compiled search (the runner's metric). ``tube.Tube`` is one, for every
profile with a table (``ConstantWidth``, ``CosineWidth``, ``SampledWidth``). A plug-in
tube without ``tables()`` runs ``impl="python"``; asked for ``impl="compiled"`` it gets a
``ControllerError`` that says so when the controller is built. On a three-dimensional tube
the compiled kernels (``controllers.compiled.geometry3d``) read ``tables()`` as a
``tube.tables3d.TubeTables3D`` (``tube.Tube3D``'s), and the wall distance stays the tube's.

Dimension: a tube's points are (M, 2) or, for a three-dimensional tube
(``tube.Tube3D``, METHODS.md 2.10), (M, 3); its ``project_one`` then takes (x, y, z).
``tube_dim`` reads a tube's ``dim`` attribute, 2 when it has none, so that plug-in tubes
written before 3-D tubes existed stay ``TubeLike`` unchanged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike, NDArray

    from tube.frame import Frame, FramePoint
    from tube.tables import TubeTables


@runtime_checkable
class TubeLike(Protocol):
    """The tube queries of the controllers: foot-point frames and r_s'."""

    def project(self, points: ArrayLike) -> Frame:
        """Foot-point frames of points (M, 2) [m]: t_c, d_t, grad d_t, u, ... (Proposition 1)."""
        ...

    def project_one(self, x: float, y: float) -> FramePoint:
        """The frame of one point (x, y) [m] as plain floats (the per-robot path); a
        three-dimensional tube's takes (x, y, z) (module docstring)."""
        ...

    def modified_safety_radius(self, r_s: float) -> float:
        """r_s' of eq. rvs1 for safety radius r_s [m]."""
        ...


def tube_dim(tube: object) -> int:
    """The dimension of a tube's points: its ``dim`` (2 or 3), 2 if it has none."""
    dim = getattr(tube, "dim", 2)
    if dim not in (2, 3) or isinstance(dim, bool):
        from tube.errors import TubeError  # here: importing tube loads numpy (start-up time)

        raise TubeError(f"a tube's dim must be 2 or 3, got {dim!r}")
    return int(dim)


@runtime_checkable
class CompiledTubeLike(TubeLike, Protocol):
    """A tube the compiled kernels can run on (module docstring)."""

    def tables(self) -> TubeTables:
        """The foot-point and wall searches as data (``tube.tables``), built once."""
        ...

    def settle_distance(
        self,
        pts: NDArray[np.float64],
        frame: Frame,
        dist: NDArray[np.float64],
        ok: NDArray[np.bool_],
    ) -> NDArray[np.float64]:
        """The wall distance [m] (M,) from a foot-point search's ``dist`` and certificates
        ``ok`` (``Tube.boundary_distance``'s last step)."""
        ...
