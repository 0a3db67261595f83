"""The solver comparison of the timing phase (METHODS.md 4.5 and 5): :class:`SolverPhase`.

Every solver of :func:`bench.job.plan.plan_solvers` for both QP controllers, warm and
cold where the solver keeps a workspace (OSQP), replay view only, on the APF's states:
``cbf-distributed`` at ``plan.solver_robots``, ``cbf-central`` at
``plan.central_solver_robots`` (``FULL``: every M of the series, to 10^4), each swarm with
its own K and budget (``plan.states_at``; the largest swarms' budget, else
``solver_budget_s``). A cell whose key is a scaling cell's (the default solver, warm, at
that M) is that cell, already timed.

- *pass 0* (``solvers``): every configuration, M ascending; each cbf-central cell checks
  its answers (``bench.timing.answers``). A dense solver (``DENSE_SOLVERS``) is refused
  where the dense arrays of the QP would exceed ``DENSE_MAX_BYTES`` (the estimate is
  recorded), and beyond ``plan.qp_min_robots`` a configuration goes on only while its next
  pass is predicted to fit the budget (``bench.job.timing_phase.should_continue``).
- *pass 1* (``solvers, measured``): the strongest CBF of each implementation selected on
  pass 0 (``bench.claims.strongest``: the fastest checked configuration at each M and the
  strongest single configuration) is timed again, as repeat 1, wherever the series did not
  time it in pass 1 already: the figure the report and the claims read is that pass's.
"""

from __future__ import annotations

from typing import Any

from bench import defaults
from bench.job.plan import plan_solvers

DENSE_SOLVERS = ("daqp", "quadprog")  # back ends that take the QP as dense arrays
DENSE_MAX_BYTES = 2.0**30  # 1 GiB of dense P and G: refused beyond (memory and O(n^3) time)
# cbf-central's QP on the dense family at density 1, per robot: 2 velocity variables, K = 8
# speed rows, at most 1 tube row, about 1.2 pair rows (2.3 neighbours per robot, each
# pair one row; METHODS.md 9); a relaxation adds one slack variable and one row.
ROWS_PER_ROBOT = 8 + 1 + 1.2


def dense_bytes(robots: int, relaxed: bool = False) -> float:
    """Estimated bytes of cbf-central's P and G as dense float64 arrays at ``robots``."""
    n = (3 if relaxed else 2) * robots
    rows = (ROWS_PER_ROBOT + (1 if relaxed else 0)) * robots
    return 8.0 * (n * n + rows * n)


