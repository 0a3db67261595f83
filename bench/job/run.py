"""The main job of ``tubebench bench`` (``make bench``): :func:`run_bench`.

Phases, into ``out`` (``tubebench bench --out``, default ``bench.defaults.OUT``), each
in its own module:

1. timing (``timing.csv``), serial: :mod:`bench.job.timing_phase`; then its
   three-dimensional series (``timing_3d``, the plan's ``three_d``), serial too:
   :mod:`bench.job.timing3d_phase`;
2. simulation figures (``figures/sim/<controller>/``) and the side-by-side animation
   (``figures/animation.mp4``): :mod:`bench.job.figures_phase`;
3. the two APF forms compared (``apf_forms.csv``): :mod:`bench.job.apf_forms_phase`;
4. the robustness set (``robustness.csv``), all cores: :mod:`bench.job.robustness_phase`;
5. safety (``safety.csv``), all cores, against a deadline (``budget_min``,
   ``--budget-min``: default ``DEFAULT_BUDGET_MIN`` from the start, minus
   ``REPORT_RESERVE_S`` for the report): :mod:`bench.job.safety_phase`;
6. the report (``bench.report.document.write_report``) and its HTML page
   (``bench.report.html_page.write_html``), and when ``reference`` is
   given (``--reference DIR``, what ``make reference`` does; never for ``quick``) a
   copy of the report, tables and timing figures into it (:mod:`bench.job.reference`).

What runs is the plan (:mod:`bench.job.plan`: ``DEFAULT``, or ``QUICK`` for
``--quick``). ``bench.json`` records the plan, the wall time and load average of
each phase (``setup``: the folder check and environment before the first), where the
QP scaling stopped, which safety seeds were left out and which series they trimmed;
the report shows it. Every sweep resumes: running the command again skips the cells
already in the CSV files (and figures already drawn), so a second run adds the
seeds a first one left out; ``bench.json`` keeps the earlier invocations. Before any
work, both tables of ``out`` are checked against the whole plan (``bench.tables.sweep
.check_resume``): a folder holding results made with other settings (a ``--quick``
folder reused by a default run) is refused, or with ``force`` backed up and cleared
of them.

The CLI (options, help text) is :mod:`bench.commands.bench`.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from bench.job.apf_forms_phase import run_apf_forms
from bench.job.figures_phase import run_sim_figures
from bench.job.plan import DEFAULT, FULL, QUICK, BenchPlan
from bench.job.reference import copy_reference
from bench.job.robustness_phase import run_robustness
from bench.job.safety_phase import run_safety
from bench.job.timing3d_phase import run_timing_3d
from bench.job.timing_phase import run_timing

DEFAULT_BUDGET_MIN = 8.0  # wall-time target of a default run [min] (2-core AMD EPYC, METHODS.md 5)
REPORT_RESERVE_S = 15.0  # kept back from the deadline for the report [s]


def _load() -> float | None:
    """1-minute load average (other processes distort timings; recorded per phase)."""
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def earlier_invocations(path: Path) -> list[dict[str, Any]]:
    """The history of an existing ``bench.json``, plus that run itself (a resumed run)."""
    from bench import files

    if not path.exists():
        return []
    try:
        old = files.read_json(path)
        return list(old.get("history", [])) + [
            {k: old.get(k) for k in ("started", "phases_s", "total_s", "load")}
        ]
    except (OSError, ValueError, AttributeError):
        return []


class BenchRecord:
    """``bench.json`` as the job fills it: the plan, then per phase its result, wall time
    [s] and load average at its start and end; written after every phase."""

    def __init__(self, out: Path, plan: BenchPlan, quick: bool, budget_min: float | None):
        from bench import environment

        self.path = out / "bench.json"
        self.data: dict[str, Any] = {
            "history": earlier_invocations(self.path),
            "quick": bool(quick),
            "plan": asdict(replace(plan, extra={})),
            "started": environment.utc_timestamp(),
            "phases_s": {},
            "load": {},
            "budget_min": budget_min,
        }

    def save(self) -> None:
        from bench import files

        files.write_json(self.path, self.data)

    def phase(self, name: str, fn: Callable[..., dict[str, Any]], *args: Any) -> None:
        """Run one phase, record what it returns, its wall time and load; save."""
        t0 = time.perf_counter()
        load0 = _load()
        self.data[name] = fn(*args)
        self.data["phases_s"][name] = round(time.perf_counter() - t0, 1)
        self.data["load"][name] = [load0, _load()]
        self.save()
        print(f"{name}: {self.data['phases_s'][name]:.0f} s", file=sys.stderr)

    @property
    def failures(self) -> list[str]:
        phases = ("timing", "timing_3d", "figures", "apf_forms", "robustness", "safety")
        return [f for ph in phases for f in self.data.get(ph, {}).get("failed", [])]


# Outputs kept whole by a resumed run (not cell by cell), and the plan fields they depend on.
PLAN_OUTPUTS = {
    "figures/sim": ("sim_t_max", "loop_impl"),
    "figures/animation.mp4": ("sim_t_max", "loop_impl"),
    "figures/animation.gif": ("sim_t_max", "loop_impl"),
    "apf_forms.csv": ("sim_t_max",),
}


def check_folder(plan: BenchPlan, out: Path, force: bool) -> Any:
    """``out`` against the plan, before any work: both tables against every cell the plan
    may run (``bench.tables.sweep.check_resume``), and the outputs a resumed run keeps whole
    (``PLAN_OUTPUTS``) against the plan recorded in ``bench.json``: made with another
    plan, they are refused, or with ``force`` moved aside (``<name>.bak-<time>``). Returns
    the timing table's ``bench.tables.resume.Resume`` (the cells done), for the timing
    phase."""
    from dataclasses import asdict

    from bench import files
    from bench.errors import UsageError
    from bench.job.safety_phase import safety_plan_cells
    from bench.job.timing_phase import planned_cells
    from bench.tables import schema, settings, sweep

    timing = sweep.check_resume(
        planned_cells(plan, out), schema.TIMING, out / "timing.csv", force=force
    )
    sweep.check_resume(safety_plan_cells(plan), schema.SAFETY, out / "safety.csv", force=force)
    if not (out / "bench.json").exists():
        return timing
    try:
        before = dict(files.read_json(out / "bench.json").get("plan", {}))
    except (OSError, ValueError, AttributeError, TypeError):
        before = {}
    now = asdict(plan)
    for name, fields in PLAN_OUTPUTS.items():
        path = out / name
        diffs = settings.differences(before, now, ()) if path.exists() else []
        diffs = [d for d in diffs if d[0] in fields]
        if not diffs:
            continue
        what = settings.describe_differences(diffs, f"in {out / 'bench.json'}", "now")
        if not force:
            raise UsageError(
                f"{path} was made with another plan ({what}); run into a new --out, or add "
                "--force to move it aside"
            )
        aside = path.with_name(f"{path.name}.bak-{files.file_stamp()}")
        path.rename(aside)
        print(f"tubebench: --force: moved {path} ({what}) to {aside}", file=sys.stderr)
    return timing


def run_bench(
    out: Path,
    quick: bool = False,
    jobs: int = 0,
    reference: Path | None = None,
    budget_min: float | None = None,
    progress: bool = True,
    force: bool = False,
    full: bool = False,
) -> int:
    """Run the whole benchmark into ``out`` and write its report; the exit code.

    out: the results folder (created; a run already there is resumed, and the
    earlier invocations are kept in ``bench.json``'s history). quick: the
    ``QUICK`` plan instead of ``DEFAULT`` (never copied to the reference
    folder). jobs: processes for the figure and safety runs, 0 = all cores (the
    timing sweep is always serial). reference: folder for the reference copy of
    the report, tables and timing figures (None: no copy). budget_min: wall-time
    target of the whole run [min] (None: ``DEFAULT_BUDGET_MIN``, or none with
    ``quick``); safety batches predicted to end after it, minus
    ``REPORT_RESERVE_S``, are left out. progress: progress bars on stderr. force:
    replace results made with other settings (after a backup) instead of refusing.
    full: the ``FULL`` plan (the default one and its heavy parts; no budget unless
    given).

    Prints the report path, the reference copy and the phase times; returns 1 if
    any timing, figure or safety cell failed (see ``*.errors.json``), else 0.
    """
    from bench import environment, files
    from bench.report.document import write_report
    from bench.report.html_page import write_html
    from bench.report.inputs import load as load_inputs

    start = time.perf_counter()  # the setup (folder check, environment) counts too
    plan = QUICK if quick else FULL if full else DEFAULT
    resumed = check_folder(plan, out, force)
    out.mkdir(parents=True, exist_ok=True)
    environment.pin_threads()
    files.write_json(out / "environment.json", environment.fingerprint())
    if budget_min is None and not quick and not full:
        budget_min = DEFAULT_BUDGET_MIN
    record = BenchRecord(out, plan, quick, budget_min)
    record.data["phases_s"]["setup"] = round(time.perf_counter() - start, 1)
    deadline = None if budget_min is None else start + 60.0 * budget_min - REPORT_RESERVE_S
    record.phase("timing", run_timing, plan, out, progress, resumed)
    record.phase("timing_3d", run_timing_3d, plan, out, progress)
    record.phase("figures", run_sim_figures, plan, out, jobs, progress)
    record.phase("apf_forms", run_apf_forms, plan, out, jobs)
    record.phase("robustness", run_robustness, plan, out, jobs, progress)
    record.phase("safety", run_safety, plan, out, jobs, progress, deadline)
    record.data["total_s"] = round(time.perf_counter() - start, 1)  # before the report
    record.data["finished"] = environment.utc_timestamp()
    record.save()
    t0 = time.perf_counter()
    inputs = load_inputs(out)  # the claims judged once, for both pages
    path = write_report(out, inputs=inputs)
    write_html(out, inputs)
    record.data["phases_s"]["report"] = round(time.perf_counter() - t0, 1)
    record.data["total_s"] = round(time.perf_counter() - start, 1)
    record.save()
    print(path)
    if (quick or full) and reference is not None:
        flag = "--quick" if quick else "--full"
        print(f"{flag}: not copied to the reference folder", file=sys.stderr)
    elif reference is not None:
        copied = copy_reference(out, reference)
        print(f"copied {len(copied)} files to {reference}/")
    phases = ", ".join(f"{k} {v:.0f} s" for k, v in record.data["phases_s"].items())
    print(f"bench: {record.data['total_s']:.0f} s in total; {phases}")
    if record.failures:
        n = len(record.failures)
        print(f"bench: {n} cell(s) failed (see *.errors.json)", file=sys.stderr)
        return 1
    return 0
