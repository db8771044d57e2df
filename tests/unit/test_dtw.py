"""Thesis DTW (eq. 7–8): hand-computed cases, dtw-python / dtaidistance oracles, window, NaN.

Every distance-returning entry point of `zeno_session.dtw` is checked through the same
parametrised cases (aeon style), so they cannot drift apart.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from zeno_session.dtw import (
    band,
    dtw_batch,
    dtw_cost_matrix,
    dtw_distance,
    dtw_normalized_distance,
    dtw_path,
)

dtwpy = pytest.importorskip("dtw")  # dtw-python, test-only oracle
dtai = pytest.importorskip("dtaidistance.dtw")

DISTANCES = {
    "dtw_distance": lambda a, b, w=None: dtw_distance(a, b, w),
    "dtw_path": lambda a, b, w=None: dtw_path(a, b, w)[0],
    "dtw_cost_matrix": lambda a, b, w=None: float(dtw_cost_matrix(a, b, w)[-1, -1]),
    "dtw_batch": lambda a, b, w=None: float(dtw_batch(np.asarray(a, float)[None],
                                                      np.asarray(b, float)[None], w)[0]),
}
distance_fns = pytest.mark.parametrize("dist", list(DISTANCES.values()), ids=list(DISTANCES))


def brute_force(a, b, allowed=lambda i, j: True) -> float:
    """Minimum over every monotone path of the summed point distances (tiny inputs only)."""
    a = np.asarray(a, float).reshape(len(a), -1)
    b = np.asarray(b, float).reshape(len(b), -1)
    n, m = len(a), len(b)
    best = np.inf

    def walk(i, j, acc):
        nonlocal best
        if not allowed(i, j):
            return
        acc += float(np.linalg.norm(a[i] - b[j]))
        if acc >= best:
            return
        if (i, j) == (n - 1, m - 1):
            best = acc
            return
        for di, dj in ((1, 1), (1, 0), (0, 1)):
            if i + di < n and j + dj < m:
                walk(i + di, j + dj, acc)

    walk(0, 0, 0.0)
    return best


# -- hand-computed cases -------------------------------------------------------------------
# a = [0, 1, 2], b = [0, 2]: local |a_i - b_j| = [[0, 2], [1, 1], [2, 0]];
# D = [[0, 2], [1, 1], [3, 1]] -> D(n, m) = 1 along (0,0) (1,0) (2,1).
HAND = [
    ([0.0, 1.0, 2.0], [0.0, 2.0], 1.0),
    ([1.0, 2.0, 3.0], [1.0, 2.0, 2.0, 3.0], 0.0),          # pure warp costs nothing
    ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 3.0),               # every cell on the diagonal costs 1
    ([5.0], [1.0, 2.0, 3.0], 4.0 + 3.0 + 2.0),             # one point against three
    ([[0.0, 0.0]], [[3.0, 4.0]], 5.0),                     # Euclidean point distance, no square
    ([[0, 0], [3, 4]], [[0, 0], [0, 0], [3, 4]], 0.0),
    ([[0, 0], [1, 0]], [[0, 1], [1, 1]], 2.0),             # 1 + 1 along the diagonal
]


@distance_fns
@pytest.mark.parametrize(("a", "b", "expected"), HAND)
def test_hand_computed(dist, a, b, expected):
    assert dist(a, b) == pytest.approx(expected, abs=1e-12)
    assert dist(b, a) == pytest.approx(expected, abs=1e-12)


def test_hand_computed_cost_matrix_and_path():
    cost = dtw_cost_matrix([0.0, 1.0, 2.0], [0.0, 2.0])
    np.testing.assert_array_equal(cost, [[0, 2], [1, 1], [3, 1]])
    d, path = dtw_path([0.0, 1.0, 2.0], [0.0, 2.0])
    assert d == 1.0
    # tie between (1,0) and (1,1) at (2,1): the documented rule takes the diagonal
    np.testing.assert_array_equal(path, [[0, 0], [1, 0], [2, 1]])
    assert path.dtype == np.int64
    assert dtw_normalized_distance([0.0, 1.0, 2.0], [0.0, 2.0]) == pytest.approx(1 / 3)


def test_identical_series_cost_zero_and_diagonal_path():
    x = np.sin(np.linspace(0, 6, 50))
    d, path = dtw_path(x, x)
    assert d == 0.0
    np.testing.assert_array_equal(path, np.column_stack([np.arange(50), np.arange(50)]))


@distance_fns
@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 5), (4, 4), (5, 3), (6, 5)])
def test_brute_force_on_tiny_random_series(dist, n, m):
    rng = np.random.default_rng((3, n, m))
    a, b = rng.normal(size=n), rng.normal(size=m)
    assert dist(a, b) == pytest.approx(brute_force(a, b), rel=1e-12)
    a2, b2 = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
    assert dist(a2, b2) == pytest.approx(brute_force(a2, b2), rel=1e-12)


# -- peers as oracles ------------------------------------------------------------------------
def _assert_equals_dtw_python_symmetric1(a, b):
    """Distance, path and path-normalised cost all equal dtw-python's symmetric1 result."""
    ref = dtwpy.dtw(a, b, step_pattern=dtwpy.symmetric1, dist_method="euclidean")
    d, path = dtw_path(a, b)
    assert dtw_distance(a, b) == pytest.approx(ref.distance, rel=1e-12)
    assert d == pytest.approx(ref.distance, rel=1e-12)
    np.testing.assert_array_equal(path[:, 0], ref.index1)
    np.testing.assert_array_equal(path[:, 1], ref.index2)
    assert dtw_normalized_distance(a, b) == pytest.approx(ref.distance / len(ref.index1))


