"""`AngleTrajectory`: arm joint angles over time, and the SPEC §3 angle CSV.

Times are seconds (strictly increasing), values degrees, NaN allowed for tracking loss.
Columns are named `<arm>_<joint>` with arm in right/left and joint in alpha/beta/gamma/theta;
a trajectory carries one or both arms (each arm's four columns together). Free-form metadata
(source, smoothing, resampling, flags) travels in `meta` and is written to a sidecar
`<name>.meta.json` beside the CSV, so the CSV itself keeps the exact SPEC header.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zeno_session.atomic import atomic_write_json, atomic_write_text
from zeno_session.errors import InputError
from zeno_session.inputfile import decode_input_text, read_input_bytes

JOINTS: tuple[str, ...] = ("alpha", "beta", "gamma", "theta")
#: the joints' plain names (thesis Fig. 3.15), for titles a therapist reads
JOINT_PLAIN_NAMES: dict[str, str] = {"alpha": "shoulder flexion", "beta": "shoulder abduction",
                                     "gamma": "upper-arm rotation", "theta": "elbow flexion"}
ARMS: tuple[str, ...] = ("right", "left")
COLUMNS: tuple[str, ...] = tuple(f"{arm}_{j}" for arm in ARMS for j in JOINTS)
TIME_COLUMN = "time_s"
#: an angle CSV value beyond this many degrees (~280 turns, even unwrapped) is not an angle
MAX_ABS_DEG = 1e5


def arm_columns(arm: str) -> tuple[str, ...]:
    """The four column names of one arm, in SPEC order (alpha, beta, gamma, theta)."""
    if arm not in ARMS:
        raise ValueError(f"arm must be one of {ARMS}, not {arm!r}")
    return tuple(f"{arm}_{j}" for j in JOINTS)


@dataclass(frozen=True)
class AngleTrajectory:
    """A (T,) time vector and a (T, C) array of joint angles in degrees."""

    time_s: np.ndarray
    columns: tuple[str, ...]
    values: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float).reshape(-1)
        v = np.asarray(self.values, dtype=float)
        if v.ndim == 1:
            v = v.reshape(-1, 1)
        cols = tuple(self.columns)
        if v.shape != (t.size, len(cols)):
            raise ValueError(f"values shape {v.shape} does not match {t.size} times x "
                             f"{len(cols)} columns")
        if len(set(cols)) != len(cols):
            raise ValueError(f"duplicate columns in {cols}")
        if t.size and not np.all(np.isfinite(t)):
            raise ValueError("times must be finite")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("times must be strictly increasing")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "columns", cols)

    # -- access -----------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def duration(self) -> float:
        """Seconds from first to last sample (0 for fewer than two samples)."""
        return float(self.time_s[-1] - self.time_s[0]) if len(self) > 1 else 0.0

    @property
    def arms(self) -> tuple[str, ...]:
        """The arms whose four columns are all present."""
        return tuple(a for a in ARMS if all(c in self.columns for c in arm_columns(a)))

    def column(self, name: str) -> np.ndarray:
        """One column's values (a view)."""
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns are {self.columns}") from None

    def select(self, columns: tuple[str, ...] | list[str]) -> AngleTrajectory:
        """A trajectory with only `columns`, in that order."""
        idx = [self.columns.index(c) for c in columns]
        return AngleTrajectory(self.time_s.copy(), tuple(columns), self.values[:, idx].copy(),
                               dict(self.meta))

    def arm(self, side: str) -> AngleTrajectory:
        """The four columns of one arm."""
        cols = arm_columns(side)
        missing = [c for c in cols if c not in self.columns]
        if missing:
            raise KeyError(f"trajectory has no {side} arm (missing {', '.join(missing)})")
        return self.select(cols)

    def with_meta(self, **extra: Any) -> AngleTrajectory:
        """A copy whose metadata is updated with `extra`."""
        return AngleTrajectory(self.time_s, self.columns, self.values, {**self.meta, **extra})

    def shifted(self, t0: float = 0.0) -> AngleTrajectory:
        """A copy whose first sample is at time `t0`."""
        if not len(self):
            return self
        return AngleTrajectory(self.time_s - self.time_s[0] + t0, self.columns, self.values,
                               dict(self.meta))

    def nan_fraction(self) -> float:
        """Fraction of NaN cells."""
        return float(np.isnan(self.values).mean()) if self.values.size else 0.0

    # -- resampling ---------------------------------------------------------------
    def resample(self, rate_hz: float) -> AngleTrajectory:
        """Uniform samples at `rate_hz` from the first to the last time, by linear interpolation.

        A new sample is NaN when either of the two original samples around it is NaN, so
        tracking loss is never bridged by resampling (gap filling is a separate, explicit step).
        """
        if not rate_hz > 0 or not math.isfinite(rate_hz):
            raise ValueError(f"rate must be a positive number of Hz, not {rate_hz}")
        if len(self) < 2:
            return self.with_meta(rate_hz=rate_hz)
        n = math.floor(self.duration * rate_hz + 1e-9) + 1
        t_new = self.time_s[0] + np.arange(n) / rate_hz
        values = interp_nan_aware(self.time_s, self.values, t_new)
        return AngleTrajectory(t_new, self.columns, values, {**self.meta, "rate_hz": rate_hz})

    @property
    def rate_hz(self) -> float | None:
        """Sampling rate if uniform (within 1 %), else None."""
        if len(self) < 2:
            return None
        dt = np.diff(self.time_s)
        med = float(np.median(dt))
        return 1.0 / med if np.allclose(dt, med, rtol=0.01, atol=1e-9) else None

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (lists), NaN kept as NaN floats."""
        return {"time_s": self.time_s.tolist(), "columns": list(self.columns),
                "values": self.values.tolist(), "meta": self.meta}


def interp_nan_aware(t: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of `values` (T, C) at `t_new`; spans touching a NaN
    stay NaN."""
    t = np.asarray(t, float)
    v = np.asarray(values, float)
    t_new = np.asarray(t_new, float)
    idx = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, len(t) - 2)
    t0, t1 = t[idx], t[idx + 1]
    w = ((t_new - t0) / (t1 - t0))[:, None]
    out = v[idx] * (1.0 - w) + v[idx + 1] * w
    # exact hits on a sample use that sample alone (a NaN neighbour must not spoil it)
    exact0 = np.isclose(w[:, 0], 0.0)
    exact1 = np.isclose(w[:, 0], 1.0)
    out[exact0] = v[idx[exact0]]
    out[exact1] = v[idx[exact1] + 1]
    return out


