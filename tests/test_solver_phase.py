"""The timing phase's solver comparison (``bench.job.solver_phase``, METHODS.md 4.5, 5):
which cells it plans, what it refuses with its estimate, what it times again in pass 1."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pandas as pd
import pytest
from test_strongest import row, table

from bench.job import solver_phase
from bench.job.plan import DEFAULT, FULL
from bench.job.solver_phase import SolverPhase
from bench.job.timing_phase import TimingPhase

SMALL = replace(
    DEFAULT,
    robots=(5, 10, 20),
    qp_min_robots=10,
    solver_robots=(20,),
    solvers=("osqp", "daqp", "piqp"),
    large=None,
    density_robots=10,
)


class Sweep:
    """Records the cells run; every cell's replay 'takes' 0.1 s."""

    def __init__(self) -> None:
        self.cells: list[Any] = []
        self.bar = SimpleNamespace(set_postfix_str=lambda text: None)

    def run(self, cells: list[Any], label: str, account: str = "") -> None:
        self.cells += cells

    def rows_of(self, cell: Any) -> Any:
        return pd.DataFrame(
            {
                "view": ["replay"],
                "mode": ["centralized"],
                "unit": ["step"],
                "mean_us": [2.5e3],
                "calls": [40],
                "budget_hit": [False],
            }
        )


def test_dense_bytes_estimate() -> None:
    assert solver_phase.dense_bytes(1000) == pytest.approx(8 * (2000**2 + 10_200 * 2000))
    assert solver_phase.dense_bytes(10_000) > solver_phase.DENSE_MAX_BYTES
    assert solver_phase.dense_bytes(1000) < solver_phase.DENSE_MAX_BYTES


def test_full_plans_cbf_central_at_every_m_and_the_default_at_two(tmp_path: Path) -> None:
    assert FULL.central_solver_robots == FULL.robots and FULL.robots[-1] == 10_000
    assert DEFAULT.central_solver_robots is None and DEFAULT.solver_robots == (20, 100)
    phase = TimingPhase(replace(FULL, solvers=("osqp", "piqp")), tmp_path, Sweep())  # type: ignore[arg-type]
    sp = SolverPhase(phase)
    assert sp.robots("cbf-central") == list(FULL.robots)
    assert sp.robots("cbf-distributed") == [20, 100]


def test_pass0_refuses_dense_solvers_with_the_estimate(tmp_path: Path) -> None:
    plan = replace(SMALL, central_solver_robots=(20,))
    sweep = Sweep()
    phase = TimingPhase(plan, tmp_path, sweep)  # type: ignore[arg-type]
    sp = SolverPhase(phase)
    real = solver_phase.dense_bytes
    try:  # make M = 20 "too large" for a dense solver
        solver_phase.dense_bytes = lambda robots, relaxed=False: 4.0 * 2**30  # type: ignore[assignment]
        sp.run_pass0()
    finally:
        solver_phase.dense_bytes = real  # type: ignore[assignment]
    assert "cbf-central daqp cold M=20" in sp.refused
    assert "4.0 GiB" in sp.refused["cbf-central daqp cold M=20"]
    timed = {(c.controller, c.solver, c.warm) for c in sweep.cells}
    assert ("cbf-central", "daqp", None) not in timed
    # cbf-distributed: per-robot QPs, never refused (daqp, its default, is the scaling cell)
    assert ("cbf-distributed", "osqp", None) in timed and ("cbf-distributed", "piqp", None) in timed
    assert ("cbf-central", "osqp", False) in timed and ("cbf-central", "piqp", None) in timed
    assert ("cbf-central", "osqp", None) not in timed  # the scaling cell, timed by the series
    assert all(c.check_answers for c in sweep.cells if c.controller == "cbf-central")
    assert all(c.repeat == 0 and not c.closed_loop for c in sweep.cells)


def test_pass1_times_the_selected_configuration_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """piqp wins M = 20 on pass 0: it is timed again as repeat 1; the default (a series
    method, timed in pass 1 by the series) is not timed here."""
    sweep = Sweep()
    phase = TimingPhase(SMALL, tmp_path, sweep)  # type: ignore[arg-type]
    sp = SolverPhase(phase)
    rows = [row("osqp", m, 0, 10.0 * m) for m in (5, 10, 20)]
    rows += [row("piqp", 20, 0, 50.0), row("daqp", 20, 0, 900.0)]
    monkeypatch.setattr(sp, "_pass0_rows", lambda: table(rows))
    sp.run_pass1()
    again = [(c.solver, c.robots, c.repeat) for c in sweep.cells]
    assert again == [("piqp", 20, 1)]
    assert sp.selected["python"]["per_m"] == {
        "5": "osqp, warm",
        "10": "osqp, warm",
        "20": "piqp, cold",
    }
    assert sp.selected["python"]["single"] == "osqp, warm"
    assert sp.record()["measured_cells"] == 1
