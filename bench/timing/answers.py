"""The answer check of a centralized QP cell (METHODS.md 4.5, "Answers checked").

A timing cell with ``check_answers`` replays a few of its recorded states again after its
timed passes, untimed: a fresh controller (``reset()``), the chosen states in their order,
one all-robots call each. After each call it takes the QP the call solved (the full QP,
``controller.qp``, or the compiled call's ``full_qp()``) and its solution, and holds them
to the independent cvxpy formulation (``controllers.solvers.cvxpy_reference``) of the
same QP:

- *feasibility*: the largest row excess max(G x - h) of the answer [row units];
- *optimality*: the objective gap |J(x) - J*| / max(1, J*), J the QP's cost with its
  constant (sum |v_i - v_hat_i|^2 plus the slack cost, m^2/s^2), J* cvxpy's optimum;
- the largest velocity difference |v - v*| [m/s] (the optimum is unique: P is positive
  definite on the velocities).

A check *passes* when every checked state's excess is at most ``ROW_TOL`` (the controller's
``row_check_tol``), its objective gap at most ``OBJECTIVE_RTOL`` and no call braked; a
braked call (no answer) fails it. The reference optimum of one QP is computed once per
process (cached by the QP's arrays), so every configuration of one swarm shares it.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.timing.protocol import call_centralized
from bench.timing.states import State

CHECK_STATES = 3  # states checked per cell: the first, middle and last recorded one
ROW_TOL = 1e-5  # row excess allowed (METHODS.md 4.3, row_check_tol)
OBJECTIVE_RTOL = 1e-5  # |J - J*| / max(1, J*) allowed (the solver tests' tolerance)


@dataclass(frozen=True)
class AnswerCheck:
    """What :func:`check_answers` found: states checked, the worst row excess, objective gap
    and velocity difference over them (NaN where a call braked), and the verdict."""

    states: int
    row_violation: float
    objective_gap: float
    velocity_gap: float
    passed: bool

    def columns(self) -> dict[str, Any]:
        """The ``timing.csv`` columns of the check."""
        return {
            "answers_checked": self.states,
            "answer_row_violation": self.row_violation,
            "answer_objective_gap": self.objective_gap,
            "answer_velocity_gap": self.velocity_gap,
            "answers_ok": self.passed,
        }


NOT_CHECKED = {
    "answers_checked": 0,
    "answer_row_violation": math.nan,
    "answer_objective_gap": math.nan,
    "answer_velocity_gap": math.nan,
    "answers_ok": False,
}
"""The check columns of a row whose cell was not checked."""


def chosen(n: int, k: int = CHECK_STATES) -> list[int]:
    """The indices of the states checked among ``n``: ``k`` evenly spaced, first and last
    included (all of them when n <= k)."""
    if n <= k:
        return list(range(n))
    return sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})


def _digest(qp: Any) -> str:
    h = hashlib.sha1()
    for a in (qp.P.data, qp.P.indices, qp.q, qp.G.data, qp.G.indices, qp.G.indptr, qp.h):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


_REFERENCES: dict[str, tuple[float, np.ndarray] | None] = {}
_MAX_REFERENCES = 512


def reference(qp: Any) -> tuple[float, np.ndarray] | None:
    """cvxpy's optimum J* and solution x* of ``qp`` (None: cvxpy found none), cached per
    process by the QP's arrays."""
    from controllers import solvers

    key = _digest(qp)
    if key not in _REFERENCES:
        if len(_REFERENCES) >= _MAX_REFERENCES:
            _REFERENCES.clear()
        ref = solvers.create("cvxpy").solve(qp)
        ok = ref.found and ref.x is not None
        _REFERENCES[key] = (qp.objective(ref.x), np.asarray(ref.x)) if ok else None
    return _REFERENCES[key]


def solved_qp(controller: Any) -> tuple[Any, np.ndarray | None]:
    """The full QP of the controller's last call and its solution (None: braked)."""
    compiled = getattr(controller, "compiled", None)
    qp = compiled.full_qp() if compiled is not None else controller.qp
    return qp, controller.x


def with_check(
    rows: list[dict[str, Any]],
    controller: Any,
    states: list[State],
    check: bool,
    passes: Sequence[Any] = (),
) -> list[dict[str, Any]]:
    """A timing cell's rows with the check columns: :func:`check_answers` with the replay's
    call where ``check`` is asked, the controller has a centralized QP and none of the
    cell's timed ``passes`` (``Samples``) hit its budget, else :data:`NOT_CHECKED` (a
    configuration too slow for its budget is no candidate: its check would cost as much)."""
    from bench.timing.protocol import CENTRALIZED

    checked = dict(NOT_CHECKED)
    fits = not any(p.budget_hit for p in passes)
    if check and fits and CENTRALIZED in controller.modes and hasattr(controller, "qp"):
        checked = check_answers(controller, states, answer_call).columns()
    return [{**row, **checked} for row in rows]


def answer_call(controller: Any, state: State) -> None:
    """One untimed all-robots call on ``state``, as the replay makes it (its sensed pairs)."""
    import controllers

    nb = controllers.find_neighbours(state.positions, float(controller.sense_radius))
    call_centralized(controller, state, nb)


def check_answers(controller: Any, states: list[State], call: Any) -> AnswerCheck:
    """Check ``controller``'s answers on the chosen ones of ``states``; ``call(controller,
    state)`` makes one all-robots call (the timing protocol's)."""
    controller.reset()
    rows, gaps, dv = [], [], []
    passed = True
    picks = chosen(len(states))
    for k in picks:
        call(controller, states[k])
        qp, x = solved_qp(controller)
        if qp is None or x is None:
            passed = False
            rows.append(math.nan)
            gaps.append(math.nan)
            dv.append(math.nan)
            continue
        excess = float(np.max(qp.G @ x - qp.h, initial=0.0))
        ref = reference(qp)
        if ref is None:  # cvxpy found no optimum: the answer cannot be confirmed
            passed = False
            rows.append(excess)
            gaps.append(math.nan)
            dv.append(math.nan)
            continue
        j_ref, x_ref = ref
        gap = abs(qp.objective(x) - j_ref) / max(1.0, abs(j_ref))
        n_v = qp.n_v
        rows.append(excess)
        gaps.append(gap)
        dv.append(float(np.max(np.abs(x[:n_v] - x_ref[:n_v]), initial=0.0)))
        passed = passed and excess <= ROW_TOL and gap <= OBJECTIVE_RTOL
    return AnswerCheck(
        states=len(picks),
        row_violation=_worst(rows),
        objective_gap=_worst(gaps),
        velocity_gap=_worst(dv),
        passed=passed and bool(picks),
    )


def _worst(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < len(values) or not finite:
        return math.nan
    return max(finite)
