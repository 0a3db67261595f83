"""The compiled closed loop's block kernels, one per controller kind (METHODS.md 3.3).

Each runs the steps of ``controllers.compiled.loop`` (sense, the controller's own
all-robots kernel, then :func:`_rest`: advance, measure, finish) up to a step or a status
that needs Python: ``block_apf`` (``apf_kernel.velocities``), ``block_panel``
(``panel_kernel.velocities``) and ``block_cbf`` (``cbf_kernel.velocities``, its per-robot
figures into the block's rows).

The APF forms project the positions once a step: a call's first step runs the kernel's
``velocities`` (the projections, then the terms), every later one its
``velocities_framed`` from the projections the previous step measured of the same
positions (``loop.measure``, kept in robot order by ``loop.finish_step``), the same
floats bit for bit, so the call's geometry time is 0 there (METHODS.md 3.3).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import apf_kernel, cbf_kernel, panel_kernel
from controllers.compiled.loop import (
    BLOCK_END,
    CONTINUE,
    K_DONE,
    N_ACTIVE,
    NEED,
    ROWS,
    SPACE,
    Block,
    Scratch,
    Settings,
    State,
    advance,
    finish_step,
    measure,
    sense_step,
)
from controllers.compiled.native import monotonic_ns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True, inline="always")
def _rest(
    F: FloatArray, T: Any, Ww: FloatArray, Cw: Any, Q: Settings, St: State, X: Scratch, B: Block
) -> int:
    """A step after its control: advance, measure, finish (or the status that stops it)."""
    status = advance(Q, St, X)
    if status == CONTINUE:
        status = measure(F, T, Ww, Cw, St, X)
    if status == CONTINUE:
        status = finish_step(Q, St, X, B)
    return status


@njit(cache=True, inline="always")
def sense_timed(Q: Settings, St: State, X: Scratch) -> tuple[int, int, int]:
    """``sense_step`` between two clock reads: (t0, t1, CONTINUE), or SPACE with
    ints[NEED] the entries the neighbour list needs."""
    t0 = monotonic_ns()
    w = sense_step(Q, St, X)
    t1 = monotonic_ns()
    if w < 0:
        St.ints[NEED] = -w
        return t0, t1, SPACE
    return t0, t1, CONTINUE


@njit(cache=True, inline="always")
def workspace_fits(C: Any, L: Any, St: State, X: Scratch, n: int) -> bool:
    """Whether the CBF workspace has rows for the robot with the most neighbours; if not,
    ints[NEED] is minus that count (SPACE: Python grows the workspace)."""
    width = 0
    for i in range(n):
        width = max(width, X.indptr[i + 1] - X.indptr[i])
    if C.sides + 2 + width > L.cap:
        St.ints[NEED] = -width
        return False
    return True


@njit(cache=True, inline="always")
def start_row(B: Block, b: int, sense_ns: int, call_ns: int) -> None:
    """Step row b's times [ns], its CallInfo figures and max slack zeroed."""
    B.sense_ns[b], B.call_ns[b] = sense_ns, call_ns
    for c in range(B.stats.shape[1]):
        B.stats[b, c] = 0
    B.slack[b] = 0.0


@njit(cache=True, inline="always")
def apf_row(B: Block, b: int, t0: int, t1: int, geo: int, build: int) -> None:
    """Step row b of an APF form's call, sensed from t0 to t1 [ns] and called since: its
    times and the call's geometry / build split."""
    start_row(B, b, t1 - t0, monotonic_ns() - t1)
    B.stats[b, 1], B.stats[b, 2] = geo, build


@njit(cache=True, inline="always")
def cbf_row(B: Block, b: int, X: Scratch, n: int, sense_ns: int, call_ns: int) -> None:
    """Step row b of a cbf-distributed call: its times, the robots' figures summed, the
    largest slack and each robot's call time."""
    start_row(B, b, sense_ns, call_ns)
    top = 0.0
    for i in range(n):
        for c in range(B.stats.shape[1]):
            B.stats[b, c] += X.stats[i, c]
        top = max(top, X.slack[i])
        B.robot_ns[b, i] = X.stats[i, 0]
    B.slack[b] = top


@njit(cache=True, inline="always")
def _end_apf_step(
    F: FloatArray,
    T: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    t0: int,
    t1: int,
    geo: int,
    build: int,
) -> int:
    """An APF form's step after its controller call (sensed from t0 to t1 [ns], the call's
    geometry / build split): its row, then :func:`_rest`."""
    apf_row(B, St.ints[ROWS], t0, t1, geo, build)
    return _rest(F, T, Ww, Cw, Q, St, X, B)


@njit(cache=True)
def block_apf(
    F: FloatArray,
    T: Any,
    P: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    k_end: int,
) -> int:
    """Steps of a compiled ``apf`` run up to step k_end (module docstring); the status."""
    framed = False  # X.frames holds the positions' projections (a step measured them)
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, status = sense_timed(Q, St, X)
        if status == SPACE:
            return SPACE
        args = (X.pos[:n], X.vm[:n], X.indptr[: n + 1], X.indices, X.frames, X.v[:n])
        if framed:
            geo, build = 0, apf_kernel.velocities_framed(P, *args)
        else:
            geo, build = apf_kernel.velocities(F, T, P, *args)
        status = _end_apf_step(F, T, Ww, Cw, Q, St, X, B, t0, t1, geo, build)
        if status != CONTINUE:
            return status
        framed = True
    return BLOCK_END


@njit(cache=True)
def block_panel(
    F: FloatArray,
    T: Any,
    P: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    k_end: int,
) -> int:
    """Steps of a compiled ``apf-panel`` run up to step k_end (as :func:`block_apf`)."""
    framed = False
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, status = sense_timed(Q, St, X)
        if status == SPACE:
            return SPACE
        args = (X.pos[:n], X.vm[:n], X.indptr[: n + 1], X.indices, X.frames, X.v[:n])
        if framed:
            geo, build = 0, panel_kernel.velocities_framed(P, *args)
        else:
            geo, build = panel_kernel.velocities(F, T, P, *args)
        status = _end_apf_step(F, T, Ww, Cw, Q, St, X, B, t0, t1, geo, build)
        if status != CONTINUE:
            return status
        framed = True
    return BLOCK_END


@njit(cache=True)
def block_cbf(
    F: FloatArray,
    T: Any,
    C: Any,
    L: Any,
    W: FloatArray,
    I: IntArray,
    sense: NDArray[np.int32],
    base: FloatArray,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    St: State,
    X: Scratch,
    B: Block,
    k_end: int,
) -> int:
    """Steps of a compiled ``cbf-distributed`` run up to step k_end; the status. SPACE also
    when a robot has more neighbours than the workspace has rows for (ints[NEED] < 0)."""
    while St.ints[K_DONE] < k_end:
        n = St.ints[N_ACTIVE]
        t0, t1, status = sense_timed(Q, St, X)
        if status == SPACE:
            return SPACE
        if not workspace_fits(C, L, St, X, n):
            return SPACE
        cbf_kernel.velocities(
            F, T, C, L, W, I, sense, base, X.pos[:n], X.vm[:n], X.indptr[: n + 1],
            X.indices, X.v[:n], X.stats[:n], X.slack[:n],
        )  # fmt: skip
        cbf_row(B, St.ints[ROWS], X, n, t1 - t0, monotonic_ns() - t1)
        status = _rest(F, T, Ww, Cw, Q, St, X, B)
        if status != CONTINUE:
            return status
    return BLOCK_END
