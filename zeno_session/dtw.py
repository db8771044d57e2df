"""Thesis DTW (eq. 7–8): distance, cost matrix, warping path, normalised cost and batches.

Definition (exact, no variants): for series a (n points) and b (m points), points being
scalars or d-vectors,

    D(i, j) = d(a_i, b_j) + min(D(i-1, j-1), D(i-1, j), D(i, j-1)),   D(0, 0) = d(a_0, b_0)

with ``d`` the Euclidean distance of the points (``|a_i - b_j|`` for scalars). The distance is
``D(n-1, m-1)``: the plain sum of point distances along the optimal path (no square root of a
sum of squares, no doubled diagonal steps, no division by length). This equals dtw-python's
``step_pattern=symmetric1`` and dtaidistance's ``inner_dist="euclidean"``.

Every function shares the arguments ``(a, b, window=None)`` (aeon's uniform surface):
`dtw_distance`, `dtw_cost_matrix`, `dtw_path`, `dtw_normalized_distance`, `dtw_batch`.

Sakoe–Chiba window ``w`` (an int >= 0, in samples): let s be the shorter series (length p)
and l the longer (length q). Cell (i, j) (i indexes s, j indexes l) is allowed when
``|j - i*(q-1)/(p-1)| <= w`` — a band of half-width w around the straight line joining the
two corners (for equal lengths the classic ``|i - j| <= w``). If w is so small for unequal
lengths that consecutive rows of the band would not touch, row i's band is extended to
reach column ``lo(i+1) - 1`` so a path always exists. The band does not depend on which of a
and b is passed first. ``window=None`` means no constraint. See `band`.

Numba kernels are compiled on first use (``cache=True``), so importing this module is cheap.
Non-finite input (NaN, inf) raises ValueError: missing samples must be dropped or filled
before DTW (`zeno_session.score` does so), never scored silently.
"""

from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

__all__ = [
    "band",
    "check_window",
    "cores",
    "dtw_batch",
    "dtw_cost_matrix",
    "dtw_distance",
    "dtw_normalized_distance",
    "dtw_path",
]

#: pairs computed side by side in one batch block (their independent recurrences fill the
#: SIMD lanes and hide the add/min latency of a single recurrence)
_BLOCK = 8

_prange = range  # replaced by numba.prange before the parallel kernels are compiled
_JIT: dict[str, Any] = {}
#: numba's fallback "workqueue" threading layer must not be entered by two threads at once
_PARALLEL_LOCK = threading.Lock()


# -- kernels (plain Python here; compiled by numba on first use) ------------------------------
def _k_dist_1d(x, y, lo, hi):  # pragma: no cover - runs compiled
    """Two-row thesis DTW, x outer (rows), y inner; lo/hi inner bounds per row (or empty)."""
    nx = x.shape[0]
    ny = y.shape[0]
    inf = np.inf
    prev = np.full(ny + 1, inf)
    cur = np.full(ny + 1, inf)
    prev[0] = 0.0
    full = lo.shape[0] == 0
    for k in range(nx):
        if full:
            lk = 0
            hk = ny - 1
        else:
            lk = lo[k]
            hk = hi[k]
        xk = x[k]
        cur[lk] = inf
        left = inf
        for j in range(lk, hk + 1):
            u = prev[j]
            v = prev[j + 1]
            mm = u if u < v else v
            if left < mm:
                mm = left
            left = abs(xk - y[j]) + mm
            cur[j + 1] = left
        if not full and k + 1 < nx:
            for j in range(hk + 2, hi[k + 1] + 2):
                cur[j] = inf
        prev[0] = inf
        prev, cur = cur, prev
    return prev[ny]


