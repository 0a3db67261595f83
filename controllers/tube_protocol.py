"""What a controller needs of a tube (METHODS.md 2), as a structural type.

``tube.Tube`` has these queries, and so may any test double or other tube model:
an object is a :class:`TubeLike` by having the methods, not by inheriting from a
class. The controllers call nothing else of their tube.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from tube.frame import Frame, FramePoint


@runtime_checkable
class TubeLike(Protocol):
    """The tube queries of the controllers: foot-point frames and r_s'."""

    def project(self, points: ArrayLike) -> Frame:
        """Foot-point frames of points (M, 2) [m]: t_c, d_t, grad d_t, u, ... (Proposition 1)."""
        ...

    def project_one(self, x: float, y: float) -> FramePoint:
        """The frame of one point (x, y) [m] as plain floats (the per-robot path)."""
        ...

    def modified_safety_radius(self, r_s: float) -> float:
        """r_s' of eq. rvs1 for safety radius r_s [m]."""
        ...
