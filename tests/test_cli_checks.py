"""Every option checked before any work (one line, exit 2), and the commands' consistency:
--out, --dask, memory, dt against r_s, TOML scenarios, plug-in parameters, seed 0, the
interrupt message, `report FILE`, the progress default, file modes, `validate`, `compare`."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from doubles import NamedParams

import controllers
from bench import cli, files
from bench.sim import memory, runner, scenarios
from bench.sim.scenarios import ScenarioError
from bench.tables import schema, table_file

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"
SIM = ["simulate", "--scenario", "tello-lab", "--controller", "apf", "--t-max", "0.05"]


def error(argv: list[str], capsys: Any, code: int = 2) -> str:
    """Run ``argv`` in-process; its only stderr line, which must say error."""
    assert cli.main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tubebench: error: "), err
    return err[0]


# -- --out ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        SIM,
        ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "1"],
        ["timing", "--robots", "5", "--controllers", "apf", "--states", "2"],
        ["bench", "--quick"],
    ],
)
def test_out_must_be_a_writable_folder_before_any_work(command, tmp_path, capsys):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    assert "is a file, not a folder" in error([*command, "--out", str(afile)], capsys)
    under = afile / "sub"
    assert "a-file is a file, so the folder cannot be made" in error(
        [*command, "--out", str(under)], capsys
    )
    assert "/proc/1 is not writable" in error([*command, "--out", "/proc/1/run"], capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_perf_check_files_are_checked_first(tmp_path, capsys):
    line = error(["perf-check", "--save", str(tmp_path)], capsys)
    assert "--save" in line and "is a folder, not a file" in line
    line = error(["perf-check", "--write-baseline", "/proc/1/x.json"], capsys)
    assert "--write-baseline" in line and "not writable" in line


# -- --dask ---------------------------------------------------------------------------------

SAFE = ["safety", "--scenarios", "tello-lab", "--controllers", "apf", "--seeds", "1"]


def test_dask_without_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if not installed
    line = error([*SAFE, "--dask", "local", "--out", str(tmp_path / "r")], capsys)
    assert "needs the dask extra: pip install 'tubebench[dask]'" in line
    assert not (tmp_path / "r").exists()


@pytest.mark.dask
def test_dask_bad_and_unreachable_addresses(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = ["--out", str(tmp_path / "r")]
    assert "expected a scheduler address" in error([*SAFE, "--dask", "nonsense", *out], capsys)
    line = error([*SAFE, "--dask", "tcp://127.0.0.1:1", *out], capsys)
    assert "no scheduler answers at 127.0.0.1:1" in line
    assert not (tmp_path / "r").exists()


# -- memory ----------------------------------------------------------------------------------


def test_a_swarm_beyond_the_memory_is_refused_with_the_figure(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(memory, "available_bytes", lambda: 16e9)
    memory.check("dense", [100_000])  # ~5.5 GB: runs
    dense = ["--scenario", "dense", "--robots", "1000000"]
    line = error(["simulate", *dense, "--controller", "apf", "--no-figures"], capsys)
    assert "--robots 1000000: a dense swarm of 1,000,000 robots (density 1) needs about" in line
    assert "GB of memory, more than the 16.0 GB available; at most about" in line
    line = error(["timing", *dense[2:], "--out", str(tmp_path / "t")], capsys)
    assert "needs about" in line
    # a trajectory of every step counts: 100,000 robots for 120 s do not fit with figures
    sim = ["simulate", "--scenario", "dense", "--robots", "100000", "--controller", "apf"]
    assert "keeping every step for the figures" in error(sim, capsys)
    estimate = memory.estimate_bytes(1000)
    assert 1.5e8 < estimate < 6e8  # measured: ~100 MB above the interpreter's own


# -- dt against r_s, and robots that leave the tube ---------------------------------------------


def test_a_coarse_step_is_refused_or_runs_and_counts_robots_that_leave(tmp_path, capsys):
    out = tmp_path / "sim"
    argv = [*SIM[:5], "--dt", "100", "--t-max", "200", "--out", str(out), "--no-figures"]
    line = error(argv, capsys)
    assert "--dt: dt = 100 s lets the fastest robot (v_m = 0.5 m/s) move 50 m per step" in line
    assert "more than r_s = 0.2 m" in line and "--allow-large-dt" in line
    assert cli.main([*argv, "--allow-large-dt"]) == 0
    assert "warning: --dt: dt = 100 s" in capsys.readouterr().err
    m = files.read_json(out / "metrics.json")
    # five land outside the walls; one lands past the finishing line, inside the end
    # section's extension, and has arrived
    assert m["left_tube"] == 5 and m["arrived"] == 1 and m["status"] == "left_tube"


def test_a_robot_outside_the_walls_is_never_arrived():
    sc = scenarios.get("tello-lab")
    res = runner.run(sc, "apf", dt=100.0, t_max=100.0)
    outside = np.flatnonzero(np.isnan(res.arrival_s))
    assert res.metrics["left_tube"] == len(outside) == 5
    assert res.metrics["min_boundary_distance_m"] < 0 < res.metrics["violation_steps"]
    ok = runner.run(sc, "apf", t_max=0.5)
    assert ok.metrics["left_tube"] == 0


# -- TOML scenarios ---------------------------------------------------------------------------


def toml(tmp_path: Path, old: str, new: str) -> str:
    text = EXAMPLE.read_text()
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new))
    return str(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("[params.apf]", "[params.nope]", "[params.nope]: unknown controller 'nope'; available:"),
        ("k3 = 1.0", "k3 = 1.0\nnope = 2", "[params.apf]: unknown apf parameter(s) nope"),
        ("s = [1.0, 2.0]", "s = [-0.5, 2.0]", "robots behind the start of the tube"),
        ("t_max = 40.0", "t_max = inf", "t_max is not a finite number"),
        ("lam = [-0.9, 0.0, 0.9]", "lam = [-0.9, nan, 0.9]", "swarm.lam[1] is not a finite"),
        ("r_s = 0.3 ", "r_s = nan ", "swarm.r_s is not a finite number"),
    ],
)
def test_toml_mistakes_are_one_line_naming_the_key(old, new, message, tmp_path, capsys):
    path = toml(tmp_path, old, new)
    with pytest.raises(ValueError, match=re_escape(message)):
        scenarios.get(path)
    assert message in error(["validate", path], capsys)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_behind_the_start_names_the_robot():
    sc = scenarios.get("tello-lab")
    p = sc.positions.copy()
    p[2] = sc.tube.point_at(np.array([-0.3]), np.array([0.0]))[0]
    with pytest.raises(
        ScenarioError, match=r"behind the start of the tube .*robot 2 at .*\[0\.3\] m"
    ):
        scenarios.Scenario("x", sc.tube, p, sc.v_max, r_s=sc.r_s, r_a=sc.r_a)


def test_validate_reports_a_valid_scenario(capsys):
    assert cli.main(["validate", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{EXAMPLE}: a valid scenario")
    assert "[params.apf]  k2=1, k3=1" in out and "content hash" in out
    assert cli.main(["validate", "dense", "--robots", "12"]) == 0
    assert "12, v_m 0.9-2.3 m/s" in capsys.readouterr().out


# -- plug-in controllers ---------------------------------------------------------------------


@pytest.fixture
def plain(register_double):
    """A registered plug-in whose __init__ names its parameters (no **params)."""
    return register_double(NamedParams)


def test_an_unknown_param_of_a_plugin_is_one_line(plain, tmp_path, capsys):
    argv = [*SIM[:4], plain, "--t-max", "0.05", "--out", str(tmp_path / "s"), "--no-figures"]
    line = error([*argv, "--param", "nope=1"], capsys)
    assert f"controller {plain!r} has no parameter nope; accepted: gain" in line
    assert cli.main([*argv, "--param", "gain=2"]) == 0


def test_a_registered_plugin_runs_in_a_parallel_safety_sweep(plain, tmp_path, capsys):
    from bench import safety
    from bench.tables import sweep

    cells = safety.safety_cells(scenarios_=["tello-lab"], controllers_=[plain], seeds=2, t_max=0.05)
    result = sweep.run_sweep(cells, schema.SAFETY, tmp_path / "s.csv", jobs=2, progress=False)
    assert result.ok and result.done == 2, result.summary()
    df = table_file.read(tmp_path / "s.csv", schema.SAFETY)
    assert (df["controller"] == plain).all() and json.loads(df["settings"][0])["gain"] == 1.0


def test_a_plugin_the_workers_cannot_load_is_a_precise_error(tmp_path, monkeypatch):
    import types

    from bench import safety
    from bench.tables import sweep

    module = types.ModuleType("tubebench_not_importable")
    cls = type("Ghost", (NamedParams,), {"name": "test-ghost", "__module__": module.__name__})
    module.Ghost = cls  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, module.__name__, module)  # in this process only
    controllers.register("test-ghost", cls)
    try:
        cells = safety.safety_cells(
            scenarios_=["tello-lab"], controllers_=["test-ghost"], seeds=2, t_max=0.05
        )
        with pytest.raises(ValueError, match="could not be run in worker processes") as info:
            sweep.run_sweep(cells, schema.SAFETY, tmp_path / "s.csv", jobs=2, progress=False)
        assert "test-ghost" in str(info.value) and "--jobs 1" in str(info.value)
    finally:
        controllers.unregister("test-ghost")


# -- seeds, interrupts, report FILE, progress, file modes ---------------------------------------


def test_seed_zero_is_the_preset_everywhere(tmp_path, capsys):
    sc = scenarios.get("paper-sine")
    assert sc.perturbed(0) is sc
    with pytest.raises(ScenarioError, match="integer >= 0"):
        sc.perturbed(-1)
    runs = []
    for seed in ([], ["--seed", "0"]):
        out = tmp_path / f"s{len(seed)}"
        argv = [*SIM[:4], "apf", "--scenario", "paper-sine", "--t-max", "0.5", "--no-figures"]
        assert cli.main([*argv, *seed, "--out", str(out)]) == 0
        runs.append(files.read_json(out / "metrics.json"))
    capsys.readouterr()
    for key in ("min_pair_distance_m", "min_boundary_distance_m", "path_length_m"):
        assert runs[0][key] == runs[1][key]


def test_an_interrupted_simulate_does_not_claim_saved_cells(tmp_path, capsys, monkeypatch):
    def interrupted(*args: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run", interrupted)
    assert cli.main([*SIM, "--out", str(tmp_path / "s")]) == 130
    err = capsys.readouterr().err
    assert "nothing was written" in err and "saved" not in err
    from bench.tables import sweep

    monkeypatch.setattr(sweep, "run_sweep", interrupted)
    assert cli.main([*SAFE, "--out", str(tmp_path / "r")]) == 130
    assert "finished cells are saved" in capsys.readouterr().err


def test_report_of_a_file_says_it_is_a_file(tmp_path, capsys):
    f = tmp_path / "timing.csv"
    f.write_text("x")
    line = error(["report", str(f)], capsys)
    assert f"{f} is a file, not a results folder" in line and str(tmp_path) in line
    assert "does not exist" in error(["report", str(tmp_path / "nope")], capsys)


def test_simulate_shows_progress_by_default_on_a_terminal(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert cli.build_parser().parse_args(SIM).progress is True
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert cli.build_parser().parse_args(SIM).progress is False


def test_files_are_written_with_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = files.write_text(tmp_path / "a.txt", "x")
        assert path.stat().st_mode & 0o777 == 0o644
        os.chmod(path, 0o600)
        files.write_text(path, "y")  # a replaced file keeps its mode
        assert path.stat().st_mode & 0o777 == 0o600
        os.umask(0o077)
        assert files.write_text(tmp_path / "b.txt", "x").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


# -- compare ---------------------------------------------------------------------------------


def test_compare_two_folders_cell_by_cell(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    base = [*SAFE, "--jobs", "1", "--no-progress", "--seeds", "2"]
    assert cli.main([*base, "--t-max", "0.5", "--out", str(a)]) == 0
    assert cli.main([*base, "--t-max", "1.0", "--out", str(b)]) == 0
    capsys.readouterr()
    assert cli.main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "2 runs in both, 0 only in A, 0 only in B" in out
    assert "- t_max: 0.5 in A, 1 in B (2 of 2 rows)" in out
    assert "| apf on tello-lab seed 0" in out and "| apf on tello-lab seed 1" in out
    assert "is a file, not a results folder" in error(
        ["compare", str(a / "safety.csv"), str(b)], capsys
    )
    assert "neither" in error(["compare", str(a), str(b), "--tables", "timing"], capsys)


def test_compare_labels_name_the_pair_form_impl_and_state_family():
    """Rows that differ only in pair form, impl or state family get different labels."""
    from bench.report import comparison
    from bench.tables import schema

    row = {"controller": "cbf-central", "impl": "python", "solver": "osqp", "relax": "none"}
    row |= {"gamma_m": 5.0, "gamma_t": 5.0, "margin": math.nan, "scenario": "tello-lab", "seed": 3}
    assert comparison._name({**row, "pairs": "neighbours"}, schema.SAFETY) == (
        "cbf-central [osqp, none] on tello-lab seed 3"
    )
    assert comparison._name({**row, "pairs": "all"}, schema.SAFETY) == (
        "cbf-central [osqp, none] pairs=all on tello-lab seed 3"
    )
    timing = {"controller": "apf", "impl": "compiled", "solver": "-", "warm": "-", "relax": "-"}
    timing |= {"pairs": "-", "scenario": "dense", "robots": 100, "density": 1.0}
    timing |= {"states_from": "cbf-central", "repeat": 2}
    assert comparison._name(timing, schema.TIMING) == (
        "apf impl=compiled states_from=cbf-central repeat=2 dense M=100"
    )
