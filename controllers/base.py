"""The controller contract every method implements (METHODS.md section 4).

A controller maps the positions of the active robots to velocity commands.
It has up to two calls:

- ``velocities(positions, v_max, neighbours=None)``: all robots at once, the
  *centralized* call; returns an (M, 2) array [m/s].
- ``velocity_one(position, v_max, neighbour_positions)``: one robot from its own
  position, its neighbours' positions and the tube only, the *distributed*
  call; returns a (2,) array [m/s]. It must not use work done for other robots.

A controller that needs the robots' velocities declares it (``needs_velocities``, a
class or instance attribute) and then receives them: ``velocities(..., robot_velocities=V)``
and ``velocity_one(..., velocity=v_i, neighbour_velocities=V_N)``, passed on to its
``_velocities`` / ``_velocity_one`` as the keywords ``robot_velocities`` and ``velocity``,
``neighbour_velocities``. A controller that does not declare it is called as before (the
keywords are not passed on). A controller whose calls return accelerations [m/s^2] instead
of velocities says so in ``command`` (``ACCELERATION``; the order-2 CBF-QPs, METHODS.md
4.8); the runner then integrates them on an acceleration-commanded robot and binds the
robot's limits to it (:meth:`Controller.bind_robot`).

After each call ``last`` holds a :class:`CallInfo` with the split of its time
(geometry, build, solve) and its QP diagnostics, so that timing harnesses and the
runner read the same numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from controllers.defaults import IMPL
from controllers.neighbours import Neighbours, find_neighbours
from controllers.tube_protocol import tube_dim
from tube.points import Wording, as_points

if TYPE_CHECKING:
    from controllers.tube_protocol import TubeLike

CENTRALIZED = "centralized"
DISTRIBUTED = "distributed"
VELOCITY, ACCELERATION = "velocity", "acceleration"  # what a controller's calls command


class ControllerError(ValueError):
    """Bad controller input or parameters; the message names what and where."""


@dataclass
class CallInfo:
    """What one controller call spent and how its solver fared.

    Times are integer nanoseconds from ``time.perf_counter_ns`` except
    ``solve_ns``, which is the solver's own reported time. The caller measures the
    call's total; overhead = total - geometry - build - solve.
    """

    geometry_ns: int = 0  # tube queries (projection, d_t, grad d_t)
    build_ns: int = 0  # rows, matrices, APF terms
    solve_ns: int = 0  # the solver's own reported time (0 for APF)
    iterations: int = 0  # solver iterations (summed over robots for a batch)
    setup: bool = False  # solver workspace set up anew in this call
    solves: int = 0  # QP solves attempted, first and recovery (robots for distributed)
    infeasible: int = 0  # first solves the solver certified primal infeasible
    infeasible_pair: int = 0  # of those, QPs with a pair barrier already negative
    failed: int = 0  # first solves that failed otherwise (iteration limit, inaccurate, NaN)
    recoveries: int = 0  # infeasible or failed solves recovered by the l1 relaxation
    brakes: int = 0  # robots commanded v = 0 after recovery failed too
    free: int = 0  # robots answered by x0 without a solve (cbf-distributed free_check)
    max_slack: float = 0.0  # largest relaxation variable used [m/s-ish units of the row]
    extra: dict[str, Any] = field(default_factory=dict)

    def add(self, other: CallInfo) -> None:
        """Accumulate another call's figures into this one (for batched distributed calls)."""
        self.geometry_ns += other.geometry_ns
        self.build_ns += other.build_ns
        self.solve_ns += other.solve_ns
        self.iterations += other.iterations
        self.setup = self.setup or other.setup
        self.solves += other.solves
        self.infeasible += other.infeasible
        self.infeasible_pair += other.infeasible_pair
        self.failed += other.failed
        self.recoveries += other.recoveries
        self.brakes += other.brakes
        self.free += other.free
        self.max_slack = max(self.max_slack, other.max_slack)


