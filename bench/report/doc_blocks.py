"""The text of each generated block of docs/METHODS.md and README.md, written from the
reference folder (METHODS.md 9; :mod:`.doc_figures` puts it between the markers).

One function per block, named in :data:`BLOCKS` with its document; each reads a
:class:`~bench.report.doc_reference.Reference` and returns one paragraph, in REPORT.md's
number format, depending on nothing but the folder's files.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from bench.report.doc_reference import DocFiguresError, Reference

# ---------------------------------------------------------------------------- formatting


def fmt(x: float, sig: int = 3) -> str:
    """REPORT.md's number format (``bench.report.markdown.fmt``)."""
    from bench.report.markdown import fmt as md_fmt

    return md_fmt(float(x), sig)


def span(values: Sequence[float], unit: str = "", sig: int = 3) -> str:
    """'0.511-0.762 us', or one figure when both ends print alike."""
    lo, hi = fmt(min(values), sig), fmt(max(values), sig)
    text = lo if lo == hi else f"{lo}-{hi}"
    return f"{text} {unit}".rstrip()


def m_range(ms: Sequence[int]) -> str:
    """'M = 5..1,000' (or 'M = 100' for one)."""
    lo, hi = min(ms), max(ms)
    return f"M = {lo:,}" if lo == hi else f"M = {lo:,}..{hi:,}"


