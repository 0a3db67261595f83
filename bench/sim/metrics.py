"""Safety metrics of a closed-loop run (METHODS.md section 3): per step and per run.

Per step, over the robots in the tube at that time (``active``; a robot that
crosses the finishing line at a step is counted in that step's row and removed
after it, so row k > 0 describes the robots commanded at step k):

- ``min_pair_distance_m``: the smallest distance between two robots: for at most
  ``PAIR_BRUTE_MAX`` robots from all pairs, else from a KD-tree: the nearest
  neighbours of ``PAIR_PROBES`` robots bound it from above (any pair's distance does),
  and the pairs within that bound (``cKDTree.query_pairs``, O(M log M + pairs)) hold
  the minimum; sqrt(dx^2 + dy^2) either way, bit for bit the KD-tree's own distance.
  NaN when fewer than two robots are in the tube. Coincident robots give 0.
- ``min_boundary_distance_m``: the smallest true Euclidean distance of a robot to
  the tube walls (``Tube.boundary_distance``; negative outside the tube), seeded by
  the step's ``Tube.project`` frame when the runner has one; a compiled controller's
  run uses the compiled twin of that search (``controllers.compiled.walls``, within
  1e-9 m: the last bits of Newton's converged iterate).

A step is a *violation* when a pair is closer than 2 r_s - ``PAIR_TOL_M`` or a
robot is nearer the walls than r_s - ``BOUNDARY_TOL_M`` (Assumption 3 and the
tube-keeping goal; CBF controllers ride exactly on the limit, hence the
tolerance). Its *penetration* is max(2 r_s - pair distance, r_s - boundary
distance) [m].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    from tube import Tube, Tube3D

PAIR_TOL_M = 1e-6  # METHODS.md 3: a pair closer than 2 r_s - 1e-6 is a violation
BOUNDARY_TOL_M = 1e-6  # METHODS.md 3: a robot nearer the walls than r_s - 1e-6 is a violation

STEP_COLUMNS = ("time_s", "active", "min_pair_distance_m", "min_boundary_distance_m")
PAIR_BRUTE_MAX = 64  # up to this many points, all pairs beat building a KD-tree
PAIR_PROBES = 128  # robots whose nearest neighbours bound the minimum from above


def row_norms(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """|v_i| of the rows of (M, 2) or (M, 3) vectors: ``np.hypot`` in 2-D (as ever), the
    square root of the summed squares in 3-D."""
    if v.shape[1] == 2:
        return np.hypot(v[:, 0], v[:, 1])
    return np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])


def min_pair_distance(points: NDArray[np.float64]) -> float:
    """Smallest distance between two of the points [m], (M, 2) or (M, 3); NaN for fewer
    than two points."""
    if len(points) < 2:
        return float("nan")
    if len(points) <= PAIR_BRUTE_MAX:
        dx = points[:, 0, None] - points[None, :, 0]
        dy = points[:, 1, None] - points[None, :, 1]
        d2 = dx * dx + dy * dy
        if points.shape[1] == 3:
            dz = points[:, 2, None] - points[None, :, 2]
            d2 = d2 + dz * dz
        np.fill_diagonal(d2, np.inf)
        return float(np.sqrt(d2.min()))
    tree = cKDTree(points)
    probe = points[:: max(1, len(points) // PAIR_PROBES)]
    bound = float(tree.query(probe, k=2)[0][:, 1].min())  # >= the minimum: a pair's distance
    pairs = tree.query_pairs(bound * (1.0 + 1e-9), output_type="ndarray")
    if not len(pairs):  # pragma: no cover - the probe's own pair lies within the bound
        return float(tree.query(points, k=2)[0][:, 1].min())
    d = points[pairs[:, 0]] - points[pairs[:, 1]]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    if points.shape[1] == 3:
        d2 = d2 + d[:, 2] * d[:, 2]
    return float(np.sqrt(np.min(d2)))


# (points (M, 2), their frame) -> true wall distances (M,) [m]: Tube.boundary_distance with
# the frame, or its compiled twin (controllers.compiled.walls, within 1e-9 m of it).
WallDistance = Callable[[NDArray[np.float64], Any], NDArray[np.float64]]


def min_boundary_distance(
    tube: Tube | Tube3D,
    points: NDArray[np.float64],
    frame: Any = None,
    distance: WallDistance | None = None,
) -> float:
    """Smallest true distance of the points to the tube walls [m]; NaN for no points.

    frame: ``tube.project(points)``, if at hand (``Tube.boundary_distance``); distance:
    the wall distance of points with their frame (``frame`` is then required).
    """
    if len(points) == 0:
        return float("nan")
    if distance is not None and frame is not None:
        return float(np.min(distance(points, frame)))
    return float(np.min(tube.boundary_distance(points, frame=frame)))


def penetration(
    pair_m: NDArray[np.float64], boundary_m: NDArray[np.float64], r_s: float
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Violation flag and penetration depth [m] of each step (NaN distances never violate)."""
    pair_pen = np.where(np.isnan(pair_m), -np.inf, 2.0 * r_s - pair_m)
    bound_pen = np.where(np.isnan(boundary_m), -np.inf, r_s - boundary_m)
    violated = (pair_pen > PAIR_TOL_M) | (bound_pen > BOUNDARY_TOL_M)
    depth = np.where(violated, np.maximum(pair_pen, bound_pen), 0.0)
    return violated, depth


