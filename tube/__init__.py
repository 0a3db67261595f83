"""Curve virtual tubes (paper section II-B): geometry only, no robots or controllers.

>>> import tube
>>> t = tube.presets.get("paper-sine")
>>> f = t.project([[3.0, 1.0]])          # Frame: s, t, n, lam, r_t, mu, m, d_t, grad_d_t, u

See docs/ARCHITECTURE.md for the API and METHODS.md 2 for its meaning.
"""

from tube import presets
from tube.curve import Curve
from tube.errors import TubeError
from tube.frame import Frame, FramePoint
from tube.tables import TubeTables, WidthKind
from tube.toml_io import load_tube
from tube.tube import Tube
from tube.width import ConstantWidth, CosineWidth, SampledWidth, Width

__all__ = [
    "ConstantWidth",
    "CosineWidth",
    "Curve",
    "Frame",
    "FramePoint",
    "SampledWidth",
    "Tube",
    "TubeError",
    "TubeTables",
    "Width",
    "WidthKind",
    "load_tube",
    "presets",
]
