"""``Scenario``: a tube, a swarm start and the controller parameters (METHODS.md section 2).

The presets, ``get`` and ``names`` are ``bench.sim.scenarios``; TOML files are
``bench.sim.scenario_toml``. Every scenario is checked when it is built
(``bench.sim.scenario_checks``): Assumptions 2 and 3 of its start, its radii and steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import controllers
from bench.sim.scenario_checks import (
    ScenarioError,
    check_assumptions,
    check_controller_params,
    close_pairs,
    tube_faults,
)
from controllers.base import check_swarm
from controllers.tube_protocol import tube_dim

if TYPE_CHECKING:
    from tube import Tube

PERTURB_ROUNDS = 100  # redraw rounds of perturbed() before giving up


@dataclass(frozen=True, eq=False)
class Scenario:
    """A tube, the robots' start and the controller parameters.

    positions: start positions, (M, 2) [m], or (M, 3) on a three-dimensional tube;
    v_max: maximum speeds v_m,i, (M,) [m/s];
    r_s, r_a: safety and avoidance radii [m]; params: per-controller parameter
    overrides, ``{"apf": {"k2": 1.0, ...}}``; dt: integration step [s]; t_max:
    horizon [s]; eps_0: arrival tolerance of eq. arrivialairway [m]; options: the
    parameters the scenario was built with (``robots``, ``density``); seed: the
    perturbation seed, None for the nominal start.
    """

    name: str
    tube: Tube  # or a Tube3D (dim 3; typed as Tube, the plane consumers refuse it at run time)
    positions: NDArray[np.float64]
    v_max: NDArray[np.float64]
    r_s: float
    r_a: float
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    dt: float = 0.01
    t_max: float = 120.0
    eps_0: float = 1e-3
    description: str = ""
    options: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        p, v = check_swarm(self.positions, self.v_max, ScenarioError, dim=tube_dim(self.tube))
        p, v = p.copy(), v.copy()  # the scenario owns its start state
        for key in ("r_s", "dt", "t_max", "eps_0"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ScenarioError(
                    f"scenario {self.name!r}: {key} must be a number, got "
                    f"{type(value).__name__} {value!r}"
                )
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(
                    f"scenario {self.name!r}: {key} must be positive, got {value!r}"
                )
        if not (
            isinstance(self.r_a, int | float) and math.isfinite(self.r_a) and self.r_a > self.r_s
        ):
            raise ScenarioError(
                f"scenario {self.name!r}: r_a must exceed r_s (section II-C), "
                f"got r_a={self.r_a!r}, r_s={self.r_s!r}"
            )
        p.flags.writeable = False
        v.flags.writeable = False
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "v_max", v)
        object.__setattr__(self, "params", {k: dict(d) for k, d in self.params.items()})
        check_assumptions(self.tube, p, self.r_s, name=self.name)

    @property
    def robots(self) -> int:
        """Number of robots M."""
        return len(self.positions)

    def controller(self, name: str, **overrides: Any) -> controllers.Controller:
        """Controller ``name`` for this tube and radii, with this scenario's parameters.

        A parameter the controller's class does not take is a ControllerError naming it
        (a plug-in whose ``__init__`` has no ``**params`` would raise a TypeError).
        """
        params = {**self.params.get(name, {}), **overrides}
        try:
            return controllers.create(name, tube=self.tube, r_s=self.r_s, r_a=self.r_a, **params)
        except TypeError:
            check_controller_params(name, params)  # names a parameter the class lacks
            raise

    def perturbed(self, seed: int, amplitude_m: float = 0.05) -> Scenario:
        """The same scenario with each start jittered uniformly in a disc of ``amplitude_m`` [m]
        (a ball on a three-dimensional tube).

        Seed 0 is the scenario's own start (returned unchanged), everywhere: safety
        sweeps, ``simulate --seed``, the perf check. For seed n > 0 jitters come from
        ``numpy.random.default_rng(n)``. A robot whose jittered start would break
        Assumption 2 (outside with its safety disc, or past the finishing line) or
        Assumption 3 (within 2 r_s of a lower-indexed robot) draws a new jitter; after
        ``PERTURB_ROUNDS`` rounds a ScenarioError is raised.
        """
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ScenarioError(f"a seed must be an integer >= 0, got {seed!r}")
        if seed == 0:
            return self
        if not (math.isfinite(amplitude_m) and amplitude_m >= 0):
            raise ScenarioError(f"amplitude_m must be >= 0, got {amplitude_m!r}")
        rng = np.random.default_rng(seed)
        draw = _disc if self.positions.shape[1] == 2 else _ball
        jitter = draw(rng, self.robots, amplitude_m)
        for _ in range(PERTURB_ROUNDS):
            cand = self.positions + jitter
            bad = tube_faults(self.tube, cand, self.r_s)
            bad[close_pairs(cand, self.r_s)[:, 1]] = True  # the higher index redraws
            if not bad.any():
                return replace(self, positions=cand, seed=int(seed))
            jitter[bad] = draw(rng, int(bad.sum()), amplitude_m)
        raise ScenarioError(
            f"scenario {self.name!r}: no jitter of amplitude {amplitude_m} m keeps "
            f"Assumptions 2-3 after {PERTURB_ROUNDS} rounds (seed {seed})"
        )


def _disc(rng: np.random.Generator, n: int, radius: float) -> NDArray[np.float64]:
    """n points uniform in a disc of ``radius`` [m], (n, 2)."""
    rho = radius * np.sqrt(rng.random(n))
    theta = 2.0 * np.pi * rng.random(n)
    return np.column_stack([rho * np.cos(theta), rho * np.sin(theta)])


def _ball(rng: np.random.Generator, n: int, radius: float) -> NDArray[np.float64]:
    """n points uniform in a ball of ``radius`` [m], (n, 3): a three-dimensional tube's jitter."""
    rho = radius * np.cbrt(rng.random(n))
    z = 2.0 * rng.random(n) - 1.0
    theta = 2.0 * np.pi * rng.random(n)
    ring = np.sqrt(1.0 - z * z)
    return rho[:, None] * np.column_stack([ring * np.cos(theta), ring * np.sin(theta), z])


def lattice(t: Tube, s: ArrayLike, lam: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Points c(s_k) + lam_r n_c(s_k), columns in the order of ``s``, rows by ``lam``.

    Returns the (len(s) len(lam), 2) positions [m] and each point's column index.
    """
    s_arr, lam_arr = np.asarray(s, dtype=float), np.asarray(lam, dtype=float)
    ss, ll = np.repeat(s_arr, len(lam_arr)), np.tile(lam_arr, len(s_arr))
    points = np.asarray(t.point_at(ss, ll), dtype=float)
    return points, np.repeat(np.arange(len(s_arr)), len(lam_arr))
