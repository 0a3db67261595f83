"""The acceleration-level calls of ``cbf-central`` and ``cbf-distributed`` (``order=2``,
METHODS.md 4.8): options, the row builders, the calls, the braking fallback.

With ``order=2`` a CBF controller needs the robots' velocities (``needs_velocities``) and
commands accelerations (``command == ACCELERATION``); its QP (``controllers.qp_rows2``) takes
the same solve -> recover -> brake path as the velocity QPs (``controllers.cbf_base``): a first
solve the solver certifies primal infeasible counts as ``infeasible`` (``failed`` for any
other failure), is re-solved with the l1 relaxation, and if that fails too the call's robots
brake: a_i = -v_i / T clipped to length a_max (the velocity stopped within the control
period T where the limit allows, else decelerated at a_max along -v_i).

Python only, plane tubes only, ``pairs`` neighbours or all, no ``decompose`` (each a one-line
ControllerError).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from controllers import defaults
from controllers.barrier2 import tube_curvature, tube_curvature_one
from controllers.base import ACCELERATION, CallInfo, ControllerError
from controllers.qp_rows import CentralBuilder, tube_active
from controllers.qp_rows2 import SPLITS, CentralBuilder2, OneBuilder2, Order2Params

if TYPE_CHECKING:
    from controllers.cbf_base import CBFBase
    from controllers.neighbours import Neighbours

FloatArray = NDArray[np.float64]
ORDERS = (1, 2)


def setup(ctrl: CBFBase) -> None:
    """Read and check ``order`` and the order-2 options of ``ctrl.options``; for order 2,
    declare velocities and accelerations and make the builders (once a_max and the period
    are known: given, or from :func:`bind`)."""
    o = ctrl.options
    order = o["order"]
    if isinstance(order, bool) or order not in ORDERS:
        raise ControllerError(f"{ctrl.name}: order must be 1 or 2, got {order!r}")
    ctrl.order = int(order)
    ctrl.o2 = None
    if ctrl.order == 1:
        given = [k for k in defaults.CBF_ORDER2 if k != "order" and o[k] != defaults.CBF_ORDER2[k]]
        if given:
            raise ControllerError(
                f"{ctrl.name}: {', '.join(given)} apply to order=2 only (the acceleration-level "
                "QP, METHODS.md 4.8)"
            )
        return
    for key in ("k0", "k1", "k_v", "v_close"):
        o[key] = _positive(ctrl.name, key, o[key])
    if o["k1"] ** 2 < 4.0 * o["k0"]:
        raise ControllerError(
            f"{ctrl.name}: order=2 needs real gains alpha_1, alpha_2 > 0 with k1 = alpha_1 + "
            f"alpha_2 and k0 = alpha_1 alpha_2, so k1^2 >= 4 k0; got k1 = {o['k1']:g}, "
            f"k0 = {o['k0']:g}"
        )
    for key in ("a_max", "period"):
        if o[key] is not None:
            o[key] = _positive(ctrl.name, key, o[key])
    central = issubclass(ctrl.builder_class, CentralBuilder)
    if central and o["split"] is not None:
        raise ControllerError(f"{ctrl.name}: split applies to the distributed pair rows only")
    if not central:
        o["split"] = defaults.ORDER2_SPLIT if o["split"] is None else o["split"]
        if o["split"] not in SPLITS:
            raise ControllerError(
                f"{ctrl.name}: split must be one of {', '.join(SPLITS)}, got {o['split']!r}"
            )
    if ctrl.dim != 2:
        raise ControllerError(f"{ctrl.name}: order=2 is not yet available in 3D")
    if not (hasattr(ctrl.tube, "width") and hasattr(ctrl.tube, "curve")):
        raise ControllerError(
            f"{ctrl.name}: order=2 needs a tube.Tube (its width profile and curvature give "
            "Hess d_t, METHODS.md 4.8)"
        )
    if getattr(ctrl, "impl", "python") != "python":
        raise ControllerError(f"{ctrl.name}: order=2 runs impl=python only")
    if o.get("decompose"):
        raise ControllerError(f"{ctrl.name}: order=2 does not take decompose=true")
    if o.get("pairs", "neighbours") == "certified":
        raise ControllerError(
            f"{ctrl.name}: pairs=certified is the velocity QP's R* bound; order=2 takes "
            "pairs=neighbours or all"
        )
    ctrl.needs_velocities = True
    ctrl.command = ACCELERATION


def alpha_1(ctrl: CBFBase) -> float:
    """The smaller of alpha_1, alpha_2 (the roots of x^2 - k1 x + k0) [1/s]."""
    k0, k1 = ctrl.options["k0"], ctrl.options["k1"]
    return 0.5 * (k1 - math.sqrt(max(k1 * k1 - 4.0 * k0, 0.0)))


def sense_radius(ctrl: CBFBase) -> float:
    """The order-2 neighbour radius R [m]: a pair that comes within R at the closing speed
    ``v_close`` W still has psi_1 = h_dot + alpha_1 h >= 0 (the first condition of the
    high-order CBF, which its second keeps), alpha_1 (R^2 - 4 r_s^2) >= 2 R W:
    R = W / alpha_1 + sqrt((W / alpha_1)^2 + 4 r_s^2), r_s that of the barriers."""
    ratio = ctrl.options["v_close"] / alpha_1(ctrl)
    return ratio + math.sqrt(ratio * ratio + 4.0 * ctrl.rows.r_s**2)


def bind(ctrl: CBFBase, a_max: float, period_s: float) -> None:
    """The robot's a_max [m/s^2] and control period [s] where the options left them unset."""
    if ctrl.order != 2:
        return
    o = ctrl.options
    o["a_max"] = o["a_max"] if o["a_max"] is not None else float(a_max)
    o["period"] = o["period"] if o["period"] is not None else float(period_s)
    ctrl.o2 = None  # the builders are made anew at the next call