class SolverPhase:
    """The solver comparison's cells, its refusals and its pass-1 measurements."""

    def __init__(self, phase: Any) -> None:
        """phase: the ``bench.job.timing_phase.TimingPhase`` whose series it joins (its
        plan, sweep and cells, and its QP scaling rule)."""
        self.phase = phase
        self.plan = phase.plan
        self.names = plan_solvers(self.plan)
        self.refused: dict[str, str] = {}
        self.measured: list[str] = []
        self.selected: dict[str, Any] = {}

    def robots(self, controller: str) -> list[int]:
        p = self.plan
        if controller == "cbf-central" and p.central_solver_robots is not None:
            return sorted(p.central_solver_robots)
        return sorted(p.solver_robots)

    def _cells(self, controller: str, m: int, repeat: int) -> list[Any]:
        """Every configuration of ``controller`` at ``m`` in pass ``repeat``."""
        import controllers
        from controllers import solvers

        p, out = self.plan, []
        warm_start = "warm" in getattr(controllers.get_class(controller), "defaults", {})
        budget = p.budget_at(m) if p.is_large(m) else p.solver_budget_s
        kw: dict[str, Any] = {"budget_s": budget, "closed_loop": False, "repeat": repeat}
        if controller == "cbf-central":
            kw["check_answers"] = p.check_answers and repeat == 0
        for name in self.names:
            warm_options: list[bool | None] = [None]
            if warm_start and solvers.REGISTRY[name].backend.reuses_workspace:
                warm_options.append(False)
            for warm in warm_options:
                cell = self.phase.cell(
                    controller, m, solver=name, warm=warm, states_from=p.families[0], **kw
                )
                out.append(cell)
        return out

    def _scaling_texts(self, m: int, repeat: int) -> set[str]:
        from bench.tables import schema

        ph, family = self.phase, self.plan.families[0]
        cells = [
            ph._method_cell(sm, m, family, repeat)
            for sm in ph.methods
            if sm.qp and ph._in_plan(sm, family, m, repeat)
        ]
        return set(schema.cell_key_strings([c.key() for c in cells], schema.TIMING))

    def _own(self, cells: list[Any], m: int, repeat: int) -> list[Any]:
        """``cells`` but those that are scaling cells (timed by the series)."""
        from bench.tables import schema

        scaling = self._scaling_texts(m, repeat)
        texts = schema.cell_key_strings([c.key() for c in cells], schema.TIMING)
        seen: set[str] = set()
        out = []
        for c, t in zip(cells, texts, strict=True):
            if t not in scaling and t not in seen:
                seen.add(t)
                out.append(c)
        return out

    def planned(self) -> list[Any]:
        """Every cell the comparison may time (pass 0, and pass 1 of every configuration
        the selection could pick), for the resume check."""
        if not self.plan.solver_robots:
            return []
        out = []
        for controller in defaults.QP_CONTROLLERS:
            for m in self.robots(controller):
                out += self._own(self._cells(controller, m, 0), m, 0)
                if controller == "cbf-central" and self.plan.passes_at(m) > 1:
                    out += self._own(self._cells(controller, m, 1), m, 1)
        return out

    def _refusal(self, cell: Any, m: int, history: list[Any]) -> str:
        """Why ``cell`` is not timed ('' : it is)."""
        should_continue = self.phase.should_continue
        if cell.controller == "cbf-central" and cell.solver in DENSE_SOLVERS:
            need = dense_bytes(m)
            if need > DENSE_MAX_BYTES:
                return (
                    f"dense P and G of about {need / 2**30:.1f} GiB at M = {m} "
                    f"(> {DENSE_MAX_BYTES / 2**30:g} GiB)"
                )
        if history:
            ok, why = should_continue(history, m, self.plan)
            if not ok:
                return why
        return ""

    def run_pass0(self) -> None:
        ph = self.phase
        replay_pass_s = ph.replay_pass_s
        history: dict[str, list[tuple[int, float, bool, int]]] = {}
        stopped: dict[str, str] = {}
        for controller in defaults.QP_CONTROLLERS:
            for m in self.robots(controller):
                for cell in self._own(self._cells(controller, m, 0), m, 0):
                    track = f"{controller} {cell.solver} {cell.key()['warm']}"
                    why = stopped.get(track) or self._refusal(cell, m, history.get(track, []))
                    if why:
                        stopped.setdefault(track, why)
                        self.refused[f"{track} M={m}"] = why
                        continue
                    ph.sweep.run([cell], f"solvers {track} M={m}", "solvers")
                    rows = ph.sweep.rows_of(cell)
                    if rows is None or rows.empty:
                        stopped[track] = f"the cell at M = {m} failed"
                        continue
                    hit = bool(rows["budget_hit"].any())
                    history.setdefault(track, []).append((m, replay_pass_s(rows), hit, cell.states))

    def _pass0_rows(self) -> Any:
        """Pass 0's cbf-central rows: the series' cells and the comparison's own."""
        import pandas as pd

        from bench.tables import schema

        ph, family = self.phase, self.plan.families[0]
        cells = []
        for sm in ph.methods:
            neighbours = sm.form is None or sm.form.pairs == "neighbours"
            if sm.controller == "cbf-central" and neighbours:
                timed = ph.timed.get((sm.key, family), [])
                cells += [ph._method_cell(sm, m, family, 0) for m in timed]
        for m in self.robots("cbf-central"):
            cells += self._own(self._cells("cbf-central", m, 0), m, 0)
        frames = [r for r in (ph.sweep.rows_of(c) for c in cells) if r is not None and len(r)]
        return pd.concat(frames, ignore_index=True) if frames else schema.TIMING.empty()

    def run_pass1(self) -> None:
        """Time the selected configurations again (repeat 1) where the series did not."""
        from bench.claims import strongest
        from bench.tables import schema

        rows = self._pass0_rows()
        wanted: dict[int, set[strongest.Config]] = {}
        for impl in self.plan.impls:
            s = strongest.strongest(rows, impl)
            if s is None:
                continue
            self.selected[impl] = {
                "per_m": {str(p.robots): p.config.label for p in s.picks},
                "single": s.single.label if s.single is not None else None,
            }
            for p in s.picks:
                wanted.setdefault(p.robots, set()).add(p.config)
            if s.single is not None:
                for m in s.robots:
                    wanted.setdefault(m, set()).add(s.single)
        for m, cfgs in sorted(wanted.items()):
            if self.plan.passes_at(m) < 2:
                continue
            cells = self._own(self._cells("cbf-central", m, 1), m, 1)
            texts = schema.cell_key_strings([c.key() for c in cells], schema.TIMING)
            for cell, text in zip(cells, texts, strict=True):
                key = cell.key()
                if any(_is(cfg, key) for cfg in cfgs):
                    self.measured.append(text)
                    label = f"solvers, measured {cell.solver} M={m}"
                    self.phase.sweep.run([cell], label, "solvers, measured")

    def record(self) -> dict[str, Any]:
        """What ``bench.json`` records of the comparison."""
        return {
            "solvers": self.names,
            "refused": dict(self.refused),
            "selected": dict(self.selected),
            "measured_cells": len(self.measured),
        }


def _is(cfg: Any, key: dict[str, Any]) -> bool:
    """Whether a cell key is configuration ``cfg`` (``bench.claims.strongest.Config``)."""
    import math

    return (
        key["impl"] == cfg.impl
        and key["solver"] == cfg.solver
        and key["warm"] == cfg.warm
        and key["relax"] == cfg.relax
        and math.isclose(float(key["tol"]), cfg.tol, rel_tol=1e-9)
        and key.get("decompose", "-") == cfg.decompose
    )
