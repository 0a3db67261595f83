"""``REPORT.md`` of a results folder (SPEC section 6, issue 4 items 3-4).

:func:`write_report` reads ``timing.csv``, ``safety.csv`` and ``environment.json``
from a run folder (each optional: a missing one gives a short "not run" note),
regenerates ``figures/timing.png`` and ``figures/timing_breakdown.png`` and writes
``REPORT.md`` with:

1. the calculation-speed tables (median and p95, per step and per robot, per
   method and M, replay view; the closed-loop view beside it) and figures;
2. the solver comparison (every solver measured for cbf-central and
   cbf-distributed at M = 20 and 100);
3. the safety tables (mean and 95 % interval over seeds, ``summarize_safety``);
4. the paper's claims with verdicts and numbers (``bench.claims``), and the note
   that the hard QP is always feasible when every h >= 0;
5. the tolerances in force, the per-controller simulation figures (embedded when
   ``figures/sim/<controller>/*.png`` exist; ``tubebench bench`` makes them) and
   the environment (CPU, cores, OS, Python, packages, threads, commit, date).

Numbers are rounded to three significant digits (times in microseconds keep all
their integer digits); a dash marks a value that does not apply.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bench import claims, io, schema
from bench.errors import UsageError
from bench.schema import NA

DASH = "–"
SOLVER_ROBOTS = (20, 100)
SIM_FOLDER = "sim"  # figures/sim/<controller>/{distances,snapshots}.png
SIM_SCENARIO = "paper-sine"
MARGIN_FLOOR_M = 1e-6  # margins below the violation tolerance (bench.metrics) print as 0


# -- formatting ----------------------------------------------------------------------


def fmt(x: Any, sig: int = 3) -> str:
    """A number to ``sig`` significant digits (``22,800``, ``130``, ``1.5``, ``2e-6``).

    Integers are printed in full; a dash marks NaN or None.
    """
    if x is None:
        return DASH
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return f"{int(x):,}"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return DASH
    if v == 0:
        return "0"
    rounded = float(f"{v:.{sig}g}")
    if abs(rounded) >= 10 ** (sig - 1):
        return f"{rounded:,.0f}"
    text = f"{v:.{sig}g}"
    if "e" in text:
        mant, exp = text.split("e")
        return f"{mant}e{int(exp)}"
    return text


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]], align: str = "") -> str:
    """A GitHub markdown table with padded, aligned columns.

    align: one letter per column, ``l`` or ``r`` (default: first column left, rest right).
    """
    n = len(headers)
    align = (align or ("l" + "r" * (n - 1))).ljust(n, "r")
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(3, *(len(r[i]) for r in cells)) for i in range(n)]

    def line(r: Sequence[str]) -> str:
        out = []
        for i, c in enumerate(r):
            out.append(c.ljust(widths[i]) if align[i] == "l" else c.rjust(widths[i]))
        return "| " + " | ".join(out) + " |"

    rule = []
    for i in range(n):
        rule.append(":" + "-" * (widths[i] - 1) if align[i] == "l" else "-" * (widths[i] - 1) + ":")
    return "\n".join([line(cells[0]), "| " + " | ".join(rule) + " |", *map(line, cells[1:])])


def _not_run(what: str, command: str) -> str:
    return f"_Not run: no `{what}` in this folder (`{command}` writes it)._\n"


# -- inputs --------------------------------------------------------------------------


def _read_table(path: Path, table: schema.Table) -> tuple[pd.DataFrame | None, str | None]:
    if not path.exists():
        return None, None
    try:
        return schema.read(path, table), None
    except schema.SchemaError as exc:
        return None, str(exc)


def _read_env(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    if not path.exists():
        return None, None
    try:
        env = io.read_json(path)
    except (OSError, ValueError) as exc:
        return None, f"cannot read {path}: {exc}"
    return (env if isinstance(env, dict) else None), None


# -- calculation speed ---------------------------------------------------------------


def speed_table(timing: pd.DataFrame, unit: str, view: str = claims.VIEW) -> str:
    """Median (p95) [µs] per method and M for one unit and view; † marks a budget stop."""
    data = {m.key: claims.series(timing, m, unit, view=view).set_index("robots")
            for m in claims.METHODS}  # fmt: skip
    robots = sorted(set().union(*(set(s.index) for s in data.values())))
    if not robots:
        return "_No rows for this view._\n"
    headers = ["M"] + [m.label for m in claims.METHODS]
    sense = claims.series(timing, claims.APF_CENTRAL, "step", view=view).set_index("robots")
    with_sense = unit == "step" and not sense.empty and sense["sense_median_us"].notna().any()
    if with_sense:
        headers.append("sensing")
    rows = []
    for m in robots:
        row: list[str] = [str(m)]
        for method in claims.METHODS:
            s = data[method.key]
            if m not in s.index:
                row.append(DASH)
                continue
            r = s.loc[m]
            mark = " †" if bool(r["budget_hit"]) else ""
            if int(r["calls"]) == 0 or not math.isfinite(float(r["median_us"])):
                row.append(f"not timed{mark}")
            else:
                row.append(f"{fmt(r['median_us'])} ({fmt(r['p95_us'])}){mark}")
        if with_sense:
            row.append(fmt(sense.at[m, "sense_median_us"]) if m in sense.index else DASH)
        rows.append(row)
    return md_table(headers, rows) + "\n"


def _config_caption(timing: pd.DataFrame) -> str:
    parts = []
    base = timing[timing["scenario"] == claims.main_scenario(timing)]
    for ctrl in ("cbf-central", "cbf-distributed"):
        cfg = claims.config_of(claims.default_rows(base, ctrl))
        if cfg:
            parts.append(
                f"`{ctrl}`: solver {cfg['solver']}, {cfg['warm']} start, relax {cfg['relax']}, "
                f"gamma_m = gamma_t = {fmt(cfg['gamma_m'])} 1/s, tol {fmt(cfg['tol'])}"
            )
    return "; ".join(parts)


def speed_section(timing: pd.DataFrame | None, figures: Sequence[str]) -> str:
    out = ["## 1. Calculation speed\n"]
    if timing is None:
        out.append(_not_run("timing.csv", "tubebench timing"))
        return "\n".join(out)
    scen = claims.main_scenario(timing)
    base = timing[timing["scenario"] == scen] if scen else timing
    dens = claims.main_density(base)
    states = sorted({int(s) for s in base["states"]}) if not base.empty else []
    out.append(
        f"Scenario `{scen}` at density {fmt(dens)}; every controller is timed on the same "
        f"{', '.join(map(str, states)) or '?'} recorded states of an APF reference run "
        "(replay view, SPEC 5), warm-up calls excluded, BLAS threads pinned to 1. "
        "**Per step**: centralized, the call for all robots; distributed, the slowest robot's "
        "call (each robot on its own processor). **Per robot**: centralized, per-step time / M; "
        "distributed, one robot's call. Cells: median (p95) in microseconds; † = the pass "
        "stopped at its time budget (fewer calls timed) or, if `not timed`, was skipped to "
        "keep within it. Sensing (neighbour search, per step) "
        "is timed apart and not included."
    )
    cap = _config_caption(timing)
    if cap:
        out.append(f"\nConfigurations: {cap}.\n")
    out.append("### Per step [µs]\n")
    out.append(speed_table(timing, "step"))
    out.append("### Per robot [µs]\n")
    out.append(speed_table(timing, "robot"))
    if (timing["view"] == "closed_loop").any():
        out.append("### Closed-loop view: each controller on its own run, per step [µs]\n")
        out.append(speed_table(timing, "step", view="closed_loop"))
    for name, caption in (
        ("timing.png", "Calculation speed vs M (log-log), p5-p95 bands"),
        ("timing_breakdown.png", "Geometry, build, solve and overhead per call"),
    ):
        if name in figures:
            out.append(f"![{caption}](figures/{name})\n")
    return "\n".join(out)


def solver_section(timing: pd.DataFrame | None) -> str:
    out = ["## 2. Solver comparison\n"]
    if timing is None:
        out.append(_not_run("timing.csv", "tubebench timing"))
        return "\n".join(out)
    scen = claims.main_scenario(timing)
    base = timing[(timing["scenario"] == scen) & (timing["view"] == claims.VIEW)]
    dens = claims.main_density(base)
    if dens is not None and not math.isnan(dens):
        base = base[np.isclose(base["density"].to_numpy(dtype=float), dens)]
    sub = base[base["controller"].isin(["cbf-central", "cbf-distributed"])]
    sub = sub[sub["robots"].isin(SOLVER_ROBOTS)]
    if sub.empty:
        out.append(
            "_No CBF timing cells at M = 20 or 100 (`tubebench timing --solver NAME` adds them)._\n"
        )
        return "\n".join(out)
    out.append(
        "Replay view, median and p95 per step and median per robot call [µs]; every solver "
        "installed and measured, warm and cold starts separately.\n"
    )
    key = ["controller", "relax", "solver", "warm", "robots"]
    rows = []
    for _, grp in sub.groupby(key, sort=True):
        step = grp[grp["unit"] == "step"]
        robot = grp[grp["unit"] == "robot"]
        first = grp.iloc[0]
        s = step.iloc[0] if len(step) else None
        r = robot.iloc[0] if len(robot) else None
        median = float(s["median_us"]) if s is not None else math.inf
        rows.append(
            [
                (first["controller"], first["relax"], int(first["robots"]), median),
                first["controller"],
                first["relax"],
                first["solver"],
                first["warm"],
                str(int(first["robots"])),
                fmt(s["median_us"]) if s is not None else DASH,
                fmt(s["p95_us"]) if s is not None else DASH,
                fmt(r["median_us"]) if r is not None else DASH,
                fmt(s["solve_median_us"]) if s is not None else DASH,
                fmt(s["iterations_median"]) if s is not None else DASH,
                fmt(int(grp["infeasible"].max())),
                "yes" if bool(grp["budget_hit"].any()) else "no",
            ]
        )
    rows.sort(key=lambda r: r[0])  # fastest solver first within (controller, relax, M)
    rows = [r[1:] for r in rows]
    headers = [
        "controller", "relax", "solver", "start", "M", "median/step", "p95/step",
        "median/robot", "solve/step", "iterations", "infeasible", "budget hit",
    ]  # fmt: skip
    out.append(md_table(headers, rows, align="lllll" + "r" * 7) + "\n")
    return "\n".join(out)


# -- safety --------------------------------------------------------------------------

SAFETY_METRICS = (
    "arrived", "total", "last_arrival_s", "min_pair_margin_m", "min_boundary_margin_m",
    "violation_steps", "max_penetration_m", "infeasible", "recoveries", "brakes", "max_slack",
    "chatter_mps", "throughput_robots_per_s", "stalled", "timeout", "mean_speed_mps",
)  # fmt: skip


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """``bench.safety.summarize_safety`` plus, per measure, ``_ci`` (half width) and the
    worst and best seed (``_min``, ``_max``).

    One row per (scenario, controller, solver, relax, gamma_m, gamma_t); ``seeds`` runs.
    """
    from bench.safety import GROUP_COLUMNS, summarize_safety

    summ = summarize_safety(df)
    groups = list(GROUP_COLUMNS)
    ext = df.groupby(groups, dropna=False, sort=True)[list(SAFETY_METRICS)].agg(["min", "max"])
    ext.columns = [f"{m}_{stat}" for m, stat in ext.columns]
    ext = ext.reset_index()
    pos = dict(zip(schema.key_strings(ext, GROUP_COLUMNS), range(len(ext)), strict=True))
    order = [pos[k] for k in schema.key_strings(summ, GROUP_COLUMNS)]
    ext = ext.iloc[order].reset_index(drop=True)
    for m in SAFETY_METRICS:
        summ[f"{m}_ci"] = (summ[f"{m}_ci_high"] - summ[f"{m}_ci_low"]) / 2.0
        summ[f"{m}_min"] = ext[f"{m}_min"].astype(float).to_numpy()
        summ[f"{m}_max"] = ext[f"{m}_max"].astype(float).to_numpy()
    return summ


def _fmt_floor(x: Any, floor: float | None, sig: int = 3) -> str:
    """:func:`fmt`, but a magnitude below ``floor`` prints as 0 (it is within tolerance)."""
    if floor is not None and isinstance(x, float | np.floating) and abs(float(x)) < floor:
        return "0"
    return fmt(x, sig)


def _mean_ci(
    row: pd.Series, col: str, sig: int = 3, worst: str | None = None, floor: float | None = None
) -> str:
    """'mean ± half width (worst)'; values below ``floor`` in magnitude print as 0."""
    mean, ci = row.get(f"{col}_mean", np.nan), row.get(f"{col}_ci", np.nan)
    text = _fmt_floor(mean, floor, sig)
    if text == DASH:
        return DASH
    if isinstance(ci, float) and math.isfinite(ci) and ci > 0 and _fmt_floor(ci, floor) != "0":
        text += f" ± {fmt(ci, 2)}"
    if worst is not None:
        w = row.get(f"{col}_{worst}", np.nan)
        text += f" ({_fmt_floor(w, floor, sig)})"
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


def _arrived(row: pd.Series) -> str:
    """Mean arrived / total robots per run ('20/20' when every seed arrived fully)."""
    return f"{fmt(row['arrived_mean'])}/{fmt(row['total_mean'])}"


def safety_section(safety: pd.DataFrame | None) -> str:
    out = ["## 3. Safety margins\n"]
    if safety is None:
        out.append(_not_run("safety.csv", "tubebench safety"))
        return "\n".join(out)
    if safety.empty:
        out.append("_safety.csv has no rows._\n")
        return "\n".join(out)
    summ = summarize(safety)
    seeds = sorted({int(s) for s in summ["seeds"]})
    out.append(
        f"Closed-loop runs, {'/'.join(map(str, seeds))} seeds per configuration (seed 0: "
        "the preset's start; seed n > 0: every start jittered, see `tubebench safety -h`). "
        "Cells: mean ± half width of the 95 % t-interval over seeds; margins also give the "
        "worst seed in parentheses. Margins: min pair distance - 2 r_s and min "
        "boundary distance - r_s [m]; negative is a violation; magnitudes below the 1e-6 m "
        "violation tolerance print as 0 (a CBF riding exactly on its limit).\n"
    )
    gammas = summ.loc[summ["controller"] != "apf", ["gamma_m", "gamma_t"]].drop_duplicates()
    vary_gamma = len(gammas) > 1

    def variant(r: pd.Series) -> str:
        if vary_gamma and r["relax"] != NA:
            return f"{r['relax']}, gamma {fmt(r['gamma_m'])}/{fmt(r['gamma_t'])}"
        return str(r["relax"])

    out.append("### Arrival and margins\n")
    rows = []
    for _, r in summ.iterrows():
        arrived = _arrived(r)
        rows.append(
            [
                r["scenario"], r["controller"], variant(r), str(int(r["seeds"])), arrived,
                _mean_ci(r, "last_arrival_s"),
                _mean_ci(r, "min_pair_margin_m", worst="min", floor=MARGIN_FLOOR_M),
                _mean_ci(r, "min_boundary_margin_m", worst="min", floor=MARGIN_FLOOR_M),
                _counts(r, "violation_steps"),
                _fmt_floor(r["max_penetration_m_max"], MARGIN_FLOOR_M),
                f"{round(r['stalled_mean'] * r['seeds'])}/{round(r['timeout_mean'] * r['seeds'])}",
            ]
        )  # fmt: skip
    headers = [
        "scenario", "controller", "relax", "seeds", "arrived", "last arrival [s]",
        "min pair margin [m]", "min boundary margin [m]", "violation steps",
        "max penetration [m]", "stalled/timeout",
    ]  # fmt: skip
    out.append(md_table(headers, rows, align="lll" + "r" * 8) + "\n")
    out.append(
        "`arrived`: mean over seeds / robots; `violation steps`: total over seeds (largest "
        "of one run); `stalled/timeout`: runs that ended so.\n"
    )
    out.append("### QP diagnostics and flow\n")
    rows = []
    for _, r in summ.iterrows():
        rows.append(
            [
                r["scenario"], r["controller"], r["solver"], variant(r),
                _counts(r, "infeasible"), _counts(r, "recoveries"), _counts(r, "brakes"),
                _fmt_floor(r["max_slack_max"], claims.SLACK_USED), _mean_ci(r, "chatter_mps"),
                _mean_ci(r, "throughput_robots_per_s"), _mean_ci(r, "mean_speed_mps"),
            ]
        )  # fmt: skip
    headers = [
        "scenario", "controller", "solver", "relax", "infeasible", "recoveries", "brakes",
        "max slack", "chatter [m/s]", "throughput [robots/s]", "mean speed [m/s]",
    ]  # fmt: skip
    out.append(md_table(headers, rows, align="llll" + "r" * 7) + "\n")
    out.append(
        "Counts are totals over seeds (largest of one run); max slack is the largest over seeds.\n"
    )
    return "\n".join(out)


# -- claims --------------------------------------------------------------------------


def _text(v: Any) -> str:
    return str(v) if v not in ("", None) else DASH


_CLAIM_COLUMNS: dict[str, list[tuple[str, str, Callable[[Any], str]]]] = {
    "a": [
        ("mode", "mode", str), ("unit", "per", str), ("robots", "M", lambda v: str(int(v))),
        ("apf_us", "APF [µs]", fmt), ("cbf_us", "CBF [µs]", fmt), ("factor", "CBF/APF", fmt),
        ("apf_alg_us", "APF alg. [µs]", fmt), ("cbf_alg_us", "CBF alg. [µs]", fmt),
        ("factor_alg", "CBF/APF alg.", fmt),
    ],
    "b": [("robots", "M", lambda v: str(int(v))), ("apf_us", "APF per step [µs]", fmt),
          ("cbf_us", "CBF per step [µs]", fmt)],
    "c": [("robots", "M", lambda v: str(int(v))), ("apf_us", "APF per robot [µs]", fmt),
          ("cbf_us", "CBF per robot [µs]", fmt)],
    "d": [("source", "source", str), ("controller", "controller", str),
          ("cells_or_runs", "cells/runs", fmt), ("solves", "timed solves", fmt),
          ("infeasible", "infeasible", fmt), ("recoveries", "recoveries", fmt),
          ("runs_with_violation", "runs with violation", fmt),
          ("infeasible_runs", "runs with infeasible (viol./limit/clear)", _text),
          ("max_slack", "max slack", lambda v: _fmt_floor(v, claims.SLACK_USED))],
}  # fmt: skip


def _claim_a_table(t: pd.DataFrame) -> str:
    """One row per M: centralized per step, distributed per robot, distributed per step."""
    blocks = (("centralized", "step"), ("distributed", "robot"), ("distributed", "step"))
    sub = {b: t[(t["mode"] == b[0]) & (t["unit"] == b[1])].set_index("robots") for b in blocks}
    robots = sorted(set().union(*(set(s.index) for s in sub.values())))
    rows = []
    for m in robots:
        row = [str(m)]
        for b in blocks:
            s = sub[b]
            if m not in s.index:
                row += [DASH] * (2 if b == blocks[2] else 4)
                continue
            r = s.loc[m]
            if b == blocks[2]:
                row += [fmt(r["factor"]), fmt(r["factor_alg"])]
            else:
                row += [fmt(r["apf_us"]), fmt(r["cbf_us"]), fmt(r["factor"]), fmt(r["factor_alg"])]
        rows.append(row)
    headers = [
        "M", "centr. APF [µs/step]", "centr. CBF [µs/step]", "CBF/APF", "alg.",
        "distr. APF [µs/robot]", "distr. CBF [µs/robot]", "CBF/APF", "alg.",
        "distr. per step CBF/APF", "alg.",
    ]  # fmt: skip
    return (
        md_table(headers, rows)
        + "\n\n`alg.`: the same factor on the algorithmic part (geometry + build + solve "
        "medians). Centralized per robot is per step / M, so its factors equal per step.\n"
    )


def _claim_table(c: claims.ClaimResult) -> str:
    if c.table is None or c.table.empty:
        return ""
    if c.key == "a":
        return _claim_a_table(c.table)
    cols = _CLAIM_COLUMNS[c.key]
    rows = []
    for _, r in c.table.iterrows():
        rows.append([f(r[col]) if not _isnan(r[col]) else DASH for col, _, f in cols])
    align = "".join("l" if f is str else "r" for _, _, f in cols)
    return md_table([h for _, h, _ in cols], rows, align=align) + "\n"


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _slope_line(c: claims.ClaimResult) -> str:
    n = c.numbers
    if c.key in ("b", "c") and "slope_apf" in n:

        def s(name: str) -> str:
            se = n.get(f"{name}_se", float("nan"))
            return f"{n[name] + 0.0:.2f}" + (f" ± {se:.2f}" if math.isfinite(se) else "")

        rng = n.get("robots", [])
        return (
            f"Slopes of log time vs log M over M = {rng[0]}..{rng[-1]}: APF {s('slope_apf')}, "
            f"CBF {s('slope_cbf')} (± one standard error).\n"
        )
    return ""


BADGE = {claims.HOLDS: "✅ holds", claims.FAILS: "❌ does not hold",
         claims.INSUFFICIENT: "⚠️ insufficient data"}  # fmt: skip


def claims_section(results: list[claims.ClaimResult]) -> str:
    out = ["## 4. The paper's claims (section V-C, Fig. TimeCompare)\n"]
    summary = [[f"({c.key})", c.title, BADGE.get(c.verdict, c.verdict)] for c in results]
    out.append(md_table(["", "claim", "verdict"], summary, align="lll") + "\n")
    for c in results:
        out.append(f"### ({c.key}) {c.title}: {c.verdict}\n")
        out.append(f'> Paper: "{c.paper}".\n')
        out.append(c.explanation + "\n")
        line = _slope_line(c)
        if line:
            out.append(line)
        table = _claim_table(c)
        if table:
            out.append(table)
    out.append(
        "Definitions and thresholds (`bench/claims.py`): the algorithmic part is geometry + "
        "build + solve (the controller's own timed sections, without interpreter overhead); "
        "the fixed-overhead floor of a method ends at the first M from which its median per "
        f"step stays at least {claims.FLOOR_FACTOR:g}x its time at the smallest common M, and "
        "slopes are fitted over the common M above the later floor (at least "
        f"{claims.MIN_POINTS} points); 'much faster' = slope difference > "
        f"{claims.MUCH_FASTER_SLOPE}; 'nearly flat' = |slope| < {claims.FLAT_SLOPE}; the "
        f"infeasibility explanation needs >= {claims.INFEASIBLE_SHARE:.0%} infeasible timed "
        "solves.\n"
    )
    out.append("### Feasibility of the hard CBF-QP\n")
    out.append(claims.FEASIBILITY_NOTE + "\n")
    return "\n".join(out)


# -- tolerances, figures, environment ------------------------------------------------


def tolerances_section(timing: pd.DataFrame | None, safety: pd.DataFrame | None) -> str:
    from bench import metrics
    from controllers import defaults

    rows = []
    if timing is not None and not timing.empty:
        qp = timing[timing["solver"] != NA]
        for (ctrl, solver), grp in qp.groupby(["controller", "solver"], sort=True):
            tols = sorted({float(t) for t in grp["tol"] if math.isfinite(t)})
            rows.append([f"solver tolerance, {ctrl} / {solver}",
                         ", ".join(fmt(t) for t in tols) or DASH,
                         "absolute and relative, where the solver takes them"])  # fmt: skip
    if not rows:
        rows.append(["solver tolerance (default)", fmt(defaults.CBF["tol"]),
                     "absolute and relative, where the solver takes them"])  # fmt: skip
    rows += [
        ["QP row check", fmt(defaults.CBF["row_check_tol"]),
         "a returned velocity must satisfy its rows to this"],
        ["pair violation", f"{fmt(metrics.PAIR_TOL_M)} m", "closer than 2 r_s - this"],
        ["boundary violation", f"{fmt(metrics.BOUNDARY_TOL_M)} m", "nearer than r_s - this"],
        ["arrival eps_0", "1e-3 m", "l(p) >= -eps_0 (eq. arrivialairway), per scenario"],
    ]  # fmt: skip
    return "## 5. Tolerances\n\n" + md_table(["what", "value", "meaning"], rows, align="lrl") + "\n"


def sim_figures(run_dir: Path) -> list[tuple[str, list[Path]]]:
    """Per-controller simulation figures under ``figures/sim/<controller>/``, sorted."""
    folder = run_dir / "figures" / SIM_FOLDER
    if not folder.is_dir():
        return []
    out = []
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        pngs = sorted(sub.glob("*.png"))
        if pngs:
            out.append((sub.name, pngs))
    return out


def sim_section(run_dir: Path) -> str:
    out = [f"## 6. Safety figures ({SIM_SCENARIO}, nominal start, one run per controller)\n"]
    figs = sim_figures(run_dir)
    if not figs:
        out.append(
            "_Not run: no figures under `figures/sim/` (`tubebench bench` runs one "
            f"{SIM_SCENARIO} simulation per controller and draws them)._\n"
        )
        return "\n".join(out)
    out.append(
        "Minimum distance between robots and to the tube boundary over time (the paper's Fig. "
        "simulation_diff2) and swarm snapshots (Fig. simulation_diff1).\n"
    )
    for ctrl, pngs in figs:
        out.append(f"### {ctrl}\n")
        for p in pngs:
            rel = p.relative_to(run_dir).as_posix()
            out.append(f"![{ctrl}: {p.stem}]({rel})\n")
    return "\n".join(out)


def _threads_text(threads: Any) -> str:
    if not isinstance(threads, dict):
        return str(threads)
    env = threads.get("env", {})
    parts = [f"{k}={v}" for k, v in env.items()]
    for pool in threads.get("threadpools", []) or []:
        parts.append(
            f"{pool.get('internal_api') or pool.get('user_api')}: {pool.get('num_threads')} "
            f"thread(s)"
        )
    return ", ".join(parts) or DASH


def environment_section(env: dict[str, Any] | None, error: str | None) -> str:
    out = ["## 7. Environment\n"]
    if env is None:
        out.append(f"_Not recorded: {error}._\n" if error else _not_run(
            "environment.json", "tubebench timing"))  # fmt: skip
        return "\n".join(out)
    known = [
        ("CPU", env.get("cpu")),
        ("cores", f"{env.get('cores')} ({env.get('cores_available', '?')} available)"),
        ("OS", env.get("platform")),
        ("Python", f"{env.get('python')} ({env.get('python_implementation', '')})".strip()),
        ("threads", _threads_text(env.get("threads"))),
        ("git commit", f"`{env.get('commit')}`"),
        ("host", env.get("hostname")),
        ("date", env.get("timestamp")),
    ]
    rows = [[k, str(v) if v is not None else DASH] for k, v in known]
    shown = {"cpu", "cores", "cores_available", "platform", "python", "python_implementation",
             "threads", "commit", "hostname", "timestamp", "packages"}  # fmt: skip
    for k, v in env.items():
        if k not in shown:
            rows.append([k, json.dumps(v) if isinstance(v, dict | list) else str(v)])
    out.append(md_table(["", "value"], rows, align="ll") + "\n")
    packages = env.get("packages")
    if isinstance(packages, dict) and packages:
        out.append("Packages:\n")
        out.append(md_table(["package", "version"], sorted(packages.items()), align="ll") + "\n")
    return "\n".join(out)


def run_section(bench: dict[str, Any] | None) -> str:
    """What ``tubebench bench`` ran (``bench.json``): plan, wall time per phase, QP scaling."""
    if not bench:
        return ""
    out = ["## 8. Benchmark run (`tubebench bench`)\n"]
    phases = bench.get("phases_s", {}) or {}
    total = bench.get("total_s")
    load = bench.get("load", {}) or {}

    def load_text(name: str) -> str:
        pair = load.get(name) or [None, None]
        return " → ".join(fmt(v) for v in pair) if any(v is not None for v in pair) else DASH

    rows = [[name, fmt(float(sec)), load_text(name)] for name, sec in phases.items()]
    if total is not None:
        rows.append(["total (to the report)", fmt(float(total)), ""])
    if rows:
        kind = "quick (smoke test)" if bench.get("quick") else "default"
        out.append(
            f"Plan: {kind}; started {bench.get('started', '?')}. Load average: the 1-minute "
            "load at the start and end of each phase; above the core count, other processes "
            "competed with the timing and inflated its tails (p95).\n"
        )
        out.append(md_table(["phase", "wall time [s]", "load average"], rows) + "\n")
    history = bench.get("history") or []
    if history:
        earlier = ", ".join(
            f"{h.get('started', '?')} ({fmt(float(h.get('total_s') or 0))} s)" for h in history
        )
        out.append(
            f"This run resumed earlier invocation(s) into the same folder: {earlier}; cells "
            "they finished were not rerun, so the wall times above cover only the rest.\n"
        )
    scaling = (bench.get("timing") or {}).get("qp_scaling") or {}
    if scaling:
        out.append("QP scaling (timing phase):\n")
        srows = [
            [c, str(v.get("max_robots")), str(v.get("reason", ""))] for c, v in scaling.items()
        ]
        out.append(md_table(["controller", "largest M", "stopped because"], srows, "lrl") + "\n")
    safety = bench.get("safety") or {}
    if safety.get("left_out"):
        out.append(
            "Safety seeds left out to keep within the time budget (run the command again to "
            "add them): " + "; ".join(safety["left_out"]) + ".\n"
        )
    plan = bench.get("plan") or {}
    if plan:
        keys = ("robots", "states", "budget_s", "closed_loop_max_robots", "densities",
                "solver_robots", "seeds", "variant_seeds", "t_max")  # fmt: skip
        prow = [[k, json.dumps(plan[k])] for k in keys if k in plan]
        out.append(md_table(["plan", "value"], prow, "ll") + "\n")
    failed = [f for ph in ("timing", "safety", "figures")
              for f in ((bench.get(ph) or {}).get("failed") or [])]  # fmt: skip
    if failed:
        out.append(f"**{len(failed)} failed cell(s)**; see `timing.errors.json` / "
                   "`safety.errors.json`:\n")  # fmt: skip
        out += [f"- {f}" for f in failed[:20]]
    return "\n".join(out)


# -- the report ------------------------------------------------------------------------


def build_report(run_dir: str | Path, *, figures: bool = True) -> str:
    """The text of ``REPORT.md`` for ``run_dir`` (regenerating the timing figures)."""
    run_dir = Path(run_dir)
    timing, t_err = _read_table(run_dir / "timing.csv", schema.TIMING)
    safety, s_err = _read_table(run_dir / "safety.csv", schema.SAFETY)
    env, e_err = _read_env(run_dir / "environment.json")
    bench, _ = _read_env(run_dir / "bench.json")
    from bench import report_figures

    written: list[str] = []
    if figures and timing is not None and not timing.empty:
        paths = report_figures.write_timing_figures(timing, run_dir / "figures", env)
        written = [p.name for p in paths]
    results = claims.evaluate(timing, safety)

    where = report_figures.machine_line(env, timing)
    commit = (env or {}).get("commit") or (
        str(timing["commit"].iloc[0]) if timing is not None and len(timing) else None
    )
    head = ["# tubebench report\n"]
    head.append(
        "APF (the paper's modified controller, eq. modifiedcontroller) against centralized and "
        "distributed CBF-QPs in curve virtual tubes: calculation speed (the paper's section "
        "V-C, Fig. TimeCompare), safety margins, and the paper's claims checked on the data."
    )
    meta = [f"Machine: {where}" if where else "", f"commit `{commit}`" if commit else ""]
    meta_text = "; ".join(m for m in meta if m)
    if meta_text:
        head.append(f"\n{meta_text}.\n")
    for name, err in (("timing.csv", t_err), ("safety.csv", s_err), ("environment.json", e_err)):
        if err:
            head.append(f"\n**Warning**: {name} could not be read: {err}\n")
    verdicts = ", ".join(f"({c.key}) {c.verdict}" for c in results)
    head.append(f"\nClaims: {verdicts} (section 4).\n")
    sections = [
        "\n".join(head),
        speed_section(timing, written),
        solver_section(timing),
        safety_section(safety),
        claims_section(results),
        tolerances_section(timing, safety),
        sim_section(run_dir),
        environment_section(env, e_err),
        run_section(bench),
    ]
    return "\n".join(s.rstrip() + "\n" for s in sections if s)


def write_report(run_dir: str | Path) -> Path:
    """Write ``run_dir/REPORT.md`` (and the timing figures) from the files there."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"results folder {run_dir} does not exist")
    return io.write_text(run_dir / "REPORT.md", build_report(run_dir))