def _make_builders(ctrl: CBFBase) -> None:
    """The order-2 builders of ``ctrl.rows`` and the order-2 options (made at the first call,
    so that the order-1 builders the constructors copy stay what they were)."""
    o = ctrl.options
    ctrl.o2 = Order2Params(
        k0=o["k0"],
        k1=o["k1"],
        k_v=o["k_v"],
        a_max=o["a_max"],
        period=o["period"],
        split=o["split"] or "half",
    )
    builder = CentralBuilder2 if issubclass(ctrl.builder_class, CentralBuilder) else OneBuilder2
    ctrl.builder = builder(ctrl.rows, ctrl.o2)
    ctrl.recovery_builder = builder(ctrl.rows.with_relax("l1"), ctrl.o2)


def params(ctrl: CBFBase) -> Order2Params:
    """The order-2 numbers (the builders made at the first call); ControllerError while
    a_max or the period is unknown."""
    if ctrl.o2 is not None:
        return ctrl.o2
    if ctrl.options["a_max"] is None or ctrl.options["period"] is None:
        raise ControllerError(
            f"{ctrl.name}: order=2 needs a_max and period: run it on --robot-model acceleration "
            "(the runner tells it both) or give a_max= [m/s^2] and period= [s]"
        )
    _make_builders(ctrl)
    assert ctrl.o2 is not None
    return ctrl.o2


def describe(ctrl: CBFBase) -> dict[str, Any]:
    """The order-2 entries of ``describe()`` (none at order 1, so its rows stay as they were)."""
    if ctrl.order != 2:
        return {}
    o = ctrl.options
    return {
        "order": 2,
        "k0": o["k0"],
        "k1": o["k1"],
        "k_v": o["k_v"],
        "v_close": o["v_close"],
        **({"split": o["split"]} if not issubclass(ctrl.builder_class, CentralBuilder) else {}),
        "a_max": o["a_max"],
        "period": o["period"],
    }


def brake(v: FloatArray, period: float, a_max: float) -> FloatArray:
    """a = -v / T, each row scaled to length a_max where longer [m/s^2] (module docstring)."""
    a = -np.asarray(v, dtype=float) / period
    clip(a, a_max)
    return a


def clip(a: FloatArray, a_max: float) -> int:
    """Scale rows of a (n, 2) down to |a_i| <= a_max in place (solver tolerance: the polygon
    is inscribed in the disc); returns how many."""
    norm = np.hypot(a[:, 0], a[:, 1])
    over = norm > a_max
    if over.any():
        a[over] *= (a_max / norm[over])[:, None]
    return int(over.sum())


