"""REPORT.md and its figures (bench.report.document, bench.report.figures) from synthetic tables.

No timing is measured: the tables come from closed-form models (fixtures in tests/conftest.py).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from bench import files
from bench.cli import main
from bench.report import document as report
from bench.report import figures as report_figures
from bench.report import speed

Factory = Callable[..., pd.DataFrame]  # a synthetic table factory fixture (tests/conftest.py)

PNG = b"\x89PNG\r\n\x1a\n"
ENV = {
    "cpu": "Intel(R) Xeon(R) CPU E5-2680 v4 @ 2.40GHz",
    "cores": 2,
    "cores_available": 2,
    "platform": "Linux-6.1-x86_64-with-glibc2.36",
    "python": "3.11.7",
    "python_implementation": "CPython",
    "packages": {"numpy": "2.0.0", "osqp": "1.0.0"},
    "threads": {"env": {"OMP_NUM_THREADS": "1"}, "threadpools": []},
    "commit": "abc1234",
    "hostname": "testhost",
    "timestamp": "2025-03-01T10:00:00Z",
}


@pytest.fixture(scope="module")
def full_run(
    tmp_path_factory: pytest.TempPathFactory,
    synthetic_timing: Factory,
    synthetic_safety: Factory,
    synthetic_robustness: Factory,
) -> Path:
    """A run folder with every input, and its report written once."""
    run = tmp_path_factory.mktemp("run")
    timing = synthetic_timing(
        extra_solvers={"cbf-central": ["clarabel"], "cbf-distributed": ["quadprog"]}
    )
    files.write_csv(run / "timing.csv", timing)
    files.write_csv(run / "safety.csv", synthetic_safety(infeasible_runs=1, seeds=4))
    files.write_json(run / "environment.json", ENV)
    for ctrl in ("apf", "cbf-central"):
        files.write_bytes(run / "figures" / "sim" / ctrl / "distances.png", PNG)
    files.write_bytes(run / "figures" / "animation.mp4", b"mp4")
    files.write_csv(run / "apf_forms.csv", pd.DataFrame([APF_FORMS_ROW]))
    files.write_csv(run / "robustness.csv", synthetic_robustness())
    report.write_report(run)
    return run


def _section(text: str, title: str) -> str:
    start = text.index(title)
    nxt = text.find("\n## ", start + 1)
    return text[start : nxt if nxt > 0 else None]


def _row(table_text: str, first_cells: list[str]) -> list[str]:
    """Cells of the markdown row whose leading cells are ``first_cells``."""
    for line in table_text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[: len(first_cells)] == first_cells:
            return cells
    raise AssertionError(f"no row {first_cells} in:\n{table_text}")


APF_FORMS_ROW = {
    "scenario": "paper-sine",
    "controller": "apf-panel",
    "robots": 20,
    "arrived": 19,
    "status": "timeout",
    "first_arrival_s": 10.0,
    "mean_arrival_s": 20.0,
    "last_arrival_s": float("nan"),
    "min_pair_margin_m": 0.15,
    "min_boundary_margin_m": -0.0098,
    "violation_steps": 231,
    "max_penetration_m": 0.0098,
    "chatter_mps2": 206.0,
    "call_median_us": 1190.0,
    "distributed_call_us": 310.0,
    "promise": False,
}


def test_report_shows_the_animation_and_the_apf_forms(full_run: Path) -> None:
    text = _section((full_run / "REPORT.md").read_text(encoding="utf-8"), "## 6. Safety figures")
    assert "[animation.mp4](figures/animation.mp4)" in text
    row = _row(text, ["paper-sine", "apf-panel", "python"])  # a file without an impl column
    assert row[3] == "1" and row[4] == "0/1" and row[-1] == "0/1"
    assert row[5] == "231" and row[6] == "1/1"
    assert "chaotic" in text and "make bench-full" in text  # one seed, and no grid


def test_report_has_every_section(full_run: Path) -> None:
    text = (full_run / "REPORT.md").read_text(encoding="utf-8")
    for title in (
        "# tubebench report",
        "## 1. Calculation speed",
        "### Per step [µs]",
        "### Per robot [µs]",
        "### Closed-loop view",
        "## 2. Solver comparison",
        "## 3. Safety margins",
        "## 4. The paper's claims",
        "### Feasibility of the hard CBF-QP",
        "## 5. Tolerances",
        "## 6. Safety figures",
        "## 7. Environment",
        "## 9. Robustness",
    ):
        assert title in text, title
    assert "Not run" not in text
    assert "can seldom be infeasible" in text and "v = 0 satisfies every row" in text


def test_speed_tables_numbers(full_run: Path) -> None:
    text = (full_run / "REPORT.md").read_text(encoding="utf-8")
    step = _section(text, "### Per step [µs]")
    # APF centralized at M = 100: 80 + 0.5 M = 130 us, p95 1.3x = 169; CBF central 2,400 (3,120)
    row = _row(step, ["100"])
    assert row[1] == "130 (169)"
    assert row[3] == "2,400 (3,120)"
    assert row[4] == "180 (234)"  # distributed per step: 1.2 x 150
    # the QPs stop at M = 200 in the synthetic table; APF goes on to 500
    assert _row(step, ["500"])[3] == report.DASH
    robot = _section(text, "### Per robot [µs]")
    assert _row(robot, ["100"])[1] == "1.3 (1.69)"
    assert _row(robot, ["100"])[2] == "30 (39)"


def test_markdown_tables_are_aligned(full_run: Path) -> None:
    text = (full_run / "REPORT.md").read_text(encoding="utf-8")
    blocks = re.findall(r"((?:^\|.*\|\n)+)", text, flags=re.M)
    assert len(blocks) >= 8
    for block in blocks:
        lines = block.splitlines()
        assert len({len(line) for line in lines}) == 1, block  # padded to equal width
        assert re.fullmatch(r"\|( :?-+:? \|)+", lines[1]), lines[1]
        n = lines[0].count("|")
        assert all(line.count("|") == n for line in lines), block


def test_solver_comparison(full_run: Path) -> None:
    text = _section((full_run / "REPORT.md").read_text(encoding="utf-8"), "## 2. Solver")
    # clarabel warm at M = 20: 1.7 x (400 + 2 x 20^1.5) = 984 us per step
    row = _row(text, ["cbf-central", "none", "clarabel", "warm", "20"])
    assert row[5] == "984"
    assert _row(text, ["cbf-central", "none", "clarabel", "cold", "100"])
    row = _row(text, ["cbf-distributed", "quadratic", "quadprog", "warm", "100"])
    assert row[7] == "255"  # per robot call: 1.7 x 150
    # the default solver comes first at each M (fastest)
    lines = [ln for ln in text.splitlines() if ln.startswith("| cbf-central ")]
    assert "osqp" in lines[0]


def test_solver_comparison_at_the_m_it_was_run_at(synthetic_timing: Factory) -> None:
    """A solver sweep at M = 50 is reported at M = 50 (it used to be dropped: only
    M = 20 and 100 were shown), and an M with one configuration only is not a comparison."""
    timing = synthetic_timing(extra_solvers={"cbf-central": ["clarabel"]})
    moved = (timing["solver"] == "clarabel") & (timing["robots"] == 20)
    timing.loc[moved, "robots"] = 50
    text = speed.solver_section(timing)
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in text.splitlines()]
    shown = {(r[2], r[3], r[4]) for r in cells if r[0] in ("cbf-central", "cbf-distributed")}
    # M = 20: osqp alone (not a comparison); cbf-distributed: its default solver alone
    assert shown == {
        (solver, start, m)
        for m in ("50", "100")
        for solver, start in (("osqp", "warm"), ("clarabel", "warm"), ("clarabel", "cold"))
    }
    single = synthetic_timing()  # no solver sweep at all
    assert "_No solver comparison" in speed.solver_section(single)


def test_safety_table(full_run: Path) -> None:
    text = _section((full_run / "REPORT.md").read_text(encoding="utf-8"), "## 3. Safety")
    row = _row(text, ["paper-sine", "apf", "-", "4", "20/20"])
    # last arrival 20, 21, 22, 23 s: mean 21.5, t(0.975, 3) x s / 2 = 3.182 x 1.291 / 2 = 2.05
    assert row[5] == "21.5 ± 2.1"
    # min pair margin 0.05..0.08: mean 0.065, worst 0.05
    assert row[6].startswith("0.065 ± ") and row[6].endswith("(0.05)")
    diag = _row(text, ["paper-sine", "cbf-central", "osqp", "none"])
    assert diag[4] == "8,001 (max 2,001)" and diag[5] == "1 (max 1)"  # solves; infeasible
    assert diag[6] == "0"  # failed
    assert _row(text, ["paper-sine", "cbf-distributed", "daqp", "quadratic"])[9] == "0.02"
    motion = _row(text, ["paper-sine", "apf", "-", "1"])  # chatter 1 m/s^2, reversals 1 %
    assert motion[4] == "1" and motion[5] == "1.5" and motion[6] == "1.2" and motion[7] == "35"
    assert "paper-sine 0.01 s" in text  # the step the motion figures belong to


@pytest.fixture(scope="module")
def sampled_run(
    tmp_path_factory: pytest.TempPathFactory, synthetic_run: Callable[..., Any]
) -> Path:
    """A run folder whose timing rows have their raw samples (two state families)."""
    run = tmp_path_factory.mktemp("sampled")
    models = {
        "apf-central": lambda m, d: 200.0 + 0.5 * m,
        "cbf-central": lambda m, d: 2000.0 + 8.0 * m,
        "cbf-central-certified": lambda m, d: 2100.0 + 8.5 * m,
        "apf-distributed": lambda m, d: 8.0,
        "cbf-distributed": lambda m, d: 27.0 * d**0.1,
        "apf-central-compiled": lambda m, d: 20.0 + 0.3 * m,
        "apf-distributed-compiled": lambda m, d: 0.5,
        "cbf-distributed-compiled": lambda m, d: 1.2,
    }
    timing, store = synthetic_run(
        models, robots=(5, 500), families=("apf", "cbf-central"), densities=(0.5, 2.0), states=10
    )
    files.write_csv(run / "timing.csv", timing)
    store.save(run / "samples")
    report.write_report(run)
    return run


def test_claims_section_without_samples(full_run: Path) -> None:
    """timing.csv alone (one pass, no samples): every statistic still has an interval,
    from its rows' figures, and the claims are decided (METHODS.md 9)."""
    text = _section((full_run / "REPORT.md").read_text(encoding="utf-8"), "## 4. The paper")
    assert "### (a) APF is much faster than CBF, both centralized and distributed: holds" in text
    assert "### (b) Centralized CBF time grows rapidly with M" in text
    assert "no raw samples for some points (row figures)" in text
    assert ": does not hold" in text  # (d): no timed solve was infeasible
    row = _row(text, ["100"])  # claim (a): CBF/APF centralized at M = 100, with an interval
    assert row[1].startswith("18.5 [")  # 2400 / 130


