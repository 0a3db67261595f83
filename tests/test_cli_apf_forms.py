"""``tubebench apf-forms``: the two APF forms over seeds and apf-panel's grid, into
apf_forms.csv, resumed run by run."""

from __future__ import annotations

import pandas as pd

from bench import cli


def test_apf_forms_runs_the_forms_and_a_grid_point_and_resumes(tmp_path, capsys) -> None:
    argv = [
        "apf-forms", "--scenarios", "tello-lab", "--seeds", "2", "--t-max", "0.3",
        "--caps", "1.2", "--k3", "1", "--grid-seeds", "1", "--impl", "python",
        "--jobs", "1", "--out", str(tmp_path),
    ]  # fmt: skip
    assert cli.main(argv) == 0
    out = capsys.readouterr()
    frame = pd.read_csv(tmp_path / "apf_forms.csv")
    assert len(frame) == 2 * 2 + 1 and set(frame["impl"]) == {"python"}
    grid = frame[frame["back_cap"].notna()]
    assert list(grid["controller"]) == ["apf-panel"] and grid["dirl_fail"].between(0, 1).all()
    assert "| tello-lab | apf-panel  | python |" in out.out and "back cap [m]" in out.out
    assert "5 runs made, 0 kept" in out.err
    assert cli.main(argv) == 0
    assert "0 runs made, 5 kept" in capsys.readouterr().err


def test_apf_forms_refuses_an_unknown_scenario(tmp_path, capsys) -> None:
    assert cli.main(["apf-forms", "--scenarios", "nowhere", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'nowhere'" in err and "Traceback" not in err