def _nanmin(values: NDArray[np.float64]) -> float:
    finite = values[~np.isnan(values)]
    return float(finite.min()) if finite.size else float("nan")


@dataclass
class StepLog:
    """Per-step rows, appended by the runner: one row per recorded state (t = 0 first)."""

    time_s: list[float]
    active: list[int]
    min_pair_distance_m: list[float]
    min_boundary_distance_m: list[float]

    @classmethod
    def empty(cls) -> StepLog:
        return cls([], [], [], [])

    def record(
        self,
        time_s: float,
        tube: Tube | Tube3D,
        points: NDArray[np.float64],
        frame: Any = None,
        distance: WallDistance | None = None,
    ) -> None:
        """Append the row of the state ``points`` (the robots in the tube) at ``time_s``;
        frame: ``tube.project(points)``, if at hand; distance: see ``min_boundary_distance``."""
        self.time_s.append(time_s)
        self.active.append(len(points))
        self.min_pair_distance_m.append(min_pair_distance(points))
        self.min_boundary_distance_m.append(min_boundary_distance(tube, points, frame, distance))

    def arrays(self) -> dict[str, NDArray[np.generic]]:
        """The rows as arrays, one per :data:`STEP_COLUMNS` entry (``active`` int64)."""
        return {
            c: np.asarray(getattr(self, c), dtype=np.int64 if c == "active" else float)
            for c in STEP_COLUMNS
        }


def safety_summary(
    pair_m: NDArray[np.float64], boundary_m: NDArray[np.float64], r_s: float
) -> dict[str, float | int]:
    """Per-run safety figures from the per-step minima.

    Margins are distance minus limit (positive = safe): pair margin
    min pair distance - 2 r_s, boundary margin min boundary distance - r_s [m].
    """
    violated, depth = penetration(pair_m, boundary_m, r_s)
    pair_min = _nanmin(pair_m)
    bound_min = _nanmin(boundary_m)
    return {
        "min_pair_distance_m": pair_min,
        "min_boundary_distance_m": bound_min,
        "min_pair_margin_m": pair_min - 2.0 * r_s,
        "min_boundary_margin_m": bound_min - r_s,
        "violation_steps": int(violated.sum()),
        "max_penetration_m": float(depth.max()) if depth.size else 0.0,
    }


