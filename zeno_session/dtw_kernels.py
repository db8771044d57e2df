"""Compiled thesis-DTW kernels (numba); `zeno_session.dtw` imports this on its first DTW call.

Every kernel states only its recurrence ``D(i, j) = d(i, j) + min(diag, up, left)``; the point
distance (`point_dist`), the predecessor choice (`best`), the band of a row (`row_band`) and
the input check (`all_finite`) are written once and inlined. Conventions shared by all:

- ``x``, ``y`` are C-contiguous float64 arrays, both (n,) or both (n, d);
- ``lo``, ``hi`` are the Sakoe–Chiba band of the rows against the columns (see
  `zeno_session.dtw.band`), or two empty arrays for no window;
- a kernel that is given an empty or non-finite series returns NaN as its distance (finite
  input never yields NaN: only |a-b|, sqrt, + and min are used), and the caller raises.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba.extending import overload

_INF = np.inf
_ONE = np.uint64(1)


# -- the shared pieces, inlined into every kernel ---------------------------------------------
def _scalar_dist(x, i, y, j):
    """|x_i - y_j| of two 1-D series."""
    return abs(x[i] - y[j])


def _vector_dist(x, i, y, j):
    """The Euclidean distance of rows x_i and y_j of two (n, d) series."""
    if x.shape[1] == 1:  # a 1-D series passed as (n, 1): no square root needed
        return abs(x[i, 0] - y[j, 0])
    s = 0.0
    for c in range(x.shape[1]):
        t = x[i, c] - y[j, c]
        s += t * t
    return np.sqrt(s)


def point_dist(x, i, y, j):
    """d(x_i, y_j): |x_i - y_j| for scalars, the Euclidean distance for d-vectors.

    This Python body runs only with NUMBA_DISABLE_JIT=1 (mutation testing); compiled kernels
    get the overload below, which picks the same piece by the array type at compile time.
    """
    return _scalar_dist(x, i, y, j) if x.ndim == 1 else _vector_dist(x, i, y, j)


@overload(point_dist, inline="always")
def _point_dist_impl(x, i, y, j):
    return _scalar_dist if x.ndim == 1 else _vector_dist


@njit(inline="always")
def best(diag, up, left):
    """(min, step code) of the three predecessors; ties prefer the diagonal (0), then up (1)."""
    mm = diag
    st = 0
    st = 1 if up < mm else st  # selects, not branches: the min is unpredictable
    mm = up if up < mm else mm
    st = 2 if left < mm else st
    mm = left if left < mm else mm
    return mm, st


@njit(inline="always")
def row_band(lo, hi, i, n, m):
    """(first, last) column of row i and the last column of row i+1 (no window: whole rows)."""
    if lo.shape[0] == 0:
        return 0, m - 1, m - 1
    return lo[i], hi[i], hi[i + 1] if i + 1 < n else hi[i]


@njit(inline="always")
def all_finite(x):
    """True unless x holds NaN or inf (x - x is 0 exactly for every finite x)."""
    flat = x.reshape(x.size)
    ok = True
    for t in range(flat.shape[0]):
        ok &= flat[t] - flat[t] == 0.0
    return ok


# -- kernels ------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def distance(x, y, lo, hi):
    """Thesis DTW distance by anti-diagonals; lo/hi: the band of the shorter against the longer.

    The cells of diagonal k = i + j depend only on diagonals k-1 and k-2, so the inner loop
    runs without a dependency chain and is vectorised (SIMD). Three diagonals of the shorter
    series (+ 2) are kept: memory O(min(n, m)). Cell (i, k - i) lives at index i + 1 of its
    diagonal; index a (below the first row on the diagonal) and b + 2 (above the last) are
    set to inf each time, which is all a later diagonal reads outside the cells written,
    because each end of the row interval [a, b] moves by 0 or 1 per diagonal (the band's
    first and last columns are non-decreasing). The inner loop's indices are unsigned, so
    numba emits no negative-index wraparound (which stops the vectoriser).
    """
    if x.shape[0] == 0 or y.shape[0] == 0 or not (all_finite(x) and all_finite(y)):
        return np.nan
    if x.shape[0] > y.shape[0]:
        x, y = y, x
    n = x.shape[0]
    m = y.shape[0]
    buf = np.full((3, n + 2), _INF)
    d2, d1, cur = buf[0], buf[1], buf[2]
    d2[0] = 0.0  # the virtual D(-1, -1) = 0 starts the recurrence at (0, 0)
    a = 0  # first row on diagonal k: the smallest i with i + last(i) >= k
    b = -1  # last row on diagonal k: the largest i with i + first(i) <= k
    for k in range(n + m - 1):
        while b + 1 < n and b + 1 + row_band(lo, hi, b + 1, n, m)[0] <= k:
            b += 1
        while a < n and a + row_band(lo, hi, a, n, m)[1] < k:
            a += 1
        cur[a] = _INF
        cur[b + 2] = _INF
        ua = np.uint64(a)
        uj = np.uint64(k - a)  # column of the first cell; the others are uj - t >= 0
        for t in range(np.uint64(0), np.uint64(max(b - a + 1, 0))):
            i = ua + t
            mm = best(d2[i], d1[i], d1[i + _ONE])[0]
            cur[i + _ONE] = point_dist(x, i, y, uj - t) + mm
        if k == 0:
            d2[0] = _INF
        d2, d1, cur = d1, cur, d2
    return d1[n]


@njit(cache=True, nogil=True)
def path(x, y, lo, hi):
    """(distance, path (L, 2) int64 from (0, 0) to (n-1, m-1)); lo/hi: band of x against y.

    Row by row, keeping two rows of len(y) + 1 and each cell's `best` step code in an (n, m)
    uint8 matrix (no n×m float64), then a backtrack along the stored steps.
    """
    n = x.shape[0]
    m = y.shape[0]
    if n == 0 or m == 0 or not (all_finite(x) and all_finite(y)):
        return np.nan, np.empty((0, 2), dtype=np.int64)
    step = np.empty((n, m), dtype=np.uint8)
    prev = np.full(m + 1, _INF)
    cur = np.full(m + 1, _INF)
    prev[0] = 0.0
    for i in range(n):
        first, last, last_next = row_band(lo, hi, i, n, m)
        cur[first] = _INF
        left = _INF
        for j in range(first, last + 1):
            mm, step[i, j] = best(prev[j], prev[j + 1], left)
            left = point_dist(x, i, y, j) + mm
            cur[j + 1] = left
        cur[last + 2:last_next + 2] = _INF  # read as "up" by the next row: outside this one
        prev[0] = _INF
        prev, cur = cur, prev
    out = np.empty((n + m - 1, 2), dtype=np.int64)
    i = n - 1
    j = m - 1
    k = 0
    out[0, 0] = i
    out[0, 1] = j
    while i > 0 or j > 0:
        st = 1 if j == 0 else (2 if i == 0 else step[i, j])
        if st != 2:
            i -= 1
        if st != 1:
            j -= 1
        k += 1
        out[k, 0] = i
        out[k, 1] = j
    return prev[m], out[: k + 1][::-1].copy()


@njit(cache=True, nogil=True)
def cost(x, y, lo, hi):
    """(distance, the accumulated cost matrix D (n, m)); cells outside the band are inf."""
    n = x.shape[0]
    m = y.shape[0]
    out = np.full((n, m), _INF)
    if n == 0 or m == 0 or not (all_finite(x) and all_finite(y)):
        return np.nan, out
    for i in range(n):
        first, last, _ = row_band(lo, hi, i, n, m)
        for j in range(first, last + 1):
            diag = (0.0 if i == 0 else _INF) if j == 0 else (out[i - 1, j - 1] if i else _INF)
            up = out[i - 1, j] if i else _INF
            left = out[i, j - 1] if j else _INF
            out[i, j] = point_dist(x, i, y, j) + best(diag, up, left)[0]
    return out[n - 1, m - 1], out


@njit(cache=True, nogil=True, parallel=True)
def batch(xa, ya, lo, hi, out):
    """out[p] = distance(xa[p], ya[p]) for every pair p, the pairs spread over the threads."""
    for p in prange(xa.shape[0]):
        out[p] = distance(xa[p], ya[p], lo, hi)
