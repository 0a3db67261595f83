"""``REPORT.md`` of a results folder (METHODS.md section 6).

:func:`write_report` reads ``timing.csv``, ``safety.csv`` and ``environment.json``
from a run folder (each optional: a missing one gives a short "not run" note),
regenerates ``figures/timing.png`` and ``figures/timing_breakdown.png`` and writes
``REPORT.md`` with:

1. the calculation-speed tables (median and p95, per step and per robot, per
   method and M, replay view; the closed-loop view beside it) and figures;
2. the solver comparison (every solver configuration measured, at each M where a
   controller was timed in more than one: ``bench.report.speed.solver_rows``);
3. the safety tables (mean and 95 % interval over seeds, ``summarize_safety``);
4. the paper's claims with verdicts and numbers (``bench.claims``), and the note
   that the hard QP is always feasible when every h >= 0;
5. the tolerances in force, the per-controller simulation figures (embedded when
   ``figures/sim/<controller>/*.png`` exist; ``tubebench bench`` makes them) and
   the environment (CPU, cores, OS, Python, packages, threads, commit, date).

Numbers are rounded to three significant digits (times in microseconds keep all
their integer digits); a dash marks a value that does not apply (``bench.report.markdown``).
The sections live in ``bench.report.speed`` (1-2), ``bench.report.safety`` (3),
``bench.report.claims`` (4) and here (5-8, and the assembly).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from bench import defaults, files
from bench.environment import cpu_description
from bench.errors import UsageError
from bench.report import three_d
from bench.report.claims import claims_section
from bench.report.inputs import Inputs
from bench.report.inputs import load as load_inputs
from bench.report.markdown import DASH, fmt, md_table, not_run
from bench.report.paths import APF_FORMS_CSV, SIM_FOLDER, animation_path, link_base
from bench.report.robustness import robustness_section
from bench.report.safety import safety_section
from bench.report.speed import solver_section, speed_section
from bench.tables.schema import NA

SIM_SCENARIO = defaults.SIM_SCENARIO


# -- tolerances, figures, environment ------------------------------------------------


SOLVER_TOL = "absolute and relative, where the solver takes them"


def tolerances_section(timing: pd.DataFrame | None, safety: pd.DataFrame | None) -> str:
    from bench.sim import metrics
    from controllers import defaults as ctrl_defaults

    rows = []
    if timing is not None and not timing.empty:
        qp = timing[timing["solver"] != NA]
        for (ctrl, solver), grp in qp.groupby(["controller", "solver"], sort=True):
            tols = sorted({float(t) for t in grp["tol"] if math.isfinite(t)})
            values = ", ".join(fmt(t) for t in tols) or DASH
            rows.append([f"solver tolerance, {ctrl} / {solver}", values, SOLVER_TOL])
    if not rows:
        rows.append(["solver tolerance (default)", fmt(ctrl_defaults.CBF["tol"]), SOLVER_TOL])
    row_check = fmt(ctrl_defaults.CBF["row_check_tol"])
    rows += [
        ["QP row check", row_check, "a returned velocity must satisfy its rows to this"],
        ["pair violation", f"{fmt(metrics.PAIR_TOL_M)} m", "closer than 2 r_s - this"],
        ["boundary violation", f"{fmt(metrics.BOUNDARY_TOL_M)} m", "nearer than r_s - this"],
        ["arrival eps_0", "1e-3 m", "l(p) >= -eps_0 (eq. arrivialairway), per scenario"],
    ]
    return "## 5. Tolerances\n\n" + md_table(["what", "value", "meaning"], rows, align="lrl") + "\n"


def sim_figure_files(run_dir: Path) -> list[tuple[str, list[Path]]]:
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


def sim_section(run_dir: Path, report_dir: Path | None = None) -> str:
    """Section 6; report_dir: the folder REPORT.md goes to, which links are relative to
    (default ``run_dir``)."""
    base = link_base(run_dir, report_dir)
    out = [f"## 6. Safety figures ({SIM_SCENARIO}, nominal start, one run per controller)\n"]
    figs = sim_figure_files(run_dir)
    if not figs:
        out.append(
            "_Not run: no figures under `figures/sim/` (`tubebench bench` runs one "
            f"{SIM_SCENARIO} simulation per controller and draws them)._\n"
        )
        out.append(apf_forms_section(run_dir))  # its own table, figures or not
        return "\n".join(out)
    out.append(
        "Minimum distance between robots and to the tube boundary over time (the paper's Fig. "
        "simulation_diff2) and swarm snapshots (Fig. simulation_diff1).\n"
    )
    movie = animation_path(run_dir)
    if movie is not None:
        out.append(
            f"Every controller's run side by side, one clock: [{movie.name}]"
            f"({base}{movie.relative_to(run_dir).as_posix()}) (safety discs to scale, coloured by "
            "v_m; links between neighbours; a red edge marks a violation).\n"
        )
    out.append(apf_forms_section(run_dir))
    for ctrl, pngs in figs:
        out.append(f"### {ctrl}\n")
        for p in pngs:
            rel = p.relative_to(run_dir).as_posix()
            out.append(f"![{ctrl}: {p.stem}]({base}{rel})\n")
    return "\n".join(out)


def apf_forms_section(run_dir: Path) -> str:
    """The paper's two APF forms (``apf_forms.csv``), as a subsection of section 6."""
    from bench.report import apf_forms
    from bench.safety.apf_forms import REPLAY_STATES

    out = ["### The paper's two APF forms: `apf-panel` (eq. control_highway_dis) and `apf`\n"]
    path = run_dir / APF_FORMS_CSV
    if not path.exists():
        out.append(f"_Not run: no `{APF_FORMS_CSV}` (`tubebench bench` writes it)._\n")
        return "\n".join(out)
    rows = pd.read_csv(path).to_dict("records")
    out.append(
        f"Each form on each scenario from {apf_forms.seeds_of(rows)} seeded starts (seed 0 "
        "the preset's own, METHODS.md 4.2), at the default panel extents. Lemma 2 and "
        "Theorem 1 promise, for `apf-panel`, that every robot arrives with no collision and "
        "stays inside; the last column counts the runs that show it. Violation steps: "
        "steps at which some robot's safety disc leaves the tube, mean over seeds with its "
        "95 % t interval (clipped at 0); deepest and the margins: the worst over seeds. The "
        "centralized call is timed in the closed loop, in the impl that ran (median over "
        "steps, median over seeds); the distributed call is the python one, timed on "
        f"{REPLAY_STATES} states of the seed-0 run (median over robot calls). "
        f"{apf_forms.CHAOS_NOTE}\n"
    )
    out.append(apf_forms.table(rows))
    grid = apf_forms.grid_table(rows)
    if grid is None:
        out.append(
            "\n_The grid of `apf-panel` over its back-extent cap and k3 is not in this "
            "run (`make bench-full` runs it)._\n"
        )
    else:
        out.append(
            "\n`apf-panel` over the two choices the paper leaves open (METHODS.md 4.2): the "
            "cap on each node's panel back extent (`back_cap`) and the panel gain k3. DirL / "
            "DirR: the share of panel nodes where the condition fails for that cap (a "
            "property of the tube, no run needed).\n"
        )
        out.append(grid)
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


