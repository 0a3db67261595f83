"""Tubes from TOML (or an already parsed mapping): the ``[tube]`` table.

```toml
[tube]
name = "hall"                    # optional
waypoints = [[0, 0], [10, 2]]    # natural cubic spline, chord-length parameter [m]; or
samples = [[0, 0], [1, 0.1]]     # a sampled curve: cubic spline through it, with
smoothing = 0.0                  #   optional smoothing [m^2] (0 interpolates)
half_width = 2.0                 # constant symmetric half width [m]; or
lam_min = -2.0                   # signed offsets along n_c [m]: numbers, or lists sampled
lam_max = [2.0, 3.0, 2.0]        #   uniformly over [0, L] (or at the arc lengths ``s``)
s = [0.0, 5.0, 10.2]             # optional sample arc lengths; the last must equal L [m]
```

Three-component points make a three-dimensional tube (``tube.Tube3D``, METHODS.md 2.10),
whose cross sections are discs: ``radius`` [m] in place of the width keys, a number or a
list sampled like lam_min/lam_max (uniformly over [0, L], or at the arc lengths ``s``):

```toml
[tube]
waypoints = [[0, 0, 0], [10, 2, 3], [20, 0, 6]]
radius = 1.8                     # or [1.8, 1.2, 1.8] (with an optional s = [...])
```

Validated like the presets (Assumption 1); errors name the key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tube.curve import Curve
from tube.curve3d import Curve3D
from tube.errors import TubeError
from tube.tube import Tube
from tube.tube3d import Tube3D
from tube.width import ConstantWidth, SampledWidth, Width

KEYS = (
    "name",
    "waypoints",
    "samples",
    "smoothing",
    "half_width",
    "lam_min",
    "lam_max",
    "radius",
    "s",
)
WIDTH_2D = ("half_width", "lam_min", "lam_max")  # the plane tube's width keys


def load_tube(source: str | Path | Mapping[str, Any]) -> Tube | Tube3D:
    """A Tube from a TOML file path, or a mapping: a parsed document or its [tube] table;
    a Tube3D when its points have three components (module docstring)."""
    if isinstance(source, Mapping):
        where = "[tube]"
        doc: Mapping[str, Any] = source
    else:
        where = f"{source} [tube]"
        try:
            doc = tomllib.loads(Path(source).read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise TubeError(f"cannot read tube file {source}: {exc}") from None
    table = doc.get("tube", doc)
    if not isinstance(table, Mapping):
        raise TubeError(f"{where}: expected a table, got {type(table).__name__}")
    try:
        return _build(table)
    except TubeError as exc:
        raise TubeError(f"{where}: {exc}") from None


def _number(table: Mapping[str, Any], key: str) -> float:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise TubeError(f"{key} must be a finite number, got {value!r}")
    return float(value)


def dimension(table: Mapping[str, Any]) -> int:
    """3 for a ``[tube]`` table whose points have three components, else 2, without
    building the tube (what ``load_tube`` would build; a malformed table gives 2, and
    ``load_tube`` then says what is wrong)."""
    return 3 if _three_d(table.get("waypoints", table.get("samples"))) else 2


def _three_d(points: Any) -> bool:
    """Whether a waypoints / samples value is a list of three-component points."""
    return (
        isinstance(points, list)
        and len(points) > 0
        and all(isinstance(p, list) and len(p) == 3 for p in points)
    )


def _build(table: Mapping[str, Any]) -> Tube | Tube3D:
    unknown = sorted(set(table) - set(KEYS))
    if unknown:
        raise TubeError(f"unknown key {', '.join(unknown)}; accepted: {', '.join(KEYS)}")
    name = table.get("name", "")
    if not isinstance(name, str):
        raise TubeError(f"name must be a string, got {name!r}")
    if ("waypoints" in table) == ("samples" in table):
        raise TubeError("give exactly one of waypoints or samples")
    points = table.get("waypoints", table.get("samples"))
    if _three_d(points):
        return _build_3d(table, name)
    if isinstance(points, list) and any(isinstance(p, list) and len(p) == 3 for p in points):
        key = "waypoints" if "waypoints" in table else "samples"
        raise TubeError(f"{key}: give every point as [x, y] (a plane tube) or as [x, y, z]")
    if "radius" in table:
        raise TubeError(
            "radius applies to a three-dimensional tube (points [x, y, z]); a plane tube "
            "takes half_width or lam_min/lam_max"
        )
    if "waypoints" in table:
        if "smoothing" in table:
            raise TubeError("smoothing applies to samples, not waypoints")
        curve = _curve(table, "waypoints", lambda pts: Curve.from_waypoints(pts))
    else:
        smoothing = _number(table, "smoothing") if "smoothing" in table else 0.0
        curve = _curve(table, "samples", lambda pts: Curve.from_samples(pts, smoothing))
    return Tube(curve, _width(table, curve.length), name=name)


def _build_3d(table: Mapping[str, Any], name: str) -> Tube3D:
    """The three-dimensional tube of a [tube] table with [x, y, z] points and a radius."""
    given = [k for k in WIDTH_2D if k in table]
    if given:
        raise TubeError(
            f"{given[0]} is a plane tube's width; a three-dimensional tube (points [x, y, z]) "
            "takes radius"
        )
    if "waypoints" in table:
        if "smoothing" in table:
            raise TubeError("smoothing applies to samples, not waypoints")
        curve = _curve(table, "waypoints", lambda pts: Curve3D.from_waypoints(pts))
    else:
        smoothing = _number(table, "smoothing") if "smoothing" in table else 0.0
        curve = _curve(table, "samples", lambda pts: Curve3D.from_samples(pts, smoothing))
    if "radius" not in table:
        raise TubeError("missing the radius of the cross sections [m] (a number or a list)")
    length = curve.length
    if not isinstance(table["radius"], list):
        if "s" in table:
            raise TubeError("s applies to radius given as a list")
        return Tube3D(curve, ConstantWidth.symmetric(_number(table, "radius"), length), name)
    r = np.array([_number({"radius": x}, "radius") for x in table["radius"]])
    s = _sample_s(table, len(r), length, "radius")
    try:
        width = SampledWidth(s, -r, r)
    except TubeError as exc:
        raise TubeError(f"radius: {exc}") from None
    return Tube3D(curve, width, name)


def _sample_s(table: Mapping[str, Any], n: int, length: float, like: str) -> Any:
    """The arc lengths of n width samples: ``s`` (ending at L) or uniform over [0, L]."""
    if "s" not in table:
        return np.linspace(0.0, length, n)
    if not isinstance(table["s"], list) or len(table["s"]) != n:
        raise TubeError(f"s must be a list of {n} arc lengths, like {like}")
    s = np.array([_number({"s": x}, "s") for x in table["s"]])
    if not math.isclose(s[-1], length, rel_tol=1e-6, abs_tol=1e-6):
        raise TubeError(f"s must end at the curve length L = {length:.9g} m, got {s[-1]}")
    s[-1] = length
    return s


def _curve(table: Mapping[str, Any], key: str, build: Callable[[Any], Any]) -> Any:
    try:
        return build(table[key])
    except TubeError as exc:
        raise TubeError(f"{key}: {exc}") from None


def _width(table: Mapping[str, Any], length: float) -> Width:
    if "half_width" in table:
        if {"lam_min", "lam_max", "s"} & set(table):
            raise TubeError("give half_width or lam_min/lam_max, not both")
        return ConstantWidth.symmetric(_number(table, "half_width"), length)
    if not {"lam_min", "lam_max"} <= set(table):
        raise TubeError("missing the width: give half_width, or both lam_min and lam_max")
    if all(not isinstance(table[k], list) for k in ("lam_min", "lam_max")):
        if "s" in table:
            raise TubeError("s applies to lam_min/lam_max given as lists")
        return ConstantWidth(_number(table, "lam_min"), _number(table, "lam_max"), length)
    sizes = {len(table[k]) for k in ("lam_min", "lam_max") if isinstance(table[k], list)}
    if len(sizes) != 1:
        raise TubeError("lam_min and lam_max lists must have the same length")
    n = sizes.pop()
    values = {}
    for key in ("lam_min", "lam_max"):
        v = table[key]
        one = [_number(table, key)] * n if not isinstance(v, list) else []
        values[key] = [_number({key: x}, key) for x in v] if isinstance(v, list) else one
    s = _sample_s(table, n, length, "lam_min/lam_max")
    try:
        return SampledWidth(s, values["lam_min"], values["lam_max"])
    except TubeError as exc:
        raise TubeError(f"lam_min/lam_max: {exc}") from None
