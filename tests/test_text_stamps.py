"""bench.report.text_stamps: a text blended from its cached stamp looks as drawn directly."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bench.report.text_stamps import TextStamps


def _figure() -> tuple[Figure, FigureCanvasAgg]:
    fig = Figure(figsize=(3.2, 1.6), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.fill_between([0, 1], [0, 0], [1, 1], color="#3b8fd9")  # a coloured ground to blend over
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    canvas.draw()
    return fig, canvas


def test_a_stamp_blends_the_pixels_a_direct_draw_gives():
    fig, canvas = _figure()
    ground = np.array(canvas.buffer_rgba())
    background = canvas.copy_from_bbox(fig.bbox)
    xy = (0.9 * fig.bbox.width, 0.2 * fig.bbox.height)
    props = {"ha": "right", "va": "bottom", "fontsize": 9}
    direct = fig.text(xy[0] / fig.bbox.width, xy[1] / fig.bbox.height, "arrived 3/20", **props)
    direct.set_animated(True)
    fig.draw_artist(direct)
    want = np.array(canvas.buffer_rgba())
    canvas.restore_region(background)
    stamps = TextStamps(fig, xy, **props)
    stamps.draw("arrived 3/20")
    got = np.array(canvas.buffer_rgba())
    assert (want != ground).any()  # the text is there
    assert np.abs(got.astype(int) - want.astype(int)).max() <= 2  # rounding of the blend
    canvas.restore_region(background)
    stamps.draw("arrived 3/20")
    stamps.draw("arrived 4/20")
    assert stamps.drawn == 2  # each distinct text drawn once
    stamps.draw("")  # a blank text blends nothing