def _k_dist_nd(x, y, lo, hi):  # pragma: no cover - runs compiled
    """As `_k_dist_1d` for (n, d) points with the Euclidean point distance."""
    nx = x.shape[0]
    ny = y.shape[0]
    nd = x.shape[1]
    inf = np.inf
    prev = np.full(ny + 1, inf)
    cur = np.full(ny + 1, inf)
    prev[0] = 0.0
    full = lo.shape[0] == 0
    for k in range(nx):
        if full:
            lk = 0
            hk = ny - 1
        else:
            lk = lo[k]
            hk = hi[k]
        cur[lk] = inf
        left = inf
        for j in range(lk, hk + 1):
            s = 0.0
            for c in range(nd):
                t = x[k, c] - y[j, c]
                s += t * t
            u = prev[j]
            v = prev[j + 1]
            mm = u if u < v else v
            if left < mm:
                mm = left
            left = np.sqrt(s) + mm
            cur[j + 1] = left
        if not full and k + 1 < nx:
            for j in range(hk + 2, hi[k + 1] + 2):
                cur[j] = inf
        prev[0] = inf
        prev, cur = cur, prev
    return prev[ny]


def _k_cost(x, y, lo, hi):  # pragma: no cover - runs compiled
    """The full accumulated cost matrix D (n, m); cells outside the band are inf."""
    n = x.shape[0]
    m = y.shape[0]
    nd = x.shape[1]
    inf = np.inf
    full = lo.shape[0] == 0
    out = np.empty((n, m)) if full else np.full((n, m), inf)
    for i in range(n):
        if full:
            li = 0
            hi_ = m - 1
        else:
            li = lo[i]
            hi_ = hi[i]
        left = inf
        for j in range(li, hi_ + 1):
            if nd == 1:
                dd = abs(x[i, 0] - y[j, 0])
            else:
                s = 0.0
                for c in range(nd):
                    t = x[i, c] - y[j, c]
                    s += t * t
                dd = np.sqrt(s)
            if i == 0:
                mm = 0.0 if j == 0 else left
            elif j == 0:
                mm = out[i - 1, 0]
            else:
                u = out[i - 1, j - 1]
                v = out[i - 1, j]
                mm = u if u < v else v
                if left < mm:
                    mm = left
            left = dd + mm
            out[i, j] = left
    return out


def _k_path(x, y, lo, hi):  # pragma: no cover - runs compiled
    """Two-row DTW that also stores each cell's chosen step (1 byte), then backtracks.

    Step codes: 0 diagonal, 1 from (i-1, j), 2 from (i, j-1); ties prefer the diagonal, then
    (i-1, j). Returns (distance, path (L, 2) int64 from (0, 0) to (n-1, m-1)).
    """
    n = x.shape[0]
    m = y.shape[0]
    nd = x.shape[1]
    inf = np.inf
    full = lo.shape[0] == 0
    step = np.empty((n, m), dtype=np.uint8)
    prev = np.full(m + 1, inf)
    cur = np.full(m + 1, inf)
    prev[0] = 0.0
    for i in range(n):
        if full:
            li = 0
            hi_ = m - 1
        else:
            li = lo[i]
            hi_ = hi[i]
        cur[li] = inf
        left = inf
        for j in range(li, hi_ + 1):
            if nd == 1:
                dd = abs(x[i, 0] - y[j, 0])
            else:
                s = 0.0
                for c in range(nd):
                    t = x[i, c] - y[j, c]
                    s += t * t
                dd = np.sqrt(s)
            mm = prev[j]
            up = prev[j + 1]
            st = 0
            # written as selects (no unpredictable branches); same tie rule as documented
            st = 1 if up < mm else st
            mm = up if up < mm else mm
            st = 2 if left < mm else st
            mm = left if left < mm else mm
            left = dd + mm
            cur[j + 1] = left
            step[i, j] = st
        if not full and i + 1 < n:
            for j in range(hi_ + 2, hi[i + 1] + 2):
                cur[j] = inf
        prev[0] = inf
        prev, cur = cur, prev
    path = np.empty((n + m - 1, 2), dtype=np.int64)
    i = n - 1
    j = m - 1
    k = 0
    path[0, 0] = i
    path[0, 1] = j
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            st = step[i, j]
            if st == 0:
                i -= 1
                j -= 1
            elif st == 1:
                i -= 1
            else:
                j -= 1
        k += 1
        path[k, 0] = i
        path[k, 1] = j
    return prev[m], path[: k + 1][::-1].copy()


