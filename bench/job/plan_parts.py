"""The parts of a bench plan (``bench.job.plan``): cbf-central's pair forms in the scaling
series (:class:`PairForm`), the largest swarms' own settings (:class:`LargeSwarms`), the
three-dimensional set (:class:`ThreeD`) and the acceleration-level CBFs of the safety
sweep (:class:`Order2Set`), with the default plan's instances of the first two."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PairForm:
    """One pair form of cbf-central in the scaling series (``controllers.pair_forms``).

    max_robots: (state family, largest M) of the families on which it stops early (the
    others: every M of the plan); passes: how many passes of the series time it
    (None: all of them); own_budget: it runs with its own per-pass ``budget_s`` [s]
    (None: none) and without the QP scaling rule (``max_robots`` bounds it instead),
    else with the plan's budget and rule. Only the default form (``neighbours``)
    times the closed-loop view.
    """

    pairs: str
    max_robots: tuple[tuple[str, int], ...] = ()
    passes: int | None = None
    own_budget: bool = False
    budget_s: float | None = None

    def top(self, family: str) -> int | None:
        """Its largest M on ``family`` (None: no limit of its own)."""
        return dict(self.max_robots).get(family)


@dataclass(frozen=True)
class LargeSwarms:
    """The largest swarms of the scaling series (M >= ``robots``): every method there is
    timed on fewer recorded states, in fewer passes, with a larger per-pass budget, and
    without the closed-loop view (METHODS.md 5).

    robots: smallest M it applies to; states: K recorded states of such a swarm (every
    method of that swarm sees the same K; the cells record it as their ``states``
    setting); passes: the first ``passes`` passes of the series time them (at least two,
    so the claims' bootstrap still resamples passes); budget_s: per-pass budget [s].
    """

    robots: int
    states: int
    passes: int
    budget_s: float

    def covers(self, m: int) -> bool:
        return m >= self.robots


# M = 10,000 on 2 shared cores (pass costs at K = 40): python cbf-distributed 31 us a robot
# call, 0.45 s a state with the gathering of neighbours (18 s a pass); python apf
# distributed 0.2 s a state; cbf-central 0.1 s a call; recording the states (1000 runner
# steps) about 40 s. K = 10 in two passes keeps the swarm's timing at about 25 s.
LARGE = LargeSwarms(robots=10_000, states=10, passes=2, budget_s=10.0)

# The naive all-pairs form: M (M - 1) / 2 rows, and OSQP needs more iterations the more
# rows there are (~300 at M = 200 on the APF's states, thousands on cbf-central's): about
# 0.15-0.35 s a call at M = 200 on the APF's states and 1.1 s at M = 100 on cbf-central's (2
# shared cores), 12 s at M = 1000. One pass, to M = 200 and 50, bounded by its M instead of
# a pass budget, so that FULL's larger M share its settings (one series, one budget).
FORMS = (PairForm("neighbours"), PairForm("certified"))
ALL_PAIRS = PairForm(
    "all", max_robots=(("apf", 200), ("cbf-central", 50)), passes=1, own_budget=True
)


@dataclass(frozen=True)
class ThreeD:
    """The three-dimensional set (METHODS.md 5, "Three-dimensional tubes"): a timing series
    on ``bench.defaults.SCALING_SCENARIO_3D`` and closed loops on ``safety_scenarios``.

    robots: M of the series; states: K per swarm; budget_s: per-pass budget [s]; impls:
    the implementations timed (each controller in those it has); qp_min_robots: the QP
    controllers are always timed up to this M, beyond it by the QP scaling rule; seeds:
    of apf and cbf-distributed on each safety scenario, central_seeds: of cbf-central (its
    python call costs a helix-3d run tens of seconds; ``loop_impl`` runs the compiled one);
    robustness_scenarios: the 3-D scenarios of the robustness set
    (``bench.job.robustness_phase``; none: no 3-D rows), run for ``robustness_controllers``
    with the 2-D set's levels and seeds."""

    robots: tuple[int, ...]
    states: int
    budget_s: float
    impls: tuple[str, ...]
    qp_min_robots: int
    safety_scenarios: tuple[str, ...]
    seeds: int
    central_seeds: int
    robustness_scenarios: tuple[str, ...] = ()
    # cbf-central left out: its python 3-D call costs tens of s a run (250 runs); its
    # compiled call would serve (loop_impl), not yet measured over the disturbances
    robustness_controllers: tuple[str, ...] = ("apf", "cbf-distributed")


@dataclass(frozen=True)
class Order2Set:
    """The acceleration-level CBFs in the safety sweep (``order=2``, METHODS.md 4.8): claim
    (d)'s QPs that can be infeasible with every barrier h >= 0 (METHODS.md 9.d).

    controllers x relax on each (scenario, sensing noise sigma [m], shared) of
    ``scenarios``, on the ``acceleration`` robot with |a| <= ``a_max`` [m/s^2], ``seeds``
    seeds each, horizon ``t_max`` [s] (None: the plan's); python closed loops (the only
    implementation order 2 has; ``bench.safety.order2``)."""

    controllers: tuple[str, ...]
    relax: tuple[str, ...]
    scenarios: tuple[tuple[str, float], ...]
    a_max: float
    seeds: int
    t_max: float | None = None
