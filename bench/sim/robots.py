"""Robot and sensing models of the closed loop (METHODS.md 3.1): what a run's robots are.

A :class:`RobotModel` says how the controller perceives the swarm (sensing noise,
latency, dropouts; ``bench.sim.sensing``), how often it runs (control period T_c, the
command held between calls) and how a robot follows its command (actuation, here).
The default model is today's ideal robot: exact positions, no delay, a call every
step, velocity applied at once; with it ``bench.sim.runner`` runs its ideal loop
unchanged. Safety metrics, arrivals and violations always use the true positions.

Actuation (no controller knows these dynamics, METHODS.md 3.1), with the command
v_c held over a step of dt and e = v_c - v the velocity error:

- ``single``: v = v_c at once, p += v_c dt (today's single integrator);
- ``first-order``: dv/dt = (v_c - v) / tau, integrated exactly,
  v += (v_c - v) (1 - exp(-dt / tau)); tau = 0 is ``single``;
- ``double``: dv/dt = a = clip((v_c - v) / tau, a_max) (the vector scaled to length
  a_max when longer) on a double integrator; tau = 0 gives a pure acceleration
  limit (a = a_max along e until v = v_c).

- ``acceleration``: an acceleration-commanded robot, p_dot = v, v_dot = a, |a| <= a_max
  (a_max required). A controller that commands accelerations (``command ==
  "acceleration"``, the order-2 CBF-QPs) sets a, held over the step, integrated exactly:
  v += a dt, p += v dt + a dt^2 / 2 (:func:`accel_step`); a velocity-commanding controller
  drives it through the inner loop a = k_v (v_c - v), clipped to a_max, k_v = 1 / tau
  (tau defaults to 1 / ``bench.defaults.ACCEL_INNER_KV``): the ``double`` model's dynamics.

Both lags start at rest (v = 0). With v_c held, e keeps its direction and its length
E obeys dE/dt = -min(E / tau, a_max): a linear phase down to the knee tau a_max,
then exponential decay. Both phases and the position, p += v_c dt - e/E * int E dt,
are integrated in closed form (:func:`lag_step`), so dt only samples the command.

Dimension (METHODS.md 3.1, 2.10): every formula is one of vectors, written once for
(n, 2) and (n, 3) arrays alike; the limits are on Euclidean lengths (``metrics.row_norms``:
``np.hypot`` in 2-D as ever, bit for bit), so |a| <= a_max is a disc in 2-D and a ball in
3-D, never a per-component box, and the velocity stays on the segment from v to v_c.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from bench.defaults import ACCEL_INNER_KV, ACCEL_MODEL, NOISE_MODELS, ROBOT_MODELS
from bench.errors import UsageError
from bench.sim.metrics import row_norms
from controllers.base import ACCELERATION, DISTRIBUTED

if TYPE_CHECKING:
    from controllers import Controller

MULTIPLE_RTOL = 1e-9  # T_c and tau_d must be within this (relative) of a multiple of dt

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RobotModel:
    """One run's robot and sensing model; the defaults are the ideal robot.

    sensing_noise_m: standard deviation sigma of the Gaussian position error [m];
    noise_model: ``shared`` (one measurement per robot per control step) or
    ``per-observer`` (each robot's own error for each robot it sees); latency_s: age
    tau_d of the perceived state [s], a multiple of dt; dropout: probability p that a
    robot misses a neighbour in a control step [-]; control_period_s: T_c [s], a
    multiple of dt (None: dt); robot_model: ``single``, ``first-order``, ``double`` or
    ``acceleration``; tau_s: time constant of the lag [s] (of ``acceleration``: 1 / k_v of
    its inner velocity loop, 0 giving 1 / ``ACCEL_INNER_KV``); a_max_mps2: acceleration
    limit of ``double`` and ``acceleration`` [m/s^2] (inf: none; ``acceleration`` needs one).
    """

    sensing_noise_m: float = 0.0
    noise_model: str = "shared"
    latency_s: float = 0.0
    dropout: float = 0.0
    control_period_s: float | None = None
    robot_model: str = "single"
    tau_s: float = 0.0
    a_max_mps2: float = math.inf

    def __post_init__(self) -> None:
        _check(self.sensing_noise_m >= 0, "--sensing-noise", self.sensing_noise_m, "a sigma >= 0 m")
        _choice("--noise-model", self.noise_model, NOISE_MODELS)
        _check(self.latency_s >= 0, "--latency", self.latency_s, "a delay >= 0 s")
        _check(0 <= self.dropout <= 1, "--dropout", self.dropout, "a probability in [0, 1]")
        if self.control_period_s is not None:
            period = self.control_period_s
            _check(period > 0, "--control-period", period, "a period > 0 s")
        _choice("--robot-model", self.robot_model, ROBOT_MODELS)
        _check(self.tau_s >= 0, "--tau", self.tau_s, "a time constant >= 0 s")
        a_max = self.a_max_mps2
        if not (isinstance(a_max, int | float) and a_max > 0 and not math.isnan(a_max)):
            raise UsageError(f"--a-max must be an acceleration > 0 m/s^2, got {a_max!r}")
        if self.robot_model == "single" and self.tau_s > 0:
            raise UsageError(
                "--tau applies to --robot-model first-order, double or acceleration, not single"
            )
        if self.robot_model not in ("double", ACCEL_MODEL) and math.isfinite(a_max):
            raise UsageError(
                f"--a-max applies to --robot-model double or acceleration, not {self.robot_model}"
            )
        if self.robot_model == ACCEL_MODEL:
            if not math.isfinite(a_max):
                raise UsageError("--robot-model acceleration needs --a-max (its bound on |a|)")
            if self.tau_s == 0:  # the inner velocity loop's default gain k_v = 1 / tau
                object.__setattr__(self, "tau_s", 1.0 / ACCEL_INNER_KV)

    @property
    def ideal(self) -> bool:
        """Today's robot: no noise, delay or dropout, a call every step, velocity at once."""
        return (
            self.sensing_noise_m == 0
            and self.latency_s == 0
            and self.dropout == 0
            and self.control_period_s is None
            and self.robot_model == "single"
        )

    @property
    def instant(self) -> bool:
        """The velocity follows the command at once (``single``, or a lag of tau 0 unlimited)."""
        return self.tau_s == 0 and math.isinf(self.a_max_mps2)

    @property
    def has_velocities(self) -> bool:
        """The robots carry a velocity state (every model but ``single``): a controller that
        needs velocities (``needs_velocities``) can run, and recorded states carry them."""
        return self.robot_model != "single"

    @property
    def accelerations(self) -> bool:
        """The robots take acceleration commands (``acceleration``)."""
        return self.robot_model == ACCEL_MODEL

    @property
    def per_observer(self) -> bool:
        """Robots perceive the swarm differently (per-observer noise, or dropouts)."""
        noisy = self.sensing_noise_m > 0 and self.noise_model == "per-observer"
        return noisy or self.dropout > 0

    def control_steps(self, dt: float) -> int:
        """T_c / dt, the steps between controller calls; UsageError unless a multiple of dt."""
        if self.control_period_s is None:
            return 1
        return max(1, _multiple("--control-period", self.control_period_s, dt))

    def latency_steps(self, dt: float) -> int:
        """tau_d / dt; UsageError unless a multiple of dt."""
        return _multiple("--latency", self.latency_s, dt)

    def check(self, dt: float, ctrl: Controller | None = None) -> None:
        """Raise UsageError naming the option if T_c or tau_d is not a multiple of dt, if
        per-observer noise meets a controller without a distributed call, if a controller
        that commands accelerations meets a robot that takes none, or one that needs
        velocities a robot that has none. Every model runs on two- and three-dimensional
        tubes alike (METHODS.md 3.1, 2.10)."""
        self.control_steps(dt)
        self.latency_steps(dt)
        if ctrl is not None and ctrl.command == ACCELERATION and not self.accelerations:
            raise UsageError(
                f"controller {ctrl.name!r} commands accelerations (order=2): it needs "
                f"--robot-model acceleration with --a-max, got --robot-model {self.robot_model}"
            )
        if ctrl is not None and ctrl.needs_velocities and not self.has_velocities:
            raise UsageError(
                f"controller {ctrl.name!r} needs the robots' velocities: --robot-model "
                f"{self.robot_model} has none (use first-order, double or acceleration)"
            )
        noisy = self.sensing_noise_m > 0 and self.noise_model == "per-observer"
        if noisy and ctrl is not None and DISTRIBUTED not in ctrl.modes:
            raise UsageError(
                f"--noise-model per-observer needs a distributed call; {ctrl.name!r} has one "
                "view of the swarm (a central computer): use --noise-model shared"
            )

    def settings(self, dt: float) -> dict[str, Any]:
        """The model as metrics.json and result-table entries. control_period_s is NaN
        (null in JSON) when the controller runs every step (T_c = dt, the default)."""
        out = asdict(self)
        period = self.control_period_s
        if period is None or abs(period - dt) <= MULTIPLE_RTOL * dt:
            out["control_period_s"] = math.nan
        else:
            out["control_period_s"] = float(period)
        return out

    @classmethod
    def from_settings(cls, row: dict[str, Any]) -> RobotModel:
        """The model of a table row or metrics.json (``settings``' inverse)."""
        kw = {f.name: row[f.name] for f in fields(cls)}
        period = kw["control_period_s"]
        kw["control_period_s"] = None if period is None or math.isnan(period) else float(period)
        kw["a_max_mps2"] = math.inf if kw["a_max_mps2"] is None else float(kw["a_max_mps2"])
        return cls(**kw)


def _check(ok: bool, option: str, value: Any, expected: str) -> None:
    if not (ok and isinstance(value, int | float) and math.isfinite(value)):
        raise UsageError(f"{option} must be {expected}, got {value!r}")


def _choice(option: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise UsageError(f"{option} must be one of {', '.join(allowed)}, got {value!r}")


def _multiple(option: str, value: float, dt: float) -> int:
    """value / dt as an integer; UsageError naming ``option`` when it is not one."""
    n = round(value / dt)
    if option == "--control-period" and value < dt * (1 - MULTIPLE_RTOL):
        raise UsageError(
            f"{option} {value:g} s is shorter than the integration step dt = {dt:g} s: the "
            "controller runs at most once per step; give a multiple of dt (or a smaller dt)"
        )
    if abs(n * dt - value) > MULTIPLE_RTOL * max(value, dt):
        raise UsageError(
            f"{option} {value:g} s is not a multiple of the integration step dt = {dt:g} s"
        )
    return int(n)


SETTINGS = tuple(f.name for f in fields(RobotModel))  # the table columns of a model
IDEAL = RobotModel()


# -- actuation ---------------------------------------------------------------------------


def lag_step(
    v: FloatArray, v_cmd: FloatArray, dt: float, tau: float, a_max: float
) -> tuple[FloatArray, FloatArray]:
    """One step of dv/dt = clip((v_c - v) / tau, a_max) with v_c held: (v(dt), mean v).

    v, v_cmd: (n, d) [m/s], d = 2 or 3; tau >= 0 [s], a_max > 0 [m/s^2] (inf: no limit);
    not both tau = 0 and a_max = inf. The error length E = |e| (Euclidean: the limit is a
    ball) falls linearly at a_max down to the knee tau a_max (time t1), then decays as
    exp(-t / tau); mean v = v_c - e/E int E / dt, so the position advances by mean v * dt
    exactly (module docstring).
    """
    e = v_cmd - v
    e0 = row_norms(e)
    knee = tau * a_max if math.isfinite(a_max) else math.inf
    t1 = np.maximum(e0 - knee, 0.0) / a_max  # linear phase [s]; 0 without a limit
    in_linear = t1 >= dt
    e_knee = np.minimum(e0, knee)
    rest = np.maximum(dt - t1, 0.0)
    if tau > 0:
        decay = np.exp(-rest / tau)
        tail = e_knee * tau * -np.expm1(-rest / tau)  # int of e_knee exp(-t / tau) over rest
    else:
        decay = np.zeros_like(rest)
        tail = np.zeros_like(rest)
    e_lin = np.where(in_linear, e0 - a_max * dt if math.isfinite(a_max) else 0.0, e_knee)
    e_end = np.where(in_linear, e_lin, e_knee * decay)
    integral = np.where(
        in_linear,
        0.5 * (e0 + e_lin) * dt,  # still in the linear phase at dt
        0.5 * (e0 + e_knee) * np.minimum(t1, dt) + tail,
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(e0[:, None] > 0, e / e0[:, None], 0.0)
    return v_cmd - unit * e_end[:, None], v_cmd - unit * (integral / dt)[:, None]


def accel_step(
    v: FloatArray, a: FloatArray, dt: float, a_max: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One step of p_dot = v, v_dot = a with a held: (v(dt), mean v, the a applied).

    v, a: (n, d) [m/s], [m/s^2], d = 2 or 3; a is first scaled to length a_max [m/s^2]
    where longer (the ball |a| <= a_max; a controller's polygon lies inside the disc, so
    this only takes up solver tolerance).
    Exact for piecewise-constant a: v(dt) = v + a dt, mean v = v + a dt / 2, so the
    position advances by v dt + a dt^2 / 2.
    """
    length = row_norms(a)
    over = length > a_max
    if over.any():
        a = a.copy()
        a[over] *= (a_max / length[over])[:, None]
    return v + a * dt, v + a * (0.5 * dt), a


class Actuator:
    """The robots' velocity state under a model, by robot id, (robots, dim) [m/s] with dim
    the tube's (2 or 3); :meth:`advance` moves them."""

    def __init__(self, model: RobotModel, robots: int, dim: int = 2) -> None:
        self.model = model
        self.v = np.zeros((robots, dim))  # at rest

    def advance(
        self,
        idx: NDArray[np.intp],
        p: FloatArray,
        cmd: FloatArray,
        dt: float,
        acceleration: bool = False,
    ) -> tuple[FloatArray, FloatArray]:
        """New positions (n, dim) [m] of robots ``idx`` at ``p`` under the held command, and
        their mean velocity over the step [m/s] (the command itself when instant).

        cmd: velocities v_c [m/s], or accelerations a [m/s^2] when ``acceleration`` (an
        ``acceleration`` robot commanded by an acceleration-level controller: :func:`accel_step`).
        """
        model = self.model
        if acceleration:
            v_end, v_mean, _ = accel_step(self.v[idx], cmd, dt, model.a_max_mps2)
            self.v[idx] = v_end
            return p + v_mean * dt, v_mean
        if model.instant:
            if model.has_velocities:  # first-order with tau 0: v = v_c
                self.v[idx] = cmd
            return p + cmd * dt, cmd
        v_end, v_mean = lag_step(self.v[idx], cmd, dt, model.tau_s, model.a_max_mps2)
        self.v[idx] = v_end
        return p + v_mean * dt, v_mean