def unwrap_degrees(x: np.ndarray) -> tuple[np.ndarray, int]:
    """Remove ±360° jumps between consecutive tracked samples; returns (copy, jumps removed).

    alpha and gamma are atan2 angles (SPEC §3) and wrap at ±180° when the arm is overhead;
    a wave that crosses the wrap would otherwise look like a 360° swing (to DTW scoring
    and to a DMP fit alike).
    """
    y = np.array(x, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return y, 0
    v = y[ok]
    u = np.unwrap(v, period=360.0)
    jumps = int(np.count_nonzero(np.abs(np.diff(u - v)) > 1e-9))
    y[ok] = u
    return y, jumps


# -- CSV ------------------------------------------------------------------------
def _meta_path(path: Path) -> Path:
    if path.suffix == ".csv":
        return path.with_suffix(".meta.json")
    return Path(str(path) + ".meta.json")


def _format_times(t: np.ndarray) -> list[str]:
    """Times with 6 decimals (microseconds), or exact round-trip reprs when 6 decimals would
    make two samples' times equal (steps below a microsecond), so the file always reads back."""
    fixed = [f"{x:.6f}" for x in t]
    if len(set(fixed)) == len(fixed):
        return fixed
    return [repr(float(x)) for x in t]


def format_angles_csv(traj: AngleTrajectory) -> str:
    """The SPEC §3 CSV text: header `time_s,<columns>`, NaN written as an empty cell."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([TIME_COLUMN, *traj.columns])
    for t, row in zip(_format_times(traj.time_s), traj.values, strict=True):
        w.writerow([t, *("" if math.isnan(x) else f"{x:.6f}" for x in row)])
    return buf.getvalue()


def write_angles_csv(traj: AngleTrajectory, path: str | os.PathLike[str], *,
                     write_meta: bool = True) -> None:
    """Write the SPEC §3 CSV atomically, plus `<name>.meta.json` when there is metadata."""
    path = Path(path)
    unknown = [c for c in traj.columns if c not in COLUMNS]
    if unknown:
        raise ValueError(f"not SPEC §3 angle columns: {unknown}")
    ordered = tuple(c for c in COLUMNS if c in traj.columns)
    atomic_write_text(path, format_angles_csv(traj.select(ordered)))
    if write_meta and traj.meta:
        atomic_write_json(_meta_path(path), traj.meta)


def read_angles_csv(path: str | os.PathLike[str]) -> AngleTrajectory:
    """Read a SPEC §3 angle CSV; raise `InputError` naming the file, row and problem."""
    path = Path(path)
    what = "an angle CSV file"
    text = decode_input_text(path, read_input_bytes(path, what), what)
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError(path, "no header and no data (only empty cells)")
    header = [c.strip() for c in rows[0]]
    if not header or header[0] != TIME_COLUMN:
        raise InputError(path, f"header must start with '{TIME_COLUMN}' (an angle CSV, SPEC §3); "
                               f"found '{','.join(header)[:80]}'")
    cols = tuple(header[1:])
    unknown = [c for c in cols if c not in COLUMNS]
    if unknown:
        raise InputError(path, f"unknown column(s) {', '.join(unknown)}; expected "
                               f"{', '.join(COLUMNS)}")
    if len(set(cols)) != len(cols):
        raise InputError(path, "duplicate columns in header")
    if not cols:
        raise InputError(path, "no angle columns")
    for arm in ARMS:
        present = [c for c in arm_columns(arm) if c in cols]
        if present and len(present) != 4:
            missing = sorted(set(arm_columns(arm)) - set(present))
            raise InputError(path, f"{arm} arm is incomplete (missing {', '.join(missing)})")
    body = rows[1:]
    if not body:
        raise InputError(path, "no data rows")
    data = np.empty((len(body), len(cols) + 1))
    for i, row in enumerate(body):
        if len(row) != len(cols) + 1:
            raise InputError(path, f"row {i + 2}: {len(row)} fields, expected {len(cols) + 1}")
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell == "" or cell.lower() == "nan":
                if j == 0:
                    raise InputError(path, f"row {i + 2}: empty time_s")
                data[i, j] = np.nan
                continue
            try:
                data[i, j] = float(cell)
            except ValueError:
                name = TIME_COLUMN if j == 0 else cols[j - 1]
                raise InputError(path, f"row {i + 2}, column {name}: not a number: "
                                       f"{cell[:30]!r}") from None
    t = data[:, 0]
    if not np.all(np.isfinite(t)):
        raise InputError(path, "time_s must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 3
        raise InputError(path, f"row {bad}: time_s is not strictly increasing")
    vals = data[:, 1:]
    if np.isinf(vals).any():
        raise InputError(path, "infinite angle value")
    big = np.abs(np.nan_to_num(vals)) > MAX_ABS_DEG
    if big.any():
        i, j = np.argwhere(big)[0]
        raise InputError(path, f"row {i + 2}, column {cols[j]}: {vals[i, j]:g} is not an angle "
                               f"in degrees (|angle| > {MAX_ABS_DEG:g})")
    meta: dict[str, Any] = {}
    mp = _meta_path(path)
    if mp.is_file():
        try:
            loaded = json.loads(mp.read_text(encoding="utf-8"))
            if isinstance(loaded, dict):
                meta = loaded
        except (OSError, ValueError, RecursionError):  # a sidecar is optional: noted, not fatal
            meta = {"meta_error": f"unreadable {mp.name}"}
    return AngleTrajectory(t, cols, vals, meta)