def test_claims_section_with_samples(sampled_run: Path) -> None:
    text = _section((sampled_run / "REPORT.md").read_text(encoding="utf-8"), "## 4. The paper")
    assert "### (a) APF is much faster than CBF, both centralized and distributed: holds" in text
    # (b): a CBF linear in M with a large offset grows only 1.3x as much as the APF (the
    # headline, does not hold) although it adds 16x the APF's time per robot (second reading)
    assert "### (b) Centralized CBF time grows rapidly with M" in text
    for family in ("apf", "cbf-central"):
        for form, growth, added in (
            ("CBF centralized", 1.32, 16),
            ("CBF centralized, all pairs (R*-sparse)", 1.33, 17),
        ):
            cells = [family, form, "centralized per step"]
            row = _row(text, [*cells, "growth factor CBF / APF over M = 5..500", "headline"])
            assert float(row[5]) == pytest.approx(growth, rel=0.1)
            assert row[6].startswith("[") and row[7] == "> 3" and row[8] == "❌ does not hold"
            row = _row(text, [*cells, "added time CBF / APF over M = 5..500", "second reading"])
            assert float(row[5]) == pytest.approx(added, rel=0.1) and row[8] == "✅ holds"
    assert "Headline holds for: none" in text
    assert "APF growth factor (not judged)" in text
    row = _row(text, ["apf", "CBF distributed", "along density, per robot"])
    assert row[4] == "headline" and row[7] == "in (0.8, 1.25)" and row[8] == "✅ holds"
    assert "and, crossed with them, the passes (3 in this run" in text
    # every claim states its statistic, reading, interval, threshold and verdict
    for key in "abc":
        part = text[text.index(f"### ({key})") :]
        head = next(ln for ln in part.splitlines() if ln.startswith("| states from"))
        for column in ("statistic", "reading", "95% interval", "threshold", "verdict"):
            assert column in head, (key, column)
        assert "Headline reading" in part.split("\n### ")[0], key


