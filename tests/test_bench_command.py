"""``tubebench bench`` (bench.job): the planning rules, the reference copy, and --quick end
to end."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pandas as pd
import pytest
from conftest import rebuilt_sections

from bench import defaults, files
from bench.cli import build_parser
from bench.job.plan import ALL_PAIRS, DEFAULT, FORMS, FULL, LARGE, QUICK
from bench.job.reference import copy_reference
from bench.job.safety_phase import safety_plan_cells
from bench.job.timing_phase import TimingPhase, planned_cells, should_continue
from bench.report.document import build_report
from bench.tables import schema, table_file

REPO = Path(__file__).resolve().parent.parent


def test_help_lists_options() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    text = sub.choices["bench"].format_help()  # type: ignore[attr-defined]
    for opt in ("--out", "--quick", "--jobs", "--reference", "--force"):
        assert opt in text
    assert "--no-reference" not in text  # deprecated: no copy is the default
    args = parser.parse_args(["bench"])
    assert args.reference is None  # make bench leaves results/reference alone


def test_qp_scaling_rule() -> None:
    plan = DEFAULT
    # below qp_min_robots: always on, whatever the cost
    assert should_continue([(100, 100.0, True, 40)], 200, plan) == (True, "")
    # beyond: stop after a budget hit
    ok, why = should_continue([(200, 3.9, True, 40)], 500, plan)
    assert not ok and "hit its" in why
    # beyond: extrapolate with the last slope (at least 1)
    ok, why = should_continue([(100, 0.5, False, 40), (200, 1.0, False, 40)], 500, plan)
    assert ok  # 1.0 x 2.5 = 2.5 s < 4 s
    ok, why = should_continue([(100, 0.25, False, 40), (200, 1.0, False, 40)], 500, plan)
    assert not ok and "predicted" in why  # slope 2: 1.0 x 6.25 s > 4 s
    # the largest swarm: K = 10 instead of 40 and its own 10 s budget
    assert plan.large is not None and plan.states_at(10_000) == plan.large.states == 10
    hist = [(500, 1.0, False, 40), (1000, 2.0, False, 40)]
    assert should_continue(hist, 10_000, plan) == (True, "")  # 2 s x 10 / 4 = 5 s < 10 s
    ok, why = should_continue([(500, 1.0, False, 40), (1000, 3.0, False, 40)], 10_000, plan)
    assert not ok and "with 10 states" in why  # slope 1.58: 3 s x 38 / 4 = 28 s > 10 s
    # a robot sample of 200 caps the calls a state times: beyond it a pass costs the same
    sample = lambda m: min(m, 200)  # noqa: E731
    hist = [(100, 0.5, False, 40), (200, 1.0, False, 40)]
    assert should_continue(hist, 500, plan, sample) == (True, "")  # 1.0 s, not 2.5 s
    hist = [(200, 1.0, False, 40), (500, 3.9, False, 40)]
    ok, why = should_continue(hist, 1000, plan, sample)
    assert ok  # the same 200 calls a state: 3.9 s < 4 s (every robot timed: 7.8 s, stop)
    assert not should_continue(hist, 1000, plan)[0]
    ok, why = should_continue([(500, 1.0, False, 40), (1000, 1.1, False, 40)], 10_000, plan, sample)
    assert ok  # K = 10 at 10,000: 1.1 x 10 / 40 s
    phase = TimingPhase(plan, Path("unused"), FakeSweep())  # type: ignore[arg-type]
    by_key = {sm.key: sm for sm in phase.methods}
    assert phase._calls_of(by_key["cbf-distributed"]) is not None
    for key in ("cbf-central", "cbf-distributed-compiled", "apf-central"):
        assert phase._calls_of(by_key[key]) is None, key


class FakeSweep:
    """Records the cells a timing phase runs; each cell's replay pass 'takes' 2.5 s, 6 s for
    cbf-distributed at M >= 200 (the scaling rule stops it beyond), 1 ms compiled."""

    def __init__(self) -> None:
        self.cells: list[Any] = []
        self.bar = SimpleNamespace(set_postfix_str=lambda text: None)

    def run(self, cells: list[Any], label: str, account: str = "") -> None:
        self.cells += cells

    def rows_of(self, cell: Any) -> Any:
        slow = cell.controller == "cbf-distributed" and (cell.robots or 0) >= 200
        return pd.DataFrame(
            {
                "view": ["replay"],
                "mode": ["centralized"],
                "unit": ["step"],
                "mean_us": [10.0 if cell.impl else 6e4 if slow else 2.5e4],
                "calls": [100],
                "budget_hit": [False],
            }
        )


# The schedule on both state families with every pair form (what FULL adds to DEFAULT), in
# DEFAULT's passes and budgets: every rule of the phase has a case here.
TWO_FAMILIES = replace(DEFAULT, families=defaults.STATE_FAMILIES, central_forms=(*FORMS, ALL_PAIRS))


def test_default_and_full_plans_differ_in_the_heavy_parts() -> None:
    """make bench: the APF's states, the neighbour and certified forms, a closed-loop view
    of its own 1 s budget, 10 seeds of every safety row, the robustness set of the two
    controllers with a compiled loop on one scenario; make bench-full adds cbf-central's
    states, the naive all-pairs form, cbf-central and paper-sine to the robustness set and
    the rest."""
    assert DEFAULT.families == (defaults.REFERENCE_CONTROLLER,)
    assert [f.pairs for f in DEFAULT.central_forms] == ["neighbours", "certified"]
    assert DEFAULT.closed_loop_budget_s == 1.0 and DEFAULT.budget_s == 4.0
    assert (DEFAULT.variant_seeds, DEFAULT.pair_seeds, DEFAULT.stress_seeds) == (10, 10, 10)
    assert DEFAULT.seeds == DEFAULT.three_d.seeds == 10  # every safety row: 10 seeds
    assert DEFAULT.robustness_scenarios == ("gazebo-waypoints",)
    assert DEFAULT.robustness_controllers == ("apf", "cbf-distributed")
    assert DEFAULT.robustness_seeds == FULL.robustness_seeds == 10
    assert FULL.families == defaults.STATE_FAMILIES
    assert FULL.closed_loop_budget_s == DEFAULT.closed_loop_budget_s  # it resumes DEFAULT
    assert [f.pairs for f in FULL.central_forms] == ["neighbours", "certified", "all"]
    assert set(FULL.robustness_scenarios) == {"gazebo-waypoints", "paper-sine"}
    assert FULL.robustness_controllers == defaults.CONTROLLERS
    assert FULL.variant_seeds == FULL.stress_seeds == 10 and FULL.repeats == 6
    phase = TimingPhase(DEFAULT, Path("unused"), FakeSweep())  # type: ignore[arg-type]
    cells = phase.plan_cells()
    assert {c.states_from for c in cells} == {"apf"}
    assert {c.closed_loop_budget_s for c in cells if c.closed_loop} == {1.0}


def test_timing_phase_schedule(tmp_path: Path) -> None:
    sweep = FakeSweep()
    phase = TimingPhase(TWO_FAMILIES, tmp_path, sweep)  # type: ignore[arg-type]
    for r in range(TWO_FAMILIES.repeats):
        phase.run_pass(r)
    cells = sweep.cells

    def ms(
        controller: str,
        family: str,
        repeat: int,
        pairs: str | None = None,
        impl: str | None = None,
        free: bool = False,
    ) -> list[int]:
        return [
            int(c.robots)
            for c in cells
            if c.controller == controller
            and c.states_from == family
            and c.repeat == repeat
            and c.density is None
            and c.impl == impl
            and (pairs is None or c.pairs == pairs)
            and bool(c.free_check) == free
        ]

    small = [m for m in DEFAULT.robots if m < 10_000]
    assert ms("apf", "apf", 0) == list(DEFAULT.robots) and DEFAULT.robots[-1] == 10_000
    # alternating order, the largest swarm's second pass last (a whole pass after its first)
    assert ms("apf", "apf", 1) == [*sorted(small, reverse=True), 10_000]
    # three passes; the largest swarm's two only (a third, going up, would follow its second)
    assert DEFAULT.repeats == 3 and ms("apf", "apf", 2) == small
    assert ms("apf", "apf", 3) == []
    assert small == [m for m in ms("apf", "apf", 0) if m < 10_000]
    for impl in (None, "compiled"):
        assert ms("apf", "cbf-central", 1, impl=impl) == [100, 50, 20, 10, 5]
    assert ms("apf", "apf", 1, impl="compiled") == [*sorted(small, reverse=True), 10_000]
    assert ms("cbf-distributed", "apf", 0, impl="compiled") == list(DEFAULT.robots)
    assert ms("cbf-central", "apf", 0, "all") == [5, 10, 20, 50, 100, 200]
    assert ms("cbf-central", "cbf-central", 0, "all") == [5, 10, 20, 50]
    assert ms("cbf-central", "apf", 1, "all") == []  # one pass only
    assert ms("cbf-central", "cbf-central", 1, "certified") == [100, 50, 20, 10, 5]
    # cbf-distributed: 6 s predicted beyond M = 200 (> 4 s): stopped in pass 0, and after
    assert ms("cbf-distributed", "apf", 0) == [5, 10, 20, 50, 100, 200]
    assert ms("cbf-distributed", "apf", 1) == [200, 100, 50, 20, 10, 5]
    assert "cbf-distributed" in phase.cut() and "predicted" in phase.cut()["cbf-distributed"]
    assert "cbf-distributed-compiled" not in phase.cut()
    # its free check, compiled (python: FULL only): the same series, replay view only
    for r in (0, 1):
        assert ms("cbf-distributed", "apf", r, impl="compiled", free=True) == ms(
            "cbf-distributed", "apf", r, impl="compiled"
        )
        assert ms("cbf-distributed", "apf", r, free=True) == []
    assert DEFAULT.free_check == ("compiled",) and set(FULL.free_check) == {"python", "compiled"}
    assert "cbf-distributed-free-compiled" not in phase.cut()
    assert not any(c.closed_loop for c in cells if c.free_check)
    assert {c.key()["free_check"] for c in cells if c.free_check and c.robots == 20} == {"on"}
    closed = {(c.controller, c.pairs, c.states_from, c.repeat) for c in cells if c.closed_loop}
    assert closed == {
        ("apf", None, "apf", 0),
        ("cbf-central", "neighbours", "apf", 0),
        ("cbf-distributed", None, "apf", 0),
    }
    assert not any(c.closed_loop for c in cells if c.impl == "compiled" or c.robots == 10_000)
    large = [c for c in cells if c.robots == 10_000]
    assert {(c.states, c.budget_s) for c in large} == {(10, 10.0)}
    assert {c.states for c in cells if c.robots != 10_000} == {DEFAULT.states}
    dens = {(c.states_from, c.density) for c in cells if c.density is not None}
    assert dens == {("apf", d) for d in DEFAULT.densities} and 0.2 in DEFAULT.densities
    # the density variation in both impls, every pass; compiled without the closed loop
    varied = [c for c in cells if c.density is not None]
    assert {(c.controller, c.impl) for c in varied} == {
        (name, impl) for name in ("apf", "cbf-distributed") for impl in (None, "compiled")
    }
    assert len(varied) == DEFAULT.repeats * len(DEFAULT.densities) * 4
    assert {(c.impl, c.repeat) for c in varied if c.closed_loop} == {(None, 0)}
    # the methods at one M run in a seeded order of each pass and M: the same plan, the
    # same orders; not one fixed order; every method first somewhere
    keys = [sm.key for sm in phase.methods]
    assert all(sorted(o) == sorted(keys) for o in phase.orders.values())
    assert len({tuple(o) for o in phase.orders.values()}) > len(phase.orders) // 2
    # seeded draws, not a balanced design: most methods are first somewhere, none mostly
    firsts = [o[0] for o in phase.orders.values()]
    assert len(set(firsts)) >= 0.75 * len(keys)
    assert max(firsts.count(k) for k in keys) <= len(firsts) / 2
    # the method first at one M in one pass is not first there in the next: the first-timed
    # check has a method timed both first and later at one M (the default plan too, whose
    # 9 M and 9 methods once gave every pass the same firsts)
    for plan_ in (TWO_FAMILIES, DEFAULT):
        ph = TimingPhase(plan_, tmp_path / plan_.__class__.__name__, FakeSweep())  # type: ignore[arg-type]
        for fam in plan_.families:
            for m in ph.robots(fam):
                heads = [ph.method_order(r, fam, m)[0].key for r in range(plan_.passes_at(m))]
                assert len(heads) < 2 or len(set(heads)) == len(heads), (fam, m, heads)
    again = TimingPhase(TWO_FAMILIES, tmp_path, FakeSweep())  # type: ignore[arg-type]
    assert [sm.key for sm in again.method_order(1, "apf", 20)] == phase.orders["pass 1 apf M=20"]
    first = phase.orders["pass 0 apf M=20"][0]
    assert cells[[c.robots for c in cells].index(20)].controller in first  # it ran first
    planned_density = [c for c in phase.plan_cells() if c.density is not None]
    assert {(c.controller, c.impl, c.density, c.repeat) for c in planned_density} == {
        (c.controller, c.impl, c.density, c.repeat) for c in varied
    }
    all_pairs = [c for c in cells if c.pairs == "all"]
    assert {c.budget_s for c in all_pairs} == {None}  # bounded by its M, not a budget
    planned = {(c.controller, c.impl, c.robots, c.repeat) for c in phase.plan_cells()}
    assert ("apf", "compiled", 10_000, 1) in planned
    assert ("apf", None, 10_000, 2) not in planned


def test_safety_plan_has_defaults_and_variants() -> None:
    cells = safety_plan_cells(QUICK)
    keys = [c.key() for c in cells]
    plan = QUICK
    default = {(k["scenario"], k["controller"]) for k in keys if k["scenario"] in plan.scenarios}
    assert len(default) == len(plan.scenarios) * 3
    relax = {k["relax"] for k in keys if k["controller"] == "cbf-central"}
    assert relax == {"none", "quadratic", "l1"}
    assert plan.three_d is not None
    stress = {(k["scenario"], k["controller"], k["relax"]) for k in keys} - {
        (k["scenario"], k["controller"], k["relax"])
        for k in keys
        if k["scenario"] in plan.scenarios + plan.three_d.safety_scenarios
    }
    assert stress == {
        (s, c, "none") for s in plan.stress_scenarios for c in ("cbf-central", "cbf-distributed")
    }
    # cbf-central's all-pairs form on the safety scenarios, default relaxation, pair_seeds
    forms = {(k["scenario"], k["pairs"], k["seed"]) for k in keys if k["pairs"] == "all"}
    assert forms == {(s, "all", n) for s in plan.scenarios for n in range(plan.pair_seeds)}
    assert {k["relax"] for k in keys if k["pairs"] == "all"} == {"none"}
    assert {k["pairs"] for k in keys if k["controller"] != "cbf-central"} == {schema.NA}
    # the 3-D set: every controller on helix-3d, cbf-central its own seeds
    helix_names = plan.three_d.safety_scenarios
    helix = [k for k in keys if k["scenario"] in helix_names]
    assert {k["controller"] for k in helix} == set(defaults.CONTROLLERS)
    seeds = {c: {k["seed"] for k in helix if k["controller"] == c} for c in defaults.CONTROLLERS}
    assert seeds["apf"] == set(range(plan.three_d.seeds))
    assert seeds["cbf-central"] == set(range(plan.three_d.central_seeds))
    # every controller with a compiled impl runs in it where it can (plan.loop_impl):
    # cbf-central's compiled call (the decomposed QP) on 2-D and 3-D tubes alike
    compiled = {("apf", "compiled"), ("cbf-distributed", "compiled"), ("cbf-central", "compiled")}
    flat = {(k["controller"], k["impl"]) for k in keys if k["scenario"] not in helix_names}
    assert flat == compiled
    assert {(k["controller"], k["impl"]) for k in helix} == compiled


def test_the_robustness_set_runs_in_the_plans_loop_impl() -> None:
    from dataclasses import replace

    from bench.job import robustness_phase
    from bench.job.plan import in_loop_impl
    from bench.robustness import robustness_cells

    base = robustness_cells(robustness_phase.bench_set(FULL))
    cells = in_loop_impl(base, FULL.loop_impl)
    assert len(cells) == len(base)
    assert {(c.controller, c.impl) for c in cells} == {
        ("apf", "compiled"),
        ("cbf-distributed", "compiled"),
        ("cbf-central", "compiled"),
    }
    assert {c.key()["impl"] for c in cells if c.controller == "cbf-distributed"} == {"compiled"}
    assert in_loop_impl(base, None) == base  # None: each controller's default
    own = [replace(base[0], impl="python")]  # a cell naming its impl keeps it
    assert in_loop_impl(own, "compiled")[0].impl == "python"


def test_full_adds_helix_3d_robustness_rows_and_the_default_plan_does_not() -> None:
    """FULL's 3-D set runs apf and cbf-distributed (compiled controllers, python loops) on
    helix-3d at the 2-D set's levels and seeds, first (the costliest runs); DEFAULT has no
    3-D robustness rows (a helix-3d run costs seconds: 500 would overrun its budget)."""
    from bench.job import robustness_phase
    from bench.job.plan import in_loop_impl
    from bench.robustness import AXES, robustness_cells

    assert robustness_phase.bench_set_3d(DEFAULT) is None
    assert "helix-3d" not in {c.scenario for c in robustness_phase.bench_cells(DEFAULT)}
    cells = robustness_phase.bench_cells(FULL)
    helix = [c for c in cells if c.scenario == "helix-3d"]
    assert FULL.three_d.robustness_scenarios == ("helix-3d",)
    assert cells[: len(helix)] == helix  # first
    assert {(c.controller, c.impl) for c in helix} == {
        ("apf", "compiled"),
        ("cbf-distributed", "compiled"),
    }
    points: dict[tuple[Any, ...], set[int]] = {}
    for c in helix:
        points.setdefault((c.controller, c.robot, c.dt), set()).add(int(c.seed))
    assert len(points) == 2 * (1 + 4 * len(AXES))
    assert all(seeds == set(range(FULL.robustness_seeds)) for seeds in points.values())
    flat = in_loop_impl(robustness_cells(robustness_phase.bench_set(FULL)), FULL.loop_impl)
    assert cells[len(helix) :] == flat  # the 2-D set as before


def fake_safety_row(cell: Any) -> list[dict[str, Any]]:
    """A safety row without a run: everyone arrives, a CBF makes 100 feasible solves."""
    row = {**cell.key(), **{c: 0 for c in schema.SAFETY.measures}}
    solves = 0 if cell.controller == "apf" else 100
    row.update(arrived=6, total=6, last_arrival_s=10.0, solves=solves, stalled=False)
    row.update(timeout=False, commit="c", host="h", timestamp="t")
    return [row]


class FakeClock:
    """A clock that moves ``step`` seconds at every reading."""

    def __init__(self, step: float) -> None:
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_safety_seeds_left_out_at_the_deadline_are_recorded_and_reported(tmp_path: Path) -> None:
    """A fake clock puts the deadline after the first batch (seeds 0-1): bench.json names
    the series run on fewer seeds, section 3 reads 'N of K', claim (d)'s closed-loop rows
    say inconclusive (trimmed); a second run without a deadline adds the seeds and clears it."""
    from dataclasses import replace

    from bench import claims
    from bench.job.safety_phase import run_safety
    from bench.report.document import build_report

    plan = replace(QUICK, scenarios=("tello-lab",), stress_scenarios=(), seeds=6, pair_seeds=3)
    rec = run_safety(plan, tmp_path, 1, False, 25.0, clock=FakeClock(10.0), worker=fake_safety_row)
    assert rec["cells_run"] < rec["cells"] and len(rec["left_out"]) == 2  # seeds 2-3, 4-5
    assert list(rec["batches_s"]) == ["seeds 0-1"]
    # each series' run costs: the runs of this invocation, costliest first
    costs = rec["series_s"]
    assert set(costs) == set(rec["seeds"])  # every series ran seed 0 in this batch
    assert all(c["runs"] >= 1 and c["total_s"] >= 0 for c in costs.values())
    totals = [c["total_s"] for c in costs.values()]
    assert totals == sorted(totals, reverse=True)
    assert sum(c["runs"] for c in costs.values()) == rec["cells_run"]
    assert set(rec["trimmed"]) == {
        "tello-lab apf: 2 of 6 seeds run",
        "tello-lab cbf-central relax=none pairs=neighbours: 2 of 6 seeds run",
        "tello-lab cbf-central relax=none pairs=all: 2 of 3 seeds run",
        "tello-lab cbf-distributed relax=quadratic: 2 of 6 seeds run",
    }
    files.write_json(tmp_path / "bench.json", {"safety": rec})
    text = build_report(tmp_path, figures=False)
    section = text.split("## 3.")[1].split("## 4.")[0]
    assert "**Trimmed**" in section and "| 2 of 6 |" in section and "| 2 of 3 |" in section
    assert re.search(r"\| l1 +\| +1 \|", section)  # a relaxation variant: 1 seed of 1
    claim_d = text.split("### (d)")[1].split("### Feasibility")[0]
    rows = [line for line in claim_d.splitlines() if line.startswith("| closed loop")]
    trimmed = [line for line in rows if claims.TRIMMED in line]
    assert len(trimmed) == 3 and all(" 2 of 6 |" in r or " 2 of 3 |" in r for r in trimmed)
    assert "Inconclusive (trimmed)" in claim_d and "pairs=all on the paper's scenarios" in claim_d

    rec = run_safety(plan, tmp_path, 1, False, None, worker=fake_safety_row)
    assert rec["trimmed"] == [] and rec["left_out"] == [] and rec["cells_skipped"] > 0
    files.write_json(tmp_path / "bench.json", {"safety": rec})
    text = build_report(tmp_path, figures=False)
    assert "Trimmed" not in text and claims.TRIMMED not in text.split("### (d)")[1]


def test_copy_reference_relinks_missing_figures(tmp_path: Path) -> None:
    out, ref = tmp_path / "latest", tmp_path / "reference"
    files.write_text(
        out / "REPORT.md",
        "![speed](figures/timing.png)\n![apf](figures/sim/apf/distances.png)\n"
        "[animation.mp4](figures/animation.mp4) and [a page](https://example.org/x.png)\n",
    )
    files.write_bytes(out / "figures" / "timing.png", b"png")
    files.write_bytes(out / "figures" / "sim" / "apf" / "distances.png", b"png")
    files.write_text(out / "timing.csv", "x\n")
    copied = copy_reference(out, ref)
    assert {p.relative_to(ref).as_posix() for p in copied} == {
        "REPORT.md",
        "timing.csv",
        "figures/timing.png",
    }
    text = (ref / "REPORT.md").read_text(encoding="utf-8")
    assert "![speed](figures/timing.png)" in text
    assert "![apf]" not in text and "figures/sim/apf/distances.png" in text
    # raw samples are copied; an earlier reference's samples not in the run are removed
    files.write_bytes(out / "samples" / "a.npz", b"a")
    files.write_bytes(ref / "samples" / "old.npz", b"old")
    copied = copy_reference(out, ref)
    assert "samples/a.npz" in {p.relative_to(ref).as_posix() for p in copied}
    assert sorted(p.name for p in (ref / "samples").iterdir()) == ["a.npz"]
    assert "[animation.mp4]" not in text and "`figures/animation.mp4` (in the full" in text
    assert "[a page](https://example.org/x.png)" in text
    # a reference file the run has not (a phase its plan leaves out) is removed
    files.write_text(ref / "robustness.csv", "old\n")
    files.write_bytes(ref / "figures" / "robustness.png", b"old")
    copy_reference(out, ref)
    assert not (ref / "robustness.csv").exists()
    assert not (ref / "figures" / "robustness.png").exists()


@pytest.mark.slow
def test_bench_quick_end_to_end(tmp_path: Path, kernels_ready: None) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench",
            "bench",
            "--quick",
            "--out",
            str(out),
            "--no-reference",
            "--no-progress",
            # one process: each phase's pool of workers would load the kernels again (the
            # parallel branches: tests/test_sweep.py, tests/test_apf_forms.py)
            "--jobs",
            "1",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,  # a hang guard, not a timing: a loaded 2-core machine needs minutes
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not (tmp_path / "results").exists()  # no reference copy

    timing = table_file.read(out / "timing.csv", schema.TIMING)
    assert set(timing["controller"]) == {"apf", "cbf-central", "cbf-distributed"}
    assert QUICK.three_d is not None
    three = timing[timing["scenario"] == defaults.SCALING_SCENARIO_3D]  # the 3-D series
    assert set(zip(three["controller"], three["impl"], strict=True)) == {
        ("apf", "python"),
        ("apf", "compiled"),
        ("cbf-central", "python"),
        ("cbf-central", "compiled"),
        ("cbf-distributed", "python"),
        ("cbf-distributed", "compiled"),
    }
    assert sorted(three["robots"].unique()) == list(QUICK.three_d.robots)
    assert set(three["view"]) == {"replay"}
    timing = timing[timing["scenario"] == defaults.SCALING_SCENARIO]
    assert set(timing["mode"]) == {"centralized", "distributed"}
    assert set(timing["unit"]) == {"step", "robot"}
    assert set(timing["view"]) == {"replay", "closed_loop"}
    apf = timing[(timing["controller"] == "apf") & (timing["density"] == 1.0)]
    assert sorted(apf["robots"].unique()) == list(QUICK.robots)
    assert (timing["density"] == QUICK.densities[0]).any()  # density variation
    assert (timing["median_us"].dropna() > 0).all()

    safety = table_file.read(out / "safety.csv", schema.SAFETY)
    assert set(safety["scenario"]) == (
        set(QUICK.scenarios) | set(QUICK.stress_scenarios) | set(QUICK.three_d.safety_scenarios)
    )
    assert set(safety["controller"]) == {"apf", "cbf-central", "cbf-distributed"}
    assert set(safety.loc[safety["controller"] == "cbf-distributed", "relax"]) == {
        "none",
        "quadratic",
        "l1",
    }

    text = (out / "REPORT.md").read_text(encoding="utf-8")
    for title in (
        "## 1. Calculation speed",
        "### Per step [µs]",
        "## 2. Solver comparison",
        "## 3. Safety margins",
        "## 4. The paper's claims",
        "### Feasibility of the hard CBF-QP",
        "## 5. Tolerances",
        "## 6. Safety figures",
        "## 7. Environment",
        "## 8. Benchmark run",
        "## 9. Robustness",
        "## 10. Three-dimensional tubes",
    ):
        assert title in text, title
    assert "_Not run" not in text
    for name in ("timing.png", "timing_breakdown.png", "timing3d.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
    for ctrl in ("apf", "apf-panel", "cbf-central", "cbf-distributed"):
        assert (out / "figures" / "sim" / ctrl / "distances.png").exists()
        assert f"figures/sim/{ctrl}/distances.png" in text
    assert (out / "figures" / "animation.mp4").stat().st_size > 10_000
    assert "(figures/animation.mp4)" in text
    forms = pd.read_csv(out / "apf_forms.csv")
    assert list(zip(forms["scenario"], forms["controller"], strict=True)) == [
        (s, c) for s in QUICK.scenarios for c in ("apf", "apf-panel")
    ]
    assert "### The paper's two APF forms" in text
    record = files.read_json(out / "bench.json")
    phases = {"setup", "timing", "timing_3d", "figures", "apf_forms", "robustness", "safety"}
    phases.add("report")
    assert set(record["phases_s"]) == phases
    unaccounted = record["total_s"] - sum(record["phases_s"].values())
    assert -0.5 <= unaccounted < 2.0  # every phase's cost is recorded (rounded to 0.1 s)
    assert record["safety"]["trimmed"] == [] and list(record["safety"]["batches_s"])
    assert set(safety["pairs"]) == {schema.NA, "neighbours", "all"}
    assert record["figures"]["animation"]["frames"] >= 10
    robust = table_file.read(out / "robustness.csv", schema.ROBUSTNESS)
    assert set(robust["scenario"]) == set(QUICK.robustness_scenarios) == {"tello-lab"}
    assert set(robust["impl"]) == {"compiled"}  # every disturbed loop in its compiled impl
    assert set(robust["robot_model"]) == {"single", "first-order", "double"}
    assert (out / "figures" / "robustness.png").stat().st_size > 10_000

    # the reference copy holds the raw samples: a report of a copy of it rebuilds the
    # claims section (and the speed tables) of the run's own report exactly (its text: the
    # run's report drew the figures, tests/conftest.py rebuilt_sections)
    ref = tmp_path / "reference"
    copy_reference(out, ref)
    assert len(list((ref / "samples").glob("*.npz"))) == len(list((out / "samples").glob("*.npz")))
    again = build_report(ref, figures=False)
    for section, rebuilt in rebuilt_sections(text, again):
        assert rebuilt == section, section[:30]


def failing_l1_row(cell: Any) -> list[dict[str, Any]]:
    """:func:`fake_safety_row`, but cbf-distributed with relax l1 fails."""
    if cell.controller == "cbf-distributed" and cell.relax == "l1":
        raise RuntimeError("no row")
    return fake_safety_row(cell)


def test_a_series_without_any_run_is_named(tmp_path: Path) -> None:
    from dataclasses import replace

    from bench.job.safety_phase import run_safety
    from bench.report.safety import safety_section

    plan = replace(QUICK, scenarios=("tello-lab",), stress_scenarios=(), pair_seeds=1)
    rec = run_safety(plan, tmp_path, 1, False, worker=failing_l1_row)
    assert len(rec["failed"]) == 1 and rec["left_out"] == []
    assert rec["trimmed"] == ["tello-lab cbf-distributed relax=l1: 0 of 1 seeds run"]
    text = safety_section(table_file.read(tmp_path / "safety.csv", schema.SAFETY), rec)
    assert "1 planned series have no run at all" in text


def test_the_full_plan_resumes_a_default_run(tmp_path: Path) -> None:
    """make bench-full resumes make bench's folder: a cell both plans time has the same
    settings in both (pass 0 on the APF's states: the cells both plans share)."""

    def first_pass(plan: Any) -> dict[str, Any]:
        cells = [c for c in planned_cells(plan, tmp_path) if c.repeat == 0]
        cells = [c for c in cells if c.states_from == "apf" and c.solver is None]
        texts = schema.cell_key_strings([c.key() for c in cells], schema.TIMING)
        return dict(zip(texts, cells, strict=True))

    default, full = first_pass(DEFAULT), first_pass(FULL)
    assert set(default) <= set(full)
    for text, cell in default.items():
        assert cell.settings() == full[text].settings(), text


def test_the_default_plan_passes_its_own_resume_check(tmp_path: Path) -> None:
    """Every setting the default plan varies along a series is a key column or a per-cell
    setting (the largest swarms' K, budget and states_impl), so the check before any work
    accepts the plan itself."""
    from bench.job.run import check_folder

    cells = planned_cells(DEFAULT, tmp_path)
    apf = [c for c in cells if c.states_from == "apf"]
    assert any(c.robots == LARGE.robots for c in apf)
    assert all(c.settings()["states_impl"] == "compiled" for c in apf)
    check_folder(DEFAULT, tmp_path, False)  # raises if the plan disagrees with itself


def test_the_default_robustness_set_has_ten_seeds_at_four_levels_per_axis() -> None:
    from bench.job import robustness_phase
    from bench.robustness import AXES, check_plan, robustness_cells

    rplan = robustness_phase.bench_set(DEFAULT)
    check_plan(rplan)  # every latency and control period a multiple of the scenario's dt
    assert set(rplan.levels) == set(AXES)
    assert all(len(set(levels)) >= 4 for levels in rplan.levels.values())
    cells = robustness_cells(rplan)
    per_point: dict[tuple[Any, ...], set[int]] = {}
    for c in cells:
        per_point.setdefault((c.controller, c.robot, c.dt), set()).add(int(c.seed))
    assert len(per_point) == 2 * (1 + 4 * len(AXES))  # the ideal robot and each level
    assert all(seeds == set(range(10)) for seeds in per_point.values())
