"""Animations of closed-loop runs (METHODS.md 6): one panel per run (on a 3-D tube two,
its top and side views: :func:`views`), one clock.

Each panel shows the tube walls (a 3-D tube: its cross-section rings, projected), the
entrance (dotted) and the finishing line (green), every robot's safety disc of radius r_s
(a 3-D robot's safety sphere projects to it) to scale filled by its v_m, trails of the last
``TRAIL_S`` seconds, links between robots within r_a + r_s (the neighbour sets), and the
arrivals and violation steps so far. A robot that violates (a pair closer than 2 r_s or
the walls nearer than r_s, with the tolerances of ``bench.sim.metrics``) at any step since the
previous frame gets a thick red edge in that frame, so a violation between two frames is
still shown. Frames are taken every 1 / fps seconds of simulated time (default 10 per
second) over the whole run, the longest of the runs for several; playback is ``speed``
times real time.

Output: H.264 MP4 through imageio-ffmpeg (the encoder binary ships in its wheel) or, when
no encoder is available or the path ends in ``.gif``, an animated GIF at half resolution
(Pillow). Rendering draws the static tube once and blits the moving artists on it (Agg);
each panel's counts are drawn once per distinct text (``bench.report.text_stamps``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
from matplotlib import colors
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from bench.report.style import LIMIT_COLOR, SPEED_CMAP
from bench.report.text_stamps import TextStamps
from bench.sim import metrics

if TYPE_CHECKING:
    from bench.sim.scenarios import Scenario
    from bench.sim.trajectories import Track

F64 = NDArray[np.float64]
TRAIL_S = 2.0  # trail length [s]
FINISH_COLOR = "#1e8449"
EDGE_COLOR = "0.2"
DPI = 100
RING_DS_M = 0.5  # a 3-D tube's cross-section rings every 0.5 m of arc length
RING_SIDES = 24


@dataclass(frozen=True)
class Animation:
    """What :func:`render` wrote: path, frames, size (width, height) [px], frames per
    simulated second, playback fps, render wall time [s], and in pixels (x right, y down)
    per panel: the robots' centres in the first frame ((M, 2), NaN if absent) and the tube's
    outline polygon."""

    path: Path
    frames: int
    size: tuple[int, int]
    fps_sim: float
    fps_video: float
    render_s: float
    first_frame_px: list[F64]
    outline_px: list[F64]


def violation_flags(scenario: Scenario, track: Track) -> NDArray[np.bool_]:
    """(T+1, M): robot i violates at state k (pair < 2 r_s - tol or walls < r_s - tol)."""
    pos = track.positions
    here = ~np.isnan(pos[..., 0])
    flags = np.zeros(here.shape, dtype=bool)
    k_idx, i_idx = np.nonzero(here)
    dist = np.asarray(scenario.tube.boundary_distance(pos[k_idx, i_idx]))
    near = dist < scenario.r_s - metrics.BOUNDARY_TOL_M
    flags[k_idx[near], i_idx[near]] = True
    limit = 2.0 * scenario.r_s - metrics.PAIR_TOL_M
    for k in range(len(pos)):
        idx = np.flatnonzero(here[k])
        if len(idx) < 2:
            continue
        pairs = cKDTree(pos[k, idx]).query_pairs(limit, output_type="ndarray")
        if len(pairs):
            flags[k, idx[pairs.ravel()]] = True
    return flags


@dataclass(frozen=True)
class View:
    """What a panel shows of the run: the two coordinates it draws (a 2-D tube: x-y; a
    3-D one: the top view x-y and the side view x-z, spheres of radius r_s projecting to
    discs of radius r_s in both) and its name in the panel title."""

    name: str
    coords: tuple[int, int]

    def project(self, points: F64) -> F64:
        """(..., d) points as (..., 2) in this view."""
        return points[..., list(self.coords)]


def views(scenario: Scenario) -> list[View]:
    """The views of each run: one on a 2-D tube, two (top, side) on a 3-D one."""
    if scenario.positions.shape[1] == 2:
        return [View("", (0, 1))]
    return [View("top, x-y", (0, 1)), View("side, x-z", (0, 2))]


def tube_lines(scenario: Scenario, view: View) -> tuple[list[tuple[str, F64]], F64]:
    """The tube as drawn in ``view``: (style, (N, 2) polyline) pairs (styles of
    ``LINE_STYLES``) and the outline polygon that holds every point of the tube (a 2-D
    tube's walls; a 3-D tube's projected cross sections: their convex hull)."""
    tube: Any = scenario.tube
    if scenario.positions.shape[1] == 2:
        out = tube.outline()
        lo, hi = out["wall_min"], out["wall_max"]
        lines = [("wall", lo), ("wall", hi), ("center", out["center"])]
        lines += [("entrance", np.array([lo[0], hi[0]])), ("finish", np.array([lo[-1], hi[-1]]))]
        return lines, np.concatenate([lo, hi[::-1]])
    from scipy.spatial import ConvexHull

    surf = tube.surface(ds=RING_DS_M, sides=RING_SIDES)
    rings = [view.project(np.vstack([r, r[:1]])) for r in surf["wall"]]
    lines = [("ring", r) for r in rings] + [("center", view.project(surf["center"]))]
    lines += [("entrance", rings[0]), ("finish", rings[-1])]
    pts = view.project(surf["wall"].reshape(-1, 3))
    return lines, pts[ConvexHull(pts).vertices]


LINE_STYLES: dict[str, dict[str, Any]] = {
    "wall": dict(color="0.15", lw=1.4),
    "ring": dict(color="0.78", lw=0.5),
    "center": dict(color="0.6", lw=0.7, ls="-."),
    "entrance": dict(color="0.3", lw=1.0, ls=":"),
    "finish": dict(color=FINISH_COLOR, lw=2.5),
}


def _bounds(lines: list[tuple[str, F64]]) -> tuple[F64, F64]:
    pts = np.concatenate([p for _, p in lines])
    return pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5


def _layout(scenario: Scenario, panels: int) -> tuple[int, int]:
    """(rows, columns) of the runs' panels on a 2-D tube: wide tubes stack in rows; on a
    3-D tube a row per run, its views side by side."""
    shown = views(scenario)
    if len(shown) > 1:
        return panels, len(shown)
    lo, hi = _bounds(tube_lines(scenario, shown[0])[0])
    aspect = (hi[0] - lo[0]) / max(hi[1] - lo[1], 1e-9)
    cols = 1 if aspect > 2.2 or panels == 1 else min(panels, 3)
    return -(-panels // cols), cols


def _figure(
    scenario: Scenario, tracks: Sequence[Track], width_px: int
) -> tuple[Figure, FigureCanvasAgg, list[tuple[Any, Track, View]], list[F64]]:
    """The figure with the tube drawn in every panel; the panels as (axes, run, view) and
    each panel's outline polygon in data coordinates."""
    shown = views(scenario)
    drawn = [tube_lines(scenario, v) for v in shown]
    bounds = [_bounds(lines) for lines, _ in drawn]
    rows, cols = _layout(scenario, len(tracks))
    per_row = len(shown) if len(shown) > 1 else cols
    aspect = max((hi[1] - lo[1]) / (hi[0] - lo[0]) for lo, hi in bounds)
    panel_w = width_px / per_row
    height = rows * (panel_w * aspect + 34) + 40
    height_px = int(16 * round(height / 16))
    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(rows, per_row, squeeze=False).ravel()
    fig.subplots_adjust(
        left=0.01, right=0.99, bottom=0.01, top=1 - 34 / height_px, hspace=0.12, wspace=0.02
    )
    panels = [(track, k) for track in tracks for k in range(len(shown))]
    out: list[tuple[Any, Track, View]] = []
    outlines: list[F64] = []
    for ax, (track, k) in zip(axes, panels, strict=False):
        lines, outline = drawn[k]
        for style, line in lines:
            ax.plot(line[:, 0], line[:, 1], **LINE_STYLES[style])
        lo, hi = bounds[k]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])
        title = f"{track.label}, {shown[k].name}" if shown[k].name else track.label
        ax.set_title(title, loc="left", fontsize=10, pad=3)
        out.append((ax, track, shown[k]))
        outlines.append(outline)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    return fig, canvas, out, outlines