def arrival_summary(arrival_s: NDArray[np.float64], duration_s: float) -> dict[str, float | int]:
    """Arrival figures [s] and throughput [robots/s].

    ``throughput_robots_per_s`` = arrived robots / duration of the run, from t = 0 to
    the end of the run (the last arrival when every robot arrives, else the time the
    run stopped at timeout or stall). It is defined for any number of arrivals and
    never rewards a run that leaves robots behind. NaN when the run has no duration.
    """
    done = arrival_s[~np.isnan(arrival_s)]
    arrived = int(done.size)
    return {
        "arrived": arrived,
        "first_arrival_s": float(done.min()) if arrived else float("nan"),
        "last_arrival_s": float(done.max()) if arrived else float("nan"),
        "mean_arrival_s": float(done.mean()) if arrived else float("nan"),
        "duration_s": float(duration_s),
        "throughput_robots_per_s": arrived / duration_s if duration_s > 0 else float("nan"),
    }


def median_us(ns: NDArray[Any]) -> float:
    """Median of nanosecond timings in microseconds; NaN for none."""
    return float(np.median(ns)) / 1e3 if len(ns) else float("nan")


class MotionLog:
    """Path length, speed, chatter and progress of the commanded velocities, per step.

    Over the robot-steps where robot i was commanded at both t - dt and t (METHODS.md 3):
    chatter rate = mean |v_i(t) - v_i(t - dt)| / dt [m/s^2], reversal share = the share
    with v_i(t) . v_i(t - dt) < 0 (more than 90 deg between consecutive commands; a zero
    velocity reverses nothing). Progress speed = arc length gained along the tube per
    robot-second (mean ds/dt over robot-steps, s of the foot point) [m/s].
    """

    def __init__(self, robots: int, dim: int = 2) -> None:
        self.path_m = np.zeros(robots)
        self._prev = np.full((robots, dim), np.nan)
        self._s = np.full(robots, np.nan)  # arc length at each robot's last recorded state
        self._speed = [0.0, 0]  # sum |v|, robot-steps
        self._change = [0.0, 0, 0]  # sum |dv| / dt, reversals, robot-steps with a previous v
        self._progress = [0.0, 0.0]  # arc length gained [m], robot-time [s]

    def record(self, idx: NDArray[np.intp], v: NDArray[np.float64], dt: float) -> None:
        """Add the velocities ``v`` [m/s] commanded to robots ``idx`` for one step of ``dt`` [s]."""
        speed = row_norms(v)
        self.path_m[idx] += speed * dt
        self._speed[0] += float(speed.sum())
        self._speed[1] += len(idx)
        prev = self._prev[idx]
        seen = ~np.isnan(prev[:, 0])
        now, before = v[seen], prev[seen]
        dv = now - before
        self._change[0] += float(row_norms(dv).sum()) / dt
        self._change[1] += int(((now * before).sum(axis=1) < 0.0).sum())
        self._change[2] += int(seen.sum())
        self._prev[idx] = v

    def arc(self, idx: NDArray[np.intp], s: NDArray[np.float64], dt: float) -> None:
        """The arc lengths s [m] (any common offset, e.g. s - L) of robots ``idx`` at a
        recorded state, ``dt`` [s] after the previous one; progress is counted from each
        robot's previous recorded state (the start state is recorded with any dt)."""
        prev = self._s[idx]
        seen = ~np.isnan(prev)
        self._progress[0] += float((s[seen] - prev[seen]).sum())
        self._progress[1] += float(seen.sum()) * dt
        self._s[idx] = s

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The per-robot arrays (path [m], last velocity (M, 2) [m/s], last arc length [m];
        NaN: none yet), for a loop that records outside Python to update in place (the
        compiled loop, METHODS.md 3.3)."""
        return self.path_m, self._prev, self._s

    def sums(self) -> NDArray[np.float64]:
        """The running sums as floats: sum |v|, robot-steps, sum |dv| / dt, reversals,
        robot-steps with a previous v, arc length gained, robot-time (:meth:`set_sums`)."""
        return np.array([*self._speed, *self._change, *self._progress], dtype=float)

    def set_sums(self, sums: NDArray[np.float64]) -> None:
        """The running sums from :meth:`sums`' layout (counts back to integers)."""
        self._speed = [float(sums[0]), int(sums[1])]
        self._change = [float(sums[2]), int(sums[3]), int(sums[4])]
        self._progress = [float(sums[5]), float(sums[6])]

    def summary(self) -> dict[str, float]:
        """``path_length_m`` (mean over all robots), ``mean_speed_mps``, ``chatter_mps2``,
        ``reversal_share``, ``progress_speed_mps``; NaN where no robot-step counts."""
        total, reversals, steps = self._change
        gained, robot_s = self._progress
        return {
            "path_length_m": float(self.path_m.mean()) if self.path_m.size else math.nan,
            "mean_speed_mps": _ratio(self._speed[0], self._speed[1]),
            "chatter_mps2": _ratio(total, steps),
            "reversal_share": _ratio(reversals, steps),
            "progress_speed_mps": _ratio(gained, robot_s),
        }


