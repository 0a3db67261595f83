"""Shared fixtures: a straight-channel test double of ``tube.Tube`` and a tiny scenario."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from bench.scenarios import Scenario
from tube import Frame
from tube.frame import FramePoint


class StraightTube:
    """The channel 0 <= x <= length, |y| <= half_width [m]: closed-form tube queries.

    Only the queries the runner, metrics, scenario checks and the controllers use
    (``project_one`` and ``modified_safety_radius`` for the APF and CBF ones). The
    finishing line is x = length; boundary distance is to the two walls
    y = +-half_width: d_t = W - |y|, grad d_t = (0, -sign y) (METHODS.md 2 with kappa = 0,
    constant width), r_s' = r_s. On the centre line y = 0, where |y| has no gradient,
    grad d_t is the y >= 0 side's, (0, -1), and u = (0, sign y) is 0.
    """

    def __init__(self, length: float = 6.0, half_width: float = 1.5) -> None:
        self.length = float(length)
        self.half_width = float(half_width)

    def project(self, points: Any) -> Frame:
        p = np.asarray(points, dtype=float)
        one, zero = np.ones(len(p)), np.zeros(len(p))
        sig = np.where(p[:, 1] >= 0.0, 1.0, -1.0)
        return Frame(
            s=p[:, 0].copy(),
            t=np.stack([one, zero], 1),
            n=np.stack([zero, one], 1),
            lam=p[:, 1].copy(),
            kappa=zero,
            r_t=self.half_width * one,
            mu=zero,
            m=np.stack([p[:, 0], zero], 1),
            d_t=self.half_width - np.abs(p[:, 1]),
            grad_d_t=np.stack([zero, -sig], 1),
            u=np.stack([zero, np.where(p[:, 1] == 0.0, 0.0, sig)], 1),
        )

    def project_one(self, x: float, y: float) -> FramePoint:
        """``project`` of the one point (x, y) as floats, with the same signs."""
        sig = 1.0 if y >= 0.0 else -1.0
        u = float((y > 0) - (y < 0))
        w = self.half_width
        return FramePoint(
            x, 1.0, 0.0, 0.0, 1.0, y, 0.0, w, 0.0, x, 0.0, w - abs(y), 0.0, -sig, 0.0, u
        )

    def modified_safety_radius(self, r_s: float) -> float:
        return r_s

    def length_to_finish(self, points: Any, frame: Frame | None = None) -> np.ndarray:
        return np.asarray(points, dtype=float)[:, 0] - self.length

    def boundary_distance(self, points: Any, frame: Frame | None = None) -> np.ndarray:
        return self.half_width - np.abs(np.asarray(points, dtype=float)[:, 1])

    def contains(self, points: Any, margin: float = 0.0) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return (p[:, 0] >= 0) & (self.boundary_distance(p) >= margin)

    def point_at(self, s: Any, lam: Any) -> np.ndarray:
        return np.column_stack([np.asarray(s, dtype=float), np.asarray(lam, dtype=float)])

    def outline(self, ds: float = 0.05) -> dict[str, np.ndarray]:
        s = np.linspace(0.0, self.length, max(2, int(self.length / ds) + 1))
        zero, w = np.zeros_like(s), np.full_like(s, self.half_width)
        return {
            "s": s,
            "center": np.column_stack([s, zero]),
            "wall_min": np.column_stack([s, -w]),
            "wall_max": np.column_stack([s, w]),
        }


@pytest.fixture
def straight_tube() -> StraightTube:
    return StraightTube()


@pytest.fixture
def tiny() -> Callable[..., Scenario]:
    """Factory: a scenario in a 6 m x 3 m straight channel; positions default to 3 robots."""

    def make(positions: Any = ((1.0, -0.6), (1.0, 0.6), (2.0, 0.0)), **kw: Any) -> Scenario:
        kw.setdefault("v_max", 1.0)
        kw.setdefault("r_s", 0.2)
        kw.setdefault("r_a", 0.4)
        return Scenario("tiny", StraightTube(), np.asarray(positions, dtype=float), **kw)  # type: ignore[arg-type]

    return make