def central(
    ctrl: Any, positions: FloatArray, velocities: FloatArray, v_max: FloatArray, nb: Neighbours
) -> FloatArray:
    """``cbf-central``'s order-2 call: accelerations (M, 2) [m/s^2]; fills ``ctrl.last``."""
    o2 = params(ctrl)
    info = CallInfo()
    clock = time.perf_counter_ns
    t0 = clock()
    frame = ctrl.tube.project(positions)
    pairs = ctrl._pairs(positions, v_max, nb)
    curv = np.zeros(len(positions))
    on = np.flatnonzero(tube_active(frame.d_t, ctrl.rows.r_a))
    if on.size:
        f = frame
        curv[on] = tube_curvature(
            ctrl.tube, f.s[on], f.t[on], f.n[on], f.lam[on], f.kappa[on], f.mu[on], velocities[on]
        )
    info.geometry_ns = clock() - t0
    rows = (positions, velocities, v_max, frame.t, frame.d_t, frame.grad_d_t, curv, pairs)
    x = ctrl._solve(rows, info, len(positions))
    ctrl.last = info
    if x is None:
        return brake(velocities, o2.period, o2.a_max)
    qp = ctrl.qp
    a = qp.velocities(x).copy()
    if qp.relax != "none":
        info.max_slack = max(float(qp.slack(x).max(initial=0.0)), 0.0)
    info.extra["clipped"] = clip(a, o2.a_max)
    info.extra["rows"] = len(qp.h)
    return a


def one(
    ctrl: Any,
    position: FloatArray,
    velocity: FloatArray,
    v_max: float,
    neighbour_positions: FloatArray,
    neighbour_velocities: FloatArray,
) -> FloatArray:
    """``cbf-distributed``'s order-2 call for one robot: its acceleration (2,) [m/s^2] from
    its own state, its neighbours' positions and velocities and the tube; fills ``ctrl.last``."""
    o2 = params(ctrl)
    info = CallInfo()
    t0 = time.perf_counter_ns()
    fp = ctrl.tube.project_one(float(position[0]), float(position[1]))
    vx, vy = float(velocity[0]), float(velocity[1])
    curv = tube_curvature_one(ctrl.tube, fp, vx, vy) if fp.d_t < ctrl.rows.r_a else 0.0
    info.geometry_ns = time.perf_counter_ns() - t0
    rows = (position, velocity, fp, v_max, neighbour_positions, neighbour_velocities, curv)
    x = ctrl._solve_one(rows, info)
    ctrl.last = info
    if x is None:
        return brake(np.array([[vx, vy]]), o2.period, o2.a_max)[0]
    ax, ay, *slack = x.tolist()
    if slack:
        info.max_slack = max(slack[0], 0.0)
    norm = math.hypot(ax, ay)
    if norm > o2.a_max:  # solver tolerance only: see clip
        ax, ay = ax * o2.a_max / norm, ay * o2.a_max / norm
    return np.array((ax, ay))


def distributed(
    ctrl: Any, positions: FloatArray, velocities: FloatArray, v_max: FloatArray, nb: Neighbours
) -> FloatArray:
    """Each robot's own :func:`one` in turn; ``ctrl.last`` sums them, ``extra["robot_ns"]``
    has each call's wall time [ns] and ``extra["robot_recovery"]`` whether it ran the
    recovery path (its first solve infeasible or failed: the re-solve, or the brake)."""
    m = len(positions)
    out = np.empty((m, 2))
    total = CallInfo()
    robot_ns = np.empty(m, dtype=np.int64)
    recovery = np.zeros(m, dtype=bool)
    clock = time.perf_counter_ns
    for i in range(m):
        near = nb.of(i)
        t0 = clock()
        out[i] = one(
            ctrl, positions[i], velocities[i], float(v_max[i]), positions[near], velocities[near]
        )
        robot_ns[i] = clock() - t0
        recovery[i] = ctrl.last.infeasible + ctrl.last.failed > 0
        total.add(ctrl.last)
    total.extra["robot_ns"] = robot_ns
    total.extra["robot_recovery"] = recovery
    ctrl.last = total
    return out


def _positive(name: str, key: str, value: Any) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value)) and float(value) > 0):
        raise ControllerError(f"{name}: {key} must be a positive number, got {value!r}")
    return float(value)
