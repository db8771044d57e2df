"""Skeleton clean-up before angles (SPEC §2): gap filling, uniform resampling, smoothing.

Each step is explicit and recorded in `meta["preprocess"]`; long gaps (tracking lost for
more than `max_gap_s`, or no frames at all for that long) stay NaN and are listed in
`meta["long_gaps"]`. With ``rate_hz=None`` and ``smooth="none"`` the frames are the raw ones
(only short NaN gaps are filled; ``max_gap_s=0`` disables that too).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton

SMOOTHERS: tuple[str, ...] = ("none", "savgol", "one-euro")
#: Savitzky–Golay: window ≈ 0.2 s (odd number of samples, at least 5), quadratic fit
SAVGOL_WINDOW_S = 0.2
SAVGOL_ORDER = 2
#: One-Euro filter (Casiez et al. 2012) for positions in metres: cut-off in Hz, beta in s/m
ONE_EURO = {"min_cutoff_hz": 1.0, "beta": 0.5, "d_cutoff_hz": 1.0}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where the 1-D boolean `mask` is True."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def bridge_limit_s(t: np.ndarray, max_gap_s: float) -> float:
    """Longest step between two frames that still counts as consecutive (not a gap).

    `max_gap_s`, but never less than 1.5 × the median frame step: an ordinary step between
    neighbouring frames is not a gap even with ``max_gap_s=0`` (which only turns off the
    filling of tracking loss), while one dropped frame (2 steps) is.
    """
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return max(max_gap_s, 1.5 * step) + 1e-9


def trim_untracked(sk: Skeleton) -> tuple[Skeleton, tuple[int, int]]:
    """Drop leading/trailing frames where none of the required joints is tracked."""
    idx = [sk.joints.index(j) for j in REQUIRED_JOINTS if j in sk.joints]
    any_tracked = ~np.isnan(sk.positions[:, idx, 0]).all(axis=1)
    if not any_tracked.any():
        return sk, (0, 0)
    first = int(np.argmax(any_tracked))
    last = len(sk) - int(np.argmax(any_tracked[::-1]))
    if first == 0 and last == len(sk):
        return sk, (0, 0)
    sl = slice(first, last)
    return (Skeleton(sk.time_s[sl], sk.joints, sk.positions[sl], sk.confidence[sl], dict(sk.meta)),
            (first, len(sk) - last))


def fill_gaps(sk: Skeleton, max_gap_s: float = 0.3) -> tuple[Skeleton, list[dict[str, Any]], int]:
    """Linearly interpolate NaN runs of each joint spanning ≤ `max_gap_s`; report longer ones.

    A run's span is the time from the last tracked sample before it to the first after it.
    Runs at the start or end are never filled (nothing to interpolate from). Filled samples
    get confidence 0 (a position that was not measured). Returns (skeleton, long gaps, count).
    """
    t = sk.time_s
    pos = sk.positions.copy()
    conf = sk.confidence.copy()
    long_gaps: dict[tuple[float, float], list[str]] = {}
    filled = 0
    for j, name in enumerate(sk.joints):
        missing = np.isnan(pos[:, j, 0]) | np.isnan(pos[:, j]).any(axis=1)
        if not missing.any():
            continue
        for a, b in _runs(missing):
            if a == 0 or b == len(t):
                start = t[a - 1] if a > 0 else t[0]
                end = t[b] if b < len(t) else t[-1]
                if a == 0 and b == len(t):
                    continue  # joint never tracked: not a gap, just absent
                long_gaps.setdefault((float(start), float(end)), []).append(name)
                continue
            span = t[b] - t[a - 1]
            if span <= max_gap_s + 1e-9:
                w = ((t[a:b] - t[a - 1]) / span)[:, None]
                pos[a:b, j] = pos[a - 1, j] * (1 - w) + pos[b, j] * w
                conf[a:b, j] = 0.0
                filled += b - a
            else:
                long_gaps.setdefault((float(t[a - 1]), float(t[b])), []).append(name)
    # stretches with no frames at all (e.g. UTKinect losing the person) longer than max_gap_s
    dt = np.diff(t)
    for i in np.flatnonzero(dt > bridge_limit_s(t, max_gap_s)):
        long_gaps.setdefault((float(t[i]), float(t[i + 1])), []).append("*no frames*")
    report = [{"start_s": round(a, 6), "end_s": round(b, 6), "duration_s": round(b - a, 6),
               "joints": sorted(set(names))} for (a, b), names in sorted(long_gaps.items())]
    return Skeleton(t, sk.joints, pos, conf, dict(sk.meta)), report, filled


def resample(sk: Skeleton, rate_hz: float, max_gap_s: float = 0.3) -> Skeleton:
    """Uniform samples at `rate_hz` from the first to the last frame by linear interpolation.

    A new sample is NaN when a neighbouring original sample is NaN or the two neighbours are
    further apart than `bridge_limit_s` (`max_gap_s`, at least 1.5 frame steps: frames
    missing in between), so resampling never invents data.
    Confidence is the smaller of the two neighbours'.
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"rate must be a positive number of Hz, not {rate_hz}")
    t = sk.time_s
    if len(t) < 2:
        return sk
    # a last frame up to 1/1000 of a sample short of the grid still counts (times read back
    # from a CSV are rounded to µs); it is then used as is, never extrapolated
    n = math.floor((t[-1] - t[0]) * rate_hz + 1e-3) + 1
    t_new = t[0] + np.arange(n) / rate_hz
    t_at = np.minimum(t_new, t[-1])
    i = np.clip(np.searchsorted(t, t_at, side="right") - 1, 0, len(t) - 2)
    w = (t_at - t[i]) / (t[i + 1] - t[i])
    # within 1/1000 of a step of a frame = that frame (CSV times are rounded to µs), so a
    # NaN neighbour on the other side cannot spoil a sample that sits on a tracked frame
    exact0 = np.isclose(w, 0.0, rtol=0.0, atol=1e-3)
    exact1 = np.isclose(w, 1.0, rtol=0.0, atol=1e-3)
    w = np.where(exact0, 0.0, np.where(exact1, 1.0, w))
    p0, p1 = sk.positions[i], sk.positions[i + 1]
    wb = w[:, None, None]
    with np.errstate(invalid="ignore"):
        pos = p0 * (1 - wb) + p1 * wb
    pos[exact0] = p0[exact0]
    pos[exact1] = p1[exact1]
    conf = np.minimum(sk.confidence[i], sk.confidence[i + 1])
    conf[exact0] = sk.confidence[i][exact0]
    conf[exact1] = sk.confidence[i + 1][exact1]
    wide = (t[i + 1] - t[i] > bridge_limit_s(t, max_gap_s)) & ~exact0 & ~exact1
    pos[wide] = np.nan
    bad = np.isnan(pos).any(axis=2)
    pos[bad] = np.nan
    conf[bad] = 0.0
    return Skeleton(t_new, sk.joints, pos, conf, dict(sk.meta))


