"""bench.report.animation and bench.sim.trajectories: a short run rendered and read back."""

from __future__ import annotations

import imageio_ffmpeg
import matplotlib
import numpy as np
import pytest
from matplotlib import colors
from matplotlib.path import Path as PolyPath
from PIL import Image

from bench.errors import UsageError
from bench.report import animation
from bench.sim import runner, trajectories


@pytest.fixture
def short_run(tiny):
    """1.5 s of apf in conftest's 6 m x 3 m straight channel, three robots."""
    sc = tiny(v_max=[0.8, 1.0, 1.2])
    res = runner.run(sc, "apf", t_max=1.5, record_trajectory=True)
    return sc, trajectories.track(res, "apf")


def read_mp4(path):
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    return meta, frames


def test_mp4_frames_size_and_first_frame(short_run, tmp_path):
    sc, track = short_run
    anim = animation.render(sc, [track, track], tmp_path / "a.mp4", width_px=640)
    meta, frames = read_mp4(anim.path)
    assert anim.path.suffix == ".mp4" and meta["codec"] == "h264"
    assert anim.frames == len(frames) == 16  # 10 per simulated second over 1.5 s, t = 0 included
    assert meta["size"] == anim.size and anim.size[0] == 640 and anim.size[1] % 16 == 0
    first = frames[0].astype(float) / 255
    norm = colors.Normalize(0.8, 1.2)
    face = matplotlib.colormaps["viridis"](norm(sc.v_max))[:, :3]
    for px, ring in zip(anim.first_frame_px, anim.outline_px, strict=True):
        assert np.isfinite(px).all() and len(px) == sc.robots
        inside = PolyPath(ring).contains_points(px)
        assert inside.all()  # every robot is drawn within the tube's walls
        for (x, y), rgb in zip(px, face, strict=True):
            got = first[int(round(y)), int(round(x))]
            assert np.abs(got - rgb).max() < 0.12  # its disc, in its v_m colour


def test_a_three_dimensional_run_draws_top_and_side_views(tmp_path):
    """A 3-D run: two panels per run (x-y and x-z); every robot, a sphere of radius r_s,
    is drawn inside the projected tube (the convex hull of its cross sections there)."""
    from bench.sim import scenarios

    sc = scenarios.get("helix-3d")
    res = runner.run(sc, "apf", t_max=0.5, record_trajectory=True)
    track = trajectories.track(res, "apf")
    assert [v.coords for v in animation.views(sc)] == [(0, 1), (0, 2)]
    anim = animation.render(sc, [track, track], tmp_path / "h.mp4", width_px=640)
    assert anim.frames == 6 and len(anim.first_frame_px) == len(anim.outline_px) == 4
    for px, ring in zip(anim.first_frame_px, anim.outline_px, strict=True):
        assert np.isfinite(px).all() and len(px) == sc.robots
        assert PolyPath(ring).contains_points(px).all()
    top, side = anim.first_frame_px[:2]
    assert np.ptp(top[:, 1]) > 0 and np.ptp(side[:, 1]) > 0  # two different views
    start = sc.positions
    # the side view's vertical pixel order is the robots' height order (z up, y down)
    order = np.argsort(-start[:, 2], kind="stable")
    assert (np.diff(side[order, 1]) >= -1e-6).all()


def test_gif_fallback(short_run, tmp_path, monkeypatch):
    sc, track = short_run
    anim = animation.render(sc, [track], tmp_path / "a.gif", fps=20, width_px=480)
    with Image.open(anim.path) as im:
        assert im.n_frames == anim.frames == 31 and im.size == anim.size
    monkeypatch.setattr(animation, "_ffmpeg", lambda: None)  # no encoder: a GIF beside it
    anim = animation.render(sc, [track], tmp_path / "b.mp4", width_px=320)
    assert anim.path == tmp_path / "b.gif" and anim.path.exists()
    assert not list(tmp_path.glob(".*partial*"))


def test_violations_flagged_per_step(tiny):
    sc = tiny()
    pos = np.repeat(sc.positions[None], 4, axis=0)
    pos[2, 1] = pos[2, 0] + [0.3, 0.0]  # robot 1 within 2 r_s of robot 0 at state 2
    pos[3, 2] = [2.0, 1.45]  # robot 2 within r_s of the wall at state 3
    flags = animation.violation_flags(sc, trajectories.Track("x", np.arange(4) * 0.01, pos))
    assert flags.tolist() == [
        [False, False, False],
        [False, False, False],
        [True, True, False],
        [False, False, True],
    ]


def test_saved_trajectory_round_trip(short_run, tmp_path, tiny):
    sc, track = short_run
    res = runner.run(sc, "apf", t_max=0.2, record_trajectory=True)
    path = trajectories.save(tmp_path / "t.npz", res, sc, "apf")
    back = trajectories.load(path, sc)
    assert back.label == "apf" and np.array_equal(back.positions, res.trajectory, equal_nan=True)
    other = tiny(positions=((1.0, -0.6), (1.0, 0.6), (2.5, 0.0)))
    with pytest.raises(UsageError, match="another start"):
        trajectories.load(path, other)