# environment.json keys shown in the first rows (the rest follow as they are)
ENV_SHOWN = frozenset(
    {
        "cpu",
        "cpu_detail",
        "cores",
        "cores_available",
        "platform",
        "python",
        "python_implementation",
        "threads",
        "commit",
        "hostname",
        "timestamp",
        "packages",
    }
)


def environment_rows(env: dict[str, Any]) -> list[list[str]]:
    """The rows of the environment table (what, value), packages apart: REPORT.md's
    section 7 and the HTML page show these."""
    known = [
        ("CPU", cpu_description(env) if env.get("cpu") else None),
        ("cores", f"{env.get('cores')} ({env.get('cores_available', '?')} available)"),
        ("OS", env.get("platform")),
        ("Python", f"{env.get('python')} ({env.get('python_implementation', '')})".strip()),
        ("threads", _threads_text(env.get("threads"))),
        ("git commit", f"`{env.get('commit')}`"),
        ("host", env.get("hostname")),
        ("date", env.get("timestamp")),
    ]
    rows = [[k, str(v) if v is not None else DASH] for k, v in known]
    for k, v in env.items():
        if k not in ENV_SHOWN:
            rows.append([k, json.dumps(v) if isinstance(v, dict | list) else str(v)])
    return rows


def package_rows(env: dict[str, Any]) -> list[list[str]]:
    """(package, version) rows of environment.json, sorted."""
    packages = env.get("packages")
    if not isinstance(packages, dict):
        return []
    return [[str(k), str(v)] for k, v in sorted(packages.items())]