def test_speed_tables_per_family_with_samples(sampled_run: Path) -> None:
    text = (sampled_run / "REPORT.md").read_text(encoding="utf-8")
    step = _section(text, "### Per step [µs], states of `cbf-central`")
    assert "CBF centralized, all pairs (R*-sparse)" in step.splitlines()[2]
    assert float(_row(step, ["500"])[1].split(" (")[0]) == pytest.approx(450, rel=0.05)


def test_compiled_columns_and_the_distributed_factor(sampled_run: Path) -> None:
    text = (sampled_run / "REPORT.md").read_text(encoding="utf-8")
    robot = _section(text, "### Per robot [µs], states of `apf`")
    head = robot.splitlines()[2]
    assert "CBF distributed | APF centralized, compiled" in head  # compiled after python
    factor = _section(text, "### Distributed factor, states of `apf`")
    head = [c.strip() for c in factor.splitlines()[4].strip("|").split("|")]
    assert head == [
        "M",
        "APF compiled",
        "CBF compiled",
        "factor, compiled",
        "APF python",
        "CBF python",
        "factor, python",
    ]
    row = _row(factor, ["500"])
    assert float(row[3].strip("*")) == pytest.approx(1.2 / 0.5, rel=0.05)
    assert float(row[6]) == pytest.approx(27 / 8, rel=0.05)
    claim_a = _section(text, "### (a)")
    assert "CBF distributed, compiled" in claim_a and "the compiled one compares" in claim_a


