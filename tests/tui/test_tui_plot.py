"""The braille plot: exact dots for hand-worked cases, NaN breaks, and no crash on bad data."""

from __future__ import annotations

import numpy as np

from zeno_session.tui.plot import Series, braille_grid, data_range, render_plot


def test_a_horizontal_line_fills_one_dot_row_across() -> None:
    # 2 x 1 cells = 4 x 4 dots; y = 1 in [0, 1] is the top dot row (bits 0x01 and 0x08)
    s = Series("flat", np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    mask, owner = braille_grid([s], 2, 1, bounds=(0.0, 1.0, 0.0, 1.0))
    assert mask.tolist() == [[0x09, 0x09]]
    assert owner.tolist() == [[0, 0]]


def test_a_diagonal_sets_one_dot_per_column() -> None:
    # 1 x 1 cell = 2 x 4 dots; from (0, bottom) to (1, top): dot rows 3 -> 0
    s = Series("rise", np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    mask, _ = braille_grid([s], 1, 1, bounds=(0.0, 1.0, 0.0, 1.0))
    # steps: (0,3) (0.33,2) (0.67,1) (1,0) -> columns 0,0,1,1 rounded -> bits 0x40|0x04|0x10|0x08
    assert mask[0, 0] == 0x40 | 0x04 | 0x10 | 0x08


def test_nan_breaks_the_line_and_is_never_drawn_as_zero() -> None:
    # 5 cells = 10 dots wide: x = 0..4 maps to dot columns 0, 2.25, 4.5, 6.75, 9; the segments
    # around the NaN (x = 1..3) are not drawn, so dot columns 3..6 (cells 1.5..3) stay empty
    x = np.arange(5.0)
    y = np.array([1.0, 1.0, np.nan, 1.0, 1.0])
    mask, _ = braille_grid([Series("gap", x, y)], 5, 1, bounds=(0.0, 4.0, 0.0, 1.0))
    assert mask.tolist() == [[0x09, 0x01, 0x00, 0x08, 0x09]]
    solid, _ = braille_grid([Series("solid", x, np.ones(5))], 5, 1, (0.0, 4.0, 0.0, 1.0))
    assert solid.tolist() == [[0x09] * 5]


def test_the_last_series_owns_a_shared_cell() -> None:
    x = np.array([0.0, 1.0])
    a = Series("a", x, np.array([0.5, 0.5]))
    b = Series("b", x, np.array([0.5, 0.5]))
    _, owner = braille_grid([a, b], 3, 2, bounds=(0.0, 1.0, 0.0, 1.0))
    assert set(owner[owner >= 0].tolist()) == {1}


def test_empty_flat_and_all_nan_data_render_without_error() -> None:
    assert data_range([]) is None
    empty = Series("e", np.array([]), np.array([]))
    nan = Series("n", np.array([0.0, 1.0]), np.array([np.nan, np.nan]))
    assert "(no data)" in render_plot([empty, nan], 40, 8, "t").plain
    flat = Series("f", np.array([2.0]), np.array([5.0]))
    x0, x1, y0, y1 = data_range([flat])
    assert x0 < 2.0 < x1 and y0 < 5.0 < y1
    text = render_plot([flat], 40, 8, "one point").plain
    assert "one point" in text and any(0x2800 < ord(ch) <= 0x28FF for ch in text)


def test_render_has_title_legend_ticks_and_fits_the_size() -> None:
    t = np.linspace(0, 5, 151)
    text = render_plot([Series("robot", t, 30 * np.sin(t)), Series("subject", t, 20 * np.cos(t))],
                       60, 12, "right_alpha").plain
    lines = text.splitlines()
    assert lines[0].startswith("right_alpha") and "robot" in lines[0] and "subject" in lines[0]
    assert len(lines) == 12
    assert all(len(line) <= 60 for line in lines[1:])
    assert "30.0" in lines[1] or "29.9" in lines[1]  # the top tick is the maximum
    assert lines[-1].strip().startswith("0.0s") and lines[-1].strip().endswith("5.0s")


def test_a_narrow_plot_keeps_its_legend_and_shortens_the_title() -> None:
    t = np.linspace(0, 5, 151)
    title = "right_alpha (shoulder flexion)"
    text = render_plot([Series("original", t, np.sin(t)), Series("learned", t, np.cos(t))],
                       38, 8, title).plain
    head = text.splitlines()[0]
    assert len(head) <= 38
    assert head.endswith("━ original  ━ learned")
    assert head.startswith("right_alpha") and "…" in head
    wide = render_plot([Series("original", t, np.sin(t))], 80, 8, title).plain.splitlines()[0]
    assert wide == f"{title}  ━ original"