def environment_section(env: dict[str, Any] | None, error: str | None) -> str:
    out = ["## 7. Environment\n"]
    if env is None:
        if error:
            out.append(f"_Not recorded: {error}._\n")
        else:
            out.append(not_run("environment.json", "tubebench timing"))
        return "\n".join(out)
    out.append(md_table(["", "value"], environment_rows(env), align="ll") + "\n")
    packages = package_rows(env)
    if packages:
        out.append("Packages:\n")
        out.append(md_table(["package", "version"], packages, align="ll") + "\n")
    return "\n".join(out)


# The plan entries section 8 shows.
PLAN_SHOWN = (
    "robots",
    "states",
    "budget_s",
    "closed_loop_max_robots",
    "densities",
    "solver_robots",
    "seeds",
    "variant_seeds",
    "pair_seeds",
    "stress_seeds",
    "t_max",
    "order2",
)


def _phases_text(bench: dict[str, Any]) -> list[str]:
    """The wall time and load average of each phase, and the invocations resumed."""
    out = []
    load = bench.get("load", {}) or {}

    def load_text(name: str) -> str:
        pair = load.get(name) or [None, None]
        return " → ".join(fmt(v) for v in pair) if any(v is not None for v in pair) else DASH

    phases = bench.get("phases_s", {}) or {}
    rows = [[name, fmt(float(sec)), load_text(name)] for name, sec in phases.items()]
    if bench.get("total_s") is not None:
        rows.append(["total (to the report)", fmt(float(bench["total_s"])), ""])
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
    return out


def run_section(bench: dict[str, Any] | None) -> str:
    """What ``tubebench bench`` ran (``bench.json``): plan, wall time per phase, QP scaling."""
    if not bench:
        return ""
    out = ["## 8. Benchmark run (`tubebench bench`)\n", *_phases_text(bench)]
    timing = bench.get("timing") or {}
    costs = timing.get("costs_s") or {}
    if costs:
        parts = ", ".join(f"{name} {fmt(float(sec))} s" for name, sec in costs.items())
        out.append(f"Timing phase by sub-phase (METHODS.md 5): {parts}.\n")
    for method, why in (timing.get("cut") or {}).items():
        out.append(f"Cut short (its claims say inconclusive (trimmed)): {method}: {why}.\n")
    scaling = timing.get("qp_scaling") or {}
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
    batches = safety.get("batches_s") or {}
    if batches:
        parts = ", ".join(f"{name} {fmt(float(sec))} s" for name, sec in batches.items())
        out.append(f"Safety phase by batch of seeds: {parts}.\n")
    if safety.get("trimmed"):
        out.append(
            "Safety series run on fewer seeds than planned (their rows in section 3 and "
            "claim (d)'s closed-loop rows say so): " + "; ".join(safety["trimmed"]) + ".\n"
        )
    plan = bench.get("plan") or {}
    if plan:
        prow = [[k, json.dumps(plan[k])] for k in PLAN_SHOWN if k in plan]
        out.append(md_table(["plan", "value"], prow, "ll") + "\n")
    phases = ("timing", "safety", "figures")
    failed = [f for ph in phases for f in ((bench.get(ph) or {}).get("failed") or [])]
    if failed:
        out.append(
            f"**{len(failed)} failed cell(s)**; see `timing.errors.json` / `safety.errors.json`:\n"
        )
        out += [f"- {f}" for f in failed[:20]]
    return "\n".join(out)