def _k_batch_1d(xa, ya, lo, hi, out):  # pragma: no cover - runs compiled
    """Thesis DTW of xa[p] vs ya[p] for all p; pairs run _BLOCK at a time, blocks in parallel."""
    npairs = xa.shape[0]
    nx = xa.shape[1]
    ny = ya.shape[1]
    nblocks = (npairs + _BLOCK - 1) // _BLOCK
    full = lo.shape[0] == 0
    inf = np.inf
    for blk in _prange(nblocks):
        p0 = blk * _BLOCK
        xs = np.zeros((nx, _BLOCK))
        ys = np.zeros((ny, _BLOCK))
        for q in range(_BLOCK):
            if p0 + q < npairs:
                for k in range(nx):
                    xs[k, q] = xa[p0 + q, k]
                for j in range(ny):
                    ys[j, q] = ya[p0 + q, j]
        prev = np.full((ny + 1, _BLOCK), inf)
        cur = np.full((ny + 1, _BLOCK), inf)
        for q in range(_BLOCK):
            prev[0, q] = 0.0
        for k in range(nx):
            if full:
                lk = 0
                hk = ny - 1
            else:
                lk = lo[k]
                hk = hi[k]
            for q in range(_BLOCK):
                cur[lk, q] = inf
            for j in range(lk, hk + 1):
                for q in range(_BLOCK):
                    u = prev[j, q]
                    v = prev[j + 1, q]
                    w = cur[j, q]
                    mm = u if u < v else v
                    mm = w if w < mm else mm
                    cur[j + 1, q] = abs(xs[k, q] - ys[j, q]) + mm
            if not full and k + 1 < nx:
                for j in range(hk + 2, hi[k + 1] + 2):
                    for q in range(_BLOCK):
                        cur[j, q] = inf
            for q in range(_BLOCK):
                prev[0, q] = inf
            prev, cur = cur, prev
        for q in range(_BLOCK):
            if p0 + q < npairs:
                out[p0 + q] = prev[ny, q]


def _k_batch_nd(xa, ya, lo, hi, out):  # pragma: no cover - runs compiled
    """Thesis DTW of multivariate pairs xa[p] (nx, d) vs ya[p] (ny, d), pairs in parallel."""
    npairs = xa.shape[0]
    nx = xa.shape[1]
    ny = ya.shape[1]
    nd = xa.shape[2]
    full = lo.shape[0] == 0
    inf = np.inf
    for p in _prange(npairs):
        prev = np.full(ny + 1, inf)
        cur = np.full(ny + 1, inf)
        prev[0] = 0.0
        for k in range(nx):
            if full:
                lk = 0
                hk = ny - 1
            else:
                lk = lo[k]
                hk = hi[k]
            cur[lk] = inf
            left = inf
            for j in range(lk, hk + 1):
                s = 0.0
                for c in range(nd):
                    t = xa[p, k, c] - ya[p, j, c]
                    s += t * t
                u = prev[j]
                v = prev[j + 1]
                mm = u if u < v else v
                if left < mm:
                    mm = left
                left = np.sqrt(s) + mm
                cur[j + 1] = left
            if not full and k + 1 < nx:
                for j in range(hk + 2, hi[k + 1] + 2):
                    cur[j] = inf
            prev[0] = inf
            prev, cur = cur, prev
        out[p] = prev[ny]


