"""What the controller perceives, in compiled code (METHODS.md 3.1 and 3.3): the
disturbed closed loop's view of the swarm, ``bench.sim.sensing.Perception`` step for step.

At a control step k (a call on what is perceived at time (k - 1) dt), :func:`perceive`
takes the true state recorded at j = max(k - 1 - m, 0) from the ring of the last
m + 1 = tau_d / dt + 1 true states (:func:`record` writes it), the robots in view being
those not removed by step j (an arrived robot stays visible until its removal is
perceived), then:

- noise: sigma times one pair of normals per robot id (2 M values a call, drawn for every
  id, the view's rows picked), added to every robot's delayed position (``shared``; under
  ``per-observer`` noise this is each observer's own-position error);
- neighbours: the cell list (``cells.neighbours``: the sets and CSR order of
  ``controllers.find_neighbours``) of the perceived positions within R; under
  ``per-observer`` noise the candidates within R + 12 sigma of the delayed true
  positions, each candidate link i -> j then perceived at its own q_ij (a pair of
  normals per link in CSR order, as ``Perception._links`` draws them) and kept when
  |q_i - q_ij| <= R;
- dropouts: one uniform per directed link in CSR order, the link kept when it is >= p.

The random streams are the python loop's: numpy's generators (``default_rng(SeedSequence(
seed, spawn_key=(k,)))``) drawn in Python into buffers (``Seen.noise``, ``Seen.drops``)
that the kernel reads in order behind a cursor. A draw of n values in one call equals
the same values drawn in several (tested), so the values each call reads are the ones the
python loop draws. When a buffer holds too few for a call, :func:`perceive` returns
``RANDOM`` before it uses any (the cursors move only when the call is kept); Python then
draws more and the step starts again.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controllers.compiled.cells import neighbours
from controllers.compiled.loop import (
    CONTINUE,
    K_DONE,
    N_ACTIVE,
    NEED,
    SPACE,
    Scratch,
    Settings,
    State,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

RANDOM = 6  # a status beside ``loop``'s: a random buffer is too short (Seen.cur[NEED_*])
# Seen.cur: the noise and dropout cursors, their values after the call being built, the
# call rows of the block, the last step recorded into the ring, the robots in view, and
# the values a too-short buffer needed
NOISE, DROPS, NOISE_NEXT, DROPS_NEXT, CALLS, RECORDED, N_VIEW, NEED_NOISE, NEED_DROPS = range(9)
CURSORS = 9


class Model(NamedTuple):
    """The robot and sensing model's constants: T_c / dt, tau_d / dt, sigma [m],
    per-observer noise, the dropout probability, a directed view (per-observer noise or
    dropouts: each robot's own call), the per-observer candidate radius [m], a lagged
    actuator (not instant), a velocity state, tau [s] and a_max [m/s^2]."""

    every: int
    delay: int
    sigma: float
    observer_noise: bool
    dropout: float
    directed: bool
    reach: float
    lag: bool
    has_velocity: bool
    tau: float
    a_max: float


class Seen(NamedTuple):
    """The disturbed loop's state and scratch: the ring (m + 1, M, 2) of true positions, each
    robot's removal step (-1: none), velocity state and held command (M, 2) by id, the
    random buffers and ``cur`` (``CURSORS``); the view (M rows): ids, perceived own
    positions, delayed true positions, v_m, the commands of its robots, and each active
    robot's row in it (``mine``); the links in CSR (ptr (M + 1,), to, their perceived
    positions (capacity rows, as ``Scratch.indices``))."""

    ring: FloatArray
    removed: IntArray
    vel: FloatArray
    cmd: FloatArray
    noise: FloatArray
    drops: FloatArray
    cur: IntArray
    ids: IntArray
    own: FloatArray
    true: FloatArray
    vm: FloatArray
    out: FloatArray
    mine: IntArray
    ptr: IntArray
    to: IntArray
    lpos: FloatArray


@njit(cache=True, inline="always")
def record(M: Model, St: State, S: Seen) -> None:
    """The true state after the last step done into the ring, and its removals (the python
    loop's ``Perception.record``); once per step."""
    k = St.ints[K_DONE]
    if S.cur[RECORDED] >= k:
        return
    slot = k % (M.delay + 1)
    for r in range(len(St.p)):
        S.ring[slot, r, 0], S.ring[slot, r, 1] = St.p[r, 0], St.p[r, 1]
        gone = not (math.isnan(St.arrival[r]) and math.isnan(St.left[r]))
        if S.removed[r] < 0 and gone:
            S.removed[r] = k
    S.cur[RECORDED] = k


@njit(cache=True, inline="always")
def _short(S: Seen, which: int, need: int) -> int:
    S.cur[which] = need
    return RANDOM


@njit(cache=True)
def perceive(Q: Settings, M: Model, St: State, X: Scratch, S: Seen, k: int) -> int:
    """The view of the call at step k and its links (module docstring): CONTINUE, SPACE
    (the neighbour list, ints[NEED]) or RANDOM (a buffer, cur[NEED_NOISE] or
    cur[NEED_DROPS]); the cursors' next values in cur[NOISE_NEXT], cur[DROPS_NEXT]."""
    m = len(St.p)
    j = max(k - 1 - M.delay, 0)
    slot = j % (M.delay + 1)
    nv = 0
    for r in range(m):
        if S.removed[r] < 0 or S.removed[r] > j:
            S.ids[nv] = r
            nv += 1
    nc, dc = S.cur[NOISE], S.cur[DROPS]
    noisy = M.sigma > 0.0
    if noisy and nc + 2 * m > len(S.noise):
        return _short(S, NEED_NOISE, 2 * m)
    for a in range(nv):
        r = S.ids[a]
        x, y = S.ring[slot, r, 0], S.ring[slot, r, 1]
        S.true[a, 0], S.true[a, 1] = x, y
        if noisy:  # p + sigma e, e the normals of id r
            x = x + M.sigma * S.noise[nc + 2 * r]
            y = y + M.sigma * S.noise[nc + 2 * r + 1]
        S.own[a, 0], S.own[a, 1] = x, y
        S.vm[a] = St.v_max[r]
    if noisy:
        nc += 2 * m
    a = 0
    for i in range(St.ints[N_ACTIVE]):  # the active robots' rows in the view
        while S.ids[a] < St.idx[i]:
            a += 1
        S.mine[i] = a
    base = S.true if M.observer_noise else S.own
    radius = M.reach if M.observer_noise else Q.radius
    w = neighbours(base, nv, radius, X.start, X.order, X.cell, X.indptr, X.indices)
    if w < 0:
        St.ints[NEED] = -w
        return SPACE
    if M.observer_noise:  # each candidate link perceived at its own q_ij
        if nc + 2 * w > len(S.noise):
            return _short(S, NEED_NOISE, 2 * w)
        kept = 0
        for a in range(nv):
            S.ptr[a] = kept
            for c in range(X.indptr[a], X.indptr[a + 1]):
                b = X.indices[c]
                qx = S.true[b, 0] + M.sigma * S.noise[nc + 2 * c]
                qy = S.true[b, 1] + M.sigma * S.noise[nc + 2 * c + 1]
                if math.hypot(S.own[a, 0] - qx, S.own[a, 1] - qy) <= Q.radius:
                    S.to[kept], S.lpos[kept, 0], S.lpos[kept, 1] = b, qx, qy
                    kept += 1
        S.ptr[nv] = kept
        nc += 2 * w
    else:
        for a in range(nv + 1):
            S.ptr[a] = X.indptr[a]
        for c in range(w):
            b = X.indices[c]
            S.to[c], S.lpos[c, 0], S.lpos[c, 1] = b, S.own[b, 0], S.own[b, 1]
    if M.dropout > 0.0:  # one uniform per directed link, in CSR order
        links = S.ptr[nv]
        if dc + links > len(S.drops):
            return _short(S, NEED_DROPS, links)
        kept = lo = 0
        for a in range(nv):
            hi = S.ptr[a + 1]
            S.ptr[a] = kept
            for c in range(lo, hi):
                if S.drops[dc + c] >= M.dropout:
                    S.to[kept], S.lpos[kept, 0], S.lpos[kept, 1] = (
                        S.to[c],
                        S.lpos[c, 0],
                        S.lpos[c, 1],
                    )
                    kept += 1
            lo = hi
        S.ptr[nv] = kept
        dc += links
    S.cur[NOISE_NEXT], S.cur[DROPS_NEXT], S.cur[N_VIEW] = nc, dc, nv
    return CONTINUE
