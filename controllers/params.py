"""Numeric controller parameters, checked once (METHODS.md 4): the APF controllers' validation."""

from __future__ import annotations

from collections.abc import Mapping
from numbers import Real
from typing import Any

from controllers.base import ControllerError


def numbers(
    controller: str,
    params: Mapping[str, Any],
    defaults: Mapping[str, float],
    ranges: Mapping[str, tuple[float, float]],
) -> dict[str, float]:
    """``params`` over ``defaults`` as floats, each a real number in its range [lo, hi).

    An unknown name, a bool, a non-number or a value out of range is a ControllerError
    naming the controller and the parameter.
    """
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ControllerError(
            f"unknown {controller} parameter(s) {', '.join(unknown)}; accepted: "
            f"{', '.join(defaults)}"
        )
    out = {}
    for key, value in {**defaults, **params}.items():
        lo, hi = ranges[key]
        ok = isinstance(value, Real) and not isinstance(value, bool)
        if not (ok and lo <= float(value) < hi):
            raise ControllerError(
                f"{controller} parameter {key} must be a number in [{lo:g}, {hi:g}), got {value!r}"
            )
        out[key] = float(value)
    return out