def _kernel(name: str):
    """The compiled kernel `name` (numba is imported and the kernel compiled on first use)."""
    fn = _JIT.get(name)
    if fn is None:
        global _prange
        import numba

        _prange = numba.prange
        py = globals()[f"_k_{name}"]
        parallel = name.startswith("batch")
        fn = numba.njit(cache=True, parallel=parallel, nogil=True)(py)
        _JIT[name] = fn
    return fn


# -- input checks and the window band ---------------------------------------------------------
def _points(x: Any, name: str) -> np.ndarray:
    """A float64 C-contiguous (n,) or (n, d) array of finite points, else ValueError."""
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if arr.ndim not in (1, 2):
        raise ValueError(f"{name} must be 1-D (n,) or 2-D (n, d), not {arr.ndim}-D")
    if arr.shape[0] == 0 or (arr.ndim == 2 and arr.shape[1] == 0):
        raise ValueError(f"{name} is empty")
    if not np.isfinite(arr).all():
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} has {bad} non-finite value(s) (NaN/inf); drop or fill missing "
                         "samples before DTW")
    return arr


def _pair(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    x = _points(a, "a")
    y = _points(b, "b")
    if x.ndim == 2 and x.shape[1] == 1 and y.ndim == 1:
        x = x[:, 0]
    if y.ndim == 2 and y.shape[1] == 1 and x.ndim == 1:
        y = y[:, 0]
    if x.ndim != y.ndim or (x.ndim == 2 and x.shape[1] != y.shape[1]):
        raise ValueError(f"a and b must have points of the same dimension: {x.shape} vs {y.shape}")
    return x, y


def check_window(window: int | None) -> int | None:
    """`window` as a plain int (or None); ValueError unless None or an int >= 0."""
    if window is None:
        return None
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 0:
        raise ValueError(f"window must be None or an int >= 0 (samples), not {window!r}")
    return int(window)


def band(n: int, m: int, window: int | None) -> tuple[np.ndarray, np.ndarray] | None:
    """Sakoe–Chiba band for rows of a length-n series against a length-m one.

    Returns ``(lo, hi)`` int64 arrays of length n: row i may visit columns lo[i]..hi[i]
    (inclusive), or None when the window does not constrain anything. Exact integer
    arithmetic; the definition is in the module docstring.
    """
    window = check_window(window)
    if window is None or n == 1 or m == 1 or window >= max(n, m) - 1:
        return None
    p, q = (n, m) if n <= m else (m, n)  # p shorter (rows of the canonical band), q longer
    i = np.arange(p, dtype=np.int64)
    num_c = i * (q - 1)
    den = p - 1
    lo = np.maximum(0, -((window * den - num_c) // den))  # ceil((i(q-1) - w(p-1)) / (p-1))
    hi = np.minimum(q - 1, (num_c + window * den) // den)
    hi[:-1] = np.maximum(hi[:-1], lo[1:] - 1)  # keep consecutive rows connected
    if n <= m:
        return lo.astype(np.int64), hi.astype(np.int64)
    # transpose: for column j of the canonical band the allowed rows form an interval
    j = np.arange(q, dtype=np.int64)
    tlo = np.searchsorted(hi, j, side="left").astype(np.int64)
    thi = (np.searchsorted(lo, j, side="right") - 1).astype(np.int64)
    return tlo, thi


_NO_BAND = np.empty(0, dtype=np.int64)


def _bounds(nx: int, ny: int, window: int | None) -> tuple[np.ndarray, np.ndarray]:
    b = band(nx, ny, window)
    return (_NO_BAND, _NO_BAND) if b is None else b


# -- public surface -------------------------------------------------------------------------
def dtw_distance(a: Any, b: Any, window: int | None = None) -> float:
    """Thesis DTW distance D(n, m) (eq. 7–8) of two series of scalars or d-vectors.

    Distance only: keeps two rows of length min(n, m) + 1 (O(min(n, m)) memory).
    """
    x, y = _pair(a, b)
    window = check_window(window)
    if x.shape[0] < y.shape[0]:  # inner loop over the shorter series keeps the rows short
        x, y = y, x
    lo, hi = _bounds(x.shape[0], y.shape[0], window)
    if x.ndim == 1:
        return float(_kernel("dist_1d")(x, y, lo, hi))
    return float(_kernel("dist_nd")(x, y, lo, hi))


def dtw_cost_matrix(a: Any, b: Any, window: int | None = None) -> np.ndarray:
    """The accumulated cost matrix D (n, m) of eq. (7); cells outside the window are inf."""
    x, y = _pair(a, b)
    window = check_window(window)
    lo, hi = _bounds(x.shape[0], y.shape[0], window)
    x2 = x.reshape(x.shape[0], -1)
    y2 = y.reshape(y.shape[0], -1)
    return _kernel("cost")(x2, y2, lo, hi)


def dtw_path(a: Any, b: Any, window: int | None = None) -> tuple[float, np.ndarray]:
    """Thesis DTW distance and the optimal warping path as an (L, 2) int array of (i, j).

    The path runs from (0, 0) to (n-1, m-1) with steps (1,1), (1,0), (0,1); among equally
    cheap predecessors the backtrack prefers the diagonal, then (i-1, j). Memory: one n×m
    uint8 matrix of chosen steps plus two rows (no n×m float64 matrix).
    """
    x, y = _pair(a, b)
    window = check_window(window)
    lo, hi = _bounds(x.shape[0], y.shape[0], window)
    dist, path = _kernel("path")(x.reshape(x.shape[0], -1), y.reshape(y.shape[0], -1), lo, hi)
    return float(dist), path


def dtw_normalized_distance(a: Any, b: Any, window: int | None = None) -> float:
    """Path-length-normalised cost: D(n, m) / L, L the number of cells on the `dtw_path`."""
    dist, path = dtw_path(a, b, window)
    return dist / path.shape[0]


def dtw_batch(A: Any, B: Any, window: int | None = None) -> np.ndarray:
    """Thesis DTW of row k of A against row k of B for every k, on all available cores.

    A is (N, n) or (N, n, d), B is (N, m) or (N, m, d); returns an (N,) float64 array equal to
    ``[dtw_distance(A[k], B[k], window) for k in range(N)]``. Univariate pairs run eight at
    a time in SIMD lanes.
    """
    xa = np.ascontiguousarray(A, dtype=np.float64)
    ya = np.ascontiguousarray(B, dtype=np.float64)
    if xa.ndim not in (2, 3) or ya.ndim != xa.ndim:
        raise ValueError(f"A and B must both be (N, n) or (N, n, d) arrays, not {xa.shape} and "
                         f"{ya.shape}")
    if xa.shape[0] != ya.shape[0]:
        raise ValueError(f"A and B need the same number of rows: {xa.shape[0]} vs {ya.shape[0]}")
    if xa.ndim == 3 and xa.shape[2] != ya.shape[2]:
        raise ValueError(f"point dimension differs: {xa.shape[2]} vs {ya.shape[2]}")
    if xa.shape[1] == 0 or ya.shape[1] == 0:
        raise ValueError("A and B series must not be empty")
    for arr, name in ((xa, "A"), (ya, "B")):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} has non-finite value(s) (NaN/inf); drop or fill missing "
                             "samples before DTW")
    window = check_window(window)
    out = np.empty(xa.shape[0])
    if xa.shape[0] == 0:
        return out
    if xa.shape[1] < ya.shape[1]:
        xa, ya = ya, xa
    lo, hi = _bounds(xa.shape[1], ya.shape[1], window)
    kernel = _kernel("batch_1d" if xa.ndim == 2 else "batch_nd")
    with _PARALLEL_LOCK:
        kernel(xa, ya, lo, hi, out)
    return out


def cores() -> int:
    """Cores this process may use (what `dtw_batch` runs on)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
