"""Phase 1 of ``tubebench bench``: the timing sweep (``timing.csv``), :func:`run_timing`.

Serial, one cell at a time (parallel cells distort each other's timings), on the
``dense`` family at density 1, in sub-phases whose wall times go to ``bench.json``:

- ``states``: the recorded states of every swarm, for each state family of the plan
  (the APF's closed loop, cbf-central's: METHODS.md 5), recorded once and cached, while
  a second process compiles the numba kernels (``bench.job.kernel_warmup``; ``kernels``:
  the time waited for it afterwards and the kernels' load into this process, so that no
  timed cell pays for compiling); ``states, compiled``: then the states a compiled
  controller records (the APF family's, wherever its tube has a compiled path), from the
  filled cache;
- ``pass r`` (r < ``plan.repeats``): the scaling series, every method at every M on
  each state family: ``apf`` (both calls), ``cbf-central`` in each pair form of
  ``plan.central_forms`` (up to its largest M, in its passes), ``cbf-distributed`` and
  its free check (``cbf-distributed-free``), then for each further impl of ``plan.impls``
  (compiled) ``apf`` and ``cbf-distributed`` (both forms) in it (replay view only), and
  the density variation of claim (c) (``apf`` and ``cbf-distributed`` at
  ``plan.density_robots`` with ``plan.densities``, in each impl, each its own account of
  ``costs_by_method_s``). The methods at one M run back to back, in a seeded random order
  drawn for each pass and M (:meth:`TimingPhase.method_order`, ``order`` in
  ``bench.json``); pass 0 goes up in M, pass 1 down (the largest swarms last:
  :meth:`TimingPhase.pass_robots`), and so on, so that a drift in the machine's speed
  hits every method alike and shows up as pass-to-pass variation.
  The largest swarms (``plan.large``) have their own K,
  passes and budget (``plan.states_at``, ``passes_at``, ``budget_at``) and no
  closed-loop view. Only pass 0 on the default family times the closed-loop view.
  The QP methods go beyond ``plan.qp_min_robots`` only while the next cell is
  predicted to fit its per-pass budget (:func:`should_continue`, decided in pass 0;
  an ``unbudgeted`` pair form runs to its largest M without a budget); a method stopped
  so is in ``cut`` (its claims say "inconclusive (trimmed)");
- ``solvers`` and ``solvers, measured``: the solver comparison (``bench.job.solver_phase``):
  every solver of :func:`bench.job.plan.plan_solvers` for both QP controllers, warm and
  cold, replay view only, on the APF's states (the default solver's warm cell at that M
  is the scaling cell, already timed), cbf-central's answers checked; then the strongest
  CBF selected on it, timed again as pass 1.

:meth:`TimingPhase.plan_cells` lists every cell the plan may time, for the resume
check before any work (``bench.job.run.check_folder``).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench import defaults
from bench.job.kernel_warmup import kernels_in_background
from bench.job.plan import BenchPlan, timing_plan_3d
from bench.job.series_methods import SeriesMethod, series_methods
from bench.job.timing_sweep import TimingSweep

ORDER_SEED = 20_240_613  # the seed of the methods' order at each M of a pass


def replay_pass_s(rows: Any) -> float:
    """Wall time of a cell's replay passes [s]: mean x calls, per call mode."""
    total = 0.0
    for mode, unit in (("centralized", "step"), ("distributed", "robot")):
        r = rows[(rows["view"] == "replay") & (rows["mode"] == mode) & (rows["unit"] == unit)]
        for _, row in r.iterrows():
            if math.isfinite(row["mean_us"]):
                total += float(row["mean_us"]) * int(row["calls"]) * 1e-6
    return total


def should_continue(
    history: list[tuple[int, float, bool, int]],
    next_m: int,
    plan: BenchPlan,
    calls: Callable[[int], int] | None = None,
) -> tuple[bool, str]:
    """Whether a QP controller goes on to ``next_m`` given its (M, pass time [s], budget
    hit, K states) so far.

    Always up to ``plan.qp_min_robots``; beyond, not after a budget hit, and only if the
    pass time per state extrapolated with the last log-log slope (at least 1) in the
    calls a state times, times the next swarm's K (``plan.states_at``), fits the next
    cell's budget (``plan.budget_at``). calls: the timed calls per state of a swarm of M
    (default M: every robot, or one call for all of them; a robot sample caps it).
    """
    if next_m <= plan.qp_min_robots:
        return True, ""
    size = calls or (lambda m: m)
    m, t, hit, k = history[-1]
    if hit:
        return False, f"the cell at M = {m} hit its {plan.budget_at(m):g} s budget"
    g = 1.0
    if len(history) >= 2:
        m0, t0, _, k0 = history[-2]
        if t0 > 0 and t > 0 and size(m) > size(m0):
            g = max(1.0, math.log((t / k) / (t0 / k0)) / math.log(size(m) / size(m0)))
    k_next, budget = plan.states_at(next_m), plan.budget_at(next_m)
    predicted = t / k * (size(next_m) / size(m)) ** g * k_next
    if predicted > budget:
        per_k = "" if k_next == k else f" with {k_next} states"
        return False, (
            f"a pass at M = {next_m}{per_k} is predicted to take {predicted:.1f} s "
            f"(> the {budget:g} s budget; M = {m} took {t:.2f} s, slope {g:.2f})"
        )
    return True, ""


