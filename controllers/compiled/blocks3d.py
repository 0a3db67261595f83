"""The compiled closed loop on a three-dimensional tube of constant radius (METHODS.md 3.3):
the block kernels of the compiled ``apf`` and ``cbf-distributed`` (``apf3d_kernel``,
``cbf3d_kernel``; the compiled ``cbf-central``'s is ``central_loop.block_central3d``), for
the ideal robot.

A step is the plane loop's (``controllers.compiled.loop``: the cell-list sensing, the
controller's own all-robots kernel, the velocity bound, the integration and the motion
sums, the closest pair, arrivals; each of them for rows of three coordinates) but its
measurement: the frames are ``geometry3d.frames`` (the runner's compiled projection), and
on a tube of constant radius a robot inside its section is at its margin d_t from the
wall (``tube.walls3d``: the distance to the curve is 1-Lipschitz), which is what
``Tube3D.boundary_distance`` returns for it. A step with a robot outside its section
(d_t < 0) returns SETTLE: Python measures that step's wall distances and the leaving test
with the tube's own search (``bench.sim.compiled_loop``), as the python loop does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import apf3d_kernel, cbf3d_kernel
from controllers.compiled.blocks import apf_row, cbf_row, sense_timed, workspace_fits
from controllers.compiled.geometry3d import DT, S, frames
from controllers.compiled.loop import (
    BLOCK_END,
    CONTINUE,
    K_DONE,
    N_ACTIVE,
    ROWS,
    SETTLE,
    SPACE,
    Block,
    Scratch,
    Settings,
    State,
    advance,
    finish_step,
)
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True, inline="always")
def measure3d(F: FloatArray, T: Any, St: State, X: Scratch) -> int:
    """Frames and wall distances (the margins d_t) of the new state; SETTLE when a robot
    is outside its section, else CONTINUE."""
    n = St.ints[N_ACTIVE]
    frames(F, T, X.pos[:n], X.frames[:n])
    status = CONTINUE
    for i in range(n):
        X.s[i] = X.frames[i, S]
        X.dist[i] = X.frames[i, DT]
        X.outside[i] = False
        if X.frames[i, DT] < 0.0:
            status = SETTLE
    return status


@njit(cache=True, inline="always")
def rest3d(F: FloatArray, T: Any, Q: Settings, St: State, X: Scratch, B: Block) -> int:
    """A step after its control: advance, measure, finish (or the status that stops it)."""
    status = advance(Q, St, X)
    if status == CONTINUE:
        status = measure3d(F, T, St, X)
    if status == CONTINUE:
        status = finish_step(Q, St, X, B)
    return status


@njit(cache=True)
def block_apf3d(
    F: FloatArray, T: Any, P: Any, Q: Settings, St: State, X: Scratch, B: Block, k_end: int
) -> int:
    """Steps of a compiled ``apf`` run on a 3-D tube up to step k_end; the status."""
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, status = sense_timed(Q, St, X)
        if status == SPACE:
            return SPACE
        geo, build = apf3d_kernel.velocities(
            F, T, P, X.pos[:n], X.vm[:n], X.indptr[: n + 1], X.indices, X.frames, X.v[:n]
        )
        apf_row(B, St.ints[ROWS], t0, t1, geo, build)
        status = rest3d(F, T, Q, St, X, B)
        if status != CONTINUE:
            return status
    return BLOCK_END


@njit(cache=True)
def block_cbf3d(
    F: FloatArray,
    T: Any,
    C: Any,
    L: Any,
    W: FloatArray,
    I: IntArray,
    sense: NDArray[np.int32],
    poly: FloatArray,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    k_end: int,
) -> int:
    """Steps of a compiled ``cbf-distributed`` run on a 3-D tube up to step k_end; the
    status (SPACE also when the workspace is too small: ints[NEED] < 0)."""
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, status = sense_timed(Q, St, X)
        if status == SPACE:
            return SPACE
        if not workspace_fits(C, L, St, X, n):
            return SPACE
        cbf3d_kernel.velocities(
            F, T, C, L, W, I, sense, poly, X.pos[:n], X.vm[:n], X.indptr[: n + 1],
            X.indices, X.v[:n], X.stats[:n], X.slack[:n],
        )  # fmt: skip
        cbf_row(B, St.ints[ROWS], X, n, t1 - t0, monotonic_ns() - t1)
        status = rest3d(F, T, Q, St, X, B)
        if status != CONTINUE:
            return status
    return BLOCK_END
