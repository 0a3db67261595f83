"""What every step of a closed loop checks and decides (METHODS.md 3), in the python loop
(``bench.sim.runner``) and around the compiled one (``bench.sim.compiled_loop``) alike:
the velocity bound, leaving the tube, and the stall window's constants.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

import controllers
from bench.sim import metrics

SPEED_RTOL = 1e-9  # |v_i| <= v_m,i (1 + SPEED_RTOL)
STALL_WINDOW_S = 5.0  # METHODS.md 3: no active robot advanced 1 cm of s in 5 s -> stalled
STALL_PROGRESS_M = 0.01


class VelocityBoundError(RuntimeError):
    """A controller returned a non-finite velocity or one above v_m,i (a controller bug)."""


def check_velocities(
    ctrl: controllers.Controller,
    v: Any,
    vmax: NDArray[np.float64],
    idx: NDArray[np.intp],
    step: int,
    dim: int = 2,
) -> NDArray[np.float64]:
    """``v`` as an (M, dim) float array (dim 3 on a three-dimensional tube);
    :class:`VelocityBoundError` naming the controller, the step and the robot unless every
    velocity is finite with |v_i| <= v_m,i (1 + rtol)."""
    v = np.asarray(v, dtype=float)
    where = f"controller {ctrl.name!r} at step {step}"
    if v.shape != (len(idx), dim):
        raise VelocityBoundError(f"{where} returned shape {v.shape}, expected ({len(idx)}, {dim})")
    speed = metrics.row_norms(v)
    bad = np.flatnonzero(~np.isfinite(speed) | (speed > vmax * (1.0 + SPEED_RTOL)))
    if bad.size:
        k = bad[0]
        raise VelocityBoundError(
            f"{where} commanded robot {idx[k]} v = {v[k].tolist()} (|v| = {speed[k]:.12g} m/s) "
            f"beyond its v_m = {vmax[k]:.12g} m/s; every velocity must satisfy |v_i| <= v_m,i "
            f"({len(bad)} robot(s) at fault)"
        )
    return v


def check_accelerations(
    ctrl: controllers.Controller,
    a: Any,
    a_max: float,
    idx: NDArray[np.intp],
    step: int,
    dim: int = 2,
) -> NDArray[np.float64]:
    """``a`` as an (M, dim) float array of accelerations [m/s^2] from a controller that
    commands them (METHODS.md 4.8); :class:`VelocityBoundError` naming the controller, the
    step and the robot unless every one is finite with |a_i| <= a_max (1 + rtol)."""
    a = np.asarray(a, dtype=float)
    where = f"controller {ctrl.name!r} at step {step}"
    if a.shape != (len(idx), dim):
        raise VelocityBoundError(f"{where} returned shape {a.shape}, expected ({len(idx)}, {dim})")
    norm = metrics.row_norms(a)
    bad = np.flatnonzero(~np.isfinite(norm) | (norm > a_max * (1.0 + SPEED_RTOL)))
    if bad.size:
        k = bad[0]
        raise VelocityBoundError(
            f"{where} commanded robot {idx[k]} a = {a[k].tolist()} (|a| = {norm[k]:.12g} "
            f"m/s^2) beyond a_max = {a_max:.12g} m/s^2 ({len(bad)} robot(s) at fault)"
        )
    return a


def outside(tube: Any, pos: NDArray[np.float64], frame: Any) -> NDArray[np.bool_]:
    """Robots outside the walls (true boundary distance < 0). Only those with a negative
    in-section margin d_t can be (Assumption 1), so the distance is computed for them."""
    out = np.asarray(frame.d_t) < 0
    if out.any():
        cand = np.flatnonzero(out)
        out[cand] = np.asarray(tube.boundary_distance(pos[cand])) < 0
    return out
