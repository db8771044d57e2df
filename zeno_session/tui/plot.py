"""A braille line plot of angle trajectories, drawn with Textual primitives only.

`braille_grid` is the pure part (series -> cells of braille glyphs with a series index per
cell), so it is testable without a terminal; `LinePlot` is the widget that frames it with a
title, legend and y-axis ticks. NaN samples break the line (tracking loss is never bridged),
and an empty or all-NaN series draws nothing instead of crashing the app.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from rich.text import Text
from textual.widget import Widget

#: braille dot bit for (row 0..3, column 0..1) inside one character cell
_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint8)

#: colours given to series in order when none is named
PALETTE: tuple[str, ...] = ("cyan", "magenta", "yellow", "green", "red", "blue", "white")


@dataclass(frozen=True)
class Series:
    """One line: x (seconds) and y (degrees) of equal length; NaN breaks the line."""

    label: str
    x: np.ndarray
    y: np.ndarray
    color: str = ""


def data_range(series: Sequence[Series]) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) over the finite points of all series, padded when flat; None if empty."""
    xs = [np.asarray(s.x, float)[np.isfinite(s.x) & np.isfinite(s.y)] for s in series]
    ys = [np.asarray(s.y, float)[np.isfinite(s.x) & np.isfinite(s.y)] for s in series]
    xs = [a for a in xs if a.size]
    ys = [a for a in ys if a.size]
    if not xs:
        return None
    x0, x1 = min(float(a.min()) for a in xs), max(float(a.max()) for a in xs)
    y0, y1 = min(float(a.min()) for a in ys), max(float(a.max()) for a in ys)
    if x1 - x0 < 1e-12:
        x0, x1 = x0 - 0.5, x1 + 0.5
    if y1 - y0 < 1e-9:
        y0, y1 = y0 - 1.0, y1 + 1.0
    return x0, x1, y0, y1


