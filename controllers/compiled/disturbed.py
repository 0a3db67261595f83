"""The disturbed closed loop's block kernels (METHODS.md 3.1 and 3.3): the python loop's
``runner._DisturbedLoop`` steps in compiled code, one kernel per controller kind.

Each step k: the ring gets the last step's true state (``perception.record``); at a
control step ((k - 1) mod T_c / dt = 0) the view and its links (``perception.perceive``),
the controller's calls on them, the bound |v_i| <= v_m,i (1 + rtol) of the commands,
held by robot id until the next call; then every active robot follows its held command
(``actuation.lag_one``, or at once), its mean velocity over the step recorded and
integrated (``loop.move``), and the new state measured and finished as in the ideal loop
(``loop.measure``, ``loop.finish_step``).

The calls are the ones the python loop makes. A shared view (no dropouts, no per-observer
noise) is the controller's all-robots call on the view: the APF forms' per-robot terms of
its active robots (the others' are discarded), and for cbf-distributed every robot in
view (its CallInfo counts them all, as the python call does). A directed view runs each
active robot's own distributed call on the neighbours it perceives. Either way a robot's
velocity is the same function of its frame and its neighbours' positions
(``apf_kernel.velocity``, ``panel_kernel.velocity``, ``cbf_kernel.robot``), with the
coincident-pair tie-break from the ids (view rows in id order).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled import apf_kernel, cbf_kernel, panel_kernel
from controllers.compiled.actuation import lag_one
from controllers.compiled.geometry import frames
from controllers.compiled.loop import (
    BAD_VELOCITY,
    BLOCK_END,
    CONTINUE,
    K_DONE,
    KEPT,
    N_ACTIVE,
    NEED,
    ROWS,
    SPACE,
    Block,
    Scratch,
    Settings,
    State,
    finish_step,
    measure,
    move,
)
from controllers.compiled.native import monotonic_ns
from controllers.compiled.perception import (
    CALLS,
    DROPS,
    DROPS_NEXT,
    N_VIEW,
    NOISE,
    NOISE_NEXT,
    Model,
    Seen,
    perceive,
    record,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Calls(NamedTuple):
    """The block's per-call extras: how many per-robot times each call row's ``robot_ns``
    holds (-1: none, a directed view's summed calls); and the velocity rows (R, M, 2)
    [m/s] of the kept trajectory rows (R = 0 without a velocity state)."""

    robot_ns: IntArray
    vrows: FloatArray


@njit(cache=True, inline="always")
def _width(S: Seen, rows: IntArray, n: int) -> int:
    width = 0
    for i in range(n):
        a = rows[i]
        width = max(width, S.ptr[a + 1] - S.ptr[a])
    return width


@njit(cache=True, inline="always")
def _gather(S: Seen, a: int, npos: FloatArray, lower: NDArray[np.bool_]) -> int:
    """View row a's links: their perceived positions into npos, ``lower`` from the ids."""
    k = 0
    for c in range(S.ptr[a], S.ptr[a + 1]):
        npos[k, 0], npos[k, 1] = S.lpos[c, 0], S.lpos[c, 1]
        lower[k] = a < S.to[c]
        k += 1
    return k


@njit(cache=True, inline="always")
def _mine_frames(F: FloatArray, T: Any, St: State, X: Scratch, S: Seen) -> int:
    """The frames of the active robots' perceived own positions into X.frames (their
    positions into X.pos), as the all-robots call projects the view."""
    n = St.ints[N_ACTIVE]
    for i in range(n):
        a = S.mine[i]
        X.pos[i, 0], X.pos[i, 1] = S.own[a, 0], S.own[a, 1]
    frames(F, T, X.pos[:n], X.frames[:n])
    return _width(S, S.mine, n)


@njit(cache=True, inline="always")
def _frame(X: Scratch, i: int) -> Any:
    fr = X.frames[i]
    return (
        fr[0], fr[1], fr[2], fr[3], fr[4], fr[5], fr[6], fr[7],
        fr[8], fr[9], fr[10], fr[11], fr[12], fr[13], fr[14], fr[15],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _apf_commands(F: FloatArray, T: Any, P: Any, St: State, X: Scratch, S: Seen) -> tuple[int, int]:
    """``apf``'s velocities of the active robots into S.out by view row; the geometry /
    build split [ns]."""
    t0 = monotonic_ns()
    width = _mine_frames(F, T, St, X, S)
    t1 = monotonic_ns()
    npos, lower = np.empty((width, 2)), np.empty(width, dtype=np.bool_)
    for i in range(St.ints[N_ACTIVE]):
        a = S.mine[i]
        k = _gather(S, a, npos, lower)
        px, py = S.own[a, 0], S.own[a, 1]
        fp = _frame(X, i)
        S.out[a, 0], S.out[a, 1] = apf_kernel.velocity(P, px, py, S.vm[a], fp, npos, lower, k)
    return t1 - t0, monotonic_ns() - t1


@njit(cache=True, inline="always")
def _panel_commands(
    F: FloatArray, T: Any, P: Any, St: State, X: Scratch, S: Seen
) -> tuple[int, int]:
    """``apf-panel``'s velocities, as :func:`_apf_commands`."""
    t0 = monotonic_ns()
    width = _mine_frames(F, T, St, X, S)
    t1 = monotonic_ns()
    npos, lower = np.empty((width, 2)), np.empty(width, dtype=np.bool_)
    for i in range(St.ints[N_ACTIVE]):
        a = S.mine[i]
        k = _gather(S, a, npos, lower)
        px, py = S.own[a, 0], S.own[a, 1]
        fp = _frame(X, i)
        S.out[a, 0], S.out[a, 1] = panel_kernel.velocity(P, px, py, S.vm[a], fp, npos, lower, k)
    return t1 - t0, monotonic_ns() - t1


@njit(cache=True, inline="always")
def _commit(
    Q: Settings,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    t0: int,
    t1: int,
    t2: int,
    robot_ns: int,
) -> int:
    """The call's row and the active robots' commands, checked against their bound and held
    by id: BAD_VELOCITY (the commands left in X.v, X.vm) or CONTINUE."""
    c = S.cur[CALLS]
    B.sense_ns[c], B.call_ns[c] = t1 - t0, t2 - t1
    D.robot_ns[c] = robot_ns
    S.cur[CALLS] = c + 1
    n = St.ints[N_ACTIVE]
    for i in range(n):
        a, r = S.mine[i], St.idx[i]
        X.v[i, 0], X.v[i, 1] = S.out[a, 0], S.out[a, 1]
        X.vm[i] = St.v_max[r]
    for i in range(n):  # every command in X.v first: Python's error counts them all
        if not math.hypot(X.v[i, 0], X.v[i, 1]) <= X.vm[i] * Q.speed_factor:
            return BAD_VELOCITY
    for i in range(n):
        r = St.idx[i]
        S.cmd[r, 0], S.cmd[r, 1] = X.v[i, 0], X.v[i, 1]
    S.cur[NOISE], S.cur[DROPS] = S.cur[NOISE_NEXT], S.cur[DROPS_NEXT]
    return CONTINUE


@njit(cache=True, inline="always")
def _clear_row(B: Block, c: int) -> None:
    for q in range(B.stats.shape[1]):
        B.stats[c, q] = 0
    B.slack[c] = 0.0


@njit(cache=True, inline="always")
def _rest(
    F: FloatArray,
    T: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
) -> int:
    """The step after its control: actuation (held commands), motion record and
    integration, the velocity row, measure and finish."""
    n = St.ints[N_ACTIVE]
    for i in range(n):
        r = St.idx[i]
        cx, cy = S.cmd[r, 0], S.cmd[r, 1]
        mx, my = cx, cy
        if M.lag:
            vx, vy, mx, my = lag_one(S.vel[r, 0], S.vel[r, 1], cx, cy, Q.dt, M.tau, M.a_max)
            S.vel[r, 0], S.vel[r, 1] = vx, vy
        elif M.has_velocity:
            S.vel[r, 0], S.vel[r, 1] = cx, cy
        X.pos[i, 0], X.pos[i, 1] = St.p[r, 0], St.p[r, 1]
        X.v[i, 0], X.v[i, 1] = mx, my
        X.vals[i] = math.hypot(mx, my)
    move(Q, St, X)
    if M.has_velocity and B.want[St.ints[ROWS]]:
        row = St.ints[KEPT]
        D.vrows[row] = np.nan
        for i in range(n):
            r = St.idx[i]
            D.vrows[row, r, 0], D.vrows[row, r, 1] = S.vel[r, 0], S.vel[r, 1]
    status = measure(F, T, Ww, Cw, St, X)
    if status == CONTINUE:
        status = finish_step(Q, St, X, B)
    return status


@njit(cache=True)
def block_apf(
    F: FloatArray,
    T: Any,
    P: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    k_end: int,
) -> int:
    """Steps of a disturbed compiled ``apf`` run up to step k_end (module docstring);
    the status."""
    while St.ints[K_DONE] < k_end:
        record(M, St, S)
        k = St.ints[K_DONE] + 1
        if (k - 1) % M.every == 0:
            t0 = monotonic_ns()
            status = perceive(Q, M, St, X, S, k)
            if status != CONTINUE:
                return status
            t1 = monotonic_ns()
            geo, build = _apf_commands(F, T, P, St, X, S)
            t2 = monotonic_ns()
            c = S.cur[CALLS]
            _clear_row(B, c)
            B.stats[c, 1], B.stats[c, 2] = geo, build
            status = _commit(Q, St, X, S, B, D, t0, t1, t2, -1)
            if status != CONTINUE:
                return status
        status = _rest(F, T, Ww, Cw, Q, M, St, X, S, B, D)
        if status != CONTINUE:
            return status
    return BLOCK_END


@njit(cache=True)
def block_panel(
    F: FloatArray,
    T: Any,
    P: Any,
    Ww: FloatArray,
    Cw: Any,
    Q: Settings,
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    k_end: int,
) -> int:
    """Steps of a disturbed compiled ``apf-panel`` run up to step k_end (as
    :func:`block_apf`)."""
    while St.ints[K_DONE] < k_end:
        record(M, St, S)
        k = St.ints[K_DONE] + 1
        if (k - 1) % M.every == 0:
            t0 = monotonic_ns()
            status = perceive(Q, M, St, X, S, k)
            if status != CONTINUE:
                return status
            t1 = monotonic_ns()
            geo, build = _panel_commands(F, T, P, St, X, S)
            t2 = monotonic_ns()
            c = S.cur[CALLS]
            _clear_row(B, c)
            B.stats[c, 1], B.stats[c, 2] = geo, build
            status = _commit(Q, St, X, S, B, D, t0, t1, t2, -1)
            if status != CONTINUE:
                return status
        status = _rest(F, T, Ww, Cw, Q, M, St, X, S, B, D)
        if status != CONTINUE:
            return status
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
    M: Model,
    St: State,
    X: Scratch,
    S: Seen,
    B: Block,
    D: Calls,
    k_end: int,
) -> int:
    """Steps of a disturbed compiled ``cbf-distributed`` run up to step k_end; the status.
    SPACE also when a robot has more links than the workspace has rows for (ints[NEED] < 0)."""
    while St.ints[K_DONE] < k_end:
        record(M, St, S)
        k = St.ints[K_DONE] + 1
        if (k - 1) % M.every == 0:
            t0 = monotonic_ns()
            status = perceive(Q, M, St, X, S, k)
            if status != CONTINUE:
                return status
            nv, n = S.cur[N_VIEW], St.ints[N_ACTIVE]
            called = n if M.directed else nv  # each active robot's own call, or the view's
            rows = X.order  # the called view rows (cells' scratch, free until the measure)
            for i in range(called):
                rows[i] = S.mine[i] if M.directed else i
            width = _width(S, rows, called)
            if C.sides + 2 + width > L.cap:
                St.ints[NEED] = -width
                return SPACE
            t1 = monotonic_ns()
            npos, lower = np.empty((width, 2)), np.empty(width, dtype=np.bool_)
            c = S.cur[CALLS]
            _clear_row(B, c)
            top = 0.0
            for i in range(called):
                a = rows[i]
                kk = _gather(S, a, npos, lower)
                S.out[a, 0], S.out[a, 1], slack = cbf_kernel.robot(
                    F, T, C, L, W, I, sense, base, S.own[a, 0], S.own[a, 1], S.vm[a], npos, kk,
                    X.stats[i],
                )  # fmt: skip
                for q in range(B.stats.shape[1]):
                    B.stats[c, q] += X.stats[i, q]
                top = max(top, slack)
                B.robot_ns[c, i] = X.stats[i, 0]
            B.slack[c] = top
            t2 = monotonic_ns()
            status = _commit(Q, St, X, S, B, D, t0, t1, t2, -1 if M.directed else nv)
            if status != CONTINUE:
                return status
        status = _rest(F, T, Ww, Cw, Q, M, St, X, S, B, D)
        if status != CONTINUE:
            return status
    return BLOCK_END