class TimingPhase:
    """The cells of the timing phase (module docstring) and where the QP scaling stopped."""

    # the QP scaling rule and a cell's pass time, for the solver comparison's own series
    should_continue = staticmethod(should_continue)
    replay_pass_s = staticmethod(replay_pass_s)

    def __init__(self, plan: BenchPlan, out: Path, sweep: TimingSweep) -> None:
        self.plan, self.out, self.sweep = plan, out, sweep
        self.methods = series_methods(plan)
        self.history: dict[tuple[str, str], list[tuple[int, float, bool, int]]] = {}
        self.stops: dict[tuple[str, str], str] = {}
        self.timed: dict[tuple[str, str], list[int]] = {}
        self.orders: dict[str, list[str]] = {}  # "pass r family M=m" -> method keys in order

    def cell(self, controller: str, m: int, **kw: Any) -> Any:
        from bench.timing.cells import TimingCell

        p = self.plan
        return TimingCell(
            scenario=p.timing_scenario,
            controller=controller,
            robots=m,
            density=kw.pop("density", None),
            states=p.states_at(m),
            budget_s=kw.pop("budget_s", p.budget_at(m)),
            closed_loop_budget_s=p.closed_loop_budget_s,
            horizon_s=p.horizon_s,
            closed_loop_max_robots=p.closed_loop_max_robots,
            states_dir=str(self.out / "states"),
            samples_dir=str(self.out / "samples"),
            **kw,
        )

    def robots(self, family: str) -> list[int]:
        """The plan's M on a state family (``plan.family_max_robots`` bounds some)."""
        top = dict(self.plan.family_max_robots).get(family)
        return [m for m in self.plan.robots if top is None or m <= top]

    def record_states(self, compiled: bool) -> None:
        """Every swarm's states, each family, before any timing (their cost apart): those
        recorded by a python controller (``compiled`` False), or those recorded by a
        compiled one (``bench.timing.states.recording_impl``; True), which run once the
        background warm-up has filled numba's cache, so that no kernel compiles twice."""
        from bench.timing.cells import reference_states
        from bench.timing.states import recording_impl

        p = self.plan
        for family in p.families:
            swarms: list[tuple[int, float | None]] = [(m, None) for m in self.robots(family)]
            if family in p.density_families:
                swarms += [(p.density_robots, d) for d in p.densities]
            for m, d in swarms:
                cell = self.cell("apf", m, density=d, states_from=family)
                if (recording_impl(family, cell.build_scenario()) is not None) != compiled:
                    continue
                self.sweep.bar.set_postfix_str(f"states of {family} M={m}")
                reference_states(cell)

    def _method_cell(self, sm: SeriesMethod, m: int, family: str, repeat: int) -> Any:
        p = self.plan
        first = repeat == 0 and family == p.families[0] and sm.closed_loop and not p.is_large(m)
        first = first and p.closed_loop_view
        kw: dict[str, Any] = {}
        if sm.impl != "python":
            kw["impl"] = sm.impl
        if sm.params:
            kw["params"] = dict(sm.params)
        neighbours = sm.form is None or sm.form.pairs == "neighbours"
        if sm.controller == "cbf-central" and neighbours and repeat == 0:  # strongest-CBF
            kw["check_answers"] = p.check_answers  # candidates (bench.job.solver_phase)
        if sm.free_check:
            kw["free_check"] = True
        if sm.form is not None:
            kw["pairs"] = sm.form.pairs
            if sm.form.own_budget:
                kw["budget_s"] = sm.form.budget_s
        return self.cell(
            sm.controller, m, states_from=family, repeat=repeat, closed_loop=first, **kw
        )

    def _in_plan(self, sm: SeriesMethod, family: str, m: int, repeat: int) -> bool:
        """Whether the plan times ``sm`` at ``m`` in pass ``repeat`` (the passes of the
        swarm, its form's limits)."""
        form = sm.form
        if repeat >= self.plan.passes_at(m):
            return False
        if form is None:
            return True
        top = form.top(family)
        return (top is None or m <= top) and (form.passes is None or repeat < form.passes)

    def _scaled(self, sm: SeriesMethod, family: str, m: int, repeat: int) -> bool:
        """Whether ``sm`` runs at ``m``: the plan, and in pass 0 the QP scaling rule (not
        for a form with its own budget); later passes time what pass 0 timed."""
        track = (sm.key, family)
        if not self._in_plan(sm, family, m, repeat):
            return False
        if repeat > 0:
            return m in self.timed.get(track, [])
        if track in self.stops:
            return False
        hist = self.history.setdefault(track, [])
        if sm.qp and hist and not (sm.form is not None and sm.form.own_budget):
            ok, why = should_continue(hist, m, self.plan, self._calls_of(sm))
            if not ok:
                self.stops[track] = why
                return False
        return True

    @staticmethod
    def _calls_of(sm: SeriesMethod) -> Callable[[int], int] | None:
        """Calls per state a python distributed-only method times at M (its robot sample
        caps them; METHODS.md 5); None for the others (their work grows with M: a call
        for all robots, or a compiled kernel that runs every robot)."""
        import controllers

        if (
            sm.impl != "python"
            or controllers.CENTRALIZED in controllers.get_class(sm.controller).modes
        ):
            return None
        sample = defaults.ROBOT_SAMPLE
        return lambda m: min(m, sample)

    def density_cells(self, family: str, repeat: int, impl: str | None = None) -> list[Any]:
        """The density variation of claim (c): ``apf`` and ``cbf-distributed`` at
        ``plan.density_robots`` with each of ``plan.densities``, in each impl of
        ``plan.impls`` (or ``impl`` alone); only python times the closed-loop view (pass 0
        on the default family), as in the scaling series."""
        p = self.plan
        if family not in p.density_families:
            return []
        first = repeat == 0 and family == p.families[0]
        out = []
        for name in p.impls if impl is None else (impl,):
            kw: dict[str, Any] = {} if name == "python" else {"impl": name}
            where = {"states_from": family, "repeat": repeat, "closed_loop": first and not kw}
            out += [
                self.cell(c, p.density_robots, density=d, **where, **kw)
                for d in p.densities
                for c in ("apf", "cbf-distributed")
            ]
        return out

    def plan_cells(self) -> list[Any]:
        """Every cell the plan may time (the QP scaling rule may stop a series earlier)."""
        out = []
        for repeat in range(self.plan.repeats):
            for family in self.plan.families:
                for m in self.robots(family):
                    out += [
                        self._method_cell(sm, m, family, repeat)
                        for sm in self.methods
                        if self._in_plan(sm, family, m, repeat)
                    ]
                out += self.density_cells(family, repeat)
        return out + self.solver_cells()[0]

    def method_order(self, repeat: int, family: str, m: int) -> list[SeriesMethod]:
        """The methods at one M of a pass, in a seeded random order of their own (METHODS.md
        5: no method is always the first timed after another swarm's, or after the states)
        whose first method cycles through the methods along M, and moves on by one from
        each pass and family to the next (so each is first somewhere, and the method first
        at one M in one pass is not first there in the next, which the first-timed check
        compares); the same plan gives the same orders."""
        import numpy as np

        n, fam = len(self.methods), self.plan.families.index(family)
        salt = [ORDER_SEED, repeat, fam, m]
        picks = [int(i) for i in np.random.default_rng(salt).permutation(n)]
        ms = self.robots(family)
        # one step a pass and family: a step of a multiple of n (len(ms) = n, say) would
        # give every pass the same firsts
        at = (ms.index(m) if m in ms else 0) + repeat * len(self.plan.families) + fam
        first = at % n
        picks.remove(first)
        return [self.methods[i] for i in [first, *picks]]

    def pass_robots(self, repeat: int, family: str) -> list[int]:
        """The swarm sizes of pass ``repeat`` in the order it times them: up in M in even
        passes, down in odd ones, except that an odd pass times the largest swarms
        (``plan.large``) last, so that their two passes are a whole pass apart instead of
        back to back (a slowdown episode there then hits one pass and widens the claims'
        intervals rather than moving both passes alike; METHODS.md 5)."""
        ms = sorted(self.robots(family), reverse=bool(repeat % 2))
        if repeat % 2:
            large = sorted(m for m in ms if self.plan.is_large(m))
            ms = [m for m in ms if not self.plan.is_large(m)] + large
        return ms

    def run_pass(self, repeat: int) -> None:
        p = self.plan
        for family in p.families:
            for m in self.pass_robots(repeat, family):
                order = self.method_order(repeat, family, m)
                self.orders[f"pass {repeat} {family} M={m}"] = [sm.key for sm in order]
                for sm in order:
                    if not self._scaled(sm, family, m, repeat):
                        continue
                    cell = self._method_cell(sm, m, family, repeat)
                    label = f"pass {repeat} {family} {sm.key} M={m}"
                    self.sweep.run([cell], label, f"{sm.key}, states of {family}")
                    if repeat == 0:
                        self._note(sm, family, m, cell)
            for impl in p.impls:
                what = "density" if impl == "python" else f"density, {impl}"
                self.sweep.run(
                    self.density_cells(family, repeat, impl),
                    f"pass {repeat} {family} {what}",
                    f"{what}, states of {family}",
                )

    def _note(self, sm: SeriesMethod, family: str, m: int, cell: Any) -> None:
        rows = self.sweep.rows_of(cell)
        track = (sm.key, family)
        if rows is None or rows.empty:
            self.stops[track] = f"the cell at M = {m} failed"
            return
        self.timed.setdefault(track, []).append(m)
        hit = bool(rows[rows["view"] == "replay"]["budget_hit"].any())
        self.history.setdefault(track, []).append((m, replay_pass_s(rows), hit, cell.states))

    def solver_cells(self) -> tuple[list[Any], list[str]]:
        """The solver comparison's cells (every cell it may time, ``bench.job.solver_phase``)
        and solvers. A cell whose key is a scaling cell's is that cell, already timed: one
        cell key has one set of settings (``bench.tables.sweep``)."""
        from bench.job.solver_phase import SolverPhase

        solver = SolverPhase(self)
        return solver.planned(), solver.names

    def scaling(self) -> dict[str, Any]:
        """What bench.json records of the QP scaling: per method and family."""
        out: dict[str, Any] = {}
        for (key, family), hist in self.history.items():
            out[f"{key}, states of {family}"] = {
                "max_robots": hist[-1][0] if hist else None,
                "reason": self.stops.get((key, family), "every planned M was timed"),
                "passes_s": {str(m): round(t, 3) for m, t, _, _ in hist},
                "states": {str(m): k for m, _, _, k in hist},
            }
        return out

    def cut(self) -> dict[str, str]:
        """Method key -> why its series stops before the plan's M (any family)."""
        return {key: f"states of {family}: {why}" for (key, family), why in self.stops.items()}


