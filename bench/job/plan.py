"""What ``tubebench bench`` runs: :class:`BenchPlan`, the ``DEFAULT`` plan (``make bench``),
the ``FULL`` plan (``--full``, ``make bench-full``: the heavy parts) and the ``QUICK``
smoke test (``--quick``).

How the default plan keeps within its wall-time target (``bench.job.run.DEFAULT_BUDGET_MIN``
on 2 cores). The wall time and load average of each phase of a run are in its
``bench.json`` and REPORT.md section 8 (the reference run's in
``results/reference/bench.json``); they depend on the machine, so none is stated here.

- timing (serial): the scaling series (every method at every M, on each state
  family) runs ``repeats`` times, in passes that alternate the order of M, so the
  claims' intervals see the drift between passes; only the first pass of the
  default state family times the closed-loop view, with a budget of its own
  (``closed_loop_budget_s``: 1 s, a sample of about a hundred steps at M = 1000;
  ``FULL`` keeps it, as it resumes the default run's folder). Each timed pass (a
  replay mode or the closed-loop view) stops after its budget and is marked
  ``budget_hit``
  (the claims then say "inconclusive (trimmed)"); a cell's fixed cost is its
  reference run and closed-loop view over the scenario's timing horizon
  (``bench.timing.cells.DEFAULT_HORIZON_S``); QP cells time the closed-loop view
  only up to ``closed_loop_max_robots``, as beyond it one pass costs a QP solve per
  robot at every step of the horizon; the QP controllers go beyond
  ``qp_min_robots`` only while the next cell is predicted to fit its budget
  (:func:`bench.job.timing_phase.should_continue`); the solver-comparison cells
  time the replay view only, with ``solver_budget_s``; cbf-central's pair forms are
  :class:`PairForm` s: the default plan times the neighbour-row and the R*-certified
  forms on the APF's states; ``FULL`` adds the naive all-pairs form (one pass up to
  M = 1000, without a pass budget: its M bounds it) and cbf-central's own states (the
  second state family, up to ``family_max_robots``: M = 1000), which together cost
  about 100 s of the default run on the slow AMD EPYC. The series has
  each impl of ``impls``: apf and cbf-distributed also compiled (replay view only:
  their closed loop is mostly the runner's own cost), in the density variation of
  claim (c) as well (``density_robots``, ``densities``). The largest swarms
  (:class:`LargeSwarms`, M = 10,000 on the APF's states) reach every curve to
  10^4 robots at a fraction of the cost: K = 10 states instead of 40, in passes 0
  and 1 only, a 10 s per-pass budget, no closed-loop view; the QP scaling rule
  predicts their pass from the last pass time per state, so it stops a QP curve
  there only if that pass would exceed its 10 s.
- figures: one run per controller (horizon ``sim_t_max``), in parallel.
- apf_forms (all cores): the two APF forms on the safety scenarios over
  ``apf_form_seeds`` seeds (8) in ``loop_impl`` (compiled closed loops: about 1 s a
  ``apf-panel`` run on paper-sine); ``FULL`` adds ``apf-panel``'s grid over
  ``panel_caps`` x ``panel_gains`` (4 x 3) for ``panel_grid_seeds`` seeds (8);
- robustness (all cores): ``robustness_controllers`` on ``robustness_scenarios`` at the
  ideal robot and four levels of each of the six disturbance axes, ``robustness_seeds``
  (10) seeds each (:mod:`bench.job.robustness_phase`): the default plan runs apf and
  cbf-distributed on gazebo-waypoints (500 compiled closed loops), ``FULL`` every
  controller on gazebo-waypoints and paper-sine, and apf and cbf-distributed on helix-3d
  (``ThreeD.robustness_scenarios``: 500 python loops calling the compiled 3-D controllers,
  3.5-8 s a run on the loaded 2-core AMD EPYC, dropouts up to 6.5x that, some 30-35
  minutes on 2 cores: kept out of the default plan);
- safety (all cores): the costliest runs start first; the seeds beyond the first
  two run only while they are predicted to end before the deadline
  (:func:`bench.job.safety_phase.run_safety`), so a slower machine leaves seeds
  out instead of overrunning (``bench.json`` records them, and every table and
  verdict resting on fewer seeds than planned says so), and running the command
  again adds them. Every configuration runs ``BENCH_SAFETY_SEEDS`` = 10 seeds
  (``tubebench safety`` and ``FULL``: 10): the defaults, the other relaxations,
  cbf-central's all-pairs form on the paper's scenarios (M <= 20: about as costly as
  its neighbour form there), the stress scenarios and helix-3d (apf and
  cbf-distributed). The costliest run is crowd's hard cbf-central (relax none: its
  large components go to the sparse solver from Python), about 13 s of one core each
  on the idle AMD EPYC; the whole phase about 150 s there.
  Every controller that has a compiled impl runs in it there (``loop_impl``), but the
  acceleration-level CBFs (``order2``, :class:`Order2Set`: claim (d) where a QP can be
  contradictory), python closed loops over the first 3 s of each run: the hard runs on
  squeeze in the default plan (about 100 s of one core on the loaded AMD), crowd,
  paper-sine with sensing noise and relax = quadratic in ``FULL`` only (``ORDER2_DEFAULT``).

The cost of a default run on each machine is in its ``bench.json``; the target is 8
minutes on the slower 2-core kind (AMD EPYC). Where the run is slower, the safety seeds
beyond the first two are left out at the deadline (and said so); the timing phase itself
has no deadline.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from bench import defaults
from bench.job.plan_parts import (
    ALL_PAIRS,
    FORMS,
    LARGE,
    LargeSwarms,
    Order2Set,
    PairForm,
    ThreeD,
)


@dataclass(frozen=True)
class BenchPlan:
    """What the bench runs; ``DEFAULT`` and ``QUICK`` below."""

    robots: tuple[int, ...]  # apf, and the candidate M of the QP controllers
    qp_min_robots: int  # QP controllers are always timed up to this M
    states: int  # K recorded states per swarm
    budget_s: float  # wall-time budget of each timed pass [s]
    closed_loop_budget_s: float | None  # the closed-loop view's budget [s] (None: budget_s)
    horizon_s: float | None  # reference run and closed-loop view [s] (None: timing's default)
    closed_loop_max_robots: int  # QP cells above this M skip the closed-loop view
    # the density variation of claim (c): apf and cbf-distributed in each impl of ``impls``
    # (compiled: replay view only) on each of ``density_families``
    density_robots: int  # M of the density variation
    densities: tuple[float, ...]  # densities besides the main one (1)
    solver_robots: tuple[int, ...]  # M of the solver comparison
    solver_budget_s: float  # per-pass budget of a solver-comparison cell [s]
    scenarios: tuple[str, ...]  # safety scenarios
    seeds: int  # seeds of the default configurations
    variant_seeds: int  # seeds of the relaxation variants
    t_max: float | None  # safety horizon [s] (None: the scenario's)
    sim_t_max: float | None  # horizon of the figure runs [s] (None: the scenario's)
    robustness_seeds: int = 1  # seeds of the robustness set (bench.job.robustness_phase)
    robustness_scenarios: tuple[str, ...] = ("paper-sine", "tello-lab")  # its scenarios
    robustness_controllers: tuple[str, ...] = defaults.CONTROLLERS  # and its controllers
    # cbf-central's pair forms besides its default in the safety sweep (METHODS.md 4.3, 9.d),
    # on the safety scenarios with its default relaxation, and their seeds
    safety_pair_forms: tuple[str, ...] = ("all",)
    pair_seeds: int = 3
    solvers: tuple[str, ...] | None = None  # None: every installed one but cvxpy
    # M of cbf-central's solver comparison (None: solver_robots; bench.job.solver_phase)
    central_solver_robots: tuple[int, ...] | None = None
    stress_scenarios: tuple[str, ...] = defaults.STRESS_SCENARIOS  # claim (d), hard CBFs only
    stress_seeds: int = 3  # seeds of the stress scenarios
    repeats: int = 1  # passes of the scaling series (METHODS.md 5)
    families: tuple[str, ...] = defaults.STATE_FAMILIES  # states_from of the series
    # (family, largest M) of the state families recorded only up to an M: cbf-central's own
    # closed loop rides its limits and OSQP needs hundreds to thousands of iterations a step
    # (about 15 s for 1000 steps at M = 100, 1 min at M = 200, 6 min at M = 500 on 2
    # shared cores), and every controller is slower on those states (cbf-central 47 ms a
    # call at M = 100 against 1.8 ms on the APF's)
    family_max_robots: tuple[tuple[str, int], ...] = ()
    density_families: tuple[str, ...] = (defaults.REFERENCE_CONTROLLER,)  # density variation
    central_forms: tuple[PairForm, ...] = ()  # cbf-central's pair forms in the series
    # implementations in the series: apf (both calls) and cbf-distributed also run
    # compiled, and cbf-central compiled in its neighbour form (METHODS.md 4.6), replay view only
    impls: tuple[str, ...] = ("python",)
    large: LargeSwarms | None = None  # the largest swarms' own K, passes and budget
    # the impl every controller of the safety and robustness sets takes where it has it
    # and tube dimension (METHODS.md 4.6: the same control law; loop_impl_of);
    # None: each one's default
    loop_impl: str | None = None
    # the two APF forms (bench.safety.apf_forms, METHODS.md 4.2): seeds of each form at its
    # default settings; apf-panel's grid over back-extent caps [m] x k3 gains [1/s], and
    # its seeds (0: no grid)
    apf_form_seeds: int = 1
    panel_caps: tuple[float, ...] = ()
    panel_gains: tuple[float, ...] = ()
    panel_grid_seeds: int = 0
    timing_scenario: str = defaults.SCALING_SCENARIO  # the scaling series' scenario family
    compiled_central: bool = True  # the series times cbf-central compiled too
    # the series times cbf-central's python decomposed call too (neighbour form, METHODS.md
    # 4.3: the compiled call's algorithm), and checks every cbf-central cell's answers in
    # pass 0 (bench.timing.answers: the strongest-CBF candidates, METHODS.md 4.5)
    central_decomposed: bool = True
    check_answers: bool = True
    closed_loop_view: bool = True  # pass 0 times the closed-loop view (see closed_loop_budget_s)
    # the impls in which the series times cbf-distributed's free check too
    # (cbf-distributed-free, METHODS.md 4.4), replay view only: the default plan the
    # compiled one only (python, where it gained nothing in the 2026-12-24 reference: its
    # factor over the APF read 3.96 against the plain call's, for 17 s of the AMD run), FULL
    # both
    free_check: tuple[str, ...] = ("compiled",)
    three_d: ThreeD | None = None  # the three-dimensional set (None: none)
    order2: Order2Set | None = None  # the acceleration-level CBFs' safety rows (None: none)
    extra: dict[str, Any] = field(default_factory=dict)

    def is_large(self, m: int) -> bool:
        """Whether M = ``m`` is one of the largest swarms (``large``)."""
        return self.large is not None and self.large.covers(m)

    def states_at(self, m: int) -> int:
        """K recorded states of a swarm of ``m`` robots."""
        return self.large.states if self.large is not None and self.is_large(m) else self.states

    def budget_at(self, m: int) -> float:
        """Per-pass budget [s] of a scaling cell with ``m`` robots."""
        return self.large.budget_s if self.large is not None and self.is_large(m) else self.budget_s

    def passes_at(self, m: int) -> int:
        """How many passes of the series time a swarm of ``m`` robots."""
        if self.large is not None and self.is_large(m):
            return min(self.large.passes, self.repeats)
        return self.repeats


def timing_plan_3d(plan: BenchPlan) -> BenchPlan | None:
    """The plan of the three-dimensional timing series (None without ``plan.three_d``): one
    pass on the APF's states of ``SCALING_SCENARIO_3D`` at density 1, every method of the
    series (cbf-central in its neighbour form), the replay view only, no density variation,
    solver comparison or largest swarms."""
    td = plan.three_d
    if td is None:
        return None
    return replace(
        plan,
        robots=td.robots,
        qp_min_robots=td.qp_min_robots,
        states=td.states,
        budget_s=td.budget_s,
        closed_loop_budget_s=None,
        densities=(),
        solver_robots=(),
        repeats=1,
        families=(defaults.REFERENCE_CONTROLLER,),
        family_max_robots=(),
        density_families=(),
        central_forms=(PairForm("neighbours"),),
        impls=td.impls,
        large=None,
        timing_scenario=defaults.SCALING_SCENARIO_3D,
        compiled_central=True,  # its decomposed call, in 3-D too (METHODS.md 4.6, 4.7)
        central_decomposed=False,
        check_answers=False,
        closed_loop_view=False,
        free_check=(),  # the claims read the 2-D series; its cost kept out of make bench
        three_d=None,
    )


def loop_impl_of(controller: str, impl: str | None, dim: int = 2) -> str | None:
    """``impl`` if ``controller`` has it on a ``dim``-dimensional tube, else None (its
    default). cbf-central's compiled call is its decomposed QP (METHODS.md 4.3: the same
    optimum; its counts are per component QP) and runs on 2-D tubes only."""
    import controllers
    from controllers.compiled import COMPILED

    if impl is None:
        return None
    cls = controllers.get_class(controller)
    if impl not in cls.impls:
        return None
    if impl == COMPILED and dim not in (cls.compiled_dims or cls.dims):
        return None
    return impl


def in_loop_impl(cells: list[Any], impl: str | None) -> list[Any]:
    """``cells`` (safety or robustness cells) with ``impl`` for every controller that has
    it and whose cell names no impl of its own; the others as they are."""
    if impl is None:
        return list(cells)
    from bench.sim import scenarios

    return [
        replace(c, impl=impl)
        if c.impl is None
        and loop_impl_of(c.controller, impl, 3 if scenarios.is_3d(c.scenario) else 2)
        else c
        for c in cells
    ]


BENCH_SAFETY_SEEDS = 10  # seeds of the default safety configurations in the default plan

# Claim (d) at order 2 (METHODS.md 4.8, 9.d): a_max = 5 m/s^2 (METHODS.md 4.8's runs; the
# paper states none: from the speeds of 0.9-3 m/s it stops a robot at 3 m/s within 0.6 s
# and 0.9 m, about 2 r_s, so the bound binds, and a_hat = k_v v_m = 6 m/s^2 from rest is
# clipped); the first 3 s of each run: from rest at a_max the swarm is at speed within about
# a second and contradictions start after it (none in the first second of crowd and
# squeeze, 11-26 % of cbf-distributed's first solves by 3 s). A run of 3 s cost (python
# closed loops, one seed, the loaded 2-core AMD EPYC): squeeze 8.2 s (cbf-distributed) and
# 1.7 s (cbf-central), crowd 7.4 and 8.6 s, paper-sine with 2 cm of noise 5.5 and 3.2 s, the
# relaxed runs about the same. The default plan keeps the hard runs on squeeze (10 seeds:
# about 100 s of one core loaded, some 35 s of the 2 cores idle); FULL adds crowd, paper-sine
# with noise and relax = quadratic (l1 is left out: its first solve is the hard QP's
# recovery re-solve, so its runs are the hard runs' to solver round-off).
ORDER2_DEFAULT = Order2Set(
    controllers=("cbf-central", "cbf-distributed"),
    relax=("none",),
    scenarios=(("squeeze", 0.0),),
    a_max=5.0,
    seeds=BENCH_SAFETY_SEEDS,
    t_max=3.0,
)
ORDER2_FULL = replace(
    ORDER2_DEFAULT,
    relax=("none", "quadratic"),
    scenarios=(("squeeze", 0.0), ("crowd", 0.0), ("paper-sine", 0.02)),
    seeds=defaults.SAFETY_SEEDS,
)

DEFAULT = BenchPlan(
    robots=(*defaults.TIMING_ROBOTS, LARGE.robots),
    qp_min_robots=200,
    states=defaults.STATES,
    budget_s=4.0,
    closed_loop_budget_s=1.0,
    horizon_s=None,
    closed_loop_max_robots=defaults.CLOSED_LOOP_MAX_ROBOTS,
    density_robots=100,
    # claim (c)'s density axis (METHODS.md 9): the neighbours per robot of the recorded
    # states at M = 100 are 0.95, 1.62, 2.3 and 3.91 at densities 0.2, 0.5, 1 and 2, a 4.1x
    # span (0.25 gives 0.99: 3.96x). Density 0.2 adds one swarm's states (a reference run
    # at M = 100, as the other densities') and a third of the density cells' cost (the
    # reference run: 4.0 + 1.3 s for two densities over 3 passes): about 5 s on the
    # reference machine, well under 30 s on a slower one.
    densities=(0.2, 0.5, 2.0),
    solver_robots=(20, 100),
    solver_budget_s=2.0,
    scenarios=defaults.SAFETY_SCENARIOS,
    seeds=BENCH_SAFETY_SEEDS,
    variant_seeds=BENCH_SAFETY_SEEDS,
    pair_seeds=BENCH_SAFETY_SEEDS,
    stress_seeds=BENCH_SAFETY_SEEDS,
    t_max=None,
    sim_t_max=None,
    # three passes: the claims resample the passes too (METHODS.md 9), and a machine
    # slowed down while one pass timed a point must not decide its verdict
    repeats=3,
    families=(defaults.REFERENCE_CONTROLLER,),
    central_forms=FORMS,
    family_max_robots=(("cbf-central", 100),),
    impls=("python", "compiled"),
    large=LARGE,
    loop_impl="compiled",
    robustness_scenarios=("gazebo-waypoints",),
    robustness_controllers=("apf", "cbf-distributed"),
    robustness_seeds=defaults.ROBUSTNESS_SEEDS,
    apf_form_seeds=BENCH_SAFETY_SEEDS,
    three_d=ThreeD(
        robots=(10, 30, 100, 300, 1000),
        states=10,
        budget_s=2.0,
        impls=("python", "compiled"),
        qp_min_robots=50,
        safety_scenarios=defaults.SAFETY_SCENARIOS_3D,
        seeds=BENCH_SAFETY_SEEDS,
        # cbf-central on helix-3d runs its compiled call (loop_impl): a whole run takes
        # about 4 s of loop time (python: 28 s)
        central_seeds=BENCH_SAFETY_SEEDS,
    ),
    order2=ORDER2_DEFAULT,
)

# The heavy parts: more passes, the naive all-pairs form and cbf-central's states up to
# M = 1000 (every M of the paper's range; at 10,000 the all-pairs QP has 5e7 rows and
# cbf-central's own closed loop would take hours).
FULL_TOP = (("apf", 1000), ("cbf-central", 1000))
FULL = replace(
    DEFAULT,
    free_check=("python", "compiled"),
    seeds=defaults.SAFETY_SEEDS,
    variant_seeds=defaults.SAFETY_SEEDS,
    pair_seeds=defaults.SAFETY_SEEDS,
    stress_seeds=defaults.SAFETY_SEEDS,
    repeats=6,
    families=defaults.STATE_FAMILIES,
    central_forms=(*FORMS, replace(ALL_PAIRS, max_robots=FULL_TOP)),
    # cbf-central's solver comparison at every M of the series, to 10^4 (METHODS.md 4.5)
    central_solver_robots=DEFAULT.robots,
    family_max_robots=(("cbf-central", 1000),),
    density_families=defaults.STATE_FAMILIES,
    robustness_scenarios=("gazebo-waypoints", "paper-sine"),
    robustness_controllers=defaults.CONTROLLERS,
    panel_caps=defaults.PANEL_BACK_CAPS,
    panel_gains=defaults.PANEL_GAINS,
    panel_grid_seeds=BENCH_SAFETY_SEEDS,
    three_d=replace(
        DEFAULT.three_d,  # type: ignore[type-var]
        seeds=defaults.SAFETY_SEEDS,
        central_seeds=defaults.SAFETY_SEEDS,
        robustness_scenarios=("helix-3d",),
    ),
    order2=ORDER2_FULL,
)

QUICK = BenchPlan(
    robots=(5, 10, 20),
    qp_min_robots=10,
    states=5,
    budget_s=1.0,
    closed_loop_budget_s=None,
    horizon_s=1.0,
    closed_loop_max_robots=10,
    density_robots=10,
    densities=(2.0,),
    solver_robots=(20,),
    solver_budget_s=0.5,
    scenarios=("paper-sine", "tello-lab"),
    seeds=2,
    variant_seeds=1,
    pair_seeds=1,
    stress_seeds=1,
    t_max=1.0,
    sim_t_max=1.0,
    solvers=("osqp", "daqp"),
    repeats=2,
    central_forms=(*FORMS, replace(ALL_PAIRS, max_robots=(("apf", 10), ("cbf-central", 10)))),
    # cbf-central's own states up to M = 10, as the default plan's up to its 100: the
    # family's cut exercised, and its costliest reference run (M = 20) left out
    family_max_robots=(("cbf-central", 10),),
    impls=("python", "compiled"),
    large=LargeSwarms(robots=20, states=3, passes=2, budget_s=1.0),
    loop_impl="compiled",
    robustness_scenarios=("tello-lab",),
    three_d=ThreeD(
        robots=(5, 10),
        states=3,
        budget_s=0.5,
        impls=("python", "compiled"),
        qp_min_robots=10,
        safety_scenarios=defaults.SAFETY_SCENARIOS_3D,
        seeds=1,
        central_seeds=1,
    ),
    extra={"figure_jobs": 1},  # three runs of 1 simulated s: no worker processes
)


def plan_solvers(plan: BenchPlan) -> list[str]:
    """The solvers of the solver comparison: the plan's, or every installed one but cvxpy."""
    if plan.solvers is not None:
        return list(plan.solvers)
    from controllers import solvers

    return [s for s in solvers.installed() if s != "cvxpy"]
