"""The acceptance set of the second round of bad-input and fault probes (docs/METHODS.md
6.1): nothing silently wrong, no traceback, no runaway. Each test names its case."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import controllers
from bench import cli, files
from bench.robustness import summary as robustness_summary
from bench.tables import schema, table_file


def error(argv: list[str], capsys: Any, code: int = 2) -> str:
    """Run ``argv`` in-process; its only stderr line, which must say error."""
    assert cli.main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tubebench: error: "), err
    return err[0]


# -- silent wrong results ---------------------------------------------------------------


def test_robustness_summary_splits_rows_of_other_integration_steps(synthetic_robustness):
    df = synthetic_robustness(seeds=1)
    fine = df[df["latency_s"] == 0].assign(control_period_s=0.01, dt=0.002)
    finer = fine.assign(dt=0.001)
    summary = robustness_summary.summarize(pd.concat([fine, finer], ignore_index=True))
    period = summary[summary["axis"] == "control-period"]
    assert sorted(period["dt"]) == [0.001, 0.001, 0.002, 0.002]
    assert set(period["seeds"]) == {1}


def test_robustness_summary_splits_implementations(synthetic_robustness):
    df = synthetic_robustness(seeds=1)
    apf = df[df["controller"] == "apf"]
    both = pd.concat([apf, apf.assign(impl="compiled")], ignore_index=True)
    summary = robustness_summary.summarize(both)
    assert len(summary) == 4 and set(summary["seeds"]) == {1}
    assert sorted(summary["impl"]) == ["compiled", "compiled", "python", "python"]


def _duplicate_last_line(path: Path) -> int:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join([*lines, lines[-1]]))
    return len(lines) + 1


@pytest.mark.parametrize("name", ["safety", "timing", "robustness"])
def test_a_duplicate_row_key_is_an_error_naming_file_and_lines(
    name, tmp_path, synthetic_safety, synthetic_timing, synthetic_robustness
):
    frames = {
        "safety": synthetic_safety,
        "timing": synthetic_timing,
        "robustness": synthetic_robustness,
    }
    table = schema.TABLES[name]
    path = files.write_csv(tmp_path / f"{name}.csv", frames[name]())
    n = len(path.read_text().splitlines())
    line = _duplicate_last_line(path)
    with pytest.raises(schema.SchemaError) as exc:
        table_file.read(path, table)
    assert f"{path} line {line}: the same row key as line {n}" in str(exc.value)
    from bench.tables.table_file import read_table

    found = read_table(path, table, lenient=True)
    assert [b.line for b in found.bad] == [line] and len(found.frame) == n - 1


def test_duplicate_rows_refused_on_resume_report_and_compare(tmp_path, capsys):
    out = tmp_path / "r"
    run = ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "1"]
    run += ["--t-max", "0.05", "--out", str(out), "--no-progress"]
    assert cli.main(run) == 0
    capsys.readouterr()
    line = _duplicate_last_line(out / "safety.csv")
    text = error(run, capsys)
    assert f"safety.csv line {line}: the same row key as line 2" in text
    other = tmp_path / "other"
    other.mkdir()
    (other / "safety.csv").write_text((out / "safety.csv").read_text())
    text = error(["compare", str(out), str(other)], capsys)
    assert f"safety.csv line {line}: the same row key" in text
    text = error(["report", str(out)], capsys)
    assert f"safety.csv line {line}: the same row key" in text
    # --force keeps the first row of the key
    assert cli.main([*run, "--force"]) == 0
    assert len(table_file.read(out / "safety.csv", schema.SAFETY)) == 1


def test_abbreviated_options_are_not_taken_for_longer_ones(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["safety", "--seed", "2", "--out", str(tmp_path / "r")])
    assert exc.value.code == 2
    assert "unrecognized arguments: --seed 2" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    parser = cli.build_parser()
    assert not parser.allow_abbrev
    sub = next(a for a in parser._actions if a.dest == "command")
    assert all(not p.allow_abbrev for p in sub.choices.values())


# -- report ----------------------------------------------------------------------------


def test_report_of_a_missing_folder_is_an_error(tmp_path, capsys):
    assert "results folder /no/such/dir does not exist" in error(["report", "/no/such/dir"], capsys)
    text = error(["compare", "/no/such/dir", str(tmp_path)], capsys)
    assert "results folder /no/such/dir does not exist" in text


def test_report_of_a_corrupt_csv_names_file_and_line_unless_allow_partial(
    tmp_path, capsys, synthetic_safety
):
    path = files.write_csv(tmp_path / "safety.csv", synthetic_safety())
    lines = path.read_text().splitlines(keepends=True)
    lines[3] = "tello-lab,apf,oops\n"
    path.write_text("".join(lines))
    text = error(["report", str(tmp_path)], capsys)
    assert f"{path} line 4: 3 fields" in text and "--allow-partial" in text
    assert not (tmp_path / "REPORT.md").exists()
    assert cli.main(["report", str(tmp_path), "--allow-partial"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and f"{path} line 4" in err
    report = (tmp_path / "REPORT.md").read_text()
    assert "no `safety.csv` in this folder" not in report
    assert "`safety.csv` could not be read" in report


def test_report_into_a_read_only_folder_is_an_error(tmp_path, capsys, monkeypatch):
    (tmp_path / "environment.json").write_text("{}")
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != tmp_path and real(p, mode))
    assert f"DIR {tmp_path}: {tmp_path} is not writable" in error(["report", str(tmp_path)], capsys)
    assert not (tmp_path / "REPORT.md").exists()


def test_report_of_a_committed_folder_goes_elsewhere_unless_asked(tmp_path, capsys, monkeypatch):
    from bench import environment

    ref = tmp_path / "reference"
    ref.mkdir()
    (ref / "REPORT.md").write_text("committed\n")
    monkeypatch.setattr(environment, "committed_files", lambda folder: ["REPORT.md"])
    assert cli.main(["report", str(ref)]) == 0
    captured = capsys.readouterr()
    assert "is committed to git" in captured.err and "--in-place" in captured.err
    assert (ref / "REPORT.md").read_text() == "committed\n"
    assert (tmp_path / "reference-report" / "REPORT.md").exists()
    assert cli.main(["report", str(ref), "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "REPORT.md").exists()
    assert cli.main(["report", str(ref), "--in-place"]) == 0
    assert (ref / "REPORT.md").read_text() != "committed\n"
    assert "--out and --in-place" in error(
        ["report", str(ref), "--in-place", "--out", str(tmp_path / "y")], capsys
    )


def test_committed_files_of_the_reference_folder():
    from bench.environment import REPO_ROOT, committed_files

    if not (REPO_ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    assert "REPORT.md" in committed_files(REPO_ROOT / "results" / "reference")


def test_an_empty_out_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["safety", "--out", ""])
    assert exc.value.code == 2
    assert "argument --out: expected a path, got ''" in capsys.readouterr().err


# -- plug-ins: distributed-only, centralized-only, their names ------------------------------

SIM = ["simulate", "--scenario", "tello-lab", "--t-max", "0.05", "--no-figures"]


class OnlyOne(controllers.Controller):
    """A distributed-only plug-in: _velocity_one and nothing else (README: "and/or")."""

    name = "class-name"
    modes = ("distributed",)

    def _velocity_one(self, position: Any, v_max: float, neighbour_positions: Any) -> Any:
        self.last = controllers.CallInfo(solves=1)
        return np.array([0.5 * v_max, 0.0])


class OnlyAll(controllers.Controller):
    """A centralized-only plug-in."""

    name = "test-central"
    modes = ("centralized",)

    def _velocities(self, positions: Any, v_max: Any, neighbours: Any) -> Any:
        self.last = controllers.CallInfo()
        v = np.zeros_like(positions)
        v[:, 0] = 0.5 * v_max
        return v


class Neither(controllers.Controller):
    name = "test-neither"
    modes = ("centralized",)


@pytest.fixture
def plugins():
    for name, cls in (("test-one", OnlyOne), ("test-central", OnlyAll), ("test-neither", Neither)):
        controllers.register(name, cls)
    yield
    for name in ("test-one", "test-central", "test-neither"):
        controllers.unregister(name)


def test_a_distributed_only_plugin_runs_in_every_command(plugins, tmp_path, capsys):
    out = tmp_path / "s"
    assert cli.main([*SIM, "--controller", "test-one", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "test-one" in printed and "class-name" not in printed
    assert files.read_json(out / "metrics.json")["controller"] == "test-one"
    run = ["safety", "--scenarios", "tello-lab", "--controllers", "test-one", "--seeds", "1"]
    assert cli.main([*run, "--t-max", "0.05", "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    df = table_file.read(tmp_path / "r" / "safety.csv", schema.SAFETY)
    assert list(df["controller"]) == ["test-one"] and "class-name" not in df["settings"][0]
    timing = ["timing", "--robots", "5", "--controllers", "test-one", "--states", "2"]
    timing += ["--warmup", "0", "--out", str(tmp_path / "t"), "--no-progress"]
    assert cli.main(timing) == 0
    rows = table_file.read(tmp_path / "t" / "timing.csv", schema.TIMING)
    assert set(rows["mode"]) == {"distributed"}


def test_a_centralized_only_plugin_runs_and_has_no_distributed_call(plugins, tmp_path, capsys):
    assert cli.main([*SIM, "--controller", "test-central", "--out", str(tmp_path / "s")]) == 0
    from bench import scenarios

    ctrl = scenarios.get("tello-lab").controller("test-central")
    with pytest.raises(controllers.ControllerError, match="has no distributed call"):
        ctrl.velocity_one(np.zeros(2), 1.0, np.zeros((0, 2)))


def test_impl_compiled_of_a_plugin_is_one_line(plugins, tmp_path, capsys):
    argv = [*SAFETY1, "--controllers", "apf,test-one", "--impl", "compiled"]
    text = error([*argv, "--out", str(tmp_path / "r")], capsys)
    assert "test-one has no compiled implementation (it has python)" in text
    sim = [*SIM, "--controller", "test-one", "--impl", "compiled", "--out", str(tmp_path / "s")]
    assert "test-one has no compiled implementation" in error(sim, capsys)


def test_a_plugin_that_implements_no_call_is_one_line(plugins, tmp_path, capsys):
    text = error([*SIM, "--controller", "test-neither", "--out", str(tmp_path / "s")], capsys)
    assert "implements neither _velocities (centralized) nor _velocity_one" in text


# -- options that mean nothing for the controllers run: one rule ------------------------------

SAFETY1 = ["safety", "--scenarios", "tello-lab", "--seeds", "1", "--t-max", "0.05"]
TIMING1 = ["timing", "--robots", "5", "--states", "2", "--warmup", "0"]


@pytest.mark.parametrize(
    ("command", "extra", "expected"),
    [
        (SAFETY1, ["--controllers", "apf", "--solver", "osqp"], "--solver: apf has no parameter"),
        (SAFETY1, ["--controllers", "apf", "--relax", "l1"], "--relax: apf has no parameter"),
        (SAFETY1, ["--controllers", "apf", "--gamma-m", "2"], "--gamma-m: apf has no parameter"),
        (
            SAFETY1,
            ["--controllers", "apf,apf-panel", "--solver", "osqp"],
            "--solver: none of the controllers run (apf, apf-panel) has the parameter solver",
        ),
        (TIMING1, ["--controllers", "apf", "--solver", "osqp"], "--solver: apf has no parameter"),
        (TIMING1, ["--controllers", "apf", "--cold"], "--cold: apf has no parameter warm"),
        (
            ["robustness", "--scenarios", "tello-lab", "--seeds", "1", "--latency", "0.01"],
            ["--controllers", "apf", "--relax", "l1"],
            "--relax: apf has no parameter relax",
        ),
        (
            [*SIM, "--controller", "apf"],
            ["--solver", "osqp"],
            "--solver: apf has no parameter solver",
        ),
    ],
)
def test_an_option_no_controller_run_has_is_refused(command, extra, expected, tmp_path, capsys):
    text = error([*command, *extra, "--out", str(tmp_path / "r")], capsys)
    assert expected in text and "would change nothing" in text
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "extra",
    [
        ["--controllers", "test-one", "--impl", "compiled"],
        ["--controllers", "apf,test-one", "--impl", "compiled"],
        ["--controllers", "test-one", "--impl", "python,compiled"],
        ["--controllers", "apf-panel,test-one", "--impl", "compiled"],
    ],
)
@pytest.mark.parametrize("command", [SAFETY1, TIMING1])
def test_impl_compiled_of_a_controller_without_one(plugins, command, extra, tmp_path, capsys):
    name = extra[1].split(",")[-1]
    text = error([*command, *extra, "--out", str(tmp_path / "r")], capsys)
    assert f"{name} has no compiled implementation (it has python)" in text


def test_impl_compiled_in_simulate_of_a_controller_without_one(plugins, tmp_path, capsys):
    argv = [*SIM, "--controller", "test-one", "--out", str(tmp_path / "s")]
    text = error([*argv, "--impl", "compiled"], capsys)
    assert "test-one has no compiled implementation (it has python)" in text
    assert cli.main([*argv, "--impl", "python"]) == 0


def test_a_param_given_twice_is_refused(tmp_path, capsys):
    argv = [*SIM, "--controller", "apf", "--out", str(tmp_path / "s")]
    text = error([*argv, "--param", "k2=1", "--param", "k2=2"], capsys)
    assert "--param apf.k2 is given twice (1.0 and 2.0)" in text
    sweep = [*SAFETY1, "--controllers", "apf", "--out", str(tmp_path / "r")]
    assert "is given twice" in error([*sweep, "--param", "k2=1", "--param", "apf.k2=2"], capsys)


def test_bench_quick_with_reference_is_refused(tmp_path, capsys):
    text = error(["bench", "--quick", "--out", str(tmp_path / "b"), "--reference", "x"], capsys)
    assert "--reference x with --quick" in text
    assert not (tmp_path / "b").exists()


# -- timing --states, the safety table's settings ---------------------------------------------


def test_timing_states_beyond_the_reference_run_are_refused(tmp_path, capsys):
    argv = ["timing", "--robots", "5", "--controllers", "apf", "--t-max", "1"]
    text = error([*argv, "--states", "100000", "--out", str(tmp_path / "t")], capsys)
    assert "--states 100000: the reference run of 1 s at dt 0.01 s has 100 steps" in text
    assert not (tmp_path / "t").exists()


def test_a_timing_cell_with_fewer_states_than_asked_fails(monkeypatch):
    from bench.timing import cells

    cell = cells.timing_cells(scenario="dense", robots=[5], controllers_=["apf"], states=4)[0]
    real = cells.reference_states
    monkeypatch.setattr(cells, "reference_states", lambda c, sc=None: real(c, sc)[:2])
    with pytest.raises(ValueError, match="has only 2 states .* not the 4 asked"):
        cells.run_timing_cell(cell)


def test_the_safety_table_shows_every_setting_that_differs(synthetic_safety):
    from bench.report.safety import safety_section

    df = synthetic_safety()
    apf = df[df["controller"] == "apf"]
    two_levels = pd.concat([apf, apf.assign(latency_s=0.05)], ignore_index=True)
    text = safety_section(two_levels)
    rows = [line for line in text.splitlines() if line.startswith("| tello") or "| apf" in line]
    assert any("latency_s 0.05" in line for line in rows)
    assert any("latency_s 0" in line and "0.05" not in line for line in rows)
    horizons = df.assign(t_max=[20.0 if c == "apf" else 10.0 for c in df["controller"]])
    text = safety_section(horizons)
    assert "t_max 20 s" in text and "t_max 10 s" in text
    assert "t_max" not in safety_section(df) and "latency_s" not in safety_section(df)


# -- scenario files and messages to make clear --------------------------------------------------

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"


def _edited(tmp_path: Path, old: str, new: str) -> str:
    text = EXAMPLE.read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return str(path)


def test_a_scenario_file_that_is_not_utf8(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'# ok\nname = "caf\xe9"\n')
    text = error(["validate", str(path)], capsys)
    assert f"scenario file {path} line 2: not UTF-8 text (byte 0xe9)" in text


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        (
            "v_max = [1.2, 0.8] ",
            "v_max = [1.2, 0.8, 1.0] ",
            "[swarm] v_max: 3 values for 6 robots; give one number, one per robot (6) or one "
            "per column (2)",
        ),
        ("v_max = [1.2, 0.8] ", 'v_max = ["fast", 0.8] ', "v_max: expected numbers"),
        ("r_s = 0.3 ", 'r_s = "0.3" ', "[swarm] r_s: expected a number, got str '0.3'"),
        ("t_max = 40.0 ", 't_max = "forty" ', "t_max: expected a number, got str 'forty'"),
        (
            "waypoints = [[0.0, 0.0], [6.0, 1.0]",
            "waypoints = [[0.0, 0.0], [0.0, 0.0]",
            "s.toml [tube]: waypoints: points 0 and 1 coincide",
        ),
    ],
)
def test_scenario_file_messages_name_the_file_and_the_problem(old, new, expected, tmp_path, capsys):
    text = error(["validate", _edited(tmp_path, old, new)], capsys)
    assert expected in text and "broadcast" not in text and "waypoints: waypoints" not in text
    assert str(tmp_path / "s.toml") in text


def test_v_max_of_the_wrong_length_in_code():
    from bench.sim.scenarios import Scenario, ScenarioError, get

    sc = get("tello-lab")
    with pytest.raises(ScenarioError, match=r"one per robot \(2 robots\), got 3 values"):
        Scenario("x", sc.tube, [[0.5, 0.0], [0.5, 0.5]], [1.0, 1.0, 1.0], r_s=0.1, r_a=0.2)
    with pytest.raises(ScenarioError, match="r_s must be a number, got str"):
        Scenario("x", sc.tube, [[0.5, 0.0]], 1.0, r_s="0.1", r_a=0.2)  # type: ignore[arg-type]


def test_a_control_period_below_dt_says_so(tmp_path, capsys):
    argv = [*SIM, "--controller", "apf", "--out", str(tmp_path / "s")]
    text = error([*argv, "--control-period", "0.001"], capsys)
    assert "--control-period 0.001 s is shorter than the integration step dt = 0.01 s" in text
    assert "not a multiple" in error([*argv, "--control-period", "0.015"], capsys)


def test_a_param_at_its_default_resumes_a_folder_made_without_it(tmp_path, capsys):
    out = tmp_path / "r"
    run = [*SAFETY1, "--controllers", "cbf-distributed", "--out", str(out), "--no-progress"]
    assert cli.main(run) == 0
    capsys.readouterr()
    for key, value in (("w", "1000"), ("w1", "1e4"), ("row_check_tol", "1e-5")):
        assert cli.main([*run, "--param", f"cbf-distributed.{key}={value}"]) == 0
        assert "0 cells run, 1 already there" in capsys.readouterr().out
    text = error([*run, "--param", "cbf-distributed.w=2000"], capsys)
    assert "made with other settings" in text and "w not recorded in the file, 2000 now" in text


def test_help_texts_tell_the_truth(capsys):
    from bench.claims.common import FAILS, HOLDS, INCONCLUSIVE, INSUFFICIENT, MIXED, TRIMMED

    def help_of(command: str) -> str:
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        return " ".join(capsys.readouterr().out.split())

    report = help_of("report")
    for verdict in (HOLDS, FAILS, INCONCLUSIVE, TRIMMED, MIXED, INSUFFICIENT):
        assert verdict in report
    compare = help_of("compare")
    for column in schema.SAFETY.row_key[:9]:
        assert column in compare
    for command in ("simulate", "animate", "timing", "safety", "robustness", "bench"):
        assert "progress bars on stderr (default on when stderr is a terminal)" in help_of(command)


# -- runaway work and memory: estimated and refused before it starts ----------------------------


def test_validate_refuses_a_swarm_that_does_not_fit(capsys):
    text = error(["validate", "dense", "--robots", "10000000"], capsys)
    assert "--robots 10000000: a dense swarm of 10,000,000 robots" in text and "GB" in text


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--scenario", "dense", "--robots", "30000", "--controller", "cbf-central"],
        ["simulate", "--scenario", "dense", "--robots", "200000", "--controller", "cbf-central"],
    ],
)
def test_the_all_pairs_qp_is_estimated_before_any_work(argv, tmp_path, capsys, monkeypatch):
    from bench.sim import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 64e9)
    out = ["--out", str(tmp_path / "s"), "--no-figures"]
    text = error([*argv, "--pairs", "all", *out], capsys)
    assert "cbf-central's all-pairs QP over" in text and "pair rows and needs about" in text
    assert "more than the 64.0 GB available" in text
    text = error([*argv, "--param", "pairs=all", *out], capsys)
    assert "all-pairs QP" in text
    assert memory.all_pairs_bytes(800) == pytest.approx(319_600 * memory.PAIR_ROW_BYTES)


def test_timing_and_safety_estimate_the_all_pairs_qp(tmp_path, capsys, monkeypatch):
    from bench.sim import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 1e9)
    argv = ["timing", "--robots", "5000", "--controllers", "cbf-central", "--param", "pairs=all"]
    assert "all-pairs QP over 5,000 robots" in error([*argv, "--out", str(tmp_path)], capsys)
    monkeypatch.setattr(memory, "PAIR_ROW_BYTES", 1e8)  # so that tello-lab's 6 robots do not fit
    argv = [*SAFETY1, "--controllers", "cbf-central", "--pairs", "all", "--out", str(tmp_path)]
    assert "all-pairs QP over 6 robots" in error(argv, capsys)


def test_timing_caps_the_qp_closed_loop_view_by_default_as_the_bench():
    from bench import defaults
    from bench.job.plan import DEFAULT

    args = cli.build_parser().parse_args(["timing"])
    assert args.closed_loop_max_robots == defaults.CLOSED_LOOP_MAX_ROBOTS
    assert DEFAULT.closed_loop_max_robots == defaults.CLOSED_LOOP_MAX_ROBOTS
    args = cli.build_parser().parse_args(["timing", "--closed-loop-max-robots", "1000"])
    assert args.closed_loop_max_robots == 1000


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            [*SIM, "--controller", "apf", "--dt", "1e-9", "--allow-large-dt"],
            "--dt 1e-09: about 50,000,000 steps, more than the 10,000,000",
        ),
        (
            ["safety", "--seeds", "10000000"],
            "--seeds 10000000: about 90,000,000 closed-loop runs, more than the 20,000",
        ),
        (
            ["robustness", "--seeds", "10000000"],
            "--seeds 10000000: about 5,250,000,000 closed-loop runs",
        ),
        (
            ["animate", "--scenario", "tello-lab", "--controllers", "apf", "--fps", "1e6"],
            "--fps 1e+06 x --speed 1 = 1e+06 video frames per second; need 1 to 240",
        ),
        (
            ["animate", "--scenario", "tello-lab", "--controllers", "apf", "--speed", "1e-6"],
            "--fps 10 x --speed 1e-06 = 1e-05 video frames per second",
        ),
        (
            ["animate", "--scenario", "tello-lab", "--controllers", "apf"]
            + ["--fps", "1e4", "--speed", "0.01"],
            "--fps 10000: about 1,200,001 frames (120 s at most",
        ),
        (
            ["animate", "--scenario", "tello-lab", "--controllers", "apf", "--width", "100000"],
            "--width 100000: about 100,000 pixels wide frames, more than the 7,680",
        ),
    ],
)
def test_runaway_work_is_refused_with_its_estimate_unless_yes(argv, expected, tmp_path, capsys):
    out = ["--runs" if argv[0] == "animate" else "--out", str(tmp_path / "o")]
    text = error([*argv, *out], capsys)
    assert expected in text
    assert "add --yes" in text or "video frames per second" in text
    assert not (tmp_path / "o").exists()


def test_yes_lets_a_large_run_start(tmp_path, capsys, monkeypatch):
    from bench import defaults

    monkeypatch.setattr(defaults, "MAX_STEPS", 2)
    argv = [*SIM, "--controller", "apf", "--out", str(tmp_path / "s")]
    assert "steps, more than the 2 this command" in error(argv, capsys)
    assert cli.main([*argv, "--yes"]) == 0


def test_a_failed_encoding_leaves_no_partial_file(tmp_path, monkeypatch):
    from bench.report import animation
    from bench.sim import scenarios, trajectories

    sc = scenarios.get("tello-lab")
    runs = tmp_path / "runs"
    tracks = trajectories.collect(sc, ["apf"], runs, simulate_missing=True, progress=False)

    def broken(*args: Any, **kw: Any) -> Any:
        raise RuntimeError("encoder died")
        yield  # pragma: no cover

    monkeypatch.setattr(animation, "_frames", broken)
    with pytest.raises(RuntimeError, match="encoder died"):
        animation.render(sc, tracks, tmp_path / "a.mp4")
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


# -- SIGTERM cleans up as Ctrl-C does ----------------------------------------------------------


def _children(pid: int) -> set[int]:
    psutil = pytest.importorskip("psutil")  # with the dask extra, as make setup installs

    try:
        return {p.pid for p in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGKILL"])
def test_sigterm_or_sigkill_of_a_parallel_sweep_stops_its_workers(signame, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    psutil = pytest.importorskip("psutil")
    if signame == "SIGKILL" and not sys.platform.startswith("linux"):
        pytest.skip("the workers' parent-death signal is Linux's")
    argv = [sys.executable, "-m", "bench", "safety", "--scenarios", "paper-sine"]
    argv += ["--controllers", "apf,cbf-central", "--seeds", "8", "--jobs", "2", "--no-progress"]
    proc = subprocess.Popen(
        [*argv, "--out", str(tmp_path / "r")], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    workers: set[int] = set()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        workers = _children(proc.pid)
        if len(workers) >= 2 and (tmp_path / "r" / "environment.json").exists():
            break
        time.sleep(0.2)
    assert proc.poll() is None and len(workers) >= 2, "the sweep ended before it was signalled"
    time.sleep(1.0)
    proc.send_signal(getattr(signal, signame))
    _, err = proc.communicate(timeout=120)
    if signame == "SIGTERM":
        assert proc.returncode == 143
        assert b"interrupted; finished cells are saved" in err and b"Traceback" not in err
    time.sleep(2.0)
    alive = [p for p in workers if psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"]
    assert not alive, f"worker processes outlived the sweep: {alive}"


def test_sigterm_inside_perf_check_against_removes_its_worktree(tmp_path):
    import signal
    import subprocess

    from bench.perf import against

    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    (repo / "f.txt").write_text("x\n")
    subprocess.run([*git, "add", "f.txt"], check=True)
    subprocess.run([*git, "commit", "-qm", "one"], check=True)
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    previous = signal.signal(signal.SIGTERM, cli._terminate)
    seen: list[Path] = []
    try:
        with pytest.raises(cli.Terminated), against.worktree(head.strip(), root=repo) as tree:
            seen.append(tree)
            assert (tree / "f.txt").exists()
            os.kill(os.getpid(), signal.SIGTERM)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen and not seen[0].exists() and not seen[0].parent.exists()
    listed = subprocess.run([*git, "worktree", "list"], capture_output=True, text=True).stdout
    assert len(listed.strip().splitlines()) == 1


def test_the_robustness_section_tells_rows_of_other_steps_apart(tmp_path, synthetic_robustness):
    from bench.report.robustness import robustness_section

    df = synthetic_robustness(seeds=1)
    ideal = df[df["latency_s"] == 0]
    fine = ideal.assign(control_period_s=0.01, dt=0.002)
    both = pd.concat([ideal, fine, fine.assign(dt=0.001)], ignore_index=True)
    files.write_csv(tmp_path / "robustness.csv", schema.sort(both, schema.ROBUSTNESS))
    text = robustness_section(tmp_path)
    assert "0.01 at dt 0.002" in text and "0.01 at dt 0.001" in text
    assert "at dt 0.002; " in text or "at dt 0.001; " in text
