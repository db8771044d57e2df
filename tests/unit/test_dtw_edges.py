"""DTW input handling the oracle tests leave open (issue 18: mutants that survived them).

The exact messages of every refusal (each names the series and its shapes), the first-use
loading of the kernels, mixed 1-D / column inputs on and off the fast path, and the
Sakoe–Chiba band worked by hand at the window where it stops constraining.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from zeno_session import dtw
from zeno_session.dtw import band, dtw_batch, dtw_cost_matrix, dtw_distance, dtw_path

ROW_FNS = [dtw_distance, dtw_path, dtw_cost_matrix]


def test_the_kernels_are_loaded_on_the_first_call(monkeypatch):
    """A fresh process has no kernels module yet: the first call (fast path too) loads it."""
    from zeno_session import dtw_kernels

    monkeypatch.setattr(dtw, "_K", None)
    assert dtw_distance(np.array([0.0, 1.0, 2.0]), np.array([0.0, 2.0])) == 1.0
    assert dtw._K is dtw_kernels
    monkeypatch.setattr(dtw, "_K", None)
    assert dtw_path([0.0, 1.0, 2.0], [0.0, 2.0])[0] == 1.0
    assert dtw._K is dtw_kernels


@pytest.mark.parametrize("fn", ROW_FNS)
def test_refusals_name_the_series_and_the_shapes(fn):
    with pytest.raises(ValueError, match=re.escape("a must be 1-D (n,) or 2-D (n, d), not 3-D")):
        fn(np.zeros((2, 2, 2)), [1.0])
    with pytest.raises(ValueError, match=re.escape("b must be 1-D (n,) or 2-D (n, d), not 3-D")):
        fn([1.0], np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match=r"^a is empty$"):
        fn([], [1.0])
    with pytest.raises(ValueError, match=r"^b is empty$"):
        fn([1.0], [])
    # points of no coordinates are empty too
    with pytest.raises(ValueError, match=r"^a is empty$"):
        fn(np.zeros((3, 0)), np.zeros((3, 0)))
    # a column against 2-D points: the shapes as given, not flattened
    with pytest.raises(ValueError, match=re.escape("same dimension: (4, 1) vs (5, 2)")):
        fn(np.zeros((4, 1)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=re.escape("same dimension: (4, 1) vs (5, 3)")):
        fn(np.zeros((4, 1)), np.zeros((5, 3)))


@pytest.mark.parametrize("fn", ROW_FNS)
@pytest.mark.parametrize("which", ["a", "b"])
def test_the_non_finite_message_names_the_series_and_the_remedy(fn, which):
    bad = np.array([0.0, np.nan, np.inf, 1.0])
    args = (bad, np.zeros(3)) if which == "a" else (np.zeros(3), bad)
    want = (f"{which} has 2 non-finite value(s) (NaN/inf); drop or fill missing samples "
            "before DTW")
    with pytest.raises(ValueError, match="^" + re.escape(want) + "$"):
        fn(*args)


@pytest.mark.parametrize(("a", "b"), [
    ([0.0, 1.0, 2.0], np.array([0.0, 2.0])),                 # list against a fast-path array
    (np.array([0.0, 1.0, 2.0]), [0.0, 2.0]),
    (np.array([0.0, 1.0, 2.0]), np.array([[0.0], [2.0]])),   # 1-D against a column
    (np.array([[0.0], [1.0], [2.0]]), np.array([0.0, 2.0])),
    (np.array([0.0, 2.0]), np.array([[0.0], [1.0], [2.0]])),
    (np.array([0, 1, 2]), np.array([0.0, 2.0])),             # int64 against float64
    (np.array([0.0, 1.0, 2.0], dtype=np.float32), np.array([0.0, 2.0])),
])
def test_mixed_inputs_give_the_hand_computed_distance(a, b):
    """Hand-computed in tests/unit/test_dtw.py's HAND: |a-b| = [[0,2],[1,1],[2,0]] -> D = 1."""
    d = dtw_distance(a, b)
    assert isinstance(d, float) and d == 1.0


