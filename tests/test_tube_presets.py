"""tube.presets (METHODS.md 2's exact numbers) and tube.toml_io."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tube
from tube import Tube, TubeError, load_tube, presets


def test_names_and_get() -> None:
    assert presets.names() == ["paper-sine", "gazebo-waypoints", "tello-lab", "dense"]
    for name in presets.names():
        t = presets.get(name)
        assert isinstance(t, Tube) and presets.get(name) is t
    with pytest.raises(TubeError, match="unknown tube preset 'nope'; known: paper-sine, gazebo"):
        presets.get("nope")


@pytest.mark.parametrize(
    ("name", "amplitude", "period", "r_end", "r_mid"),
    [("paper-sine", 2.0, 30.0, 3.5, 1.5), ("tello-lab", 0.6, 8.0, 1.3, 0.7)],
)
def test_sine_presets(name: str, amplitude: float, period: float, r_end: float, r_mid: float):
    t = presets.get(name)
    out = t.outline(ds=0.01)
    c = out["center"]
    assert np.abs(c[:, 1] - amplitude * np.sin(2 * math.pi * c[:, 0] / period)).max() < 1e-9
    assert np.abs(c[[0, -1]] - [[0.0, 0.0], [period, 0.0]]).max() < 1e-9
    _, r, _, _ = t.width.section(np.array([0.0, t.length / 2, t.length]))
    assert r == pytest.approx([r_end, r_mid, r_end], abs=1e-12)
    assert np.allclose(t.width.section(out["s"])[0], 0.0)  # symmetric


def test_gazebo_waypoints_preset_is_proper() -> None:
    t = presets.get("gazebo-waypoints")
    assert np.abs(t.curve.point(t.curve.breaks()) - presets.GAZEBO_WAYPOINTS).max() < 1e-9
    s = np.linspace(0, t.length, 20001)
    assert np.allclose(t.width.section(s)[1], 2.2)
    # Assumption 1 holds with margin: tightest bend radius ~3.10 m > 2.2 m.
    assert 1.0 / np.abs(t.curve.kappa(s)).max() == pytest.approx(3.10, abs=0.01)


@pytest.mark.parametrize("length", [30.0, 101.3, 400.0])
def test_dense_tube(length: float) -> None:
    t = presets.dense_tube(length)
    assert length <= t.length < length + 2e-3
    assert np.allclose(t.width.section(np.linspace(0, t.length, 101))[1], 2.5)
    assert presets.dense_tube(length) is t
    with pytest.raises(TubeError, match="length must be a number > 0"):
        presets.dense_tube(-1.0)


def test_package_exports() -> None:
    for name in ("Tube", "Frame", "FramePoint", "TubeError", "presets", "load_tube"):
        assert hasattr(tube, name)
    assert issubclass(TubeError, ValueError)


# -- TOML -------------------------------------------------------------------------------
def test_load_tube_from_file_and_mapping(tmp_path) -> None:
    path = tmp_path / "t.toml"
    path.write_text(
        '[tube]\nname = "gz"\n'
        "waypoints = [[17, 0], [20, 0], [32, -8], [41, 0], [31, 7]]\nhalf_width = 2.2\n"
    )
    t = load_tube(path)
    ref = presets.get("gazebo-waypoints")
    assert t.name == "gz" and t.length == ref.length
    p = ref.point_at(np.linspace(1, 40, 50), np.linspace(-2, 2, 50))
    assert np.array_equal(t.project(p).s, ref.project(p).s)
    table = {"waypoints": [[0, 0], [10, 0]], "lam_min": -1.0, "lam_max": 2.0}
    for source in (table, {"tube": table}):
        f = load_tube(source).project([[5.0, 1.0]])
        assert f.mu[0] == 0.5 and f.r_t[0] == 1.5


def test_load_tube_sampled_widths() -> None:
    t = load_tube(
        {
            "samples": [[x, 0.1 * x] for x in range(11)],
            "lam_min": [-1.0, -1.5, -1.0],
            "lam_max": 1.0,
        }
    )
    lo, hi, _, _ = t.width.bounds(np.array([0.0, t.length / 2, t.length]))
    assert lo == pytest.approx([-1.0, -1.5, -1.0]) and hi == pytest.approx([1.0, 1.0, 1.0])
    s = [0.0, 2.0, math.sqrt(101)]
    t = load_tube({"waypoints": [[0, 0], [10, 1]], "lam_min": -1, "lam_max": [1, 2, 1], "s": s})
    assert t.width.lam_max(np.array([2.0]))[0] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"waypoints": [[0, 0], [1, 0]], "half_width": 1, "colour": "red"}, "unknown key colour"),
        ({"half_width": 1.0}, "exactly one of waypoints or samples"),
        ({"waypoints": [[0, 0], [1, 0]]}, "missing the width"),
        ({"waypoints": [[0, 0], [1, 0]], "half_width": "2"}, "half_width must be a finite"),
        ({"waypoints": [[0, 0]], "half_width": 1.0}, "waypoints: .*at least 2"),
        ({"waypoints": [[0, 0], [1, 0]], "half_width": 1, "smoothing": 1}, "smoothing applies"),
        ({"waypoints": [[0, 0], [1, 0]], "lam_min": [-1, -1], "lam_max": [1, 1, 1]}, "same length"),
        ({"waypoints": [[0, 0], [1, 0]], "lam_min": -1, "lam_max": [1, 1], "s": [0, 2]}, "end at"),
        ({"waypoints": [[0, 0], [1, 0]], "lam_min": [-1, "x"], "lam_max": 1}, "lam_min must be"),
        ({"waypoints": [[0, 0], [10, 0]], "half_width": 0.0}, r"r_t = 0 m <= 0 at s = 0 m"),
    ],
)
def test_load_tube_errors_name_the_key(table: dict, message: str) -> None:
    with pytest.raises(TubeError, match=r"^\[tube\]: .*" + message):
        load_tube(table)


def test_load_tube_bad_file(tmp_path) -> None:
    with pytest.raises(TubeError, match="cannot read tube file"):
        load_tube(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[tube\n")
    with pytest.raises(TubeError, match="cannot read tube file"):
        load_tube(bad)
    nan = tmp_path / "nan.toml"
    nan.write_text("[tube]\nwaypoints = [[0, 0], [nan, 1]]\nhalf_width = 1\n")
    with pytest.raises(TubeError, match=r"nan.toml \[tube\]: waypoints: .*point 1 is not finite"):
        load_tube(nan)
