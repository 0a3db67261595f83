"""Claim (a): the APF is faster than the CBF, centralized and distributed (CBF/APF factors).

See the ``bench.claims`` docstring for the rows compared and the units.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from bench.claims.common import (
    APF_CENTRAL,
    APF_DISTRIBUTED,
    CBF_CENTRAL,
    CBF_DISTRIBUTED,
    FAILS,
    HOLDS,
    INSUFFICIENT,
    ClaimResult,
    algorithmic_us,
    fmt_g,
    series,
)

_PAIRS = (
    ("centralized", APF_CENTRAL, CBF_CENTRAL),
    ("distributed", APF_DISTRIBUTED, CBF_DISTRIBUTED),
)
PRIMARY_UNIT = {"centralized": "step", "distributed": "robot"}


def _span(lo: float, hi: float) -> str:
    """'5x' or '5.12-69x'."""
    a, b = fmt_g(lo), fmt_g(hi)
    return f"{a}x" if a == b else f"{a}-{b}x"


def claim_apf_faster(df: pd.DataFrame) -> ClaimResult:
    """(a) APF is faster than CBF, centralized and distributed, at every common M.

    Factor = CBF time / APF time at each robot count measured for both, for both
    units (per step and per robot), on the total median and on the algorithmic
    part (:func:`algorithmic_us`). The verdict uses each mode's own unit
    (``PRIMARY_UNIT``): per step for centralized (the one call; per robot is the
    same ratio), per robot for distributed (what each robot's processor computes).
    The distributed per-step figure, the slowest of M robot calls at a state, is
    in the table but not in the verdict: a maximum over M calls picks up every
    scheduler preemption (a time slice of milliseconds on a shared machine), so it
    measures the machine's load more than the controller. Holds when every
    verdict factor exceeds 1 in both modes; does not hold when any is <= 1;
    insufficient data when a mode has no common M (and no mode fails).
    """
    title = "APF is faster than CBF, both centralized and distributed"
    paper = (
        "our method possesses a much higher calculation speed than the CBF method "
        "whether centralized or distributed"
    )
    rows: list[dict[str, Any]] = []
    missing: list[str] = []
    for mode, apf_m, cbf_m in _PAIRS:
        found = False
        for unit in ("step", "robot"):
            primary = unit == PRIMARY_UNIT[mode]
            a = series(df, apf_m, unit).set_index("robots")
            c = series(df, cbf_m, unit).set_index("robots")
            common = sorted(set(a.index) & set(c.index))
            if not common:
                continue
            found = found or primary
            a_alg, c_alg = algorithmic_us(a), algorithmic_us(c)
            for m in common:
                rows.append(
                    {
                        "mode": mode,
                        "unit": unit,
                        "robots": int(m),
                        "apf_us": float(a.at[m, "median_us"]),
                        "cbf_us": float(c.at[m, "median_us"]),
                        "factor": float(c.at[m, "median_us"] / a.at[m, "median_us"]),
                        "apf_alg_us": float(a_alg.at[m]),
                        "cbf_alg_us": float(c_alg.at[m]),
                        "factor_alg": float(c_alg.at[m] / a_alg.at[m]),
                        "primary": primary,
                    }
                )
        if not found:
            missing.append(mode)
    table = pd.DataFrame(
        rows,
        columns=[
            "mode", "unit", "robots", "apf_us", "cbf_us", "factor",
            "apf_alg_us", "cbf_alg_us", "factor_alg", "primary",
        ],
    )  # fmt: skip
    numbers: dict[str, Any] = {"units": dict(PRIMARY_UNIT)}
    verdict_rows = table[table["primary"].astype(bool)]
    for mode in ("centralized", "distributed"):
        sub = verdict_rows[verdict_rows["mode"] == mode]
        if sub.empty:
            continue
        numbers[f"{mode}_factor_min"] = float(sub["factor"].min())
        numbers[f"{mode}_factor_max"] = float(sub["factor"].max())
        numbers[f"{mode}_factor_alg_min"] = float(sub["factor_alg"].min())
        numbers[f"{mode}_factor_alg_max"] = float(sub["factor_alg"].max())
        numbers[f"{mode}_robots"] = sorted(int(m) for m in sub["robots"].unique())
    failing_total = verdict_rows[~(verdict_rows["factor"] > 1.0)]
    failing_alg = verdict_rows[
        verdict_rows["factor_alg"].notna() & ~(verdict_rows["factor_alg"] > 1.0)
    ]
    parts = []
    for mode in ("centralized", "distributed"):
        if f"{mode}_factor_min" in numbers:
            ms = numbers[f"{mode}_robots"]
            total = _span(numbers[f"{mode}_factor_min"], numbers[f"{mode}_factor_max"])
            alg = _span(numbers[f"{mode}_factor_alg_min"], numbers[f"{mode}_factor_alg_max"])
            parts.append(
                f"{mode} (per {PRIMARY_UNIT[mode]}), CBF/APF = {total} on the total median and "
                f"{alg} on the algorithmic part over M = {ms[0]}..{ms[-1]}"
            )
    summary = "; ".join(parts)
    if not failing_total.empty or not failing_alg.empty:
        verdict = FAILS
        bad = pd.concat([failing_total, failing_alg]).drop_duplicates()
        where = ", ".join(
            f"{r.mode} per {r.unit} at M = {r.robots} (total {fmt_g(r.factor)}x, "
            f"algorithmic {fmt_g(r.factor_alg)}x)"
            for r in bad.itertuples()
        )
        explanation = (
            f"Does not hold: the CBF is as fast as or faster than the APF at {where}. "
            f"Over all common robot counts, {summary}."
        )
    elif missing:
        verdict = INSUFFICIENT
        explanation = (
            f"No robot count was measured for both APF and CBF in the {' and '.join(missing)} "
            "mode, so the claim cannot be checked there."
        )
        if summary:
            explanation += f" Where it can: {summary}."
    else:
        verdict = HOLDS
        explanation = (
            f"The APF is faster at every robot count measured for both, on the total time and "
            f"on the algorithmic part alone (geometry + build + solve, without interpreter "
            f"overhead): {summary}."
        )
    other = table[(table["mode"] == "distributed") & ~table["primary"].astype(bool)]
    if not other.empty:
        explanation += (
            f" The distributed per-step factor (slowest of M robot calls at a state; "
            f"{_span(float(other['factor'].min()), float(other['factor'].max()))}) is in the "
            "table but not in the verdict: a maximum over M calls picks up scheduler "
            "preemptions on a shared machine."
        )
    return ClaimResult("a", title, paper, verdict, explanation, numbers, table)
