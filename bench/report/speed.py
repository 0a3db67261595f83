"""``REPORT.md`` sections 1-2: calculation speed per method and M, and the solver comparison."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from bench import claims, defaults
from bench.report.markdown import DASH, fmt, md_table, not_run
from bench.report.strongest import strongest_section
from bench.tables.schema import NA

# The configuration columns the solver comparison tells apart.
COMPARED = ("solver", "warm", "relax")


# The units, stated in every table header (the definitions of METHODS.md 5).
UNIT_TEXT = {
    "step": "Per step [µs] (centralized: the call for all robots; distributed: the slowest "
    "robot's call at the step, each robot on its own processor)",
    "robot": "Per robot [µs] (centralized: the step's call / M; distributed: one robot's call)",
}


def speed_table(
    data: claims.TimingData, unit: str, view: str = claims.VIEW, states_from: str = "apf"
) -> str:
    """Median (p95) [µs] per method and M for one unit, view and state family, pooled over
    the sweep's passes; † marks a budget stop. Methods without rows are left out (the
    compiled ones follow the python ones)."""
    where = {"view": view, "states_from": states_from}
    data_by = {m.key: data.series(m, unit, **where) for m in claims.ALL_METHODS}
    methods = [m for m in claims.ALL_METHODS if not data_by[m.key].empty]
    indexed = {k: v.set_index("robots") for k, v in data_by.items() if not v.empty}
    robots = sorted(set().union(*(set(s.index) for s in indexed.values())))
    if not robots:
        return "_No rows for this view._\n"
    headers = ["M"] + [m.label for m in methods]
    sense = indexed.get(claims.APF_CENTRAL.key)
    with_sense = unit == "step" and sense is not None and sense["sense_median_us"].notna().any()
    if with_sense:
        headers.append("sensing")
    rows = []
    for m in robots:
        row: list[str] = [str(m)]
        for method in methods:
            s = indexed[method.key]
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
            assert sense is not None
            row.append(fmt(sense.at[m, "sense_median_us"]) if m in sense.index else DASH)
        rows.append(row)
    return md_table(headers, rows) + "\n"


# The distributed factor: (impl, APF method, CBF method); the compiled pair first.
FACTOR_PAIRS = (
    ("compiled", claims.APF_DISTRIBUTED_COMPILED, claims.CBF_DISTRIBUTED_COMPILED),
    ("python", claims.APF_DISTRIBUTED, claims.CBF_DISTRIBUTED),
)


def distributed_factor_table(data: claims.TimingData, states_from: str = "apf") -> str:
    """Per M: the APF's and the CBF's median robot call [µs] and their factor CBF / APF,
    compiled (the algorithmic comparison) beside python; empty without compiled rows."""
    medians: dict[str, dict[int, tuple[float, float]]] = {}
    for impl, apf, cbf in FACTOR_PAIRS:
        a = data.series(apf, "robot", states_from=states_from)
        c = data.series(cbf, "robot", states_from=states_from)
        if a.empty or c.empty:
            continue
        a_at = dict(zip(a["robots"], a["median_us"], strict=True))
        c_at = dict(zip(c["robots"], c["median_us"], strict=True))
        medians[impl] = {int(m): (a_at[m], c_at[m]) for m in sorted(set(a_at) & set(c_at))}
    if "compiled" not in medians:
        return ""
    impls = [i for i, _, _ in FACTOR_PAIRS if i in medians]
    robots = sorted(set().union(*(set(v) for v in medians.values())))
    headers = ["M"]
    for impl in impls:
        headers += [f"APF {impl}", f"CBF {impl}", f"factor, {impl}"]
    rows = []
    for m in robots:
        row = [str(m)]
        for impl in impls:
            if m not in medians[impl]:
                row += [DASH] * 3
                continue
            a, c = medians[impl][m]
            factor = c / a if a > 0 else math.nan
            row += [fmt(a), fmt(c), f"**{fmt(factor)}**" if impl == "compiled" else fmt(factor)]
        rows.append(row)
    return md_table(headers, rows) + "\n"


def free_share_text(data: claims.TimingData, states_from: str = "apf") -> str:
    """The share of robot calls the free check answered without a solve, per M ("CBF
    distributed, free check", METHODS.md 4.4); empty without its rows."""
    parts = []
    for method in (claims.CBF_DISTRIBUTED_FREE, claims.CBF_DISTRIBUTED_FREE_COMPILED):
        rows = data.rows(method, "robot", states_from=states_from)  # every pass
        if rows.empty:
            continue
        sums = rows.groupby("robots")[["free", "calls"]].sum()
        text = ", ".join(
            f"{int(m)}: {100 * r['free'] / max(int(r['calls']), 1):.0f} %"
            for m, r in sums.iterrows()
        )
        parts.append(f"{method.label} (M: share) {text}")
    if not parts:
        return ""
    return (
        "Robot calls answered without a solve by the free check (x0 = (v_hat, 0) satisfies "
        f"every row, METHODS.md 4.4), states of `{states_from}`: " + "; ".join(parts) + ".\n"
    )


def fmt_time(us: float) -> str:
    """A time given in µs: "744 µs" below a millisecond, "8.32 ms" from one on (3 digits)."""
    if not math.isfinite(us):
        return DASH
    return f"{fmt(us)} µs" if us < 1000 else f"{fmt(us / 1000)} ms"


# README's headline table (its reference block): (header, unit, python method, compiled
# method or None) per column, and the swarm sizes it shows.
HEADLINE_COLUMNS = (
    ("APF centralized, per step", "step", claims.APF_CENTRAL, claims.APF_CENTRAL_COMPILED),
    ("CBF centralized (OSQP, warm), per step", "step", claims.CBF_CENTRAL, None),
    (
        "APF distributed, per robot",
        "robot",
        claims.APF_DISTRIBUTED,
        claims.APF_DISTRIBUTED_COMPILED,
    ),
    (
        "CBF distributed (DAQP), per robot",
        "robot",
        claims.CBF_DISTRIBUTED,
        claims.CBF_DISTRIBUTED_COMPILED,
    ),
)
HEADLINE_ROBOTS = (20, 100, 1000, 10_000)


def headline_table(data: claims.TimingData, states_from: str = "apf") -> str:
    """README's table of the reference run: per M of ``HEADLINE_ROBOTS`` and column of
    ``HEADLINE_COLUMNS``, the median of the replay view on ``states_from``'s states,
    python / compiled, the figures of :func:`speed_table` (so README and REPORT.md cannot
    differ), times in µs or ms."""
    medians = {}
    for _, unit, *methods in HEADLINE_COLUMNS:
        for method in methods:
            if method is not None:
                s = data.series(method, unit, view=claims.VIEW, states_from=states_from)
                medians[method.key] = dict(zip(s["robots"], s["median_us"], strict=True))
    headers = ["robots M"] + [h for h, *_ in HEADLINE_COLUMNS]
    kinds = [""] + [
        "python / compiled" if compiled is not None else "python only"
        for _, _, _, compiled in HEADLINE_COLUMNS
    ]
    rows = [kinds]
    for m in HEADLINE_ROBOTS:
        row = [fmt(m)]
        for _, _, python, compiled in HEADLINE_COLUMNS:
            figures = [medians[python.key].get(m, math.nan)]
            if compiled is not None:
                figures.append(medians[compiled.key].get(m, math.nan))
            row.append(" / ".join(fmt_time(float(x)) for x in figures))
        rows.append(row)
    return md_table(headers, rows, align="r" * len(headers)) + "\n"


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


def _states_text(base: pd.DataFrame) -> str:
    """'40' or '40 (10 at M = 10000)': the K recorded states, by swarm size where they differ."""
    if base.empty:
        return "?"
    by_m = base.groupby("robots")["states"].max().astype(int)
    common = int(by_m.mode().iloc[0])
    other = {k: [int(m) for m in by_m.index[by_m == k]] for k in sorted(set(by_m)) if k != common}
    extra = "; ".join(f"{k} at M = {', '.join(map(str, ms))}" for k, ms in other.items())
    return f"{common} ({extra})" if extra else str(common)


def speed_section(
    timing: pd.DataFrame | None,
    figures: Sequence[str],
    data: claims.TimingData | None = None,
    bench: dict[str, Any] | None = None,
) -> str:
    out = ["## 1. Calculation speed\n"]
    if timing is None:
        out.append(not_run("timing.csv", "tubebench timing"))
        return "\n".join(out)
    data = data or claims.TimingData(timing)
    scen = claims.main_scenario(timing)
    base = timing[timing["scenario"] == scen] if scen else timing
    dens = claims.main_density(base)
    families = data.families()
    out.append(
        f"Scenario `{scen}` at density {fmt(dens)}; every controller is timed on the same "
        f"{_states_text(base)} recorded states of a closed-loop run (replay "
        f"view, METHODS.md 5), for each state family: the states of "
        f"{' and of '.join(f'`{f}`' for f in families)}'s own run. Warm-up calls excluded, "
        f"BLAS threads pinned to 1; {data.passes} pass(es) of the sweep pooled (medians over "
        "all their calls). **Per step**: centralized, the call for all robots; distributed, "
        "the slowest robot's call (each robot on its own processor). **Per robot**: "
        "centralized, per-step time / M; distributed, one robot's call. Cells: median (p95) "
        "in microseconds; † = the pass stopped at its time budget (fewer calls timed) or, if "
        "`not timed`, was skipped to keep within it. Sensing (neighbour search, per step) is "
        "timed apart and not included. The CBF centralized forms: neighbours (pair rows "
        "within r_a + r_s, the default), all pairs (every pair a row, the paper's CBF), "
        "R*-sparse (every pair that can bind, the same QP optimum as all pairs; METHODS.md "
        "4.3). Columns marked *compiled*: the compiled implementation (METHODS.md 4.6; its "
        "per-robot calls timed by a clock inside compiled code, METHODS.md 5.1). The "
        "largest swarms may rest on fewer states and passes (the `states` of their cells; "
        "METHODS.md 5)."
    )
    cap = _config_caption(timing)
    if cap:
        out.append(f"\nConfigurations: {cap}.\n")
    for family in families:
        for unit in ("step", "robot"):
            head, _, definition = UNIT_TEXT[unit].partition(" (")
            out.append(f"### {head}, states of `{family}` ({definition}\n")
            out.append(speed_table(data, unit, states_from=family))
    factor = distributed_factor_table(data, families[0]) if families else ""
    if factor:
        out.append(
            f"### Distributed factor, states of `{families[0]}`: CBF / APF per robot call "
            "[µs, medians]\n"
        )
        out.append(
            "The compiled kernels (METHODS.md 4.6: the APF's terms, the CBF's rows and "
            "DAQP's C solve, no interpreter) compare the algorithms; the python "
            "implementation, beside it, compares the same algorithms as interpreted code, "
            "where numpy calls on 8 x 2 arrays and the solver wrapper dominate. Their "
            "intervals and verdicts: section 4, claim (a).\n"
        )
        out.append(factor)
    free = free_share_text(data, families[0]) if families else ""
    if free:
        out.append(free)
    if (timing["view"] == "closed_loop").any():
        head, _, definition = UNIT_TEXT["step"].partition(" (")
        own = "each controller on its own run"
        out.append(f"### Closed-loop view, {head.lower()}: {own} ({definition}\n")
        out.append(speed_table(data, "step", view="closed_loop", states_from=families[0]))
    if ((bench or {}).get("timing") or {}).get("order"):  # the order the run recorded
        from bench.claims import first_timed

        out.append(first_timed.from_bench(timing, bench).sentence() + "\n")
    for name, caption in (
        ("timing.png", "Calculation speed vs M (log-log), p5-p95 bands"),
        ("timing_breakdown.png", "Geometry, build, solve and overhead per call"),
    ):
        if name in figures:
            out.append(f"![{caption}](figures/{name})\n")
    return "\n".join(out)


def solver_rows(timing: pd.DataFrame) -> pd.DataFrame:
    """The rows the solver comparison shows: replay view, main scenario and density, the
    controllers with a solver, at every (controller, M) that was timed in more than one
    configuration (solver, warm or cold start, relaxation) -- wherever a solver sweep ran.

    A (controller, M) with one configuration only is a point of the scaling series of
    section 1, not a comparison.
    """
    scen = claims.main_scenario(timing)
    base = timing[(timing["scenario"] == scen) & (timing["view"] == claims.VIEW)]
    # one pass, the default state family and pair form: a solver sweep's own cells
    base = base[
        (base["repeat"] == 0)
        & (base["states_from"] == defaults.REFERENCE_CONTROLLER)
        & base["pairs"].isin([NA, claims.CBF_CENTRAL.pairs])
    ]
    dens = claims.main_density(base)
    if dens is not None and not math.isnan(dens):
        base = base[np.isclose(base["density"].to_numpy(dtype=float), dens)]
    # the python solvers; the decomposed and the compiled calls: the strongest-CBF tables
    qp = base[(base["solver"] != NA) & (base["decompose"] == NA) & (base["impl"] == "python")]
    where = ["controller", "robots"]
    configs = qp.drop_duplicates([*where, *COMPARED]).groupby(where).size()
    compared = set(configs[configs > 1].index)
    keep = [(c, m) in compared for c, m in zip(qp["controller"], qp["robots"], strict=True)]
    return qp[keep]


def _answers_text(grp: pd.DataFrame) -> str:
    """'ok (3)', 'failed (3)' or '-' (not checked): the answer check of a cell's rows."""
    checked = int(grp["answers_checked"].max())
    if checked == 0:
        return DASH
    return f"{'ok' if bool(grp['answers_ok'].all()) else 'failed'} ({checked})"


def solver_section(timing: pd.DataFrame | None, bench: dict[str, Any] | None = None) -> str:
    out = ["## 2. Solver comparison\n"]
    if timing is None:
        out.append(not_run("timing.csv", "tubebench timing"))
        return "\n".join(out)
    sub = solver_rows(timing)
    best = strongest_section(timing, bench)
    if sub.empty:
        out.append(
            "_No solver comparison: no controller was timed in more than one solver "
            "configuration at the same M (`tubebench timing --solver A,B --cold` adds them)._\n"
        )
        return "\n".join([*out, best] if best else out)
    out.append(
        "Replay view, median and p95 per step and median per robot call [µs]; every solver "
        "installed and measured, warm and cold starts separately; answers: the check of "
        "cbf-central's answers against cvxpy (states checked; METHODS.md 4.5).\n"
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
                _answers_text(grp),
            ]
        )
    rows.sort(key=lambda r: r[0])  # fastest solver first within (controller, relax, M)
    rows = [r[1:] for r in rows]
    headers = [
        "controller",
        "relax",
        "solver",
        "start",
        "M",
        "median/step",
        "p95/step",
        "median/robot",
        "solve/step",
        "iterations",
        "infeasible",
        "budget hit",
        "answers",
    ]
    out.append(md_table(headers, rows, align="lllll" + "r" * 7 + "l") + "\n")
    if best:
        out.append(best)
    return "\n".join(out)
