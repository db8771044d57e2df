"""The safe trajectory player (SPEC §7): plan, stream, and end every way a replay can end.

`play_trajectory` plans the frames (`robot.plan`), refuses what must not run (limits,
speed, bus rate, an active e-stop, a virtual clock on a real robot), streams the plan
(`robot.stream`: approach the start pose at a capped speed, then goal + moving speed frames
paced against absolute deadlines, positions read back round-robin) and ends it: completed,
stopped (an emergency stop or a stop request), or a fault (an alarm, a lost port, a silent
servo, a stalled stream), the robot stopped safely in every case but a soft stop, and the
command and feedback logs recorded so far returned in a `PlaybackResult`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from zeno_session.errors import RobotError
from zeno_session.robot.base import Clock, EmergencyStopped, Robot, VirtualClock
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.plan import PlaybackPlan, plan_playback
from zeno_session.robot.stream import (
    DEFAULT_START_SPEED_DPS,
    Progress,
    Stopped,
    Stream,
    TimingStats,
    realtime_priority,
)
from zeno_session.trajectory import AngleTrajectory

__all__ = ["DEFAULT_START_SPEED_DPS", "PlaybackResult", "TimingStats", "play_trajectory"]


@dataclass
class PlaybackResult:
    """What happened: status, a one-line message, and the command and feedback logs."""

    status: str  # "completed" | "stopped" | "fault" | "refused"
    message: str
    command: AngleTrajectory
    feedback: AngleTrajectory
    rate_hz: float
    timing: TimingStats
    warnings: list[str] = field(default_factory=list)
    stretch_factor: float = 1.0

    @property
    def ok(self) -> bool:
        """True when the replay completed."""
        return self.status == "completed"


def period_stats(sent: np.ndarray, nominal: np.ndarray, targets: np.ndarray,
                 stats: TimingStats) -> None:
    """Fill `stats`' period error (consecutive sent frames vs their nominal spacing) and
    lateness (sent vs due) figures, in ms; frames never sent (NaN) are left out."""
    ok = ~np.isnan(sent)
    if ok.sum() >= 2:
        idx = np.flatnonzero(ok)
        consecutive = np.diff(idx) == 1
        err = (np.diff(sent[idx]) - np.diff(nominal[idx]))[consecutive]
        if err.size:
            a = np.abs(err) * 1e3
            stats.median_period_error_ms = float(np.median(a))
            stats.p99_period_error_ms = float(np.percentile(a, 99))
            stats.max_period_error_ms = float(a.max())
    if ok.any():
        late = (sent[ok] - targets[ok]) * 1e3
        stats.median_lateness_ms = float(np.median(late))
        stats.max_lateness_ms = float(late.max())


def _result(plan: PlaybackPlan, stats: TimingStats, robot: Robot, status: str, message: str,
            stream: Stream | None = None) -> PlaybackResult:
    """The result with the logs of the frames `stream` covered (none without a stream)."""
    joints = plan.joints
    meta = {"rate_hz": plan.rate_hz, "robot": type(robot).__name__,
            "stretch_factor": plan.stretch_factor, "status": status, "message": message}
    upto = 0 if stream is None else len(plan.times) if status == "completed" \
        else stream.frames_logged()
    if stream is not None and status != "completed":
        period_stats(stream.sent[:upto], plan.times[:upto], stream.targets[:upto], stats)
    t = plan.times[:upto].copy()
    empty = np.zeros((0, len(joints)))
    cmd = empty if stream is None else stream.cmd[:upto].copy()
    fb = empty if stream is None else stream.fb[:upto].copy()
    return PlaybackResult(status, message, AngleTrajectory(t, joints, cmd, meta),
                          AngleTrajectory(t.copy(), joints, fb, meta), plan.rate_hz, stats,
                          plan.warnings, plan.stretch_factor)


def play_trajectory(robot: Robot, traj: AngleTrajectory, config: RobotConfig, *,
                    rate_hz: float | None = None, realtime: bool = True,
                    progress: Progress | None = None,
                    stop_event: threading.Event | None = None, stretch: bool = False,
                    start_speed_dps: float = DEFAULT_START_SPEED_DPS,
                    watchdog_s: float | None = None, rt_priority: bool = False,
                    ) -> PlaybackResult:
    """Play `traj` on a connected `robot`; see the module docstring for the safety rules.

    `realtime=False` runs on a virtual clock as fast as possible (simulated robot only).
    `stop_event` stops the stream with torque left on (the robot holds the last goal);
    `robot.emergency_stop()` from any thread switches torque off and ends it too.
    `rt_priority=True` streams under SCHED_FIFO when permitted (see `realtime_priority`).
    """
    plan = plan_playback(traj, config, rate_hz=rate_hz, stretch=stretch, baud=robot.baud,
                         read_time_s=robot.read_time_s())
    stats = TimingStats(frames_planned=len(plan.times), reads_per_frame=plan.reads_per_frame,
                        period_s=1.0 / plan.rate_hz if plan.rate_hz else 0.0)
    if plan.refused:
        return _result(plan, stats, robot, "refused", "; ".join(p.text for p in plan.problems))
    if not start_speed_dps > 0:
        return _result(plan, stats, robot, "refused",
                       f"start speed must be positive, not {start_speed_dps}")
    clock: Clock = Clock()
    if not realtime:
        clock = VirtualClock(time.monotonic())
        if not robot.use_clock(clock):
            return _result(plan, stats, robot, "refused",
                           "realtime=False needs the simulated robot: a real robot can only "
                           "be played in real time")
    if robot.estopped:
        return _result(plan, stats, robot, "refused",
                       "emergency stop is active: switch torque on first")
    stream = Stream(robot, plan, config, clock, stats, progress=progress, stop_event=stop_event,
                    start_speed_dps=start_speed_dps, watchdog_s=watchdog_s)
    try:
        with realtime_priority(rt_priority and realtime, plan.warnings):
            return _run(stream)
    finally:
        if not realtime:
            robot.use_clock(Clock())


def safe_stop(robot: Robot) -> str:
    """Switch torque off (best effort) and say truthfully whether the torque-off went out."""
    try:
        robot.emergency_stop()
    except Exception as exc:  # the fault being reported matters more than this one
        problem: str | None = str(exc)
    else:
        problem = robot.stop_error
    if problem:
        return (f"the torque-off could not be sent ({problem}): the servos may still hold "
                "their last goal; switch the robot's power off if it does not go limp")
    return "robot stopped (torque off)"


def _run(stream: Stream) -> PlaybackResult:
    """Stream every frame; end as completed, stopped or a fault (torque off), logs kept."""
    robot, plan, stats = stream.robot, stream.plan, stream.stats

    def end(status: str, message: str) -> PlaybackResult:
        return _result(plan, stats, robot, status, message, stream)

    try:
        stream.setup()
        for k in range(len(plan.times)):
            stream.update(k)
        period_stats(stream.sent, plan.times, stream.targets, stats)
        n = stats.frames_sent
        msg = (f"played {n} frame{'' if n == 1 else 's'} at {plan.rate_hz:.1f} Hz"
               + (f" ({stats.frames_skipped} late frames dropped)" if stats.frames_skipped
                  else ""))
        return end("completed", msg)
    except Stopped as stop:
        if stop.status == "fault":
            return end("fault", f"{stop.message}; {safe_stop(robot)}")
        return end(stop.status, stop.message)
    except EmergencyStopped as exc:
        if stream.watchdog is not None and stream.watchdog.fired:  # its stop refused the frame
            return end("fault", f"{stream.watchdog.message}; {safe_stop(robot)}")
        return end("stopped", str(exc))
    except RobotError as exc:
        return end("fault", f"{exc}; {safe_stop(robot)}")
    except BaseException:
        safe_stop(robot)
        raise
    finally:
        stream.close()