def _dense_points(px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dot coordinates along straight segments between consecutive finite points."""
    ok = np.isfinite(px) & np.isfinite(py)
    single = ok.copy()
    if px.size < 2:
        return px[ok], py[ok]
    seg = ok[:-1] & ok[1:]
    single[:-1] &= ~seg
    single[1:] &= ~seg
    x0, y0 = px[:-1][seg], py[:-1][seg]
    dx, dy = px[1:][seg] - x0, py[1:][seg] - y0
    steps = np.ceil(np.maximum(np.abs(dx), np.abs(dy))).astype(int) + 1
    start = np.repeat(np.cumsum(steps) - steps, steps)
    t = (np.arange(int(steps.sum())) - start) / np.repeat(np.maximum(steps - 1, 1), steps)
    xs = np.repeat(x0, steps) + t * np.repeat(dx, steps)
    ys = np.repeat(y0, steps) + t * np.repeat(dy, steps)
    return np.concatenate([xs, px[single]]), np.concatenate([ys, py[single]])


def braille_grid(series: Sequence[Series], width: int, height: int,
                 bounds: tuple[float, float, float, float] | None = None,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise `series` into `height` x `width` cells.

    Returns (mask, owner): `mask` holds the braille dot bits of each cell (glyph is
    chr(0x2800 + mask)), `owner` the index of the last series that drew in it (-1 = none).
    `bounds` = (x0, x1, y0, y1) maps data to the grid; y grows upwards.
    """
    mask = np.zeros((max(height, 0), max(width, 0)), dtype=np.uint8)
    owner = np.full(mask.shape, -1, dtype=int)
    if width <= 0 or height <= 0:
        return mask, owner
    bounds = bounds or data_range(series)
    if bounds is None:
        return mask, owner
    x0, x1, y0, y1 = bounds
    dots_w, dots_h = 2 * width, 4 * height
    for k, s in enumerate(series):
        x = np.asarray(s.x, float)
        y = np.asarray(s.y, float)
        if x.size == 0 or x.shape != y.shape:
            continue
        px = (x - x0) / (x1 - x0) * (dots_w - 1)
        py = (y1 - y) / (y1 - y0) * (dots_h - 1)
        dx, dy = _dense_points(px, py)
        ix, iy = np.rint(dx).astype(int), np.rint(dy).astype(int)
        keep = (ix >= 0) & (ix < dots_w) & (iy >= 0) & (iy < dots_h)
        ix, iy = ix[keep], iy[keep]
        if not ix.size:
            continue
        cy, cx = iy // 4, ix // 2
        np.bitwise_or.at(mask, (cy, cx), _BITS[iy % 4, ix % 2])
        owner[cy, cx] = k
    return mask, owner


def _tick(v: float) -> str:
    return f"{v:7.1f}" if abs(v) < 1e5 else f"{v:7.0e}"


def render_plot(series: Sequence[Series], width: int, height: int, title: str = "",
                bounds: tuple[float, float, float, float] | None = None,
                x_unit: str = "s") -> Text:
    """The whole plot as Rich text: title and legend line, braille body with y ticks, x range."""
    colors = [s.color or PALETTE[i % len(PALETTE)] for i, s in enumerate(series)]
    out = Text(no_wrap=True, overflow="crop")
    legend = Text()
    for s, c in zip(series, colors, strict=True):
        legend.append("  ━ ", style=c)
        legend.append(s.label)
    head = Text(title, style="bold")
    if len(title) + len(legend) > width:  # narrow: the legend (which colour is what) wins
        head.truncate(max(width - len(legend), min(len(title), 12)), overflow="ellipsis")
    head.append_text(legend)
    head.truncate(max(width, 1), overflow="ellipsis")
    out.append_text(head)
    body_h = max(height - 2, 1)
    body_w = max(width - 9, 1)
    bounds = bounds or data_range(series)
    if bounds is None:
        out.append("\n  (no data)")
        return out
    x0, x1, y0, y1 = bounds
    mask, owner = braille_grid(series, body_w, body_h, bounds)
    for r in range(body_h):
        out.append("\n")
        if r == 0:
            label = _tick(y1)
        elif r == body_h - 1:
            label = _tick(y0)
        elif body_h > 4 and r == body_h // 2:
            label = _tick((y0 + y1) / 2)
        else:
            label = " " * 7
        out.append(label + " ┤", style="dim")
        run_style: str | None = None
        run = []
        for c in range(body_w):
            k = owner[r, c]
            style = colors[k] if k >= 0 else ""
            ch = chr(0x2800 + int(mask[r, c])) if mask[r, c] else " "
            if style != run_style and run:
                out.append("".join(run), style=run_style or None)
                run = []
            run_style = style
            run.append(ch)
        if run:
            out.append("".join(run), style=run_style or None)
    left, right = f"{x0:.1f}{x_unit}", f"{x1:.1f}{x_unit}"
    gap = max(body_w - len(left) - len(right), 1)
    out.append("\n" + " " * 9 + left + " " * gap + right, style="dim")
    return out


class LinePlot(Widget):
    """A framed braille line plot; call `set_series` to (re)draw, it never raises on bad data."""

    DEFAULT_CSS = """
    LinePlot { height: 12; min-height: 5; width: 1fr; }
    """

    def __init__(self, title: str = "", *, x_unit: str = "s", name: str | None = None,
                 id: str | None = None, classes: str | None = None) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self.title = title
        self.x_unit = x_unit
        self._series: list[Series] = []
        self._bounds: tuple[float, float, float, float] | None = None

    @property
    def series(self) -> list[Series]:
        """The series currently drawn."""
        return list(self._series)

    def set_series(self, series: Sequence[Series], *, title: str | None = None,
                   bounds: tuple[float, float, float, float] | None = None) -> None:
        """Replace what is drawn (and optionally the title and fixed bounds)."""
        self._series = [s for s in series if np.asarray(s.x).size]
        if title is not None:
            self.title = title
        self._bounds = bounds
        self.refresh()

    def render(self) -> Text:
        w, h = self.size.width, self.size.height
        try:
            return render_plot(self._series, w, h, self.title, self._bounds, self.x_unit)
        except (ValueError, IndexError, FloatingPointError) as exc:  # never take the app down
            return Text(f"{self.title}\n  (cannot draw: {exc})")

