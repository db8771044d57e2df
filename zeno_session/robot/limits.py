"""A trajectory against the robot's limits (SPEC §7): one check used by the player and adaptation.

`trajectory_problems` lists every joint-limit, speed, column and emptiness problem;
`peak_speed_ratio` is how far the fastest joint is over (or under) its max speed; both see
the trajectory as the player plays it (NaN held at the previous value, positions clamped to
the joint limits). `SPEED_MARGIN` is the one factor by which a too-fast motion is slowed
beyond that ratio, in the player's time stretch and in the tau of a DMP rollout alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zeno_session.robot.config import JointConfig, RobotConfig
from zeno_session.trajectory import AngleTrajectory

#: a too-fast motion is slowed to (peak speed / max speed) × this: a DMP re-rolled out at a
#: fixed control rate samples other phases of the motion, so its sampled peak scales by 1/tau
#: only to within a fraction of a percent; 1 % clears that in one correction (docs/robot.md)
SPEED_MARGIN = 1.01
#: a speed counts as over its cap only beyond this relative rounding allowance
SPEED_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Problem:
    """One reason a trajectory cannot be played as it is."""

    kind: str  # "limit" | "speed" | "column" | "empty" | "rate"
    joint: str
    text: str


def held(values: np.ndarray) -> np.ndarray:
    """NaN replaced by the previous valid sample (leading NaN by the first valid one), as the
    player streams it; an all-NaN column stays NaN."""
    out = values.copy()
    for j in range(out.shape[1]):
        col = out[:, j]
        ok = np.flatnonzero(~np.isnan(col))
        if ok.size == 0:
            continue
        idx = np.maximum.accumulate(np.where(~np.isnan(col), np.arange(col.size), -1))
        idx[idx < 0] = ok[0]
        out[:, j] = col[idx]
    return out


def clamped_speed(col: np.ndarray, t: np.ndarray, joint: JointConfig) -> np.ndarray:
    """|d angle / dt| between samples once the (NaN-free) column is clamped to the limits."""
    return np.abs(np.diff(np.clip(col, joint.min_deg, joint.max_deg))) / np.diff(t)


def _joint_problems(name: str, col: np.ndarray, t: np.ndarray, joint: JointConfig,
                    ) -> list[Problem]:
    out = []
    lo_i, hi_i = int(np.argmin(col)), int(np.argmax(col))
    if col[lo_i] < joint.min_deg:
        out.append(Problem("limit", name, f"{name}: {col[lo_i]:.1f}° at t={t[lo_i]:.2f} s is "
                                          f"below the limit {joint.min_deg:g}°"))
    if col[hi_i] > joint.max_deg:
        out.append(Problem("limit", name, f"{name}: {col[hi_i]:.1f}° at t={t[hi_i]:.2f} s is "
                                          f"above the limit {joint.max_deg:g}°"))
    if len(t) > 1:
        speed = clamped_speed(col, t, joint)
        k = int(np.argmax(speed))
        if speed[k] > joint.max_speed_dps * (1 + SPEED_TOLERANCE):
            out.append(Problem("speed", name,
                               f"{name}: {speed[k]:.0f}°/s at t={t[k]:.2f} s exceeds its max "
                               f"speed {joint.max_speed_dps:g}°/s"))
    return out


def trajectory_problems(traj: AngleTrajectory, config: RobotConfig) -> list[Problem]:
    """Every limit, speed, column and emptiness problem of `traj` for this robot."""
    if len(traj) == 0 or not traj.columns:
        return [Problem("empty", "", "trajectory has no samples")]
    out: list[Problem] = []
    values = held(traj.values)
    for j, name in enumerate(traj.columns):
        joint = config.joints.get(name)
        if joint is None:
            out.append(Problem("column", name, f"{name}: no such joint in the robot config "
                                               f"({config.source})"))
        elif np.isnan(values[:, j]).all():
            out.append(Problem("column", name, f"{name}: no values (all NaN)"))
        else:
            out.extend(_joint_problems(name, values[:, j], traj.time_s, joint))
    return out


def check_trajectory(traj: AngleTrajectory, config: RobotConfig) -> list[str]:
    """Problems with playing `traj` on this robot (limits, speed, columns); [] means OK."""
    return [p.text for p in trajectory_problems(traj, config)]


def peak_speed_ratio(traj: AngleTrajectory, config: RobotConfig) -> float:
    """max over joints of (peak speed of the trajectory as played) / (the joint's max speed).

    As played: NaN held at the previous value (so the jump at the end of a gap counts, in the
    one step the player takes it), positions clamped to the limits. Joints the robot does not
    have and all-NaN joints are left out (`trajectory_problems` refuses them); 0.0 for fewer
    than two samples.
    """
    if len(traj) < 2:
        return 0.0
    values = held(traj.values)
    ratio = 0.0
    for j, name in enumerate(traj.columns):
        joint = config.joints.get(name)
        if joint is None or np.isnan(values[:, j]).all():
            continue
        speed = clamped_speed(values[:, j], traj.time_s, joint)
        ratio = max(ratio, float(np.max(speed)) / joint.max_speed_dps)
    return ratio
