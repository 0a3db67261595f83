"""Calibration workloads: the yardstick that makes perf-check figures machine-independent.

A timing figure in nanoseconds says as much about the machine as about the code.
The perf check (METHODS.md section 7) divides each figure by the time of a *fixed*
workload measured in the same process, right next to it, so the result is a
dimensionless ratio that a uniformly faster or slower machine (or a machine
that is busier for a while) leaves unchanged.

Two workloads, because controller code is bound by two different things:

- ``python``: a pure-Python loop over plain floats with ``math`` calls, a
  small helper function call, dict and list operations -- what the per-robot
  (distributed) calls spend their time on: interpreter dispatch, not arithmetic.
- ``numpy``: element-wise math on 1e4 floats (cache-resident, as a swarm's
  arrays are; 1e5 floats mostly measured page faults and memory bandwidth), a
  stretch of operations on 200-element arrays (numpy's per-call dispatch cost,
  which dominates centralized calls at a few hundred robots) and a 64 x 64
  matmul with BLAS pinned to one thread.

Each is timed as the median of short interleaved repeats (:func:`measure`; the perf
check's ``calibration_repeats``; ``time.perf_counter_ns``, garbage collector off),
short so that a repeat the scheduler interrupts on a shared machine is an outlier the
median drops, just as for the timed controller calls. A metric is normalized by the
workload that matches its nature (see :data:`KINDS`): distributed per-robot calls by
``python``; centralized calls, which mix numpy kernels, Python glue, scipy.sparse
builds and a C solver, by ``mixed`` = the geometric mean of the two, so neither a
faster interpreter nor a faster BLAS alone moves the figure by more than the square
root of its gain.
"""

from __future__ import annotations

import gc
import math
import statistics
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

KINDS = ("python", "numpy", "mixed")

_PY_ITERATIONS = 500  # loop iterations: a short workload, as long as a controller call
_NP_LARGE = 10_000  # floats in the vectorized part (80 kB arrays: cache-resident, no mmap)
_NP_SMALL = 200  # floats in the dispatch-bound part (a centralized call at M = 200)
_NP_SMALL_OPS = 20  # repetitions of the small-array block
_NP_MATMUL = 64  # matrix size of the BLAS part
REPEATS = 15  # short runs of each workload per calibration (their median is the figure)


# -- the workloads ------------------------------------------------------------
def _pair_term(dx: float, dy: float, r: float) -> tuple[float, float]:
    d = math.hypot(dx, dy)
    g = (d - r) / (d * d + 1e-9)
    return g * dx, g * dy


def python_workload(iterations: int = _PY_ITERATIONS) -> float:
    """A fixed pure-Python loop: float arithmetic, ``math``, calls, dict and list ops."""
    acc_x = acc_y = 0.0
    x, y = 0.3, -0.7
    table: dict[int, float] = {}
    recent: list[float] = []
    for i in range(iterations):
        x = 0.999 * x + 0.001 * math.cos(i * 0.01)
        y = 0.999 * y + 0.001 * math.sin(i * 0.01)
        gx, gy = _pair_term(x - 0.1, y + 0.2, 0.8)
        acc_x += gx
        acc_y += gy
        table[i & 127] = table.get(i & 63, 0.0) * 0.5 + gx
        recent.append(gy)
        if len(recent) > 16:
            acc_y -= max(recent) * 1e-6
            recent.clear()
    return acc_x + acc_y + sum(table.values())


class NumpyWorkload:
    """A fixed numpy workload on seeded data (allocated once, outside the timed call).

    Three parts, as in a centralized controller call: element-wise math over 1e4
    floats into preallocated buffers (no page faults from fresh large arrays), a
    block of operations on 200-element arrays (numpy's per-call dispatch cost), and a
    64 x 64 matrix product (BLAS, pinned to one thread by :func:`measure`).
    """

    def __init__(self) -> None:
        rng = np.random.default_rng(20240521)
        self.a = rng.random(_NP_LARGE)
        self.b = rng.random(_NP_LARGE)
        self.c = np.empty(_NP_LARGE)
        self.s = np.empty(_NP_LARGE)
        self.p = rng.random((_NP_SMALL, 2))
        self.m = rng.random((_NP_MATMUL, _NP_MATMUL)) / _NP_MATMUL

    def __call__(self) -> float:
        a, b, c, s = self.a, self.b, self.c, self.s
        np.multiply(a, a, out=c)
        c += b * b
        np.sqrt(c, out=c)
        np.sin(c, out=s)
        s *= b
        total = float(np.where(s > 0.3, s, 0.0).sum() + np.maximum(a, b).mean())
        total += float(np.cumsum(c)[-1]) * 1e-9
        p = self.p
        for _ in range(_NP_SMALL_OPS):
            d = p - p[::-1]
            r = np.hypot(d[:, 0], d[:, 1])
            g = np.clip(r - 0.5, 0.0, None) / (r + 1e-9)
            total += float((g[:, None] * d).sum())
        mm: NDArray[np.float64] = self.m @ self.m @ self.m
        return total + float(mm.trace())


# -- timing -------------------------------------------------------------------
@dataclass(frozen=True)
class Calibration:
    """Median times of the two workloads [ns], measured in this process."""

    python_ns: float
    numpy_ns: float

    @property
    def mixed_ns(self) -> float:
        """Geometric mean of the two [ns]: the yardstick of mixed numpy/Python/C work."""
        return math.sqrt(self.python_ns * self.numpy_ns)

    def normalizer(self, kind: str) -> float:
        """The yardstick [ns] of a metric of ``kind`` (one of :data:`KINDS`)."""
        if kind == "python":
            return self.python_ns
        if kind == "numpy":
            return self.numpy_ns
        if kind == "mixed":
            return self.mixed_ns
        raise ValueError(f"unknown calibration kind {kind!r}; known: {', '.join(KINDS)}")

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "mixed_ns": self.mixed_ns}


_numpy_workload: NumpyWorkload | None = None


def measure(repeats: int = REPEATS) -> Calibration:
    """Time both workloads: one warm-up each, then ``repeats`` interleaved runs; medians.

    Each run is short (each workload about as long as a controller call), so the median
    over runs ignores the runs that the scheduler interrupted, as the median over
    calls does for the metric. BLAS is pinned to one thread (METHODS.md section 5) and the
    garbage collector is off while timing.
    """
    global _numpy_workload
    if _numpy_workload is None:
        _numpy_workload = NumpyWorkload()
    numpy_workload = _numpy_workload
    from threadpoolctl import threadpool_limits

    py: list[int] = []
    nps: list[int] = []
    with threadpool_limits(limits=1):
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            python_workload()
            numpy_workload()
            for _ in range(max(1, repeats)):
                t0 = time.perf_counter_ns()
                python_workload()
                t1 = time.perf_counter_ns()
                numpy_workload()
                t2 = time.perf_counter_ns()
                py.append(t1 - t0)
                nps.append(t2 - t1)
        finally:
            if gc_was_enabled:
                gc.enable()
    return Calibration(python_ns=statistics.median(py), numpy_ns=statistics.median(nps))


def median_of(calibrations: list[Calibration]) -> Calibration:
    """Element-wise median of several calibrations (what a run reports)."""
    return Calibration(
        python_ns=statistics.median(c.python_ns for c in calibrations),
        numpy_ns=statistics.median(c.numpy_ns for c in calibrations),
    )
