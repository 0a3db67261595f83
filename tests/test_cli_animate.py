"""``tubebench simulate --animate`` (the real process) and ``tubebench animate`` (in-process)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np

from bench import cli

ROOT = Path(__file__).resolve().parents[1]


def tubebench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def frame_count(path: Path) -> int:
    gen = imageio_ffmpeg.read_frames(str(path))
    next(gen)
    return sum(1 for _ in gen)


def test_simulate_animate_then_animate_saved_runs(tmp_path, capsys):
    runs = tmp_path / "runs"
    common = ["--scenario", "tello-lab", "--t-max", "1.2", "--save-trajectory", "--no-figures"]
    out = runs / "tello-lab-apf"
    r = tubebench("simulate", *common, "--controller", "apf", "--animate", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "animation: animation.mp4, 13 frames" in r.stdout
    out = runs / "tello-lab-apf-panel"
    assert cli.main(["simulate", *common, "--controller", "apf-panel", "--out", str(out)]) == 0
    assert frame_count(runs / "tello-lab-apf" / "animation.mp4") == 13  # 10/s over 1.2 s
    with np.load(runs / "tello-lab-apf-panel" / "trajectory.npz") as z:
        assert str(z["controller"]) == "apf-panel" and z["positions"].shape[1:] == (6, 2)
    argv = ["animate", "--scenario", "tello-lab", "--controllers", "apf,apf-panel"]
    assert cli.main([*argv, "--runs", str(runs), "--out", str(tmp_path), "--no-simulate"]) == 0
    movie = tmp_path / "tello-lab-animation.mp4"
    assert "13 frames" in capsys.readouterr().out and frame_count(movie) == 13


def test_animate_input_errors(tmp_path, capsys):
    argv = ["animate", "--scenario", "tello-lab", "--runs", str(tmp_path), "--no-simulate"]
    assert cli.main([*argv, "--controllers", "apf"]) == 2
    err = capsys.readouterr().err
    assert "no saved trajectory" in err and "--save-trajectory" in err
    assert cli.main([*argv, "--controllers", "apf,apf"]) == 2
    assert "twice" in capsys.readouterr().err