@pytest.mark.parametrize("seed", range(6))
def test_equals_dtw_python_symmetric1_univariate(seed):
    rng = np.random.default_rng(seed)
    a = np.cumsum(rng.normal(size=rng.integers(20, 120)))
    b = np.cumsum(rng.normal(size=rng.integers(20, 120)))
    _assert_equals_dtw_python_symmetric1(a, b)


@pytest.mark.parametrize(("seed", "dim"), [(0, 2), (1, 3), (2, 4), (3, 8)])
def test_equals_dtw_python_symmetric1_multivariate(seed, dim):
    rng = np.random.default_rng(100 + seed)
    a = rng.normal(size=(rng.integers(10, 80), dim))
    b = rng.normal(size=(rng.integers(10, 80), dim))
    _assert_equals_dtw_python_symmetric1(a, b)


def test_differs_from_dtw_python_default_step_pattern():
    """symmetric2 (dtw-python's default) counts diagonals twice: not the thesis value."""
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=40), rng.normal(size=40)
    assert dtwpy.dtw(a, b).distance > dtw_distance(a, b) * 1.2


@pytest.mark.parametrize("seed", range(4))
def test_dtaidistance_relations(seed):
    rng = np.random.default_rng(200 + seed)
    a, b = rng.normal(size=60), rng.normal(size=75)
    # inner_dist="euclidean" is the thesis sum of |a - b| for 1-D points
    assert dtw_distance(a, b) == pytest.approx(
        dtai.distance_fast(a, b, inner_dist="euclidean"), rel=1e-12)
    # its default is sqrt of the DTW with squared point costs: a different number
    sq = dtai.distance_fast(a, b)
    assert sq != pytest.approx(dtw_distance(a, b), rel=1e-3)


@pytest.mark.parametrize("w", [0, 1, 3, 10])
@pytest.mark.parametrize("seed", range(4))
def test_dtaidistance_window_is_ours_plus_one_for_equal_lengths(seed, w):
    # for equal lengths its `window` counts the diagonal itself: our w == its w + 1
    rng = np.random.default_rng(200 + seed)
    a, _b, c = rng.normal(size=60), rng.normal(size=75), rng.normal(size=60)
    assert dtw_distance(a, c, w) == pytest.approx(
        dtai.distance_fast(a, c, window=w + 1, inner_dist="euclidean", use_pruning=False),
        rel=1e-12)


# -- the anti-diagonal distance kernel at its edges ------------------------------------------
def _band_allowed(n, m, w):
    """Cell predicate of `band` (n rows against m columns), or everything without a window."""
    b = band(n, m, w)
    if b is None:
        return lambda i, j: True
    lo, hi = b
    return lambda i, j: bool(lo[i] <= j <= hi[i])


def _dtw_python_banded(a, b, allowed):
    def win(iw, jw, query_size, reference_size):
        return np.vectorize(allowed)(iw, jw)

    return dtwpy.dtw(a, b, step_pattern=dtwpy.symmetric1, window_type=win).distance