def words(items: Sequence[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def load_span(bench: dict[str, Any], phase: str | None = None) -> str:
    """'1.1-2.08': the 1-minute load averages a ``bench.json`` (or an invocation of its
    ``history``) recorded at the start and end of one phase, or of every phase."""
    load = bench.get("load") or {}
    values = [float(x) for k, v in load.items() if phase in (None, k) for x in v]
    return span(values) if values else "not recorded"


def interval(est: float, lo: float, hi: float) -> str:
    return f"{fmt(est)} [{fmt(lo)}, {fmt(hi)}]"


# ------------------------------------------------------------------------------- blocks


def pair_forms(ref: Reference) -> str:
    """METHODS.md 4.3: cbf-central's all-pairs form against its neighbour form in the
    reference run's safety runs (the seeds both ran, every other key column equal)."""
    from bench.safety.summary import GROUP_COLUMNS

    velocity = _velocity(ref)
    central = velocity[velocity["controller"] == "cbf-central"]
    same = [c for c in GROUP_COLUMNS if c != "pairs"]
    base = central[central["pairs"] == "neighbours"]
    both = central[central["pairs"] == "all"].merge(base, on=[*same, "seed"], suffixes=("", "_n"))
    if both.empty:
        raise DocFiguresError(f"{ref.folder / 'safety.csv'}: no cbf-central run in both forms")

    def delta(col: str) -> float:
        return float((both[col] - both[f"{col}_n"]).abs().max())

    margins = max(delta("min_pair_margin_m"), delta("min_boundary_margin_m"))
    alike = [
        what
        for what, cols in (
            ("arrivals", ("arrived",)),
            ("violation steps", ("violation_steps",)),
            ("stalls", ("stalled", "timeout")),
        )
        if all((both[c] == both[f"{c}_n"]).all() for c in cols)
    ]
    seeds = sorted(int(s) for s in both["seed"].unique())
    seed_text = (
        "seed 0, the preset start," if seeds == [0] else f"seeds {words([str(x) for x in seeds])}"
    )
    changed = "no such row changed a run" if len(alike) == 3 else "the forms' runs differ"
    same_text = f", the same {words(alike)}" if alike else ""
    return (
        f"In the reference run (`results/reference/safety.csv`, {ref.machine}: {seed_text} "
        f"of {words(sorted(both['scenario'].unique()))}, relax = "
        f"{words(sorted(both['relax'].unique()))}) {changed}: min pair and boundary margins "
        f"equal within {fmt(margins, 2)} m{same_text}, and path lengths within "
        f"{fmt(delta('path_length_m'), 2)} m."
    )


def python_vs_compiled(ref: Reference) -> str:
    """METHODS.md 4.6: the python and the compiled cbf-distributed's robot call."""
    from bench import claims

    py = ref.series(claims.CBF_DISTRIBUTED, "robot")
    comp = ref.series(claims.CBF_DISTRIBUTED_COMPILED, "robot")
    return (
        f"In the reference run ({ref.machine}; replay medians on the APF's states) the python "
        f"cbf-distributed spends {span(list(py.values()), 'us')} a robot call ({m_range(list(py))})"
        f" against {span(list(comp.values()), 'us')} compiled ({m_range(list(comp))})."
    )


def largest_swarm(ref: Reference) -> str:
    """METHODS.md 5: the largest swarm's figures and the timing phase's costs."""
    from bench import claims

    t = ref.timing
    m = int(t["robots"].max())
    at = {}
    for method, unit in (
        (claims.APF_CENTRAL, "step"),
        (claims.APF_DISTRIBUTED, "robot"),
        (claims.CBF_CENTRAL, "step"),
        (claims.CBF_CENTRAL_CERTIFIED, "step"),
        (claims.APF_DISTRIBUTED_COMPILED, "robot"),
        (claims.CBF_DISTRIBUTED_COMPILED, "robot"),
    ):
        at[method.key] = ref.series(method, unit).get(m, math.nan)
    rows = t[(t["robots"] == m) & (t["view"] == "replay")]
    states = int(rows["states"].max())
    passes = int(rows["repeat"].nunique())
    timing = ref.bench.get("timing") or {}
    costs = timing.get("costs_s") or {}
    cut = timing.get("cut") or {}
    stops = [
        f"the python cbf-distributed stops at M = {max(s):,}"
        for key, s in (("cbf-distributed", ref.series(claims.CBF_DISTRIBUTED, "robot")),)
        if key in cut and s
    ]
    phase = (ref.bench.get("phases_s") or {}).get("timing", math.nan)
    parts = ", ".join(f"`{k}` {fmt(v)} s" for k, v in costs.items())
    text = (
        f"In the reference run ({ref.machine}; {passes} passes x {states} states at "
        f"M = {m:,}): the python APF's robot call takes {fmt(at['apf-distributed'])} us and "
        f"its centralized call {fmt(at['apf-central'] / 1e3)} ms a step, cbf-central "
        f"{fmt(at['cbf-central'] / 1e6)} s a call (R*-sparse "
        f"{fmt(at['cbf-central-certified'] / 1e6)} s), the compiled calls "
        f"{fmt(at['apf-distributed-compiled'])} us (APF) and "
        f"{fmt(at['cbf-distributed-compiled'])} us (CBF, DAQP's solve included) a robot"
    )
    text += f"; {stops[0]} (its next pass was predicted beyond the budget)." if stops else "."
    return text + f" Its timing phase took {fmt(phase)} s: {parts}."


def first_timed(ref: Reference) -> str:
    """METHODS.md 5: the first-timed check of the reference run."""
    from bench.claims import first_timed as check

    f = check.from_bench(ref.timing, ref.bench)
    worst = ""
    if f.largest is not None:
        label, m, r = f.largest
        worst = f" (the largest single ratio {fmt(r)}, {label} at M = {m:,})"
    return (
        f"In the reference run ({ref.machine}; load average {load_span(ref.bench, 'timing')} over "
        "its timing phase) it reads "
        f"{interval(f.ratio, f.low, f.high)} over {f.comparisons} comparisons: "
        f"{f.verdict}{worst}."
    )


def copy_compare(ref: Reference) -> str:
    """METHODS.md 6.2: two copies of the reference folder's timing table compared."""
    from bench.report import changes

    c = ref.copy_changes
    n = c["counts"]
    moved = n[changes.SLOWER] + n[changes.FASTER]
    rest = [
        f"{n[v]} {v}"
        for v in (changes.INCONCLUSIVE, changes.TRIMMED, changes.NO_DATA)
        if n[v] and v != changes.INCONCLUSIVE
    ]
    unsure = n[changes.INCONCLUSIVE]
    unsure_text = f"{unsure} inconclusive"
    if unsure and 2 * c["distributed_step"] > unsure:
        unsure_text += (
            " (mostly distributed per-step rows, whose p5-p95 spread holds the spread "
            "between robots)"
        )
    return (
        f"On a copy of `results/reference` ({ref.machine}; row figures only, no raw samples) "
        f"{n[changes.UNCHANGED]} of its {c['rows']} rows read unchanged, "
        f"{words([unsure_text, *rest])}, "
        + ("none slower or faster." if moved == 0 else f"{moved} slower or faster.")
    )


def distributed_factor(ref: Reference) -> str:
    """METHODS.md 9: the distributed factor of claim (a), compiled and python."""
    table = ref.claim("a").table
    assert table is not None
    rows = table[
        (table["mode"] == "distributed")
        & (table["part"] == "total")
        & (table["states_from"] == "apf")
    ]
    by = {
        impl: {int(r.robots): (float(r.apf_us), float(r.cbf_us)) for r in g.itertuples()}
        for impl, g in rows.groupby("impl")
    }
    comp, py = by["compiled"], by["python"]
    big = max(comp)
    small = [m for m in comp if m != big]

    def figures(d: dict[int, tuple[float, float]], ms: Sequence[int]) -> tuple[str, str, str]:
        return (
            span([d[m][1] for m in ms], "us"),
            span([d[m][0] for m in ms], "us"),
            span([d[m][1] / d[m][0] for m in ms]),
        )

    c_cbf, c_apf, c_f = figures(comp, small)
    p_cbf, p_apf, p_f = figures(py, sorted(py))
    factors = [d[m][1] / d[m][0] for d in (comp, py) for m in d]
    common = sorted(set(comp) & set(py))
    speedups = [py[m][k] / comp[m][k] for m in common for k in (0, 1)]
    head = next(
        j
        for j in ref.claim("a").judgements
        if j.method == "CBF distributed, compiled"
        and j.reading == "headline"
        and "wall time" in j.scope
    )
    from bench import claims

    decided = {
        claims.HOLDS: "lies above 2: compiled, the distributed CBF is much slower",
        claims.FAILS: "lies below 2: compiled, not much slower",
    }.get(head.verdict, f"straddles 2 ({head.verdict})")
    return (
        f"The reference run ({ref.machine}) measured on the APF's states, compiled, "
        f"{c_cbf} against {c_apf} a robot call at {m_range(small)} (a factor of {c_f}) and "
        f"{fmt(comp[big][1])} us against {fmt(comp[big][0])} us "
        f"({fmt(comp[big][1] / comp[big][0])}) at M = {big:,}; python, {p_cbf} against "
        f"{p_apf} ({p_f}) at {m_range(sorted(py))}, "
        f"where its series stops. So the CBF's distributed call costs {span(factors, sig=2)} "
        "times the APF's whether compiled or interpreted: the python factor is not an artefact "
        "of the interpreter, while each absolute figure is (a compiled call is "
        f"{span(speedups, sig=2)} times faster). The smallest compiled factor over M, "
        f"{interval(head.estimate, head.lo, head.hi)} (claim (a)), {decided}."
    )


def neighbours(ref: Reference) -> str:
    """METHODS.md 9 (c): the neighbours per robot of the density axis."""
    table = ref.claim("c").table
    assert table is not None
    rows = table[
        (table["axis"] == "density")
        & (table["method"] == "APF distributed")
        & (table["states_from"] == "apf")
    ].sort_values("density")
    nb = [float(x) for x in rows["neighbours"]]
    dens = [fmt(float(d)) for d in rows["density"]]
    m = int(rows["robots"].iloc[0])
    return (
        f"In the reference run ({ref.machine}) the APF's states at M = {m:,} have "
        f"{words([fmt(x) for x in nb])} neighbours per robot at densities {words(dens)} "
        f"({fmt(nb[-1] / nb[0], 2)}x)."
    )


def _velocity(ref: Reference) -> Any:
    """The reference run's velocity-level safety rows (the order-2 runs left out,
    ``bench.safety.order2``: claim (d)'s own source); imported here, so the generator
    parses without pandas."""
    from bench.safety.order2 import is_order2

    return ref.safety[~is_order2(ref.safety)]


def feasibility(ref: Reference) -> str:
    """METHODS.md 9.d: what the reference run's velocity-level closed loops measured of (d)
    (the order-2 runs, ``bench.safety.order2``, are claim (d)'s own source)."""
    s = _velocity(ref)
    cbf = s[s["controller"].isin(["cbf-central", "cbf-distributed"])]
    first = int((cbf["solves"] - cbf["recoveries"]).sum())
    infeasible, failed = int(cbf["infeasible"].sum()), int(cbf["failed"].sum())
    paper = cbf[~cbf["scenario"].isin(["crowd", "squeeze"])]
    seeds = sorted(int(x) for x in paper["seed"].unique())
    text = (
        f"Measured in the reference run (`results/reference/safety.csv`, {ref.machine}: "
        f"{len(cbf)} CBF runs, seeds {words([str(x) for x in seeds])} of the paper's scenarios "
        f"and the preset start of each stress scenario, {first:,} first solves): "
        f"{infeasible} infeasible"
    )
    text += ", the stress scenarios included" if infeasible == 0 else ""
    bad = cbf[cbf["failed"] > 0]
    if failed:
        where = "; ".join(
            f"cbf-central relax = {r.relax} on {r.scenario}, seed {r.seed}: {r.failed} of its "
            f"{r.solves:,} solves, the run's min pair margin {r.min_pair_margin_m:+.2g} m"
            if r.controller == "cbf-central"
            else f"{r.controller} relax = {r.relax} on {r.scenario}, seed {r.seed}: {r.failed}"
            for r in bad.itertuples()
        )
        recovered = int(bad["recoveries"].sum()) >= failed
        text += f"; {failed} failed ({where}"
        text += (", all recovered by the l1 re-solve)" if recovered else ")") + "."
    else:
        text += "; no failed solve."
    for scen in ("crowd", "squeeze"):
        g = cbf[cbf["scenario"] == scen]
        if g.empty:
            continue
        through = words([f"{int(r.arrived)}" for r in g.itertuples()])
        clean = int(g["infeasible"].sum()) == 0 and int(g["failed"].sum()) == 0
        tail = ", no infeasible or failed solve." if clean else "."
        if (g["arrived"] == g["total"]).all():
            below_mm = [-1e3 * float(x) for x in g["min_boundary_margin_m"]]
            text += (
                f" `{scen}`: every run arrives; both CBFs ride the tube limit below r_s by "
                f"{span(below_mm, sig=2)} mm (the Euler term above; "
                f"{span(list(g['violation_steps']), sig=4)} violation steps per run){tail}"
            )
        else:
            stalled = "stall" if g["stalled"].all() else "end"
            text += (
                f" `{scen}`: both CBF runs {stalled}, with {through} of "
                f"{int(g['total'].iloc[0])} robots through{tail}"
            )
    return text


def slack(ref: Reference) -> str:
    """METHODS.md 9.d: the largest slack of the velocity-level l1 runs and of the quadratic
    ones."""
    s = _velocity(ref)
    l1 = float(s.loc[s["relax"] == "l1", "max_slack"].max())
    quad = [float(x) for x in s.loc[s["relax"] == "quadratic", "max_slack"]]
    return (
        f"In the reference run ({ref.machine}) the l1 runs' largest slack is {fmt(l1, 2)}, "
        f"and slack actually spent is far larger (relax = quadratic: {fmt(min(quad), 2)} to "
        f"{fmt(max(quad), 2)})."
    )


def bench_cost(ref: Reference) -> str:
    """README: what the default set of the reference run cost, and what it left out; a run
    resumed (``bench.json``'s ``history``) gives its first invocation, then what others added."""
    calls = [*(ref.bench.get("history") or []), ref.bench]
    safety = ref.bench.get("safety") or {}
    runs, planned = ([int(n) for n in (safety.get(k) or {}).values()] for k in ("seeds", "planned"))
    text = (
        f"On that {ref.env.get('cpu', '?')} the default set took "
        f"{fmt(float(calls[0].get('total_s', math.nan)))} s (the reference run below, one "
        f"invocation; load average {load_span(calls[0])} over its phases)"
    )
    if len(calls) > 1:
        added, more = sum(float(c.get("total_s", math.nan)) for c in calls[1:]), len(calls) - 1
        text += (
            f"; running it again ({more} more invocation{'s' if more > 1 else ''}, reusing "
            f"what was done) added what its deadline had left out in {fmt(added)} s"
        )
    if runs and planned and max(runs) < max(planned):
        text += (
            f"; its safety phase ran {max(runs)} of the {max(planned)} seeds and left the "
            "rest out at its deadline, and the report says so (running `make bench` again "
            "adds them)"
        )
    return text + "."


def headline_table(ref: Reference) -> str:
    """README's reference block: the headline speed table (``bench.report.speed``)."""
    from bench.report.speed import headline_table as table

    return table(ref.inputs.data)


def _apf_forms(ref: Reference) -> list[dict[str, object]]:
    import pandas as pd

    path = ref.folder / "apf_forms.csv"
    if not path.is_file():
        raise DocFiguresError(f"{path}: no such file")
    return list(pd.read_csv(path).to_dict("records"))


def apf_forms_table(ref: Reference) -> str:
    """METHODS.md 4.2: the two APF forms over seeds (``bench.report.apf_forms.table``)."""
    from bench.report.apf_forms import table

    return table(_apf_forms(ref))


def apf_forms_reading(ref: Reference) -> str:
    """METHODS.md 4.2: which runs leave the tube, and the call-time factors of the forms."""
    from bench.report.apf_forms import frame_of, mean_ci

    df = frame_of(_apf_forms(ref))
    df = df[df["back_cap"].isna()]
    parts = []
    for scenario, g in df[df["controller"] == "apf-panel"].groupby("scenario", sort=False):
        steps = g["violation_steps"].astype(float)
        bad = int((steps > 0).sum())
        if bad:
            parts.append(
                f"on {scenario} {bad} of {len(g)} seeds' runs leave the tube (violation steps "
                f"{mean_ci(steps)}, deepest {fmt(float(g['max_penetration_m'].max()))} m)"
            )
        else:
            parts.append(f"on {scenario} none of {len(g)} leaves it")
    apf = df[df["controller"] == "apf"]
    clean = int((apf["violation_steps"] == 0).sum())
    central, distributed = [], []
    for _, g in df.groupby("scenario", sort=False):
        med = g.groupby("controller")["call_median_us"].median()
        first = g[g["seed"] == 0].set_index("controller")["distributed_call_us"]
        central.append(float(med["apf-panel"] / med["apf"]))
        distributed.append(float(first["apf-panel"] / first["apf"]))
    impls = words(sorted(set(df["impl"].astype(str))))
    return (
        f"In the reference run the original form's runs: {'; '.join(parts)}. The modified "
        f"form keeps every robot inside in {clean} of {len(apf)} runs. The original form's "
        f"call costs {span(central)}x the modified one's centralized ({impls}) and "
        f"{span(distributed)}x distributed (python), medians as in the table."
    )


# name -> (document, writer)
BLOCKS: dict[str, tuple[str, Callable[[Reference], str]]] = {
    "pair-forms": ("docs/METHODS.md", pair_forms),
    "python-vs-compiled": ("docs/METHODS.md", python_vs_compiled),
    "largest-swarm": ("docs/METHODS.md", largest_swarm),
    "first-timed": ("docs/METHODS.md", first_timed),
    "copy-compare": ("docs/METHODS.md", copy_compare),
    "distributed-factor": ("docs/METHODS.md", distributed_factor),
    "neighbours": ("docs/METHODS.md", neighbours),
    "feasibility": ("docs/METHODS.md", feasibility),
    "slack": ("docs/METHODS.md", slack),
    "apf-forms-table": ("docs/METHODS.md", apf_forms_table),
    "apf-forms-reading": ("docs/METHODS.md", apf_forms_reading),
    "bench-cost": ("README.md", bench_cost),
    "headline-table": ("README.md", headline_table),
}