class Controller:
    """Base class: validated inputs, neighbour sets, and the two calls.

    Subclasses set ``name`` and ``modes`` and implement ``_velocities`` and/or
    ``_velocity_one``; the public methods validate the input once so error
    messages name the robot at fault. A controller with ``_velocity_one`` only (a
    distributed one) gets the centralized call as each robot's own call
    (:meth:`_velocities`' default); one with ``_velocities`` only has no distributed
    call. Implementing neither is a ControllerError when the class is instantiated.
    ``impl`` says which implementation runs
    (``python``, or ``compiled`` where ``impls`` has it, METHODS.md 4.6); who runs the
    controller reads it (the runner then takes the compiled twins of the tube's
    queries), never the controller's other attributes.
    """

    name: ClassVar[str] = ""
    modes: ClassVar[tuple[str, ...]] = ()
    uses_ids: ClassVar[bool] = False  # _velocity_one takes (index, neighbour_indices) too
    impls: ClassVar[tuple[str, ...]] = ("python",)  # implementations (``impl=``) it has
    impl: str = IMPL  # the one this controller runs, of ``impls`` (its constructor sets it)
    dims: ClassVar[tuple[int, ...]] = (2,)  # the tube dimensions it runs on (METHODS.md 2.10)
    # the tube dimensions its impl=compiled runs on (None: every one of ``dims``)
    compiled_dims: ClassVar[tuple[int, ...] | None] = None
    dim: int = 2  # its tube's: positions and velocities are (M, dim)
    needs_velocities: bool = False  # its calls take the robots' velocities (module docstring)
    command: str = VELOCITY  # what its calls return: VELOCITY [m/s] or ACCELERATION [m/s^2]

    def __init__(self, tube: TubeLike, r_s: float, r_a: float) -> None:
        if not (np.isfinite(r_s) and r_s > 0):
            raise ControllerError(f"r_s must be a positive number of metres, got {r_s!r}")
        if not (np.isfinite(r_a) and r_a > r_s):
            raise ControllerError(
                f"r_a must exceed r_s (paper section II-C), got r_a={r_a!r}, r_s={r_s!r}"
            )
        self.tube = tube
        self.r_s = float(r_s)
        self.r_a = float(r_a)
        self.last = CallInfo()
        own = type(self)
        self.dim = tube_dim(tube)
        if self.dim not in own.dims:
            raise ControllerError(
                f"controller {self.name or own.__name__!r} is not yet available in "
                f"{self.dim}D (the tube {getattr(tube, 'name', '')!r} is {self.dim}-dimensional; "
                f"it runs on {' and '.join(f'{d}D' for d in own.dims)} tubes)"
            )
        if own._velocities is Controller._velocities and own._velocity_one is (
            Controller._velocity_one
        ):
            raise ControllerError(
                f"controller {self.name or own.__name__!r} implements neither _velocities "
                "(centralized) nor _velocity_one (distributed)"
            )
        if DISTRIBUTED in self.modes and own._velocity_one is Controller._velocity_one:
            raise ControllerError(
                f"controller {self.name or own.__name__!r} lists the distributed mode but "
                "does not implement _velocity_one"
            )

    @property
    def sense_radius(self) -> float:
        """Neighbour radius r_a + r_s [m]: N_i = {j : |p_i - p_j| <= r_a + r_s} (section II-C)."""
        return self.r_a + self.r_s

    def bind_robot(self, a_max: float, period_s: float) -> None:
        """The robot's acceleration limit a_max [m/s^2] and the control period T_c [s], told
        by the runner before a run on an acceleration-commanded robot; no-op here (the
        order-2 CBF-QPs take them where not given as parameters)."""

    def bind_hold(self, hold_s: float) -> None:
        """How long the runner holds each command [s] (dt or the control period), told
        before a run; no-op here (the 3-D CBF-QPs' tube rows guard it, METHODS.md 4.7)."""

    # -- public calls -------------------------------------------------------
    def velocities(
        self,
        positions: NDArray[np.float64],
        v_max: NDArray[np.float64],
        neighbours: Neighbours | None = None,
        *,
        robot_velocities: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Velocities of all robots [m/s], shape (M, 2); the centralized call (accelerations
        [m/s^2] where ``command`` is ACCELERATION).

        robot_velocities: the robots' velocities (M, 2) [m/s], required where
        ``needs_velocities`` (and passed on), ignored elsewhere."""
        positions, v_max = check_swarm(positions, v_max, dim=self.dim)
        if neighbours is None:
            neighbours = find_neighbours(positions, self.sense_radius)
        elif neighbours.robots != len(positions):
            raise ControllerError(
                f"neighbours were found for {neighbours.robots} robots but {len(positions)} "
                "positions were given"
            )
        if self.needs_velocities:
            rv = check_robot_velocities(self.name, robot_velocities, positions.shape)
            return self._velocities(  # type: ignore[call-arg]
                positions, v_max, neighbours, robot_velocities=rv
            )
        return self._velocities(positions, v_max, neighbours)

    def velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        *,
        index: int | None = None,
        neighbour_indices: NDArray[np.intp] | None = None,
        velocity: NDArray[np.float64] | None = None,
        neighbour_velocities: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Velocity of one robot [m/s], shape (2,); the distributed call (an acceleration
        [m/s^2] where ``command`` is ACCELERATION).

        Inputs are not re-validated here (the call is timed per robot); the runner
        and ``velocities`` validate the whole swarm once. ``index`` and
        ``neighbour_indices`` (optional, row by row with ``neighbour_positions``)
        are the robot ids a real robot knows; they only break exact ties, for
        controllers that override ``_velocity_one_ids`` (apf: coincident robots).
        ``velocity`` (2,) and ``neighbour_velocities`` (k, 2) [m/s]: the robot's own and
        its neighbours' velocities, required where ``needs_velocities`` (and passed on to
        ``_velocity_one``), ignored elsewhere.
        """
        if DISTRIBUTED not in self.modes:
            raise ControllerError(
                f"controller {self.name!r} has no distributed call; its modes: {self.modes}"
            )
        if self.needs_velocities:
            if velocity is None or neighbour_velocities is None:
                raise ControllerError(
                    f"controller {self.name!r} needs the robots' velocities: give velocity= "
                    "and neighbour_velocities="
                )
            return self._velocity_one(  # type: ignore[call-arg]
                position,
                float(v_max),
                neighbour_positions,
                velocity=velocity,
                neighbour_velocities=neighbour_velocities,
            )
        if index is not None and neighbour_indices is not None:
            return self._velocity_one_ids(
                position, float(v_max), neighbour_positions, index, neighbour_indices
            )
        return self._velocity_one(position, float(v_max), neighbour_positions)

    def reset(self) -> None:
        """Forget state carried between steps (solver workspaces); call before a new run."""
        self.last = CallInfo()

    def describe(self) -> dict[str, Any]:
        """Parameters that identify this controller in result tables."""
        return {"controller": self.name}

    # -- to implement ---------------------------------------------------------
    def _velocities(
        self,
        positions: NDArray[np.float64],
        v_max: NDArray[np.float64],
        neighbours: Neighbours,
    ) -> NDArray[np.float64]:
        """The centralized call of a controller that implements only ``_velocity_one``:
        each robot's own distributed call, its CallInfo figures summed and each call's wall
        time [ns] in ``extra["robot_ns"]`` (as ``CBFDistributed._velocities``)."""
        m = len(positions)
        out = np.empty((m, 2))
        total = CallInfo()
        robot_ns = np.empty(m, dtype=np.int64)
        clock = time.perf_counter_ns
        for i in range(m):
            near = neighbours.of(i)
            self.last = CallInfo()
            t0 = clock()
            out[i] = self._velocity_one_ids(positions[i], float(v_max[i]), positions[near], i, near)
            robot_ns[i] = clock() - t0
            total.add(self.last)
        total.extra["robot_ns"] = robot_ns
        self.last = total
        return out

    def _velocity_one(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        raise NotImplementedError

    def _velocity_one_ids(
        self,
        position: NDArray[np.float64],
        v_max: float,
        neighbour_positions: NDArray[np.float64],
        index: int,
        neighbour_indices: NDArray[np.intp],
    ) -> NDArray[np.float64]:
        """The distributed call given robot ids; passed on where ``uses_ids`` (the APF
        controllers settle coincident pairs by id), else not used."""
        if self.uses_ids:
            return self._velocity_one(  # type: ignore[call-arg]
                position, v_max, neighbour_positions, index, neighbour_indices
            )
        return self._velocity_one(position, v_max, neighbour_positions)


def check_robot_velocities(name: str, given: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """The robots' velocities as a float array of ``shape`` [m/s]; ControllerError naming
    the controller when missing, misshapen or not finite."""
    if given is None:
        raise ControllerError(
            f"controller {name!r} needs the robots' velocities: give robot_velocities= "
            "(an (M, 2) array [m/s])"
        )
    v = np.ascontiguousarray(given, dtype=float)
    if v.shape != shape:
        raise ControllerError(
            f"{name}: robot_velocities must have shape {shape} (as the positions), got {v.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        raise ControllerError(f"{name}: robot_velocities are not finite: robot {bad[0]}")
    return v


def checked_r_s_prime(name: str, tube: Any, r_s: float, r_a: float) -> float:
    """r_s' of eq. rvs1 for ``tube`` [m]; ControllerError unless 0 < r_s' < r_a.

    sigma_t of eq. Vti is undefined otherwise, and every CBF tube row would start with
    h_t = d_t - r_s' < 0 (METHODS.md 2.6).
    """
    r_s_prime = float(tube.modified_safety_radius(r_s))
    if not (0.0 < r_s_prime < r_a):
        raise ControllerError(
            f"{name}: the modified safety radius r_s' = {r_s_prime!r} m of this tube (eq. rvs1, "
            f"r_s = {r_s} m) must lie in (0, r_a = {r_a} m)"
        )
    return r_s_prime


def strict_bool(name: str, key: str, value: Any) -> bool:
    """``value`` as a bool; ControllerError for anything but a bool (or numpy bool)."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ControllerError(f"{name}: {key} must be true or false, got {value!r}")


SWARM = Wording(  # the messages of check_swarm (tube.points)
    numbers="{what} must be an (M, 2) array of numbers: {exc}",
    shape="{what} must have shape (M, 2), got {shape}",
    too_few="the swarm is empty: {what} has no rows",
    finite="{what} are not finite: {rows}",
)


SWARM_3D = Wording(  # check_swarm's messages for a three-dimensional tube
    numbers="{what} must be an (M, 3) array of numbers: {exc}",
    shape="{what} must have shape (M, 3) for a three-dimensional tube, got {shape}",
    too_few="the swarm is empty: {what} has no rows",
    finite="{what} are not finite: {rows}",
)


def check_swarm(
    positions: Any, v_max: Any, error: type[ValueError] = ControllerError, dim: int = 2
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate and convert a swarm state; errors (of class ``error``) name the robots at fault.

    dim: 2, or 3 for a three-dimensional tube (positions (M, 3))."""
    p = as_points(
        positions,
        "positions",
        minimum=1,
        wording=SWARM if dim == 2 else SWARM_3D,
        error=error,
        name_rows=name_robots,
        dim=dim,
    )
    try:
        given = np.asarray(v_max, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"v_max must be numbers [m/s]: {exc}") from exc
    try:
        v = given if given.shape == (len(p),) else np.broadcast_to(given, (len(p),))
    except ValueError:
        raise error(
            f"v_max must be a number or one per robot ({len(p)} robots), got {given.size} values"
        ) from None
    bad = np.flatnonzero(~(np.isfinite(v) & (v > 0)))
    if bad.size:
        raise error(f"v_max must be a positive speed [m/s]: robot {bad[0]} has {v[bad[0]]}")
    # Writable C-contiguous float64 (a copy only of a read-only input, such as a scenario's
    # frozen start, or of a broadcast v_max; the runner's per-step arrays pass as they
    # are): numba compiles a kernel once per array type, and read-only is a type of its
    # own (METHODS.md 4.6), so every kernel sees one kind of array.
    return np.require(p, np.float64, ("C", "W")), np.require(v, np.float64, ("C", "W"))


def name_robots(idx: NDArray[np.intp], p: NDArray[np.float64], limit: int = 5) -> str:
    """'robot 3 at (1.2, 0.5), ...' for robots ``idx`` of positions ``p`` (at most ``limit``);
    three coordinates for (M, 3) positions."""
    if p.shape[1] == 3:
        parts = [f"robot {i} at ({p[i, 0]:.4g}, {p[i, 1]:.4g}, {p[i, 2]:.4g})" for i in idx[:limit]]
    else:
        parts = [f"robot {i} at ({p[i, 0]:.4g}, {p[i, 1]:.4g})" for i in idx[:limit]]
    more = f" and {len(idx) - limit} more" if len(idx) > limit else ""
    return ", ".join(parts) + more
