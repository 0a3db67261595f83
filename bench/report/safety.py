"""``REPORT.md`` section 3: safety margins and QP diagnostics over seeds, cbf-central's
pair forms side by side, the acceleration-level CBFs' runs (order 2, a table of their
own), and which rows rest on fewer seeds than the bench planned."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from bench import claims
from bench.report.markdown import DASH, TextTable, fmt, fmt_floor, md_table, not_run
from bench.safety.order2 import ORDER2, is_order2, series_orders
from bench.safety.summary import GROUP_COLUMNS, series_texts, summarize_safety
from bench.tables.schema import NA

MARGIN_FLOOR_M = 1e-6  # margins below the violation tolerance (bench.sim.metrics) print as 0


def _mean_ci(
    row: pd.Series,
    col: str,
    sig: int = 3,
    worst: str | None = None,
    floor: float | None = None,
    scale: float = 1.0,
) -> str:
    """'mean ± half width (worst)', all times ``scale``; magnitudes below ``floor`` print as 0."""
    mean = scale * row.get(f"{col}_mean", np.nan)
    ci = scale * row.get(f"{col}_ci", np.nan)
    text = fmt_floor(mean, floor, sig)
    if text == DASH:
        return DASH
    if isinstance(ci, float) and math.isfinite(ci) and ci > 0 and fmt_floor(ci, floor) != "0":
        text += f" ± {fmt(ci, 2)}"
    if worst is not None:
        w = scale * row.get(f"{col}_{worst}", np.nan)
        text += f" ({fmt_floor(w, floor, sig)})"
    return text


def _counts(row: pd.Series, col: str) -> str:
    """A count over seeds: the total over seeds, and the largest of one run if not 0."""
    mean, n = row.get(f"{col}_mean", np.nan), int(row["seeds"])
    if not (isinstance(mean, float) and math.isfinite(mean)):
        return DASH
    total = int(round(mean * n))
    if total == 0:
        return "0"
    return f"{fmt(total)} (max {fmt(int(row.get(f'{col}_max', 0)))})"


def seeds_text(row: pd.Series) -> str:
    """'10', or '2 of 10' for a trimmed set (fewer seeds than planned)."""
    n, planned = int(row["seeds"]), int(row.get("planned_seeds", row["seeds"]))
    return f"{n} of {planned}" if n < planned else str(n)


def _arrived(row: pd.Series) -> str:
    """Mean arrived / total robots per run ('20/20' when every seed arrived fully)."""
    return f"{fmt(row['arrived_mean'])}/{fmt(row['total_mean'])}"


# A table column: header, alignment ("l" or "r"), and the cell of a summary row.
Column = tuple[str, str, Callable[[pd.Series], str]]


def _table(summ: pd.DataFrame, columns: list[Column]) -> str:
    rows = [[cell(r) for _, _, cell in columns] for _, r in summ.iterrows()]
    headers = [header for header, _, _ in columns]
    return md_table(headers, rows, align="".join(a for _, a, _ in columns)) + "\n"


def _margin_columns(variant: Callable[[pd.Series], str]) -> list[Column]:
    def margin(col: str) -> Callable[[pd.Series], str]:
        return lambda r: _mean_ci(r, col, worst="min", floor=MARGIN_FLOOR_M)

    def ended(r: pd.Series) -> str:
        n = r["seeds"]
        return f"{round(r['stalled_mean'] * n)}/{round(r['timeout_mean'] * n)}"

    return [
        ("scenario", "l", lambda r: r["scenario"]),
        ("controller", "l", lambda r: r["controller"]),
        ("relax", "l", variant),
        ("seeds", "r", seeds_text),
        ("arrived", "r", _arrived),
        ("last arrival [s]", "r", lambda r: _mean_ci(r, "last_arrival_s")),
        ("min pair margin [m]", "r", margin("min_pair_margin_m")),
        ("min boundary margin [m]", "r", margin("min_boundary_margin_m")),
        ("violation steps", "r", lambda r: _counts(r, "violation_steps")),
        (
            "max penetration [m]",
            "r",
            lambda r: fmt_floor(r["max_penetration_m_max"], MARGIN_FLOOR_M),
        ),
        ("stalled/timeout", "r", ended),
    ]


def _diagnostics_columns(variant: Callable[[pd.Series], str]) -> list[Column]:
    def infeasible(r: pd.Series) -> str:
        text = _counts(r, "infeasible")
        pair = int(round(r.get("infeasible_pair_mean", 0.0) * r["seeds"]))
        return f"{text}, {pair} with h_ij < 0" if pair else text

    return [
        ("scenario", "l", lambda r: r["scenario"]),
        ("controller", "l", lambda r: r["controller"]),
        ("solver", "l", lambda r: r["solver"]),
        ("relax", "l", variant),
        ("solves", "r", lambda r: _counts(r, "solves")),
        ("infeasible", "r", infeasible),
        ("failed", "r", lambda r: _counts(r, "failed")),
        ("recoveries", "r", lambda r: _counts(r, "recoveries")),
        ("brakes", "r", lambda r: _counts(r, "brakes")),
        ("max slack", "r", lambda r: fmt_floor(r["max_slack_max"], claims.SLACK_USED)),
    ]


def _motion_columns(variant: Callable[[pd.Series], str]) -> list[Column]:
    return [
        ("scenario", "l", lambda r: r["scenario"]),
        ("controller", "l", lambda r: r["controller"]),
        ("relax", "l", variant),
        ("chatter [m/s²]", "r", lambda r: _mean_ci(r, "chatter_mps2")),
        ("reversals [%]", "r", lambda r: _mean_ci(r, "reversal_share", scale=100.0)),
        ("mean speed [m/s]", "r", lambda r: _mean_ci(r, "mean_speed_mps")),
        ("progress ds/dt [m/s]", "r", lambda r: _mean_ci(r, "progress_speed_mps")),
        ("path length [m]", "r", lambda r: _mean_ci(r, "path_length_m")),
        ("throughput [robots/s]", "r", lambda r: _mean_ci(r, "throughput_robots_per_s")),
    ]


def step_sizes(scenario_names: list[str]) -> str:
    """'paper-sine 0.01 s, ...': each scenario's integration step dt (a dash if unknown)."""
    from bench.sim import scenarios

    parts = []
    for name in scenario_names:
        try:
            dt = fmt(scenarios.get(name).dt)
        except ValueError:
            dt = DASH
        parts.append(f"{name} {dt} s")
    return ", ".join(parts)