def planned_cells(plan: BenchPlan, out: Path) -> list[Any]:
    """Every timing cell ``plan`` may run into ``out`` (:meth:`TimingPhase.plan_cells`),
    its three-dimensional series' included."""
    plans = [plan, timing_plan_3d(plan)]
    sweep = TimingSweep(out / "timing.csv", None)
    return [c for p in plans if p is not None for c in TimingPhase(p, out, sweep).plan_cells()]


def run_timing(plan: BenchPlan, out: Path, progress: bool, resumed: Any = None) -> dict[str, Any]:
    """Phase 1; returns what ``bench.json`` records of it (with each sub-phase's cost).
    resumed: the check of ``timing.csv`` against the plan, if done before any work
    (``bench.job.run.check_folder``); None: checked here."""
    from tqdm import tqdm

    opts = {"desc": "timing", "unit": "cell", "file": sys.stderr, "dynamic_ncols": True}
    bar = tqdm(total=0, disable=not progress, **opts)
    sweep = TimingSweep(out / "timing.csv", bar)
    phase = TimingPhase(plan, out, sweep)
    sweep.start([] if resumed is not None else phase.plan_cells(), resumed)
    costs: dict[str, float] = {}

    def timed(name: str, fn: Any, *args: Any) -> Any:
        t0 = time.perf_counter()
        result = fn(*args)
        costs[name] = round(time.perf_counter() - t0, 1)
        return result

    try:
        with kernels_in_background("compiled" in plan.impls) as kernels:
            timed("states", phase.record_states, False)
        costs["kernels"] = round(kernels.waited_s + kernels.load_s, 1)  # after the states
        timed("states, compiled", phase.record_states, True)
        for r in range(plan.repeats):
            timed(f"pass {r}", phase.run_pass, r)
        from bench.job.solver_phase import SolverPhase

        solver = SolverPhase(phase)
        timed("solvers", solver.run_pass0)
        timed("solvers, measured", solver.run_pass1)
    finally:
        sweep.close()
        bar.close()
    more = {"kernels": kernels.record(), "solvers": solver.names}
    return {**series_record(phase, sweep, costs), **more, "solver_comparison": solver.record()}


def series_record(phase: TimingPhase, sweep: TimingSweep, costs: dict[str, float]) -> dict:
    """What ``bench.json`` records of a scaling series (2-D and 3-D): cells, cuts, costs."""
    return {
        "cells_run": sweep.done,
        "cells_skipped": sweep.skipped,
        "failed": sweep.failed,
        "qp_scaling": phase.scaling(),
        "cut": phase.cut(),
        "costs_s": costs,
        "order": phase.orders,
        "costs_by_method_s": {k: round(v, 1) for k, v in sorted(sweep.spent.items())},
    }
