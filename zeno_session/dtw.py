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

The numba kernels live in `zeno_session.dtw_kernels`, imported (and loaded from numba's
cache, or compiled) on the first DTW call, so importing this module is cheap. Non-finite
input (NaN, inf) raises ValueError: missing samples must be dropped or filled before DTW
(`zeno_session.score` does so), never scored silently. The kernels detect it themselves (one
vectorised read of the input inside the compiled call), not numpy passes before the call.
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

_F8 = np.dtype(np.float64)
_NO_BAND = np.empty(0, dtype=np.int64)
#: `zeno_session.dtw_kernels` once imported (it imports numba, so only on the first DTW call)
_K: Any = None
#: numba's fallback "workqueue" threading layer must not be entered by two threads at once
_PARALLEL_LOCK = threading.Lock()


def _kernels() -> Any:
    """The compiled kernels module (imports numba and loads or compiles on first use)."""
    global _K
    if _K is None:
        from zeno_session import dtw_kernels

        _K = dtw_kernels
    return _K


# -- input checks and the window band ---------------------------------------------------------
def _points(x: Any, name: str) -> np.ndarray:
    """A float64 (n,) or (n, d) non-empty array, C-contiguous, aligned and writeable, else
    ValueError. (Read-only input, e.g. pandas' `to_numpy()`, is copied: a read-only array is
    another numba type, which would compile the kernels once more.)

    Finiteness is checked by the kernels; `_non_finite` makes the error they lead to.
    """
    arr = _carray(x)
    if arr.ndim not in (1, 2):
        raise ValueError(f"{name} must be 1-D (n,) or 2-D (n, d), not {arr.ndim}-D")
    if arr.shape[0] == 0 or (arr.ndim == 2 and arr.shape[1] == 0):
        raise ValueError(f"{name} is empty")
    return arr


def _carray(x: Any) -> np.ndarray:
    """x as float64, copied unless already C-contiguous, aligned and writeable."""
    arr = np.asarray(x, dtype=np.float64)
    return arr if arr.flags.carray else np.array(arr, dtype=np.float64, order="C")