# lengths 1 and 2, unequal lengths both ways (the kernel keeps diagonals of the shorter one),
# and windows narrow enough that the band is extended to stay connected (w = 0, unequal)
EDGE_SHAPES = [(1, 1), (1, 2), (2, 1), (2, 2), (1, 7), (7, 1), (2, 7), (7, 2), (3, 3), (4, 6),
               (6, 4)]


@distance_fns
@pytest.mark.parametrize(("n", "m"), EDGE_SHAPES)
@pytest.mark.parametrize("w", [None, 0, 1, 2])
def test_small_shapes_and_windows_equal_brute_force(dist, n, m, w):
    rng = np.random.default_rng(1000 * n + 10 * m + (w or 0))
    a, b = rng.normal(size=n), rng.normal(size=m)
    assert dist(a, b, w) == pytest.approx(brute_force(a, b, _band_allowed(n, m, w)), rel=1e-12)


@distance_fns
@pytest.mark.parametrize(("n", "m"), [(2, 90), (90, 2), (5, 200), (61, 60), (150, 149)])
@pytest.mark.parametrize("w", [None, 0, 3, 25])
def test_long_unequal_shapes_and_windows_equal_dtw_python(dist, n, m, w):
    rng = np.random.default_rng(n * m + (w or 0))
    a, b = np.cumsum(rng.normal(size=n)), np.cumsum(rng.normal(size=m))
    ref = _dtw_python_banded(a, b, _band_allowed(n, m, w))
    assert dist(a, b, w) == pytest.approx(ref, rel=1e-12)
    if w is None:
        assert dist(a, b) == pytest.approx(dtai.distance_fast(a, b, inner_dist="euclidean"),
                                           rel=1e-12)


@pytest.mark.parametrize("w", [None, 0, 1, 5])
@pytest.mark.parametrize("n", [1, 2, 3, 64, 301])
def test_equal_lengths_equal_dtaidistance_with_and_without_window(n, w):
    rng = np.random.default_rng(n)
    a, b = rng.normal(size=n), rng.normal(size=n)
    # for equal lengths dtaidistance's `window` counts the diagonal itself: our w == its w + 1
    theirs = {} if w is None else {"window": w + 1}
    assert dtw_distance(a, b, w) == pytest.approx(
        dtai.distance_fast(a, b, inner_dist="euclidean", use_pruning=False, **theirs), rel=1e-12)


@pytest.mark.parametrize("convert", [
    lambda x: x[::2],                        # not contiguous
    lambda x: x.astype(np.float32),          # another dtype (exact in float32 here)
    lambda x: x.tolist(),                    # a list
    lambda x: x[:, None],                    # an (n, 1) column
    lambda x: x.astype(">f8"),               # float64 of the other byte order
    lambda x: np.frombuffer(x.tobytes()),    # read-only (as pandas' to_numpy() gives)
], ids=["strided", "float32", "list", "column", "big-endian", "read-only"])
def test_inputs_off_the_fast_path_give_the_fast_path_value(convert):
    rng = np.random.default_rng(51)
    a, b = (rng.normal(size=k).astype(np.float32).astype(np.float64) for k in (40, 33))
    ca, cb = convert(a), convert(b)

    def fast(x):  # the same numbers as two 1-D C-contiguous float64 arrays
        return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1))

    assert dtw_distance(ca, cb) == dtw_distance(fast(ca), fast(cb))


def test_overflowing_finite_input_gives_inf_not_an_error():
    """Only NaN means 'refused': a finite sum that overflows is returned as inf."""
    assert dtw_distance(np.array([1e308, 1e308]), np.array([-1e308])) == np.inf
    assert dtw_path([1e308], [-1e308])[0] == np.inf


# -- the warping path -----------------------------------------------------------------------
@pytest.mark.parametrize("window", [None, 0, 2, 7])
def test_path_is_valid_and_sums_to_the_distance(window):
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=(33, 2)), rng.normal(size=(47, 2))
    d, path = dtw_path(a, b, window)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (32, 46)
    steps = {tuple(s) for s in np.diff(path, axis=0)}
    assert steps <= {(1, 0), (0, 1), (1, 1)}
    local = np.linalg.norm(a[path[:, 0]] - b[path[:, 1]], axis=1).sum()
    assert local == pytest.approx(d, rel=1e-12)
    assert d == pytest.approx(dtw_distance(a, b, window), rel=1e-12)
    if window is not None:
        lo, hi = band(33, 47, window)
        assert np.all((path[:, 1] >= lo[path[:, 0]]) & (path[:, 1] <= hi[path[:, 0]]))


