"""The robot series a trial is scored on (SPEC §5): what the robot did, over the motion.

The score compares the subject with **the robot's feedback** (present positions read back
during the replay), not with what was commanded, over **the motion**: from the first goal
of the stream to its last goal that belongs to the gesture. Left out are the approach to
the start pose (before the first goal), anything read after the last goal, and the DMP's
settling tail (the rollout runs past the phase end, tau × the demonstration's duration,
until every joint has converged on its goal: goals that change by hundredths of a degree
while the gesture is over). The feedback is put onto the control times (the goals' times):
the player reads joints round-robin as the bus allows, so in a frame where a joint was not
read (or its read failed) its value is interpolated linearly between the reads around it;
gaps longer than `MAX_GAP_S` stay missing (NaN) and the scorer's own missing-sample rules
apply to them. A trial without feedback (a dry run, a take not played) scores the command
over the same window and says so (`kind = "command"`).

`scored_series` is the one place this is decided; `Trial.score` and the score screen use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from zeno_session.trajectory import AngleTrajectory

#: longest run of control times without a read of a joint that is interpolated over (s)
MAX_GAP_S = 0.3
FEEDBACK, COMMAND = "feedback", "command"


@dataclass(frozen=True)
class RobotSeries:
    """The robot trajectory scored, what it is, and the window it covers."""

    trajectory: AngleTrajectory
    kind: str  # FEEDBACK | COMMAND
    window_s: tuple[float, float]  # first and last control time used (stream time base)
    filled: dict[str, int] = field(default_factory=dict)  # interpolated samples per joint
    missing: dict[str, int] = field(default_factory=dict)  # still NaN (gaps > MAX_GAP_S)

    def to_dict(self) -> dict[str, object]:
        """What score.json records about the robot series."""
        return {"robot_series": self.kind, "window_s": list(self.window_s),
                "samples": len(self.trajectory), "filled": dict(self.filled),
                "missing": dict(self.missing), "max_gap_s": MAX_GAP_S}


def motion_window(goal_times: np.ndarray, sent: np.ndarray | None = None,
                  motion_end_s: float | None = None) -> tuple[float, float] | None:
    """(first, last) goal time of the motion, or None when no goal went out.

    `sent` (T, joints) marks streamed frames (rows with a finite value; the player leaves a
    dropped late frame as a NaN row); `motion_end_s` (the DMP phase end, in the same time
    base) ends the window earlier when the stream ran past it into the settling tail.
    """
    t = np.asarray(goal_times, float)
    ok = np.ones(t.size, bool) if sent is None else np.isfinite(sent).any(axis=1)
    if not ok.any():
        return None
    first, last = float(t[ok][0]), float(t[ok][-1])
    if motion_end_s is not None and math.isfinite(motion_end_s):
        inside = t[ok & (t <= motion_end_s + 1e-9)]
        if inside.size:
            last = max(first, float(inside[-1]))
    return first, last


def _onto(times: np.ndarray, t_read: np.ndarray, v_read: np.ndarray,
          max_gap: float) -> tuple[np.ndarray, int, int]:
    """One joint's reads put onto `times`: interpolated across gaps up to `max_gap` seconds,
    held at either end for up to `max_gap`; NaN elsewhere. Returns (values, filled, missing)."""
    ok = np.isfinite(v_read)
    t_read, v_read = t_read[ok], v_read[ok]
    out = np.full(times.size, np.nan)
    if t_read.size == 0:
        return out, 0, times.size
    i = np.searchsorted(t_read, times, side="left")  # first read at or after each time
    exact = (i < t_read.size) & np.isclose(t_read[np.minimum(i, t_read.size - 1)], times,
                                           rtol=0.0, atol=1e-9)
    prev_t = np.where(i > 0, t_read[np.maximum(i - 1, 0)], -np.inf)
    next_t = np.where(i < t_read.size, t_read[np.minimum(i, t_read.size - 1)], np.inf)
    gap = np.where(np.isfinite(prev_t) & np.isfinite(next_t), next_t - prev_t,
                   np.where(np.isfinite(next_t), next_t - times, times - prev_t))
    usable = exact | (gap <= max_gap + 1e-9)
    out[usable] = np.interp(times[usable], t_read, v_read)
    return out, int((usable & ~exact).sum()), int((~usable).sum())


def feedback_series(feedback: AngleTrajectory, goal_times: np.ndarray,
                    window: tuple[float, float], *,
                    max_gap_s: float = MAX_GAP_S) -> tuple[AngleTrajectory, dict[str, int],
                                                           dict[str, int]]:
    """The feedback on the control times inside `window` (see the module docstring)."""
    t = np.asarray(goal_times, float)
    times = t[(t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)]
    order = np.argsort(feedback.time_s, kind="stable")
    t_fb = np.asarray(feedback.time_s, float)[order]
    values = np.full((times.size, len(feedback.columns)), np.nan)
    filled: dict[str, int] = {}
    missing: dict[str, int] = {}
    for j, c in enumerate(feedback.columns):
        values[:, j], filled[c], missing[c] = _onto(times, t_fb, feedback.values[order, j],
                                                    max_gap_s)
    meta = {"robot_series": FEEDBACK, "window_s": list(window)}
    return AngleTrajectory(times, feedback.columns, values, meta), filled, missing


def has_feedback(feedback: AngleTrajectory | None) -> bool:
    """True when `feedback` holds at least one present-position read."""
    return feedback is not None and len(feedback) > 0 and bool(np.isfinite(feedback.values).any())


def scored_series(command: AngleTrajectory, *, sent: AngleTrajectory | None = None,
                  feedback: AngleTrajectory | None = None,
                  motion_end_s: float | None = None) -> RobotSeries:
    """The robot series to score: the feedback over the motion, else the command over it.

    `command` is the rollout (its times from 0), `sent` the frames streamed (None for a take
    never played: the command's own times are the control times), `feedback` the present
    positions read (same time base as `sent`), `motion_end_s` the end of the gesture in that
    time base (the DMP phase end; None: the last goal).
    """
    if has_feedback(feedback) and sent is not None and len(sent):
        window = motion_window(sent.time_s, sent.values, motion_end_s)
        if window is not None:
            traj, filled, missing = feedback_series(feedback, sent.time_s, window)  # type: ignore[arg-type]
            return RobotSeries(traj, FEEDBACK, window, filled, missing)
    window = motion_window(command.time_s, None, motion_end_s) or (0.0, 0.0)
    keep = (command.time_s >= window[0] - 1e-9) & (command.time_s <= window[1] + 1e-9)
    traj = AngleTrajectory(command.time_s[keep], command.columns, command.values[keep],
                           {"robot_series": COMMAND, "window_s": list(window)})
    return RobotSeries(traj, COMMAND, window)