def _pair(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    """Both series as `_points` of one dimension; (n, 1) columns become 1-D (the fast kernel)."""
    x = _points(a, "a")
    y = _points(b, "b")
    if x.ndim == 2 and x.shape[1] == 1 and (y.ndim == 1 or y.shape[1] == 1):
        x = x[:, 0]
    if y.ndim == 2 and y.shape[1] == 1 and x.ndim == 1:
        y = y[:, 0]
    if x.ndim != y.ndim or (x.ndim == 2 and x.shape[1] != y.shape[1]):
        raise ValueError(f"a and b must have points of the same dimension: {x.shape} vs {y.shape}")
    return x, y


def _non_finite(*named: tuple[np.ndarray, str]) -> ValueError:
    """The error for a kernel's NaN (its refusal of non-finite input), naming the series."""
    for arr, name in named:
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        if bad:
            return ValueError(f"{name} has {bad} non-finite value(s) (NaN/inf); drop or fill "
                              "missing samples before DTW")
    return ValueError("DTW kernel refused finite input")  # pragma: no cover - a kernel bug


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


def _bounds(n: int, m: int, window: int | None) -> tuple[np.ndarray, np.ndarray]:
    """`band` of n rows against m columns, with no window as two empty arrays (the kernels')."""
    b = band(n, m, window)
    return (_NO_BAND, _NO_BAND) if b is None else b


# -- public surface -------------------------------------------------------------------------
def dtw_distance(a: Any, b: Any, window: int | None = None) -> float:
    """Thesis DTW distance D(n, m) (eq. 7–8) of two series of scalars or d-vectors.

    Distance only: keeps three anti-diagonals of the shorter series (O(min(n, m)) memory).
    Two 1-D float64 arrays (C-contiguous, aligned, writeable) without a window go straight
    to the kernel after a few O(1) checks; anything else is converted and checked first.
    """
    if (window is None and type(a) is np.ndarray and type(b) is np.ndarray
            and a.dtype is _F8 and b.dtype is _F8 and a.ndim == 1 and b.ndim == 1
            and a.flags.carray and b.flags.carray):
        d = (_K or _kernels()).distance(a, b, _NO_BAND, _NO_BAND)
        if d == d:
            return d
        # NaN: empty or non-finite input; the checked path below raises the precise error
    x, y = _pair(a, b)
    window = check_window(window)
    lo, hi = _bounds(min(x.shape[0], y.shape[0]), max(x.shape[0], y.shape[0]), window)
    d = _kernels().distance(x, y, lo, hi)
    if d != d:
        raise _non_finite((x, "a"), (y, "b"))
    return float(d)


def _by_rows(kernel: str, a: Any, b: Any, window: int | None) -> tuple[float, np.ndarray]:
    """(distance, result) of the row kernel `kernel` ("cost" or "path") on (n, d) views."""
    x, y = _pair(a, b)
    lo, hi = _bounds(x.shape[0], y.shape[0], check_window(window))
    fn = getattr(_kernels(), kernel)
    d, out = fn(x.reshape(x.shape[0], -1), y.reshape(y.shape[0], -1), lo, hi)
    if d != d:
        raise _non_finite((x, "a"), (y, "b"))
    return float(d), out


def dtw_cost_matrix(a: Any, b: Any, window: int | None = None) -> np.ndarray:
    """The accumulated cost matrix D (n, m) of eq. (7); cells outside the window are inf."""
    return _by_rows("cost", a, b, window)[1]


def dtw_path(a: Any, b: Any, window: int | None = None) -> tuple[float, np.ndarray]:
    """Thesis DTW distance and the optimal warping path as an (L, 2) int array of (i, j).

    The path runs from (0, 0) to (n-1, m-1) with steps (1,1), (1,0), (0,1); among equally
    cheap predecessors the backtrack prefers the diagonal, then (i-1, j). Memory: one n×m
    uint8 matrix of chosen steps plus two rows (no n×m float64 matrix).
    """
    return _by_rows("path", a, b, window)


def dtw_normalized_distance(a: Any, b: Any, window: int | None = None) -> float:
    """Path-length-normalised cost: D(n, m) / L, L the number of cells on the `dtw_path`."""
    dist, path = dtw_path(a, b, window)
    return dist / path.shape[0]


def dtw_batch(A: Any, B: Any, window: int | None = None) -> np.ndarray:
    """Thesis DTW of row k of A against row k of B for every k, on all available cores.

    A is (N, n) or (N, n, d), B is (N, m) or (N, m, d); returns an (N,) float64 array equal to
    ``[dtw_distance(A[k], B[k], window) for k in range(N)]`` (the same kernel, pairs spread
    over numba's threads).
    """
    xa = _carray(A)
    ya = _carray(B)
    if xa.ndim not in (2, 3) or ya.ndim != xa.ndim:
        raise ValueError(f"A and B must both be (N, n) or (N, n, d) arrays, not {xa.shape} and "
                         f"{ya.shape}")
    if xa.shape[0] != ya.shape[0]:
        raise ValueError(f"A and B need the same number of rows: {xa.shape[0]} vs {ya.shape[0]}")
    if xa.ndim == 3 and xa.shape[2] != ya.shape[2]:
        raise ValueError(f"point dimension differs: {xa.shape[2]} vs {ya.shape[2]}")
    if xa.shape[1] == 0 or ya.shape[1] == 0 or (xa.ndim == 3 and xa.shape[2] == 0):
        raise ValueError("A and B series must not be empty")
    if xa.ndim == 3 and xa.shape[2] == 1:
        xa, ya = xa[:, :, 0], ya[:, :, 0]  # still C-contiguous: the univariate kernel
    window = check_window(window)
    out = np.empty(xa.shape[0])
    if xa.shape[0] == 0:
        return out
    n, m = xa.shape[1], ya.shape[1]
    lo, hi = _bounds(min(n, m), max(n, m), window)
    kernel = _kernels().batch
    with _PARALLEL_LOCK:
        kernel(xa, ya, lo, hi, out)
    bad = np.flatnonzero(np.isnan(out))
    if bad.size:
        k = int(bad[0])
        err = _non_finite((xa[k], "A"), (ya[k], "B"))
        raise ValueError(f"row {k}: {err}")
    return out


def cores() -> int:
    """Cores this process may use (what `dtw_batch` runs on)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
