"""The memory a run of the ``dense`` family needs, estimated before any work (METHODS.md 6.1).

``dense`` with M robots lays a lattice along a tube whose length grows with M
(``bench.sim.scenarios.dense_layout``), and building that tube dominates the memory:
the walls are sampled every 2.5 cm and the projection keeps a seed grid of cells of
25 cm. Measured (peak RSS after ``scenarios.get("dense", robots=M)`` and a 0.05 s
run of the APF, 2-core development machine): python impl 477 MB at M = 10,000 (a
3.8 km tube) and 1.14 GB at 30,000 (11.2 km); compiled impl (numba and its copies of
the tables loaded too) 703 MB and 1.53 GB; the M = 100,000 timing command of
METHODS.md 5 peaked at 3.4 GB (37.5 km). That is 74-134 kB per metre of tube above
the interpreter's 200 MB; :data:`TUBE_BYTES_PER_M` takes the upper end. The runner,
neighbour search and metrics add about :data:`ROBOT_BYTES` per robot, and a
recorded trajectory (``simulate``'s figures, ``--animate``, ``--save-trajectory``) 16
bytes per robot and step, twice (the list of states, then the stacked array). The
timing's reference run keeps no trajectory (``bench.sim.state_sampler``): its K states
and a buffer of at most 32 MiB, within :data:`ROBOT_BYTES` and the base; measured at M =
10,000 (K = 10 of 1000 steps, 2-core AMD EPYC, loaded) the peak RSS of building the
scenario and recording its states is 428 MB, the tube build's own peak (648 MB when it
kept the whole trajectory), against an estimate of 748 MB.

:func:`check` refuses, with the figure, a run whose estimate exceeds the memory
the machine has available (``MemAvailable``); M = 100,000 needs about 5.5 GB, M =
1,000,000 about 55 GB.

cbf-central's all-pairs form (``pairs = "all"``, METHODS.md 4.3) holds a QP row for
every pair, M (M - 1) / 2 of them, whatever the scenario: their pair list, the
sparse constraint matrix and the solver's copy of it. Measured (peak RSS of a
two-step ``simulate --scenario dense --robots 800 --controller cbf-central --pairs
all``, OSQP, against the neighbour form): 273 MB more for 319,600 pairs, 855 bytes a
pair; :data:`PAIR_ROW_BYTES` rounds it up. :func:`check_all_pairs` refuses, with the
figure, a swarm whose all-pairs QP does not fit (M = 30,000: about 450 GB).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from bench.errors import UsageError

TUBE_BYTES_PER_M = 1.4e5  # dense tube, per metre of length (see above)
ROBOT_BYTES = 2.0e3  # runner, neighbour search and metrics, per robot
STATE_BYTES = 16.0  # one robot's position in one recorded state (2 float64)
BASE_BYTES = 2.0e8  # the interpreter with numpy, scipy, pandas and the solvers loaded
PAIR_ROW_BYTES = 1.0e3  # one pair row of the all-pairs QP, with the solver's copy (see above)


def available_bytes() -> float | None:
    """Memory available to a new process [bytes] (``MemAvailable``); None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def estimate_bytes(robots: int, density: float = 1.0, recorded_states: int = 0) -> float:
    """Memory of a ``dense`` run with ``robots`` robots [bytes]: its tube, the per-robot
    work, and ``recorded_states`` states of the whole swarm kept (a trajectory)."""
    from bench.sim.scenarios import dense_layout

    length = dense_layout(int(robots), float(density)).length
    return (
        BASE_BYTES
        + TUBE_BYTES_PER_M * length
        + ROBOT_BYTES * robots
        + 2.0 * STATE_BYTES * robots * recorded_states
    )


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB"


def check(
    scenario: str,
    robots: list[int] | None,
    densities: list[float] | None = None,
    recorded_states: int = 0,
    what: str = "",
) -> None:
    """UsageError, with the estimate and what fits, if a ``dense`` run of any of the swarm
    sizes (and densities) would need more memory than is available. Other scenarios
    have fixed, small tubes and are not checked. what: how the trajectory is kept
    (for the message)."""
    from bench import defaults

    if scenario != defaults.SCALING_SCENARIO or not robots:
        return
    free = available_bytes()
    if free is None:
        return
    for density in densities or [1.0]:
        for m in robots:
            need = estimate_bytes(m, density, recorded_states)
            if need <= free:
                continue
            fit = max(1, math.floor(m * (free - BASE_BYTES) / (need - BASE_BYTES)))
            kept = f", {what}" if what else ""
            raise UsageError(
                f"--robots {m}: a {scenario} swarm of {m:,} robots (density {density:g}) "
                f"needs about {_gb(need)} of memory{kept}, more than the {_gb(free)} "
                f"available; at most about {fit:,} robots fit"
            )


def all_pairs_bytes(robots: int) -> float:
    """Memory of cbf-central's all-pairs QP over ``robots`` robots [bytes] (see above)."""
    return PAIR_ROW_BYTES * robots * (robots - 1) / 2.0


def check_all_pairs(robots: int, base: float = BASE_BYTES, option: str = "--pairs all") -> None:
    """UsageError, with the estimate and what fits, if the all-pairs QP over ``robots``
    robots (and ``base`` bytes for the rest of the run) needs more memory than is
    available; checked before the swarm is built."""
    free = available_bytes()
    need = base + all_pairs_bytes(robots)
    if free is None or need <= free:
        return
    fit = max(2, math.floor(0.5 + math.sqrt(0.25 + 2.0 * max(free - base, 0.0) / PAIR_ROW_BYTES)))
    raise UsageError(
        f"{option}: cbf-central's all-pairs QP over {robots:,} robots has "
        f"{robots * (robots - 1) // 2:,} pair rows and needs about {_gb(need)} of memory, more "
        f"than the {_gb(free)} available; at most about {fit:,} robots fit (the neighbours "
        "or certified form has O(M) rows, METHODS.md 4.3)"
    )


def check_pairs_form(
    scenario: str,
    robots: list[int] | None,
    pairs: object,
    densities: list[float] | None = None,
    option: str = "--pairs all",
) -> None:
    """:func:`check_all_pairs` for a run of ``scenario`` whose pair forms ``pairs`` (a
    form, a list of them, or None) include ``all``: the ``dense`` family at each size of
    ``robots`` (with its tube, :func:`estimate_bytes`), any other scenario at its own
    size (presets and TOML files are small to build)."""
    from bench import defaults

    forms = pairs if isinstance(pairs, list | tuple) else [pairs]
    if "all" not in forms:
        return
    from bench.sim import scenarios

    if scenario == defaults.SCALING_SCENARIO:
        for m in robots or [scenarios.DENSE_ROBOTS]:
            for density in densities or [1.0]:
                check_all_pairs(m, estimate_bytes(m, density), option)
        return
    check_all_pairs(scenarios.get(scenario).robots, option=option)
