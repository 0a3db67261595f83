"""The one exception of the tube package."""

from __future__ import annotations


class TubeError(ValueError):
    """An invalid tube or query; the message names the place (arc length, point index, key)."""
