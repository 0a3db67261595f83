"""Texts of an animation drawn once per distinct string and pasted on every frame after.

Laying a text out and rendering its glyphs is most of what an animation frame costs
(about half of ``bench.report.animation``'s frames, where a panel's "arrived 12/20 ..."
changes only when a robot arrives). :class:`TextStamps` draws each distinct string once
on a transparent sheet the size of the figure, keeps the pixels it covered (plain RGBA,
as the Agg canvas holds them) and blends them into the canvas at the same place (alpha
over what lies beneath: the frame shows the same text).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray


class TextStamps:
    """Texts anchored at ``xy`` (display pixels of ``fig``, origin lower left) with the
    text properties ``props`` (``Figure.text``'s keywords: ha, va, fontsize, color...);
    :meth:`draw` blends one into ``fig``'s Agg canvas (inside a blitting loop, after the
    artists it covers are drawn)."""

    def __init__(self, fig: Figure, xy: tuple[float, float], **props: Any) -> None:
        self._fig = fig
        width, height = fig.get_size_inches()
        self._sheet = Figure(figsize=(float(width), float(height)), dpi=fig.dpi)
        self._sheet.patch.set_alpha(0.0)
        self._canvas = FigureCanvasAgg(self._sheet)
        x, y = xy[0] / fig.bbox.width, xy[1] / fig.bbox.height
        self._text = self._sheet.text(x, y, "", **props)
        self._cache: dict[str, tuple[NDArray[np.float32], NDArray[np.float32], int, int]] = {}

    def _stamp(self, text: str) -> tuple[NDArray[np.float32], NDArray[np.float32], int, int]:
        """The colour (premultiplied by alpha) and alpha of the pixels ``text`` covers, and
        their top-left corner (row, column) in the canvas [px]."""
        self._text.set_text(text)
        self._canvas.draw()
        sheet = np.asarray(self._canvas.buffer_rgba())
        rows = np.flatnonzero(sheet[..., 3].any(axis=1))
        cols = np.flatnonzero(sheet[..., 3].any(axis=0))
        if not len(rows):  # an empty or blank text: nothing to blend
            return np.zeros((0, 0, 3), np.float32), np.zeros((0, 0, 1), np.float32), 0, 0
        top, bottom, left, right = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        pixels = sheet[top:bottom, left:right].astype(np.float32)
        alpha = pixels[..., 3:] / 255.0
        return pixels[..., :3] * alpha, 1.0 - alpha, int(top), int(left)

    def draw(self, text: str) -> None:
        """Blend ``text`` into the canvas (drawn on first use, then from the cache)."""
        if text not in self._cache:
            self._cache[text] = self._stamp(text)
        colour, keep, top, left = self._cache[text]
        canvas: Any = self._fig.canvas
        frame = np.asarray(canvas.buffer_rgba())
        under = frame[top : top + colour.shape[0], left : left + colour.shape[1], :3]
        under[...] = (colour + under * keep + 0.5).astype(np.uint8)

    @property
    def drawn(self) -> int:
        """Distinct texts drawn so far."""
        return len(self._cache)