def test_timing_figure_has_a_compiled_row(sampled_run: Path) -> None:
    from bench import claims
    from bench.tables import schema, table_file

    data = claims.TimingData(table_file.read(sampled_run / "timing.csv", schema.TIMING))
    fig = report_figures.timing_figure(data)
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert len(titles) == 4 and titles[2].startswith("(c) compiled, per step")
    compiled = fig.axes[3].get_legend_handles_labels()[1]
    assert compiled == [
        "APF centralized, compiled",
        "APF distributed, compiled",
        "CBF distributed, compiled",
        "CBF centralized (python)",  # a stand-in: this folder has no compiled cbf-central
    ]
    python_only = data.table[data.table["impl"] == "python"].drop(columns="_cell")
    fig = report_figures.timing_figure(claims.TimingData(python_only))
    assert len(fig.axes) == 2  # no compiled rows: the python panels only


def test_environment_and_tolerances(full_run: Path) -> None:
    text = (full_run / "REPORT.md").read_text(encoding="utf-8")
    env = _section(text, "## 7. Environment")
    for needle in ("E5-2680", "3.11.7", "abc1234", "2025-03-01", "OMP_NUM_THREADS=1", "osqp"):
        assert needle in env, needle
    tol = _section(text, "## 5. Tolerances")
    assert "cbf-central / osqp" in tol and "1e-6" in tol


def test_figures_written_and_embedded(full_run: Path) -> None:
    text = (full_run / "REPORT.md").read_text(encoding="utf-8")
    for name in ("timing.png", "timing_breakdown.png"):
        path = full_run / "figures" / name
        assert path.read_bytes()[:8] == PNG
        assert path.stat().st_size > 20_000
        assert f"](figures/{name})" in text
    sim = _section(text, "## 6. Safety figures")
    assert "](figures/sim/apf/distances.png)" in sim
    assert "](figures/sim/cbf-central/distances.png)" in sim