# -- Sakoe–Chiba window -----------------------------------------------------------------------
@distance_fns
@pytest.mark.parametrize("w", [0, 1, 2, 5, 20])
def test_window_equal_lengths_matches_dtw_python_sakoechiba(dist, w):
    rng = np.random.default_rng(w)
    a, b = rng.normal(size=50), rng.normal(size=50)
    ref = dtwpy.dtw(a, b, step_pattern=dtwpy.symmetric1, window_type="sakoechiba",
                    window_args={"window_size": w}).distance
    assert dist(a, b, w) == pytest.approx(ref, rel=1e-12)


@distance_fns
def test_window_zero_equal_lengths_is_the_lockstep_sum(dist):
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=30), rng.normal(size=30)
    assert dist(a, b, 0) == pytest.approx(np.abs(a - b).sum(), rel=1e-12)


@distance_fns
@pytest.mark.parametrize(("n", "m", "w"),
                         [(30, 45, 1), (45, 30, 1), (20, 50, 2), (50, 20, 3), (40, 41, 1)])
def test_window_unequal_lengths_is_the_slanted_band(dist, n, m, w):
    """Independent float check of |j - i(q-1)/(p-1)| <= w (p shorter), on a DP oracle."""
    rng = np.random.default_rng((9, n, m, w))
    a, b = rng.normal(size=n), rng.normal(size=m)
    p, q = min(n, m), max(n, m)

    def allowed(i, j):
        s, long_ = (i, j) if n == p else (j, i)
        return abs(long_ - s * (q - 1) / (p - 1)) <= w + 1e-9

    def win(iw, jw, query_size, reference_size):
        return np.vectorize(allowed)(iw, jw)

    ref = dtwpy.dtw(a, b, step_pattern=dtwpy.symmetric1, window_type=win).distance
    assert dist(a, b, w) == pytest.approx(ref, rel=1e-12)


def test_window_properties():
    rng = np.random.default_rng(21)
    a, b = rng.normal(size=40), rng.normal(size=55)
    values = [dtw_distance(a, b, w) for w in range(0, 60)]
    assert all(x >= y - 1e-12 for x, y in itertools.pairwise(values))  # wider never costs more
    assert values[-1] == pytest.approx(dtw_distance(a, b))
    assert dtw_distance(a, b, 1000) == dtw_distance(a, b)


@pytest.mark.parametrize("w", [0, 1, 4])
def test_the_band_does_not_depend_on_the_argument_order(w):
    rng = np.random.default_rng(21)
    a, b = rng.normal(size=40), rng.normal(size=55)
    assert dtw_distance(a, b, w) == pytest.approx(dtw_distance(b, a, w), rel=1e-12)


@pytest.mark.parametrize(("n", "m"), [(10, 10), (10, 37), (37, 10), (5, 100), (2, 9), (40, 41)])
def test_band_always_connects_the_corners(n, m):
    lo, hi = band(n, m, 0)
    assert lo[0] == 0 and hi[-1] == m - 1
    assert np.all(lo <= hi) and np.all(np.diff(lo) >= 0) and np.all(np.diff(hi) >= 0)
    assert np.all(lo[1:] <= hi[:-1] + 1)
    assert np.isfinite(dtw_distance(np.zeros(n), np.ones(m), 0))


def test_band_none_when_unconstrained():
    assert band(10, 12, None) is None
    assert band(10, 12, 11) is None
    assert band(1, 12, 0) is None


def test_cost_matrix_outside_the_window_is_inf():
    cost = dtw_cost_matrix(np.arange(6.0), np.arange(6.0), 1)
    i, j = np.indices(cost.shape)
    assert np.all(np.isinf(cost[np.abs(i - j) > 1]))
    assert np.all(np.isfinite(cost[np.abs(i - j) <= 1]))