def savgol_smooth(sk: Skeleton, window_s: float = SAVGOL_WINDOW_S,
                  order: int = SAVGOL_ORDER) -> tuple[Skeleton, dict[str, Any]]:
    """Savitzky–Golay smoothing of each joint over each tracked stretch (NaN breaks a stretch).

    Assumes (near-)uniform sampling; stretches shorter than the window are left as they are.
    """
    from scipy.signal import savgol_filter

    dt = float(np.median(np.diff(sk.time_s))) if len(sk) > 1 else 1.0
    win = max(order + 3, round(window_s / dt))
    win += 1 - win % 2
    pos = sk.positions.copy()
    for j in range(len(sk.joints)):
        ok = ~np.isnan(pos[:, j]).any(axis=1)
        for a, b in _runs(ok):
            if b - a >= win:
                pos[a:b, j] = savgol_filter(pos[a:b, j], win, order, axis=0, mode="interp")
    params = {"method": "savgol", "window_samples": win, "window_s": round(win * dt, 6),
              "polyorder": order}
    return Skeleton(sk.time_s, sk.joints, pos, sk.confidence, dict(sk.meta)), params


def one_euro_smooth(sk: Skeleton, min_cutoff_hz: float = ONE_EURO["min_cutoff_hz"],
                    beta: float = ONE_EURO["beta"],
                    d_cutoff_hz: float = ONE_EURO["d_cutoff_hz"]
                    ) -> tuple[Skeleton, dict[str, Any]]:
    """One-Euro filter (Casiez, Roussel, Vogel, CHI 2012) on every coordinate, causal.

    The cut-off rises with speed: `min_cutoff_hz + beta·|velocity|`. A NaN sample restarts
    the filter for that joint.
    """
    t = sk.time_s
    x = sk.positions
    out = np.full_like(x, np.nan)
    prev = np.full(x.shape[1:], np.nan)
    dprev = np.zeros(x.shape[1:])

    def alpha(cut: np.ndarray | float, dt: float) -> np.ndarray:
        tau = 1.0 / (2 * np.pi * np.asarray(cut))
        return 1.0 / (1.0 + tau / dt)

    for k in range(len(t)):
        xk = x[k]
        if k == 0:
            out[k] = prev = xk.copy()
            dprev = np.zeros_like(xk)
            continue
        dt = t[k] - t[k - 1]
        restart = np.isnan(prev)
        dx = np.where(restart, 0.0, (xk - prev) / dt)
        ad = alpha(d_cutoff_hz, dt)
        dhat = ad * dx + (1 - ad) * np.where(restart, 0.0, dprev)
        a = alpha(min_cutoff_hz + beta * np.abs(dhat), dt)
        xhat = np.where(restart, xk, a * xk + (1 - a) * prev)
        xhat = np.where(np.isnan(xk), np.nan, xhat)
        out[k] = xhat
        prev, dprev = xhat, np.where(np.isnan(xk), 0.0, dhat)
    params = {"method": "one-euro", "min_cutoff_hz": min_cutoff_hz, "beta": beta,
              "d_cutoff_hz": d_cutoff_hz}
    return Skeleton(t, sk.joints, out, sk.confidence, dict(sk.meta)), params