def test_missing_tables_give_notes(tmp_path: Path) -> None:
    path = report.write_report(tmp_path)
    text = path.read_text(encoding="utf-8")
    assert text.count("_Not run") >= 5
    assert "insufficient data" in text
    assert not (tmp_path / "figures").exists()


def test_only_safety(tmp_path: Path, synthetic_safety: Factory) -> None:
    files.write_csv(tmp_path / "safety.csv", synthetic_safety(seeds=2))
    text = report.write_report(tmp_path).read_text(encoding="utf-8")
    assert "_Not run: no `timing.csv`" in text
    assert "| paper-sine | cbf-central" in text.replace("  ", " ").replace("  ", " ")


def test_unreadable_table_is_a_warning(tmp_path: Path) -> None:
    (tmp_path / "timing.csv").write_text("scenario,robots\ndense,5\n", encoding="utf-8")
    text = report.write_report(tmp_path).read_text(encoding="utf-8")
    assert "**Warning**: timing.csv could not be read" in text


def test_report_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], synthetic_timing: Factory
) -> None:
    files.write_csv(tmp_path / "timing.csv", synthetic_timing(robots=(5, 10, 20, 50)))
    assert main(["report", str(tmp_path)]) == 0
    assert (tmp_path / "REPORT.md").exists()
    assert (tmp_path / "figures" / "timing.png").exists()
    assert "REPORT.md" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nope")]) == 2


def test_fmt_and_md_table() -> None:
    assert [report.fmt(v) for v in (22761.0, 999.9, 0.66, 2e-6, float("nan"), 12345)] == [
        "22,800",
        "1,000",
        "0.66",
        "2e-6",
        report.DASH,
        "12,345",
    ]
    text = report.md_table(["a", "bb"], [["x", "1"], ["yyyy", "22"]])
    assert text.splitlines() == [
        "| a    |  bb |",
        "| :--- | --: |",
        "| x    |   1 |",
        "| yyyy |  22 |",
    ]


def test_machine_line(synthetic_timing: Factory) -> None:
    assert (
        report_figures.machine_line(ENV) == "Intel Xeon E5-2680 v4 @ 2.40GHz, 2 cores, 2025-03-01"
    )
    kind = {**ENV, "cpu": "AMD EPYC", "cpu_detail": {"family": 26, "model": 2, "mhz": 2596}}
    kind["cpu_detail"]["threads_per_core"] = 1  # the CPU's kind: two EPYCs apart
    line = "AMD EPYC (family 26 model 2, 2.6 GHz, 1 thread per core), 2 cores, 2025-03-01"
    assert report_figures.machine_line(kind) == line
    df = synthetic_timing(robots=(5, 10))
    assert report_figures.machine_line(None, df) == "testhost, 2025-01-01"
    assert report_figures.machine_line(None, pd.DataFrame()) == ""


def test_robustness_section_says_where_each_configuration_fails(full_run: Path) -> None:
    text = _section((full_run / "REPORT.md").read_text(encoding="utf-8"), "## 9. Robustness")
    fails = _section(text, "### Where each configuration first fails")
    assert _row(fails, ["tello-lab", "apf"])[2:4] == ["2/2", "holds to 0.05"]
    assert _row(fails, ["tello-lab", "cbf-central none"])[3] == "**fails at 0.05** (0/2)"
    latency = _section(text, "### latency tau_d [s]")
    row = _row(latency, ["tello-lab", "cbf-central none"])
    assert row[3] == "**0/2 [0, 0.84]**" and row[6] == "0.01"


def test_states_text_names_the_swarms_with_fewer_states() -> None:
    from bench.report.speed import _states_text

    df = pd.DataFrame({"robots": [5, 10, 10000, 10000], "states": [40, 40, 10, 10]})
    assert _states_text(df) == "40 (10 at M = 10000)"
    assert _states_text(df[df["robots"] < 100]) == "40"
