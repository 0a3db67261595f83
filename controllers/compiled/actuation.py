"""The robots' actuation in compiled code (METHODS.md 3.1): the closed-form lag step.

:func:`lag_one` is ``bench.sim.robots.lag_step`` for one robot, the same arithmetic in
the same order (numpy's ``hypot``, ``exp`` and ``expm1`` are the C library's, as numba's
``math`` functions are here), so the two give the same bits (tested on random velocities,
commands, time constants and limits, against the python step that the python closed loop
runs). dv/dt = clip((v_c - v) / tau, a_max) with v_c held over dt: the error length E
falls linearly at a_max down to the knee tau a_max (time t1), then decays as
exp(-t / tau); the mean velocity over the step is v_c - e / E int E / dt, so the position
advances by mean v * dt exactly. ``first-order`` is a_max = inf, ``double`` a finite
a_max, and the ``acceleration`` robot under a velocity-commanding controller is
``double`` with tau = 1 / k_v (its inner velocity loop).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@njit(cache=True, inline="always")
def lag_one(
    vx: float, vy: float, cx: float, cy: float, dt: float, tau: float, a_max: float
) -> tuple[float, float, float, float]:
    """One step of robot velocity (vx, vy) under the held command (cx, cy) [m/s]: (v(dt)
    x, y, mean v x, y) [m/s]; tau >= 0 [s], a_max > 0 [m/s^2] (inf: no limit), not both
    tau = 0 and a_max = inf (``lag_step``'s arithmetic, module docstring)."""
    ex, ey = cx - vx, cy - vy
    e0 = math.hypot(ex, ey)
    limited = math.isfinite(a_max)
    knee = tau * a_max if limited else math.inf
    t1 = max(e0 - knee, 0.0) / a_max  # the linear phase [s]; 0 without a limit
    in_linear = t1 >= dt
    e_knee = min(e0, knee)
    rest = max(dt - t1, 0.0)
    decay = tail = 0.0
    if tau > 0:
        decay = math.exp(-rest / tau)
        tail = e_knee * tau * -math.expm1(-rest / tau)
    if in_linear:
        e_lin = e0 - a_max * dt if limited else 0.0
        e_end = e_lin
        integral = 0.5 * (e0 + e_lin) * dt
    else:
        e_end = e_knee * decay
        integral = 0.5 * (e0 + e_knee) * min(t1, dt) + tail
    ux = uy = 0.0
    if e0 > 0:
        ux, uy = ex / e0, ey / e0
    mean = integral / dt
    return cx - ux * e_end, cy - uy * e_end, cx - ux * mean, cy - uy * mean


@njit(cache=True)
def lag_rows(
    v: FloatArray, v_cmd: FloatArray, dt: float, tau: float, a_max: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`lag_one` of each row of v, v_cmd (n, 2): (v(dt), mean v), as ``lag_step``."""
    n = len(v)
    end, mean = np.empty((n, 2)), np.empty((n, 2))
    for i in range(n):
        end[i, 0], end[i, 1], mean[i, 0], mean[i, 1] = lag_one(
            v[i, 0], v[i, 1], v_cmd[i, 0], v_cmd[i, 1], dt, tau, a_max
        )
    return end, mean
