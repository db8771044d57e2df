"""Synthetic angle trajectories with known shape: raised-cosine bumps for scoring (`trial`,
with the analytic onset `bump_onset`), rest-to-rest / start = goal demonstrations for the
DMP (`smooth_demo`, `wave_demo`), constant-speed ramps for the robot (`ramp`), and the
arm's elevation read back from angles."""

from __future__ import annotations

import math

import numpy as np

from zeno_session.score import DEFAULTS
from zeno_session.trajectory import AngleTrajectory, arm_columns

RIGHT = arm_columns("right")
RATE = DEFAULTS["rate_hz"]


def bump(t, t0, dur, amp):
    """Raised-cosine excursion 0 → amp → 0 between t0 and t0 + dur."""
    u = np.clip((t - t0) / dur, 0.0, 1.0)
    return amp * (1.0 - np.cos(2.0 * np.pi * u)) / 2.0


def bump_onset(t0, dur, frac=0.1):
    """Analytic time at which `bump` first reaches frac of its peak."""
    return t0 + dur * math.acos(1.0 - 2.0 * frac) / (2.0 * math.pi)


def trial(t0=1.0, dur=2.0, total=4.0, rate=RATE, amps=(60.0, 30.0, 0.0, 80.0),
          offsets=(0.0, 10.0, 5.0, 0.0), arm="right"):
    t = np.arange(0.0, total, 1.0 / rate)
    vals = np.column_stack([bump(t, t0, dur, a) + o for a, o in zip(amps, offsets, strict=True)])
    return AngleTrajectory(t, arm_columns(arm), vals)


def smooth_demo(n: int = 301, T: float = 3.0) -> AngleTrajectory:
    """Four joints, rest to rest (minimum-jerk base + bumps whose slopes vanish at both ends)."""
    t = np.linspace(0.0, T, n)
    u = t / T
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    vals = np.column_stack([
        20 + 40 * mj + 10 * np.sin(np.pi * u) ** 2 * np.sin(2 * np.pi * u),
        -30 * mj + 15 * np.sin(np.pi * u) ** 3,
        50 * np.sin(np.pi * u) ** 2,
        5 + 30 * mj,
    ])
    return AngleTrajectory(t, RIGHT, vals)


def wave_demo(n: int = 241, T: float = 4.0) -> AngleTrajectory:
    """A wave that returns to its start on every joint (start = goal)."""
    t = np.linspace(0.0, T, n)
    u = t / T
    env = np.sin(np.pi * u) ** 2
    vals = np.column_stack([10 + 60 * env, 20 + 25 * env * np.sin(6 * np.pi * u),
                            -5 + 30 * env * np.sin(4 * np.pi * u), np.full(n, 40.0)])
    return AngleTrajectory(t, RIGHT, vals)


def ramp(duration=2.0, rate=50.0, start=(10.0, 5.0, 0.0, 20.0), speed=(30.0, 15.0, -10.0, 20.0),
         cols=RIGHT) -> AngleTrajectory:
    """Four joints at constant speeds (deg/s) from `start`, sampled at `rate` Hz."""
    t = np.arange(round(duration * rate) + 1) / rate
    v = np.array(start)[None, :] + t[:, None] * np.array(speed)[None, :]
    return AngleTrajectory(t, cols, v)


def elevation(tr: AngleTrajectory, side: str) -> np.ndarray:
    """Angle between the upper arm and straight down: cos = cos(alpha)·cos(beta)."""
    a, b = np.radians(tr.column(f"{side}_alpha")), np.radians(tr.column(f"{side}_beta"))
    return np.degrees(np.arccos(np.cos(a) * np.cos(b)))