def _trimmed_note(summ: pd.DataFrame, run: Mapping[str, Any]) -> str:
    """Which rows rest on fewer seeds than the bench planned (``bench.json``), or ''."""
    trimmed = summ[summ["seeds"] < summ["planned_seeds"]]
    absent = set(run.get("planned") or {}) - set(series_texts(summ))
    if len(trimmed) or absent:
        missing = (
            f"; {len(absent)} planned series have no run at all (section 8 names them)"
            if absent
            else ""
        )
        return (
            f"**Trimmed**: the bench's safety phase left seeds out (`bench.json`, "
            f"`safety.trimmed`): {len(trimmed)} row(s) below read 'N of K' seeds and rest on "
            f"N of the K planned seeds{missing}; their intervals and everything judged on "
            "them are inconclusive (trimmed). Running `tubebench bench` again into the same "
            "folder adds the seeds left out.\n"
        )
    if run.get("left_out") and not run.get("planned"):
        return (
            "**Trimmed**: the bench's safety phase left seeds out at its deadline ("
            + "; ".join(map(str, run["left_out"]))
            + "), and its `bench.json` does not say which rows lack them: every interval "
            "below may rest on fewer seeds than planned (inconclusive (trimmed)).\n"
        )
    return ""


def _variant(
    summ: pd.DataFrame, safety: pd.DataFrame
) -> tuple[pd.DataFrame, Callable[[pd.Series], str]]:
    """``summ`` with each row's series, and the relax column's cell: the relax mode, gammas
    where they vary, the pair form, and every other setting that differs between rows so
    that no two rows of other runs look alike: a key column (a disturbance level, the
    margin, impl) or the horizon t_max, a setting of each series (docs/METHODS.md 6.1)."""
    gammas = summ.loc[summ["controller"] != "apf", ["gamma_m", "gamma_t"]].drop_duplicates()
    vary_gamma = len(gammas) > 1
    shown = ("scenario", "controller", "relax", "gamma_m", "gamma_t", "pairs")
    alike = summ.astype({c: str for c in GROUP_COLUMNS}).groupby(list(shown), dropna=False)
    varying = [c for c in GROUP_COLUMNS if c not in shown and (alike[c].nunique() > 1).any()]
    summ = summ.assign(_series=series_texts(summ))
    horizon = dict(zip(series_texts(safety), safety["t_max"], strict=True))
    vary_t_max = safety["t_max"].astype(str).nunique() > 1

    def variant(r: pd.Series) -> str:
        text = str(r["relax"])
        if vary_gamma and r["relax"] != NA:
            text += f", gamma {fmt(r['gamma_m'])}/{fmt(r['gamma_t'])}"
        if r["pairs"] not in (NA, "neighbours"):
            text += f", {r['pairs']} pairs"
        for col in varying:
            value = r[col]
            text += f", {col} {fmt(value) if isinstance(value, float) else value}"
        if vary_t_max:
            text += f", t_max {fmt(horizon.get(r['_series'], math.nan))} s"
        return text

    return summ, variant


