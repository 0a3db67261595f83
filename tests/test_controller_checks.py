"""Checks every controller makes of its tube and parameters before the first call."""

from __future__ import annotations

import pytest

import controllers
import tube as tube_pkg
from controllers import ControllerError


@pytest.mark.parametrize("name", ["apf", "cbf-central", "cbf-distributed"])
def test_r_s_prime_must_lie_below_r_a(name: str) -> None:
    """r_s < r_a <= r_s' leaves sigma_t (eq. Vti) undefined and every CBF tube row violated
    at the start; on tello-lab r_s' = 0.21106 m for r_s = 0.2 m (METHODS.md 2.6)."""
    tube = tube_pkg.presets.get("tello-lab")
    r_s = 0.2
    r_s_prime = tube.modified_safety_radius(r_s)
    assert r_s < 0.205 < r_s_prime
    with pytest.raises(ControllerError, match=r"modified safety radius r_s' = .* must lie in"):
        controllers.create(name, tube=tube, r_s=r_s, r_a=0.205)
    controllers.create(name, tube=tube, r_s=r_s, r_a=0.4)  # accepted


@pytest.mark.parametrize("value", ["no", "off", 0, 1, None])
def test_warm_takes_only_booleans(make_straight_tube, value: object) -> None:
    """A string "no" is not silently True (nor a number silently a bool)."""
    with pytest.raises(ControllerError, match="warm must be true or false"):
        controllers.create("cbf-central", tube=make_straight_tube(), r_s=0.4, r_a=0.8, warm=value)
    assert controllers.create(
        "cbf-central", tube=make_straight_tube(), r_s=0.4, r_a=0.8, warm=False
    ).describe()["warm"] in (False, "cold")