# -- batches ---------------------------------------------------------------------------------
@pytest.mark.parametrize("window", [None, 0, 3])
def test_batch_equals_the_serial_loop_univariate(window):
    rng = np.random.default_rng(31)
    A = np.cumsum(rng.normal(size=(21, 40)), axis=1)  # 21: not a multiple of the block size
    B = np.cumsum(rng.normal(size=(21, 53)), axis=1)
    got = dtw_batch(A, B, window)
    want = [dtw_distance(x, y, window) for x, y in zip(A, B, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose(dtw_batch(B, A, window), want, rtol=1e-12)


@pytest.mark.parametrize("window", [None, 2])
def test_batch_equals_the_serial_loop_multivariate(window):
    rng = np.random.default_rng(32)
    A, B = rng.normal(size=(9, 30, 3)), rng.normal(size=(9, 25, 3))
    want = [dtw_distance(x, y, window) for x, y in zip(A, B, strict=True)]
    np.testing.assert_allclose(dtw_batch(A, B, window), want, rtol=1e-12)


@pytest.mark.parametrize("which", ["A", "B"])
def test_batch_names_the_row_with_non_finite_values(which):
    A, B = np.zeros((6, 12)), np.ones((6, 9))
    (A if which == "A" else B)[4, 3] = np.nan
    with pytest.raises(ValueError, match=f"row 4: {which} has 1 non-finite"):
        dtw_batch(A, B)


def test_batch_of_column_vectors_equals_univariate():
    rng = np.random.default_rng(33)
    A, B = rng.normal(size=(5, 30)), rng.normal(size=(5, 41))
    np.testing.assert_allclose(dtw_batch(A[:, :, None], B[:, :, None]), dtw_batch(A, B),
                               rtol=1e-12)


def test_batch_shapes():
    assert dtw_batch(np.zeros((0, 5)), np.zeros((0, 5))).shape == (0,)
    with pytest.raises(ValueError, match="same number of rows"):
        dtw_batch(np.zeros((3, 5)), np.zeros((4, 5)))
    with pytest.raises(ValueError, match="point dimension"):
        dtw_batch(np.zeros((3, 5, 2)), np.zeros((3, 5, 3)))


# -- bad input -------------------------------------------------------------------------------
@distance_fns
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_refused(dist, bad):
    a = np.array([0.0, 1.0, bad, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        dist(a, np.zeros(4))
    with pytest.raises(ValueError, match="non-finite"):
        dist(np.zeros(4), a)


@pytest.mark.parametrize("fn", [dtw_distance, dtw_path, dtw_cost_matrix, dtw_normalized_distance])
def test_other_bad_input(fn):
    with pytest.raises(ValueError, match="empty"):
        fn([], [1.0])
    with pytest.raises(ValueError, match="same dimension"):
        fn(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="window"):
        fn([1.0, 2.0], [1.0], -1)
    with pytest.raises(ValueError, match="window"):
        fn([1.0, 2.0], [1.0], 1.5)


def test_column_vector_equals_1d():
    rng = np.random.default_rng(41)
    a, b = rng.normal(size=20), rng.normal(size=25)
    assert dtw_distance(a[:, None], b) == pytest.approx(dtw_distance(a, b), rel=1e-12)
    assert dtw_distance(a[:, None], b[:, None]) == pytest.approx(dtw_distance(a, b), rel=1e-12)


def test_importing_the_package_does_not_import_numba():
    import subprocess
    import sys

    code = ("import sys, zeno_session, zeno_session.dtw, zeno_session.score; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# -- properties (hypothesis) ------------------------------------------------------------------
hyp = pytest.importorskip("hypothesis")
st = pytest.importorskip("hypothesis.strategies")

_series = st.lists(st.floats(-100, 100, allow_nan=False, allow_infinity=False),
                   min_size=1, max_size=6)


@hyp.settings(max_examples=150, deadline=None)
@hyp.given(_series, _series, st.floats(-50, 50), st.floats(0.1, 10))
def test_properties_against_brute_force(a, b, shift, scale):
    d = dtw_distance(a, b)
    assert d == pytest.approx(brute_force(a, b), rel=1e-9, abs=1e-9)
    assert d == pytest.approx(dtw_distance(b, a), rel=1e-12, abs=1e-12)
    assert dtw_distance(a, a) == 0.0
    a2, b2 = np.asarray(a) + shift, np.asarray(b) + shift
    assert dtw_distance(a2, b2) == pytest.approx(d, rel=1e-9, abs=1e-7)   # translation
    assert dtw_distance(np.asarray(a) * scale, np.asarray(b) * scale) == pytest.approx(
        scale * d, rel=1e-9, abs=1e-9)                                     # homogeneity
    dist, path = dtw_path(a, b)
    assert dist == pytest.approx(d, rel=1e-12, abs=1e-12)
    assert max(len(a), len(b)) <= len(path) <= len(a) + len(b) - 1
