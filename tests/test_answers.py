"""The answer check of a centralized QP cell (``bench.timing.answers``, METHODS.md 4.5)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.timing import answers
from bench.timing.answers import answer_call
from bench.timing.cells import TimingCell, reference_states, run_timing_cell


def small_cell(**kw: object) -> TimingCell:
    settings: dict[str, object] = {"check_answers": True, **kw}
    return TimingCell(
        controller="cbf-central",
        robots=20,
        states=5,
        horizon_s=1.0,
        closed_loop=False,
        **settings,  # type: ignore[arg-type]
    )


def test_chosen_states_are_first_middle_last() -> None:
    assert answers.chosen(40) == [0, 20, 39]
    assert answers.chosen(2) == [0, 1]
    assert answers.chosen(10, 4) == [0, 3, 6, 9]


@pytest.mark.parametrize("kw", [{}, {"solver": "highs"}, {"params": {"decompose": True}}])
def test_a_right_answer_passes(kw: dict[str, object]) -> None:
    rows = run_timing_cell(small_cell(**kw))
    assert rows and all(r["answers_ok"] for r in rows)
    r = rows[0]
    assert r["answers_checked"] == 3
    assert r["answer_row_violation"] <= answers.ROW_TOL
    assert r["answer_objective_gap"] <= answers.OBJECTIVE_RTOL
    assert r["answer_velocity_gap"] < 1e-3


def test_a_wrong_answer_fails() -> None:
    """An answer off by 0.05 m/s in one velocity is not the optimum (and may break a row)."""
    cell = small_cell()
    sc = cell.build_scenario()
    states = reference_states(cell, sc)
    ctrl = cell.make_controller(sc)

    def off(controller: object, state: object) -> None:
        answer_call(controller, state)  # type: ignore[arg-type]
        x = np.array(controller.x)  # type: ignore[attr-defined]
        x[0] += 0.05
        controller.x = x  # type: ignore[attr-defined]

    got = answers.check_answers(ctrl, states, off)
    assert not got.passed and got.objective_gap > answers.OBJECTIVE_RTOL
    right = answers.check_answers(ctrl, states, answer_call)
    assert right.passed


def test_an_unchecked_cell_says_so() -> None:
    rows = run_timing_cell(small_cell(check_answers=False))
    assert all(r["answers_checked"] == 0 and not r["answers_ok"] for r in rows)


def test_a_cell_over_its_budget_is_not_checked() -> None:
    """A configuration whose pass did not fit its budget is no candidate: not checked."""
    rows = run_timing_cell(small_cell(budget_s=1e-9))
    assert all(r["budget_hit"] for r in rows)
    assert all(r["answers_checked"] == 0 and not r["answers_ok"] for r in rows)
