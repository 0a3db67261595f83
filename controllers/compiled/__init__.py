"""Compiled kernels (numba): ``impl="compiled"`` of ``apf``, ``apf-panel``, ``cbf-distributed``
and ``cbf-central``.

>>> ctrl = controllers.create("apf", tube=tube, r_s=0.4, r_a=0.8, impl="compiled")

The python implementations stay the default and the reference. The compiled ones run
the same algorithms with no Python between robots (METHODS.md 4.1, 4.4 and the compiled
section of METHODS.md 5): the foot point (``geometry``, the operations of
``Tube.project_one``), the APF velocity (``apf_kernel``), the CBF rows of one robot and
its QP solve by DAQP's own C routine (``cbf_kernel``, ``native``), the centralized QP's
decomposed call (``central_kernel``: rows, components and the dense components' DAQP
solves; the larger components through the sparse solver from Python). A compiled call needs
a tube with ``tables()`` (``controllers.CompiledTubeLike``: a ``tube.Tube``; its tables
are compiled), and cbf-distributed needs DAQP as its solver and recovery solver.

numba is imported only when a compiled controller is built: the python path does not
pay its import. Kernels are cached on disk (``cache=True``; numba's ``__pycache__``
next to the sources, or ``NUMBA_CACHE_DIR``). Importing this package does nothing else:
the check of that cache (:func:`check_cache`, ``controllers.compiled.cache``: the cache
beside the sources is dropped when any source of this package changed, since numba
alone would keep a kernel whose callee in another file changed) is an explicit step,
run once per process before the first kernel loads. :func:`warm_up` compiles or loads
every kernel and says how long that took (``python -m controllers.compiled`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.base import ControllerError
from controllers.compiled.cache import check_cache, drop_stale_cache
from controllers.defaults import IMPLS

__all__ = [
    "COMPILED",
    "IMPLS",
    "KERNEL_GROUPS",
    "PYTHON",
    "RobotTimes",
    "check_cache",
    "check_impl",
    "drop_stale_cache",
    "warm_up",
]

PYTHON, COMPILED = IMPLS


def check_impl(controller: str, impl: Any, supported: tuple[str, ...]) -> str:
    """``impl`` if ``controller`` has it; else a one-line error listing what it has."""
    if impl not in supported:
        raise ControllerError(
            f"{controller}: impl must be one of {', '.join(supported)}, got {impl!r}"
        )
    if impl == COMPILED:
        try:
            import numba  # noqa: F401
        except ImportError as exc:
            raise ControllerError(
                f"{controller}: impl=compiled needs numba (pip install numba)"
            ) from exc
    return str(impl)


def _i64(m: int) -> NDArray[np.int64]:
    return np.zeros(m, dtype=np.int64)


@dataclass
class RobotTimes:
    """Per-robot figures of the distributed calls at one state, timed inside compiled code.

    total_ns, geometry_ns, build_ns, solve_ns: each robot's call and its split [ns]
    (solve_ns: the solver's own clock, as ``CallInfo.solve_ns``); iterations, infeasible,
    failed, free: as in ``CallInfo``; setup: the solver set a workspace up (every cold DAQP
    call).
    """

    total_ns: NDArray[np.int64]
    geometry_ns: NDArray[np.int64]
    build_ns: NDArray[np.int64]
    solve_ns: NDArray[np.int64] = field(default_factory=lambda: _i64(0))
    iterations: NDArray[np.int64] = field(default_factory=lambda: _i64(0))
    infeasible: NDArray[np.int64] = field(default_factory=lambda: _i64(0))
    failed: NDArray[np.int64] = field(default_factory=lambda: _i64(0))
    setup: bool = False
    free: NDArray[np.int64] = field(default_factory=lambda: _i64(0))  # took x0, no solve

    def __post_init__(self) -> None:
        m = len(self.total_ns)
        for name in ("solve_ns", "iterations", "infeasible", "failed", "free"):
            if len(getattr(self, name)) == 0:
                setattr(self, name, _i64(m))


KERNEL_GROUPS: tuple[str, ...] = (
    "apf",
    "apf-panel",
    "cbf-distributed",
    "cbf-central",
    "3d",
)  # warm_up's parts


def warm_up(closed_loop: bool = True, only: tuple[str, ...] = KERNEL_GROUPS) -> dict[str, float]:
    """Compile (or load from the cache) every kernel on a small case; seconds per controller.

    Its first step is :func:`check_cache` (which the kernels' tables would run anyway).
    closed_loop: also the compiled closed loop's kernels (METHODS.md 3.3); only: the
    groups of :data:`KERNEL_GROUPS` to compile (the set-up runs two processes on disjoint
    groups side by side, METHODS.md 4.6). The 3-D kernels (a three-dimensional tube's apf
    and cbf-distributed, group ``3d``) come last."""
    import time

    import controllers
    from controllers.compiled import closed_loop as loop
    from controllers.compiled import disturbed_loop
    from controllers.neighbours import find_neighbours
    from tube import presets

    unknown = sorted(set(only) - set(KERNEL_GROUPS))
    if unknown:
        raise ControllerError(
            f"unknown kernel group {unknown[0]!r}: the groups are {', '.join(KERNEL_GROUPS)}"
        )
    tube = presets.get("paper-sine")
    s, lam = np.meshgrid(np.linspace(1.0, 4.0, 4), np.linspace(-1.0, 1.0, 3))
    p = tube.point_at(s.ravel(), lam.ravel())
    v = np.ones(len(p))
    check_cache()
    out: dict[str, float] = {}
    for name in ("apf", "apf-panel", "cbf-distributed"):
        if name not in only:
            continue
        t0 = time.perf_counter()
        ctrl = controllers.create(name, tube=tube, r_s=0.4, r_a=0.8, impl=COMPILED)
        nb = find_neighbours(p, ctrl.sense_radius)
        ctrl.velocities(p, v, nb)
        ctrl.velocity_one(p[0], v[0], p[nb.of(0)])
        compiled = getattr(ctrl, "compiled", None)
        timed = getattr(compiled, "timed_distributed", None)  # apf-panel is not timed
        if timed is not None:
            timed(p, v, nb)
        if closed_loop:
            loop.warm_up(ctrl, p, v)  # the compiled closed loop (METHODS.md 3.3)
            disturbed_loop.warm_up(ctrl, p, v)  # its robot and sensing models (3.1)
        out[name] = time.perf_counter() - t0
    if "cbf-central" in only:  # its decomposed call (the dense solves compile with it)
        t0 = time.perf_counter()
        ctrl = controllers.create("cbf-central", tube=tube, r_s=0.4, r_a=0.8, impl=COMPILED)
        ctrl.velocities(p, 3.0 * v, find_neighbours(p, ctrl.sense_radius))
        if closed_loop:  # its compiled closed loop (METHODS.md 3.3)
            from controllers.compiled import central_disturbed, central_loop

            central_loop.warm_up(ctrl, p, 3.0 * v)
            central_disturbed.warm_up(ctrl, p, 3.0 * v)  # its robot and sensing models
        out["cbf-central"] = time.perf_counter() - t0
    if "3d" in only:
        out.update(_warm_up_3d(s.ravel(), lam.ravel(), v, closed_loop))
    return out


def _warm_up_3d(
    s: NDArray[np.float64], lam: NDArray[np.float64], v: Any, closed_loop: bool = True
) -> dict[str, float]:
    """:func:`warm_up`'s step for the 3-D kernels (``geometry3d``, ``apf3d_kernel``,
    ``cbf3d_kernel``, ``central_kernel.decomposed3d``, and the closed loop's ``blocks3d``)
    on helix-3d; seconds per controller ("apf 3d", ...)."""
    import time

    import controllers
    from controllers.compiled import closed_loop as loop
    from controllers.neighbours import find_neighbours
    from tube import presets3d

    tube: Any = presets3d.get("helix-3d")  # a Tube3D: the controllers take it (METHODS.md 2.10)
    p = tube.point_at(s, np.column_stack((lam, 0.5 * lam)))
    out: dict[str, float] = {}
    for name in ("apf", "cbf-distributed"):
        t0 = time.perf_counter()
        ctrl: Any = controllers.create(name, tube=tube, r_s=0.4, r_a=0.8, impl=COMPILED)
        nb = find_neighbours(p, ctrl.sense_radius)
        ctrl.velocities(p, v, nb)
        ctrl.velocity_one(p[0], v[0], p[nb.of(0)])
        ctrl.compiled.timed_distributed(p, v, nb)
        if closed_loop:
            loop.warm_up(ctrl, p, v)  # the compiled closed loop on a 3-D tube
        out[f"{name} 3d"] = time.perf_counter() - t0
    t0 = time.perf_counter()  # the decomposed 3-D cbf-central (its dense solves compile with it)
    ctrl = controllers.create("cbf-central", tube=tube, r_s=0.4, r_a=0.8, impl=COMPILED)
    ctrl.velocities(p, 3.0 * v, find_neighbours(p, ctrl.sense_radius))
    if closed_loop:
        from controllers.compiled import central_loop

        central_loop.warm_up(ctrl, p, 3.0 * v)
    out["cbf-central 3d"] = time.perf_counter() - t0
    return out