def test_band_worked_by_hand():
    """|i - j| <= w for equal lengths: w = n - 2 still removes the two far corners."""
    lo, hi = band(5, 5, 3)
    assert lo.tolist() == [0, 0, 0, 0, 1] and hi.tolist() == [3, 4, 4, 4, 4]
    assert band(5, 5, 4) is None
    # 3 rows against 7 columns, w = 1: around the line j = 3i, [ceil(3i - 1), floor(3i + 1)]
    # clipped to 0..6 (rows already touch: hi[i] = lo[i+1] - 1)
    lo, hi = band(3, 7, 1)
    assert lo.tolist() == [0, 2, 5] and hi.tolist() == [1, 4, 6]
    # the transpose: rows of the longer series against columns of the shorter
    tlo, thi = band(7, 3, 1)
    assert tlo.tolist() == [0, 0, 1, 1, 1, 2, 2] and thi.tolist() == [0, 0, 1, 1, 1, 2, 2]


def test_batch_refusals_are_exact():
    with pytest.raises(ValueError, match=re.escape(
            "A and B must both be (N, n) or (N, n, d) arrays, not (3,) and (3,)")):
        dtw_batch(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=re.escape(
            "A and B must both be (N, n) or (N, n, d) arrays, not (2, 3) and (2, 3, 1)")):
        dtw_batch(np.zeros((2, 3)), np.zeros((2, 3, 1)))
    with pytest.raises(ValueError, match=re.escape("same number of rows: 3 vs 4")):
        dtw_batch(np.zeros((3, 5)), np.zeros((4, 6)))
    for A, B in [((2, 0), (2, 3)), ((2, 3), (2, 0)), ((2, 3, 0), (2, 3, 0))]:
        with pytest.raises(ValueError, match=r"^A and B series must not be empty$"):
            dtw_batch(np.zeros(A), np.zeros(B))


@pytest.mark.parametrize(("a", "b"), [
    ([1e308, -1e308, 1e308], [-1e308, 1e308]),   # every cost inf: the first column is walked
    ([-1e308, 1e308], [1e308, -1e308, 1e308]),   # ... and the first row
])
def test_an_overflowing_path_still_runs_corner_to_corner(a, b):
    """With every accumulated cost inf all three steps tie; on the edges only one is possible,
    so the path must still be a valid walk from (0, 0) to (n-1, m-1)."""
    d, path = dtw_path(a, b)
    assert d == np.inf
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (len(a) - 1, len(b) - 1)
    assert {tuple(s) for s in np.diff(path, axis=0)} <= {(1, 0), (0, 1), (1, 1)}


def test_ties_prefer_the_diagonal_then_up():
    """The documented backtrack order, on hand-computed matrices.

    [0, 0] vs [0, 0]: D is all 0, so at (1, 1) all three predecessors tie -> the diagonal.
    [0, 1, 0] vs [1, 0, 1]: D = [[1, 1, 2], [1, 2, 1], [2, 1, 2]]; at (2, 2) diagonal 2,
    up 1, left 1 -> up to (1, 2); there diagonal 1 < up 2 = left 2 -> (0, 1); then left.
    """
    d, path = dtw_path([0.0, 0.0], [0.0, 0.0])
    assert d == 0.0 and path.tolist() == [[0, 0], [1, 1]]
    d, path = dtw_path([0.0, 1.0, 0.0], [1.0, 0.0, 1.0])
    assert d == 2.0 and path.tolist() == [[0, 0], [0, 1], [1, 2], [2, 2]]
    np.testing.assert_array_equal(dtw_cost_matrix([0.0, 1.0, 0.0], [1.0, 0.0, 1.0]),
                                  [[1, 1, 2], [1, 2, 1], [2, 1, 2]])
