"""Claim (d): the paper's explanation of the CBF's cost, contradictory constraints.

Counts infeasible CBF solves in the timing and safety tables and classifies the
safety runs with infeasible solves (``FEASIBILITY_NOTE``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from bench.claims.common import (
    FAILS,
    HOLDS,
    INFEASIBLE_SHARE,
    INSUFFICIENT,
    ON_LIMIT_M,
    SLACK_USED,
    VIEW,
    ClaimResult,
    fmt_g,
)

FEASIBILITY_NOTE = (
    "With every barrier value h >= 0 the hard CBF-QP is always feasible: v = 0 satisfies "
    "every row (pair rows -2 p_ij^T (v_i - v_j) <= gamma_m h_ij, tube rows "
    "-grad d_t^T v_i <= gamma_t h_t, and the speed polygon, which contains the origin). "
    "Infeasibility can therefore only follow a state that already violates a barrier "
    "(h < 0): the forward-Euler step overshooting a boundary the continuous-time "
    "controller would keep, or slack used by a relaxed controller. A solve counted as "
    "infeasible while every h >= 0 is a solver failure (iteration limit, tolerance), not a "
    "contradiction between constraints."
)


def claim_infeasibility(timing: pd.DataFrame | None, safety: pd.DataFrame | None) -> ClaimResult:
    """(d) The paper's explanation of CBF slowness: contradictory constraints, no solution.

    Counts infeasible solves of the CBF controllers in the timing table (per view;
    centralized cells count per step, distributed cells per robot call, from the
    rows of that unit, so a cell is not counted twice) and infeasible solves,
    recoveries, violation steps and slack in the safety runs. The explanation holds
    only if at least ``INFEASIBLE_SHARE`` of the timed CBF solves were infeasible;
    safety runs with infeasible solves are classified by what preceded them (see
    ``FEASIBILITY_NOTE``): a violation or slack; a margin within ``ON_LIMIT_M`` of
    the limit or below it (a barrier value a hair below zero, within the violation
    tolerance, already makes the hard QP infeasible); or both margins clear (a
    solver failure, or a tube row: h_t = d_t - r_s' can be negative while the wall
    is still r_s away).
    """
    title = "CBF slowness comes from contradictory constraints (no QP solution)"
    paper = (
        "for a dense and complex environment, inequality constraints of the CBF method may "
        "become contradictory, which leads to no solution to the QP problem"
    )
    rows: list[dict[str, Any]] = []
    numbers: dict[str, Any] = {"threshold_share": INFEASIBLE_SHARE}
    timed_calls = timed_infeasible = 0
    if timing is not None and not timing.empty:
        for ctrl, unit in (("cbf-central", "step"), ("cbf-distributed", "robot")):
            sub = timing[(timing["controller"] == ctrl) & (timing["unit"] == unit)]
            for view, grp in sub.groupby("view", sort=True):
                calls = int(grp["calls"].sum())
                inf = int(grp["infeasible"].sum())
                rows.append(
                    {
                        "source": f"timing ({view})",
                        "controller": ctrl,
                        "cells_or_runs": len(grp),
                        "solves": calls,
                        "infeasible": inf,
                        "recoveries": np.nan,
                        "runs_with_violation": np.nan,
                        "infeasible_runs": "",
                        "max_slack": np.nan,
                    }
                )
                if view == VIEW:
                    timed_calls += calls
                    timed_infeasible += inf
    inf_kinds = {"violation": 0, "on_limit": 0, "clear": 0}
    safety_infeasible = 0
    if safety is not None and not safety.empty:
        for (ctrl, relax), grp in safety[safety["controller"] != "apf"].groupby(
            ["controller", "relax"], sort=True
        ):
            viol = grp["violation_steps"] > 0
            slack = grp["max_slack"].fillna(0.0) > SLACK_USED
            has_inf = grp["infeasible"] > 0
            margin = grp[["min_pair_margin_m", "min_boundary_margin_m"]].min(axis=1)
            on_limit = margin.fillna(np.inf) < ON_LIMIT_M
            kinds = {
                "violation": int((has_inf & (viol | slack)).sum()),
                "on_limit": int((has_inf & ~viol & ~slack & on_limit).sum()),
                "clear": int((has_inf & ~viol & ~slack & ~on_limit).sum()),
            }
            for k, v in kinds.items():
                inf_kinds[k] += v
            safety_infeasible += int(grp["infeasible"].sum())
            rows.append(
                {
                    "source": f"safety (relax={relax})",
                    "controller": ctrl,
                    "cells_or_runs": len(grp),
                    "solves": np.nan,
                    "infeasible": int(grp["infeasible"].sum()),
                    "recoveries": int(grp["recoveries"].sum()),
                    "runs_with_violation": int(viol.sum()),
                    "infeasible_runs": (
                        f"{int(has_inf.sum())} ({kinds['violation']}/{kinds['on_limit']}/"
                        f"{kinds['clear']})"
                    ),
                    "max_slack": float(grp["max_slack"].max()),
                }
            )
    table = pd.DataFrame(
        rows,
        columns=[
            "source", "controller", "cells_or_runs", "solves", "infeasible",
            "recoveries", "runs_with_violation", "infeasible_runs", "max_slack",
        ],
    )  # fmt: skip
    numbers.update(
        {
            "timed_solves": timed_calls,
            "timed_infeasible": timed_infeasible,
            "safety_infeasible": safety_infeasible,
            "safety_infeasible_runs": dict(inf_kinds),
        }
    )
    if table.empty:
        return ClaimResult(
            "d", title, paper, INSUFFICIENT,
            "No CBF timing cells or CBF safety runs were measured. " + FEASIBILITY_NOTE,
            numbers, table,
        )  # fmt: skip
    share = timed_infeasible / timed_calls if timed_calls else float("nan")
    numbers["timed_infeasible_share"] = share
    n_inf_runs = sum(inf_kinds.values())
    failures = ""
    if n_inf_runs:
        failures = (
            f" Of the {n_inf_runs} safety run(s) with infeasible solves, {inf_kinds['violation']} "
            f"had a violation or used slack, {inf_kinds['on_limit']} rode a limit (a min margin "
            f"below {fmt_g(ON_LIMIT_M)} m: a barrier value at or a hair below zero, within the "
            f"violation tolerance, already makes the hard QP infeasible) and "
            f"{inf_kinds['clear']} stayed clear of both limits (solver failures, or tube rows, "
            "whose h_t = d_t - r_s' can be negative while the wall is still r_s away)."
        )
    counts = (
        f"{timed_infeasible:,} of {timed_calls:,} timed CBF solves (replay view) were infeasible "
        f"({fmt_g(100 * share, 2) if timed_calls else 'n/a'} %), and the safety runs counted "
        f"{safety_infeasible:,} infeasible solves in total."
    )
    if timed_calls and share >= INFEASIBLE_SHARE:
        verdict = HOLDS
        explanation = (
            f"{counts} At least {INFEASIBLE_SHARE:.0%} of the timed solves were infeasible, "
            "so recovery re-solves can account for part of the CBF's cost; by the "
            "feasibility argument below each of them follows a state on or past a limit." + failures
        )
    elif not timed_calls:
        verdict = INSUFFICIENT
        explanation = f"{counts} No CBF solves were timed, so the cost cannot be attributed."
    else:
        verdict = FAILS
        explanation = (
            f"{counts} Infeasibility is too rare to explain the CBF's calculation time: its "
            "cost is that of building and solving a feasible QP at every step." + failures
        )
    return ClaimResult("d", title, paper, verdict, explanation, numbers, table)