def split_orders(
    summ: pd.DataFrame, safety: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(summary rows of order 1, of order 2, safety rows of order 1): the acceleration-level
    CBFs' series (``bench.safety.order2``) apart, so the other tables stay as they were."""
    orders = series_orders(safety)
    two = pd.Series([orders.get(t, 1) == ORDER2 for t in series_texts(summ)], index=summ.index)
    return summ[~two], summ[two], safety[~is_order2(safety)]


def _order2_scenario(r: pd.Series) -> str:
    sigma = float(r["sensing_noise_m"])
    return r["scenario"] + (f", noise {fmt(sigma)} m ({r['noise_model']})" if sigma else "")


def _order2_columns() -> list[Column]:
    """The order-2 table: margins and QP diagnostics in one."""
    margins = {h: f for h, _, f in _margin_columns(lambda r: str(r["relax"]))}
    diag = {h: f for h, _, f in _diagnostics_columns(lambda r: str(r["relax"]))}
    return [
        ("scenario", "l", _order2_scenario),
        ("controller", "l", lambda r: r["controller"]),
        ("relax", "l", lambda r: str(r["relax"])),
        ("a_max [m/s²]", "r", lambda r: fmt(r["a_max_mps2"])),
        ("seeds", "r", seeds_text),
        ("arrived", "r", _arrived),
        ("min pair margin [m]", "r", margins["min pair margin [m]"]),
        ("min boundary margin [m]", "r", margins["min boundary margin [m]"]),
        ("violation steps", "r", margins["violation steps"]),
        ("stalled/timeout", "r", margins["stalled/timeout"]),
        ("solves", "r", diag["solves"]),
        ("infeasible", "r", diag["infeasible"]),
        ("failed", "r", diag["failed"]),
        ("recoveries", "r", diag["recoveries"]),
        ("brakes", "r", diag["brakes"]),
        ("max slack", "r", diag["max slack"]),
    ]


def order2_section(summ2: pd.DataFrame, safety: pd.DataFrame) -> str:
    """The acceleration-level CBFs' runs (``summ2``: their summary rows); '' without any."""
    if summ2.empty:
        return ""
    runs = safety[is_order2(safety)]
    horizons = sorted({float(t) for t in runs["t_max"] if math.isfinite(float(t))})
    horizon = f", horizon {'/'.join(fmt(t) for t in horizons)} s" if horizons else ""
    return (
        "### Acceleration-level CBFs (order 2)\n\n"
        + _table(summ2, _order2_columns())
        + "\n`--param order=2` (docs/METHODS.md 4.8) on the `acceleration` robot (|a| <= "
        f"a_max, python closed loops){horizon}: the QPs that can be infeasible with every "
        "barrier h >= 0, claim (d)'s source of its own (section 4). Counts as in the QP "
        "diagnostics above (first solves and recovery re-solves; `infeasible`: first "
        "solves certified primal infeasible, with those whose pair barrier was already "
        "negative); margins as in the first table; noise: shared Gaussian sensing noise "
        "of that sigma.\n"
    )


def safety_tables(safety: pd.DataFrame, run: Mapping[str, Any] | None = None) -> list[TextTable]:
    """Section 3's tables (arrival and margins, QP diagnostics, motion, and the order-2 runs
    where there are some) as cells."""
    summ = summarize_safety(safety, planned=(run or {}).get("planned"))
    summ, summ2, safety = split_orders(summ, safety)
    summ, variant = _variant(summ, safety)
    qp = summ[summ["controller"] != "apf"]
    out = []
    for title, part, columns in (
        ("Arrival and margins", summ, _margin_columns(variant)),
        ("QP diagnostics", qp, _diagnostics_columns(variant)),
        ("Motion", summ, _motion_columns(variant)),
        ("Acceleration-level CBFs (order 2)", summ2, _order2_columns()),
    ):
        if not part.empty:
            rows = [[cell(r) for _, _, cell in columns] for _, r in part.iterrows()]
            headers = [header for header, _, _ in columns]
            out.append(TextTable(title, headers, rows, "".join(a for _, a, _ in columns)))
    return out


def safety_section(safety: pd.DataFrame | None, run: Mapping[str, Any] | None = None) -> str:
    """Section 3 from ``safety.csv``; run: what ``bench.json`` records of the bench's
    safety phase (``bench.job.safety_phase.run_safety``: the seeds planned per series),
    if the table comes from one."""
    out = ["## 3. Safety margins\n"]
    if safety is None:
        out.append(not_run("safety.csv", "tubebench safety"))
        return "\n".join(out)
    if safety.empty:
        out.append("_safety.csv has no rows._\n")
        return "\n".join(out)
    run = run or {}
    summ = summarize_safety(safety, planned=run.get("planned"))
    seeds = sorted({int(s) for s in summ["seeds"]})
    out.append(
        f"Closed-loop runs, {'/'.join(map(str, seeds))} seeds per configuration (seed 0: "
        "the preset's start; seed n > 0: every start jittered, see `tubebench safety -h`). "
        "Cells: mean ± half width of the 95 % t-interval over seeds; margins also give the "
        "worst seed in parentheses. Margins: min pair distance - 2 r_s and min "
        "boundary distance - r_s [m]; negative is a violation; magnitudes below the 1e-6 m "
        "violation tolerance print as 0 (a CBF riding exactly on its limit).\n"
    )
    note = _trimmed_note(summ, run)
    if note:
        out.append(note)
    full = safety
    summ, summ2, safety = split_orders(summ, safety)  # order 2: a table of its own
    summ, variant = _variant(summ, safety)

    if summ.empty:  # order-2 runs alone
        return "\n".join([*out, order2_section(summ2, full)])
    out.append("### Arrival and margins\n")
    out.append(_table(summ, _margin_columns(variant)))
    out.append(
        "`arrived`: mean over seeds / robots; `violation steps`: total over seeds (largest "
        "of one run); `stalled/timeout`: runs that ended so.\n"
    )
    qp = summ[summ["controller"] != "apf"]
    if not qp.empty:
        out.append("### QP diagnostics\n")
        out.append(_table(qp, _diagnostics_columns(variant)))
        out.append(
            "Counts are totals over seeds (largest of one run). `solves`: QP solves, first "
            "and recovery; `infeasible`: first solves the solver certified primal infeasible "
            "(a QP with no known feasible point), with how many had a pair barrier already "
            "negative; `failed`: first solves that failed otherwise (iteration limit, "
            "inaccurate, numerical trouble); both are re-solved with relax = l1 "
            "(`recoveries`), else the robots brake. Max slack: the largest over seeds; below "
            f"the solver tolerance ({fmt(claims.SLACK_USED)}) it prints as 0.\n"
        )
    out.append(pair_form_section(safety, summ))
    if not summ2.empty:
        out.append(order2_section(summ2, full))
    out.append("### Motion\n")
    out.append(_table(summ, _motion_columns(variant)))
    out.append(
        "Per commanded robot-step, over robots commanded at both t - dt and t: chatter = "
        "mean |v(t) - v(t - dt)| / dt; reversals = share with more than 90 deg between "
        "consecutive velocities. Progress = arc length gained along the tube per "
        "robot-second (mean ds/dt); mean speed = mean |v|, which chatter inflates above "
        "the progress speed. Here the control period equals the integration step dt of "
        f"each scenario: {step_sizes(sorted(summ['scenario'].unique()))}; chatter per step "
        "scales with dt, so the figures belong to that dt.\n"
    )
    return "\n".join(out)


def _both(a: str, b: str) -> str:
    return a if a == b else f"{a} / {b}"


def _form_row(g: pd.DataFrame, form: str, seeds: str) -> list[str]:
    """One row of the pair-form table: ``g`` holds one configuration's runs in both forms,
    merged on the seed (the neighbour form's columns suffixed ``_n``)."""

    def both(col: str, how: str, floor: float | None = None) -> str:
        return _both(fmt_floor(g[f"{col}_n"].agg(how), floor), fmt_floor(g[col].agg(how), floor))

    def delta(col: str) -> str:
        return fmt(float((g[col] - g[f"{col}_n"]).abs().max()), 2)

    def total(col: str) -> str:
        return _both(str(int(g[f"{col}_n"].sum())), str(int(g[col].sum())))

    ended = int((g["stalled"] | g["timeout"]).sum())
    ended_n = int((g["stalled_n"] | g["timeout_n"]).sum())
    return [
        str(g["scenario"].iloc[0]),
        f"{g['relax'].iloc[0]}, {form}",
        seeds,
        f"{total('arrived')} of {int(g['total'].sum())}",
        both("last_arrival_s", "mean"),
        both("min_pair_margin_m", "min", MARGIN_FLOOR_M),
        delta("min_pair_margin_m"),
        both("min_boundary_margin_m", "min", MARGIN_FLOOR_M),
        delta("min_boundary_margin_m"),
        total("violation_steps"),
        _both(str(ended_n), str(ended)),
    ]


def pair_form_section(safety: pd.DataFrame, summ: pd.DataFrame) -> str:
    """cbf-central's other pair forms against its neighbour form, on the seeds both ran
    with every other key column equal; '' without another form."""
    central = safety[safety["controller"] == "cbf-central"]
    forms = sorted(set(central["pairs"]) - {"neighbours", NA})
    base = central[central["pairs"] == "neighbours"]
    if not forms or base.empty:
        return ""
    same = [c for c in GROUP_COLUMNS if c != "pairs"]
    planned = {
        tuple(str(r[c]) for c in ("scenario", "relax", "pairs")): seeds_text(r)
        for _, r in summ.iterrows()
    }
    rows = []
    for form in forms:
        runs = central[central["pairs"] == form]
        both = runs.merge(base, on=[*same, "seed"], suffixes=("", "_n"))
        for _, g in both.groupby(same, dropna=False, sort=True):
            scen, relax = str(g["scenario"].iloc[0]), str(g["relax"].iloc[0])
            sets = [planned.get((scen, relax, p), "?") for p in ("neighbours", form)]
            n = str(len(g))
            rows.append(_form_row(g, form, n if sets == [n, n] else f"{n} ({_both(*sets)})"))
    headers = [
        "scenario",
        "relax, pairs",
        "seeds",
        "arrived",
        "last arrival [s]",
        "worst pair margin [m]",
        "max Δ [m]",
        "worst boundary margin [m]",
        "max Δ [m]",
        "violation steps",
        "stalled/timeout",
    ]
    return (
        "### cbf-central: its pair forms against neighbours\n\n"
        + md_table(headers, rows, align="ll" + "r" * 9)
        + "\n\nOn the seeds both forms ran (the same starts): each cell gives the neighbour "
        "form's figure, then the other form's when they differ (arrived and violation "
        "steps: totals over those seeds; last arrival: their mean; margins: the worst "
        "seed); max Δ: the largest difference of one seed's margin between the forms (not "
        "floored at the 1e-6 m tolerance). "
        "The all-pairs form (the paper's CBF, METHODS.md 4.3) adds a row for every pair, "
        "and a pair row can bind up to R* (about 2.6 m at 3 m/s, gamma_m = 5) beyond the "
        "neighbour radius r_a + r_s; where no such row binds, the two forms solve the same "
        "QP and their runs differ by solver round-off, which the chaotic closed loop "
        "amplifies. Seeds: those both forms ran; where a form ran others too, or fewer than "
        "planned ('N of K'), each form's seeds follow in parentheses.\n"
    )