def _state_index(times: F64, t: float) -> int:
    """The last state at or before simulated time t [s]."""
    return int(np.clip(np.searchsorted(times, t + 1e-9, side="right") - 1, 0, len(times) - 1))


def _frames(
    scenario: Scenario, tracks: Sequence[Track], fps: float, width_px: int
) -> Iterator[tuple[NDArray[np.uint8], list[F64], list[F64]]]:
    """RGBA frames (H, W, 4), the robots' pixel positions in each panel, the panels' tube
    outlines [px]."""
    fig, canvas, panels, outlines_xy = _figure(scenario, tracks, width_px)
    t_end = max(float(tr.times_s[-1]) for tr in tracks)
    n_frames = int(np.floor(t_end * fps + 1e-9)) + 1
    frame_t = np.arange(n_frames) / fps
    speeds = np.unique(scenario.v_max)
    norm = colors.Normalize(
        float(speeds[0]), float(speeds[-1]) if len(speeds) > 1 else float(speeds[0]) + 1.0
    )
    face = matplotlib.colormaps[SPEED_CMAP](norm(scenario.v_max))
    sense = scenario.r_a + scenario.r_s
    trail_n = int(round(TRAIL_S * fps))
    runs: dict[int, tuple[Any, Any, Any]] = {}  # per run: frame states, violations seen, steps
    for tr in tracks:
        idx = np.array([_state_index(tr.times_s, t) for t in frame_t])
        flags = violation_flags(scenario, tr)
        steps_bad = np.cumsum(flags.any(axis=1))  # violation steps up to each state
        # frame k flags a robot that violated at any state in (idx[k-1], idx[k]]
        cum = np.vstack([np.zeros((1, scenario.robots), int), np.cumsum(flags, axis=0)])
        prev = np.concatenate(([-1], idx[:-1]))
        seen = (cum[idx + 1] - cum[prev + 1]) > 0
        seen[0] = flags[idx[0]]
        runs[id(tr)] = (idx, seen, steps_bad)
    per_panel = []
    for ax, tr, view in panels:
        links = LineCollection([], colors="0.45", linewidths=0.6, alpha=0.7, animated=True)
        trails = LineCollection([], colors="0.5", linewidths=0.8, alpha=0.6, animated=True)
        discs = EllipseCollection(
            widths=2 * scenario.r_s,
            heights=2 * scenario.r_s,
            angles=0.0,
            units="xy",
            offsets=np.zeros((0, 2)),
            offset_transform=ax.transData,
            animated=True,
        )
        for artist in (links, trails, discs):
            ax.add_collection(artist)
        per_panel.append((ax, tr, view, *runs[id(tr)], links, trails, discs))
    top = 1 - 5 / fig.bbox.height
    clock = fig.text(0.01, top, "", ha="left", va="top", fontsize=12, animated=True)
    fill = (
        f"v_m = {speeds[0]:g} m/s"
        if len(speeds) == 1
        else f"colour v_m {speeds[0]:g}-{speeds[-1]:g} m/s ({SPEED_CMAP})"
    )
    shape = "spheres" if scenario.positions.shape[1] == 3 else "discs"
    legend = (
        f"{shape}: r_s = {scenario.r_s:g} m to scale, {fill}; red edge: violation; "
        "lines: within r_a + r_s; green: finishing line"
    )
    fig.text(0.99, top, legend, ha="right", va="top", fontsize=7, color="0.3", wrap=True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    corner = {"ha": "right", "va": "bottom", "fontsize": 9}  # each panel's counts
    counts = [
        TextStamps(fig, ax.transAxes.transform((0.995, 0.015)), **corner) for ax, *_ in panels
    ]
    height = int(fig.bbox.height)
    outlines = []
    for (ax, _, _), ring in zip(panels, outlines_xy, strict=True):
        disp = ax.transData.transform(ring)
        outlines.append(np.column_stack((disp[:, 0], height - disp[:, 1])))
    for k, t in enumerate(frame_t):
        canvas.restore_region(background)
        pixels = []
        near: dict[
            int, Any
        ] = {}  # per run: its robots within r_a + r_s (a 3-D run's views share it)
        for (ax, tr, view, idx, seen, steps_bad, links, trails, discs), count in zip(
            per_panel, counts, strict=True
        ):
            pos = tr.positions[idx[k]]
            here = np.flatnonzero(~np.isnan(pos[:, 0]))
            p = view.project(pos[here])
            if id(tr) not in near:
                near[id(tr)] = (
                    cKDTree(pos[here]).query_pairs(sense, output_type="ndarray")
                    if len(here) > 1
                    else np.zeros((0, 2), dtype=np.intp)
                )
            pairs = near[id(tr)]
            links.set_segments(p[pairs] if len(pairs) else [])
            hist = view.project(tr.positions[idx[max(0, k - trail_n) : k + 1]][:, here])
            trails.set_segments([hist[:, j][~np.isnan(hist[:, j, 0])] for j in range(len(here))])
            bad = seen[k, here]
            discs.set_offsets(p)
            discs.set_facecolor(face[here])
            discs.set_edgecolor([LIMIT_COLOR if b else EDGE_COLOR for b in bad])
            discs.set_linewidth([2.5 if b else 0.6 for b in bad])
            arrived = scenario.robots - len(here)
            for artist in (links, trails, discs):
                ax.draw_artist(artist)
            count.draw(
                f"arrived {arrived}/{scenario.robots}   violation steps {int(steps_bad[idx[k]])}"
            )
            px = np.full((scenario.robots, 2), np.nan)
            if len(here):
                disp = ax.transData.transform(p)
                px[here] = np.column_stack((disp[:, 0], height - disp[:, 1]))
            pixels.append(px)
        clock.set_text(f"{scenario.name}    t = {t:5.1f} s")
        fig.draw_artist(clock)
        yield np.asarray(canvas.buffer_rgba()), pixels, outlines


def render(
    scenario: Scenario,
    tracks: Sequence[Track],
    path: str | os.PathLike[str],
    *,
    fps: float = 10.0,
    speed: float = 1.0,
    width_px: int = 1024,
) -> Animation:
    """Render ``tracks`` (runs of ``scenario``) side by side into ``path`` (.mp4 or .gif).

    fps: frames per simulated second (>= 10 for the whole run); speed: playback speed
    relative to real time; width_px: frame width [px] (a multiple of 16). An .mp4 path
    falls back to .gif beside it when no H.264 encoder is available. Written atomically.
    """
    if not tracks:
        raise ValueError("render: no runs to draw")
    if not (fps > 0 and speed > 0 and width_px >= 160):
        raise ValueError(
            f"render: need fps > 0, speed > 0, width_px >= 160; got {fps}, {speed}, {width_px}"
        )
    path = Path(path)
    width_px = 16 * (width_px // 16)
    ffmpeg = _ffmpeg() if path.suffix.lower() != ".gif" else None
    if ffmpeg is None:
        path = path.with_suffix(".gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.partial{path.suffix}")
    t0 = time.perf_counter()
    try:
        count, size, first, rings = _encode(scenario, tracks, fps, width_px, speed, partial, ffmpeg)
    except BaseException:
        partial.unlink(missing_ok=True)  # no hidden half-written file is left behind
        raise
    os.replace(partial, path)
    wall = time.perf_counter() - t0
    return Animation(path, count, size, fps, fps * speed, wall, first, rings)


def _encode(
    scenario: Scenario,
    tracks: Sequence[Track],
    fps: float,
    width_px: int,
    speed: float,
    partial: Path,
    ffmpeg: Any,
) -> tuple[int, tuple[int, int], list[F64], list[F64]]:
    """Draw and encode every frame into ``partial``: (frames, size, the first frame's
    robot pixels and outlines)."""
    frames = _frames(scenario, tracks, fps, width_px)
    first: list[F64] = []
    rings: list[F64] = []
    count, size = 0, (0, 0)
    video_fps = fps * speed
    if ffmpeg is not None:
        writer = None
        for rgba, px, outline in frames:
            if writer is None:
                size = (rgba.shape[1], rgba.shape[0])
                writer = ffmpeg.write_frames(
                    str(partial),
                    size,
                    pix_fmt_in="rgba",
                    fps=video_fps,
                    codec="libx264",
                    quality=7,
                    output_params=["-preset", "veryfast"],
                    macro_block_size=16,
                )
                writer.send(None)
                first, rings = px, outline
            writer.send(np.ascontiguousarray(rgba))
            count += 1
        assert writer is not None
        writer.close()
    else:
        from PIL import Image

        images = []
        for rgba, px, outline in frames:
            image = Image.fromarray(rgba[..., :3]).reduce(2)
            images.append(image.convert("P", palette=Image.Palette.ADAPTIVE, colors=128))
            if not count:
                first, rings = [p / 2 for p in px], [r / 2 for r in outline]
            count += 1
        size = images[0].size
        images[0].save(
            partial, save_all=True, append_images=images[1:], duration=1000 / video_fps, loop=0
        )
    return count, size, first, rings


def _ffmpeg() -> Any:
    """imageio_ffmpeg if it has an encoder binary, else None (then a GIF is written)."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None
    return imageio_ffmpeg
