"""Planning a playback (SPEC §7): the frames the player streams, at a rate the bus carries.

`plan_playback` turns an `AngleTrajectory` into frames at the robot's control rate
(`[bus] rate_hz`, lowered only to what the bus carries), resampling it: NaN held, goals
clamped to the joint limits, speeds checked against each joint's max speed (refused, or
time-stretched by `limits.SPEED_MARGIN` over the peak ratio when asked). `bus_budget` and
`reads_per_frame` are the wire arithmetic behind the rate and the read-back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from zeno_session.robot.config import RobotConfig
from zeno_session.robot.control_table import DPS_PER_SPEED_UNIT, GOAL_BLOCK_SIZE
from zeno_session.robot.limits import (
    SPEED_MARGIN,
    Problem,
    held,
    peak_speed_ratio,
    trajectory_problems,
)
from zeno_session.robot.protocol import sync_write_size, wire_time_s
from zeno_session.trajectory import AngleTrajectory, interp_nan_aware

#: fraction of each frame the plan fills with bus traffic (the rest absorbs jitter)
BUS_SHARE = 0.8
MAX_RATE_HZ = 500.0


@dataclass
class PlaybackPlan:
    """Frames ready to stream: times from 0, clamped goals, moving speeds, read budget."""

    joints: tuple[str, ...]
    times: np.ndarray
    goals: np.ndarray
    speeds: np.ndarray
    rate_hz: float
    bus_limit_hz: float
    reads_per_frame: int
    stretch_factor: float = 1.0
    warnings: list[str] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)

    @property
    def refused(self) -> bool:
        """True when the plan has problems and must not be played."""
        return bool(self.problems)


def bus_budget(baud: float, n_joints: int, read_time_s: float) -> tuple[float, float]:
    """(command frame seconds, highest rate in Hz that fits one frame plus one READ)."""
    cmd = wire_time_s(sync_write_size(n_joints, GOAL_BLOCK_SIZE), baud)
    return cmd, min(MAX_RATE_HZ, BUS_SHARE / (cmd + read_time_s))


def reads_per_frame(rate_hz: float, baud: float, n_joints: int, read_time_s: float) -> int:
    """How many present-position READs fit in one frame next to the SYNC_WRITE."""
    cmd, _ = bus_budget(baud, n_joints, read_time_s)
    free = BUS_SHARE / rate_hz - cmd
    return max(0, min(n_joints, math.floor(free / read_time_s + 1e-9)))


def _rate(config: RobotConfig, rate_hz: float | None, limit: float, n_joints: int,
          baud: float, warnings: list[str]) -> tuple[float, Problem | None]:
    """The stream rate: the robot's one control rate ([bus] rate_hz, lowered to the bus
    limit with a warning), or an explicit `rate_hz` (refused above the limit)."""
    if rate_hz is None:
        rate = float(config.bus.rate_hz)
        if rate > limit:
            warnings.append(f"rate lowered from {rate:.1f} to {limit:.1f} Hz: the bus limit for "
                            f"{n_joints} servos at {baud:.0f} bps")
            rate = limit
        return rate, None
    rate = float(rate_hz)
    if not (rate > 0 and math.isfinite(rate)):
        return rate, Problem("rate", "", f"rate must be a positive number of Hz, not {rate_hz}")
    if rate > limit:
        return rate, Problem("rate", "", f"rate {rate:g} Hz exceeds the bus limit of "
                                         f"{limit:.1f} Hz for {n_joints} servos at "
                                         f"{baud:.0f} bps (goal + speed frame and one "
                                         "read per frame)")
    return rate, None


def _frame_times(duration: float, rate: float) -> np.ndarray:
    """Frame times 0, 1/rate, ... ending exactly on `duration` (the final pose)."""
    n = math.floor(duration * rate + 1e-9) + 1
    times = np.arange(n) / rate
    gap = duration - times[-1]
    if gap > 0.25 / rate:
        times = np.append(times, duration)
    else:  # a remainder (or a rounding error of either sign): the last step absorbs it
        times[-1] = duration
    return times


def _frames(traj: AngleTrajectory, config: RobotConfig, factor: float, rate: float,
            warnings: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, goals, moving speeds) of `traj` stretched by `factor`, resampled to `rate`."""
    joints = traj.columns
    t_src = (traj.time_s - traj.time_s[0]) * factor
    lo = np.array([config.joints[n].min_deg for n in joints])
    hi = np.array([config.joints[n].max_deg for n in joints])
    values = np.clip(held(traj.values), lo, hi)
    n_nan = int(np.isnan(traj.values).sum())
    if n_nan:
        warnings.append(f"{n_nan} NaN sample(s) held at the previous value")
    times = _frame_times(float(t_src[-1]) if len(t_src) else 0.0, rate)
    goals = interp_nan_aware(t_src, values, times) if len(t_src) > 1 else values[:1].copy()
    goals = np.clip(goals, lo, hi)
    speeds = np.zeros_like(goals)
    if len(times) > 1:
        speeds[1:] = np.abs(np.diff(goals, axis=0)) / np.diff(times)[:, None]
        speeds[0] = speeds[1]
    speeds = np.clip(speeds, DPS_PER_SPEED_UNIT, [config.joints[n].max_speed_dps for n in joints])
    return times, goals, speeds


def plan_playback(traj: AngleTrajectory, config: RobotConfig, *, rate_hz: float | None = None,
                  stretch: bool = False, baud: float | None = None,
                  read_time_s: float | None = None) -> PlaybackPlan:
    """Frames for `traj` at a rate within the bus limit; `problems` non-empty means refused."""
    joints = tuple(traj.columns)
    baud = float(baud or config.bus.baud)
    rt = config.bus.read_time_s(baud) if read_time_s is None else read_time_s
    # the rate limit is the baud's (wire + return delay + configured latency); a slow adapter
    # measured at connect (`read_time_s`) leaves fewer reads per frame, not a lower rate
    _, limit = bus_budget(baud, max(1, len(joints)), min(rt, config.bus.read_time_s(baud)))
    warnings: list[str] = []
    empty = PlaybackPlan(joints, np.zeros(0), np.zeros((0, len(joints))),
                         np.zeros((0, len(joints))), 0.0, limit, 0)
    all_problems = trajectory_problems(traj, config)
    blocking = [p for p in all_problems if p.kind in ("column", "empty")]
    if blocking:
        empty.problems = blocking
        return empty
    warnings += [f"clamped: {p.text}" for p in all_problems if p.kind == "limit"]
    factor = 1.0
    speed_problems = [p for p in all_problems if p.kind == "speed"]
    if speed_problems:
        if not stretch:
            empty.problems = speed_problems
            return empty
        factor = peak_speed_ratio(traj, config) * SPEED_MARGIN
        warnings.append(f"time-stretched ×{factor:.3f} to respect the joints' max speeds")
    rate, problem = _rate(config, rate_hz, limit, len(joints), baud, warnings)
    if problem is not None:
        empty.problems = [problem]
        return empty
    times, goals, speeds = _frames(traj, config, factor, rate, warnings)
    rpf = reads_per_frame(rate, baud, len(joints), rt)
    if rpf == 0 and joints:
        warnings.append(f"no position read fits in a {1e3 / rate:.0f} ms frame next to the "
                        f"command (a read takes {rt * 1e3:.1f} ms here): the feedback log stays "
                        "empty during the stream; a slow USB adapter? see the connect warning")
    return PlaybackPlan(joints, times, goals, speeds, rate, limit, rpf, factor, warnings)
