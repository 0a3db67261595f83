"""Curve virtual tubes (paper section II-B): geometry only, no robots or controllers.

>>> import tube
>>> t = tube.presets.get("paper-sine")
>>> f = t.project([[3.0, 1.0]])          # Frame: s, t, n, lam, r_t, mu, m, d_t, grad_d_t, u
>>> h = tube.presets3d.get("helix-3d")   # a Tube3D (dim 3): the same queries on (M, 3)

See docs/ARCHITECTURE.md for the API and METHODS.md 2 for its meaning.
"""

from tube import presets, presets3d
from tube.curve import Curve
from tube.curve3d import Curve3D
from tube.errors import TubeError
from tube.frame import Frame, Frame3D, FramePoint, FramePoint3D
from tube.tables import TubeTables, WidthKind
from tube.toml_io import load_tube
from tube.tube import Tube
from tube.tube3d import Tube3D
from tube.width import ConstantWidth, CosineWidth, SampledWidth, Width

__all__ = [
    "ConstantWidth",
    "CosineWidth",
    "Curve",
    "Curve3D",
    "Frame",
    "Frame3D",
    "FramePoint",
    "FramePoint3D",
    "SampledWidth",
    "Tube",
    "Tube3D",
    "TubeError",
    "TubeTables",
    "Width",
    "WidthKind",
    "load_tube",
    "presets",
    "presets3d",
]