def _ratio(num: float, den: float) -> float:
    return num / den if den else math.nan


def call_totals(infos: list[Any]) -> dict[str, Any]:
    """Solver diagnostics over a run's ``CallInfo`` list (metrics.json): counts summed,
    max_slack maxed."""
    return {
        "solves": sum(i.solves for i in infos),
        "infeasible": sum(i.infeasible for i in infos),
        "infeasible_pair": sum(i.infeasible_pair for i in infos),
        "failed": sum(i.failed for i in infos),
        "recoveries": sum(i.recoveries for i in infos),
        "brakes": sum(i.brakes for i in infos),
        "max_slack": max((i.max_slack for i in infos), default=0.0),
    }


def recovery_cost(infos: list[Any], call_ns: NDArray[np.int64]) -> dict[str, float]:
    """What the solver's recovery path cost a run (METHODS.md 4.8): ``recovery_time_share``,
    the controller time of the calls that ran it (first solve infeasible or failed, then
    the re-solve or the brake) over all calls' time, and ``recovery_cost_factor``, the
    median time of such a call over the median of the others (NaN without both kinds).

    A call is one solver call: a robot's own call where the CallInfo has them
    (``extra["robot_ns"]``, with ``extra["robot_recovery"]``, the distributed QPs), else
    the whole call (``call_ns``, one per CallInfo). A per-robot call list without the
    flags is all clean when its step ran no recovery; with one it cannot be told apart,
    and both figures are NaN."""
    nan = {"recovery_time_share": math.nan, "recovery_cost_factor": math.nan}
    if not any(i.infeasible + i.failed for i in infos):  # almost every run: no such call
        return {**nan, "recovery_time_share": 0.0} if infos else nan
    times: list[NDArray[np.int64]] = []
    flags: list[NDArray[np.bool_]] = []
    for info, ns in zip(infos, call_ns, strict=False):
        ran = info.infeasible + info.failed > 0
        robot_ns = info.extra.get("robot_ns")
        if robot_ns is None:
            times.append(np.array([ns], dtype=np.int64))
            flags.append(np.array([ran]))
            continue
        recovery = info.extra.get("robot_recovery")
        if recovery is None and ran:
            return nan
        times.append(np.asarray(robot_ns, dtype=np.int64))
        flags.append(np.zeros(len(robot_ns), dtype=bool) if recovery is None else recovery)
    if not times:
        return nan
    t, f = np.concatenate(times).astype(float), np.concatenate(flags)
    total = float(t.sum())
    share = float(t[f].sum()) / total if total > 0 else math.nan
    factor = float(np.median(t[f]) / np.median(t[~f])) if f.any() and (~f).any() else math.nan
    return {"recovery_time_share": share, "recovery_cost_factor": factor}