def preprocess(sk: Skeleton, *, rate_hz: float | None = 30.0, max_gap_s: float = 0.3,
               smooth: str = "none") -> Skeleton:
    """Trim untracked ends, fill gaps ≤ `max_gap_s`, resample to `rate_hz` (None = native
    frames), then smooth ("none", "savgol", "one-euro"). Everything done is in the meta."""
    if smooth not in SMOOTHERS:
        raise ValueError(f"smooth must be one of {', '.join(SMOOTHERS)}, not {smooth!r}")
    if not (max_gap_s >= 0 and math.isfinite(max_gap_s)):
        raise ValueError(f"max_gap_s must be a finite number ≥ 0, not {max_gap_s}")
    frames_in = len(sk)
    sk, trimmed = trim_untracked(sk)
    sk, long_gaps, filled = fill_gaps(sk, max_gap_s)
    if rate_hz is not None:
        sk = resample(sk, rate_hz, max_gap_s)
    smooth_params: dict[str, Any] = {"method": "none"}
    if smooth == "savgol":
        sk, smooth_params = savgol_smooth(sk)
    elif smooth == "one-euro":
        sk, smooth_params = one_euro_smooth(sk)
    record = {"frames_in": frames_in, "frames_out": len(sk),
              "trimmed_untracked_frames": {"start": trimmed[0], "end": trimmed[1]},
              "max_gap_s": max_gap_s, "filled_samples": filled,
              "rate_hz": "native" if rate_hz is None else float(rate_hz),
              "smooth": smooth_params}
    return sk.with_meta(preprocess=record, long_gaps=long_gaps)