# -- the report ------------------------------------------------------------------------


# The files the report reads; one that exists but cannot be read is an error of `report`.
def _unread_note(section: str, name: str, err: str | None) -> str:
    """A section whose input exists but could not be read says so, not "not run"."""
    if not err:
        return section
    lines = [line for line in section.splitlines() if not line.startswith("_Not run: no `")]
    lines.append(f"_Not shown: `{name}` could not be read: {err}._\n")
    return "\n".join(lines)


def build_report(
    run_dir: str | Path,
    *,
    figures: bool = True,
    inputs: Inputs | None = None,
    report_dir: str | Path | None = None,
) -> str:
    """The text of ``REPORT.md`` for ``run_dir`` (regenerating the timing figures), from
    ``inputs`` (``bench.report.inputs.load(run_dir)`` when not given).

    report_dir: where REPORT.md and the timing figures go (default ``run_dir``); the
    links to the figures that stay in ``run_dir`` are relative to it.
    """
    run_dir = Path(run_dir)
    report_dir = run_dir if report_dir is None else Path(report_dir)
    from bench.report import figures as report_figures

    got = inputs if inputs is not None else load_inputs(run_dir)
    timing, safety, env, bench, data = got.timing, got.safety, got.env, got.bench, got.data
    written: list[str] = []
    if figures and timing is not None and not timing.empty:
        paths = report_figures.write_timing_figures(data, report_dir / "figures", env)
        written = [p.name for p in paths]
    if figures:
        written.append(three_d.write_figure(got.timing3d, report_dir / "figures", env))
        written = [w for w in written if w]
    safety_run = got.safety_run
    results = got.results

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
    for name, err in got.errors.items():
        head.append(f"\n**Warning**: {name} could not be read: {err}\n")
    verdicts = ", ".join(f"({c.key}) {c.verdict}" for c in results)
    head.append(f"\nClaims: {verdicts} (section 4).\n")
    t_err = got.errors.get("timing.csv")
    robust_text = robustness_section(run_dir)
    base = link_base(run_dir, report_dir)
    if base:
        robust_text = robust_text.replace("](figures/", f"]({base}figures/")
    sections = [
        "\n".join(head),
        _unread_note(speed_section(timing, written, data, bench), "timing.csv", t_err),
        _unread_note(solver_section(timing, bench), "timing.csv", t_err),
        _unread_note(
            safety_section(safety, safety_run), "safety.csv", got.errors.get("safety.csv")
        ),
        claims_section(results, data.passes),
        tolerances_section(timing, safety),
        sim_section(run_dir, report_dir),
        environment_section(env, got.errors.get("environment.json")),
        run_section(bench),
        robust_text,
        three_d.three_d_section(got.timing3d, three_d.split(safety)[1], written),
    ]
    return "\n".join(s.rstrip() + "\n" for s in sections if s)


def write_report(
    run_dir: str | Path, report_dir: str | Path | None = None, inputs: Inputs | None = None
) -> Path:
    """Write ``REPORT.md`` (and the timing figures) from the files in ``run_dir`` (or the
    ``inputs`` read from them) into ``report_dir`` (default ``run_dir``)."""
    run_dir = Path(run_dir)
    report_dir = run_dir if report_dir is None else Path(report_dir)
    if not run_dir.is_dir():
        raise UsageError(f"results folder {run_dir} does not exist")
    text = build_report(run_dir, report_dir=report_dir, inputs=inputs)
    return files.write_text(report_dir / "REPORT.md", text)
