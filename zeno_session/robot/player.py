"""The safe trajectory player: plan, approach the start pose, stream, read back (SPEC §7).

`plan_playback` turns an `AngleTrajectory` into frames at the robot's control rate
(`[bus] rate_hz`, lowered only to what the bus carries), resampling it:
NaN held, goals clamped to the joint limits, speeds checked against each joint's max speed
(refused, or time-stretched when asked). `play_trajectory` then moves the robot to the first
frame at a capped speed, streams goal + moving speed frames paced against absolute deadlines
(never faster than the wire; late frames are dropped, not queued), reads present positions
round-robin as the bus budget allows, and stops the robot on an alarm, a lost port, a stalled
stream (watchdog) or an emergency stop, returning the logs recorded so far.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from zeno_session.errors import RobotError
from zeno_session.robot.base import Clock, EmergencyStopped, Robot, VirtualClock
from zeno_session.robot.config import JointConfig, RobotConfig
from zeno_session.robot.control_table import DPS_PER_SPEED_UNIT, GOAL_BLOCK_SIZE
from zeno_session.robot.protocol import sync_write_size, wire_time_s
from zeno_session.trajectory import AngleTrajectory, interp_nan_aware

#: fraction of each frame the plan fills with bus traffic (the rest absorbs jitter)
BUS_SHARE = 0.8
#: a read is started only if its whole timeout ends this long before the next frame is due
#: (half duplex: a frame never starts while a status packet may still come)
READ_GUARD_S = 0.001
MAX_RATE_HZ = 500.0
DEFAULT_START_SPEED_DPS = 30.0
#: a joint counts as at the start pose within this many degrees
START_TOLERANCE_DEG = 1.5
#: a servo that misses this many reads in a row, over at least MISSED_FOR_S, is lost
MAX_MISSED_READS = 5
MISSED_FOR_S = 0.5

Progress = Callable[[int, int, dict[str, float], dict[str, float] | None], None]


@dataclass(frozen=True)
class Problem:
    """One reason a trajectory cannot be played as it is."""

    kind: str  # "limit" | "speed" | "column" | "empty"
    joint: str
    text: str


@dataclass
class TimingStats:
    """How well the stream kept time (all zero for a virtual-clock replay)."""

    frames_planned: int = 0
    frames_sent: int = 0
    frames_skipped: int = 0
    period_s: float = 0.0
    median_period_error_ms: float = 0.0
    p99_period_error_ms: float = 0.0
    max_period_error_ms: float = 0.0
    median_lateness_ms: float = 0.0
    max_lateness_ms: float = 0.0
    reads_per_frame: int = 0
    reads_ok: int = 0
    reads_failed: int = 0
    approach_s: float = 0.0
    stream_wall_s: float = 0.0
    stream_cpu_s: float = 0.0

    @property
    def cpu_fraction(self) -> float:
        """CPU time of the streaming thread over its wall time (1.0 would be a busy core)."""
        return self.stream_cpu_s / self.stream_wall_s if self.stream_wall_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for playback.json and the log sidecars)."""
        return {**vars(self), "cpu_fraction": self.cpu_fraction}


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


# -- bus budget ----------------------------------------------------------------------------
def bus_budget(baud: float, n_joints: int, read_time_s: float) -> tuple[float, float]:
    """(command frame seconds, highest rate in Hz that fits one frame plus one READ)."""
    cmd = wire_time_s(sync_write_size(n_joints, GOAL_BLOCK_SIZE), baud)
    return cmd, min(MAX_RATE_HZ, BUS_SHARE / (cmd + read_time_s))


def reads_per_frame(rate_hz: float, baud: float, n_joints: int, read_time_s: float) -> int:
    """How many present-position READs fit in one frame next to the SYNC_WRITE."""
    cmd, _ = bus_budget(baud, n_joints, read_time_s)
    free = BUS_SHARE / rate_hz - cmd
    return max(0, min(n_joints, math.floor(free / read_time_s + 1e-9)))


# -- checks ----------------------------------------------------------------------------
def _filled(values: np.ndarray) -> np.ndarray:
    """NaN replaced by the previous valid sample (leading NaN by the first valid one)."""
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


def _clamped_speed(col: np.ndarray, t: np.ndarray, joint: JointConfig) -> np.ndarray:
    """|d angle / dt| between samples once the column is clamped to the joint's limits."""
    return np.abs(np.diff(np.clip(col, joint.min_deg, joint.max_deg))) / np.diff(t)


def trajectory_problems(traj: AngleTrajectory, config: RobotConfig) -> list[Problem]:
    """Every limit, speed, column and emptiness problem of `traj` for this robot."""
    out: list[Problem] = []
    if len(traj) == 0 or not traj.columns:
        return [Problem("empty", "", "trajectory has no samples")]
    values = _filled(traj.values)
    t = traj.time_s
    for j, name in enumerate(traj.columns):
        joint = config.joints.get(name)
        if joint is None:
            out.append(Problem("column", name, f"{name}: no such joint in the robot config "
                                               f"({config.source})"))
            continue
        col = values[:, j]
        if np.isnan(col).all():
            out.append(Problem("column", name, f"{name}: no values (all NaN)"))
            continue
        lo_i, hi_i = int(np.argmin(col)), int(np.argmax(col))
        if col[lo_i] < joint.min_deg:
            out.append(Problem("limit", name, f"{name}: {col[lo_i]:.1f}° at t={t[lo_i]:.2f} s is "
                                              f"below the limit {joint.min_deg:g}°"))
        if col[hi_i] > joint.max_deg:
            out.append(Problem("limit", name, f"{name}: {col[hi_i]:.1f}° at t={t[hi_i]:.2f} s is "
                                              f"above the limit {joint.max_deg:g}°"))
        if len(t) > 1:
            speed = _clamped_speed(col, t, joint)
            k = int(np.argmax(speed))
            if speed[k] > joint.max_speed_dps * (1 + 1e-9):
                out.append(Problem("speed", name,
                                   f"{name}: {speed[k]:.0f}°/s at t={t[k]:.2f} s exceeds its max "
                                   f"speed {joint.max_speed_dps:g}°/s"))
    return out


def check_trajectory(traj: AngleTrajectory, config: RobotConfig) -> list[str]:
    """Problems with playing `traj` on this robot (limits, speed, columns); [] means OK."""
    return [p.text for p in trajectory_problems(traj, config)]


def _peak_speed_ratio(traj: AngleTrajectory, config: RobotConfig) -> float:
    if len(traj) < 2:
        return 0.0
    values = _filled(traj.values)
    ratio = 0.0
    for j, name in enumerate(traj.columns):
        joint = config.joints[name]
        if np.isnan(values[:, j]).all():
            continue
        speed = _clamped_speed(values[:, j], traj.time_s, joint)
        ratio = max(ratio, float(np.max(speed)) / joint.max_speed_dps)
    return ratio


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
    for p in all_problems:
        if p.kind == "limit":
            warnings.append(f"clamped: {p.text}")
    factor = 1.0
    speed_problems = [p for p in all_problems if p.kind == "speed"]
    if speed_problems:
        if not stretch:
            empty.problems = speed_problems
            return empty
        factor = _peak_speed_ratio(traj, config) * 1.001
        warnings.append(f"time-stretched ×{factor:.3f} to respect the joints' max speeds")
    # rate: the robot's one control rate ([bus] rate_hz), whatever the trajectory's own sample
    # rate or tau; the trajectory is resampled to it below
    if rate_hz is None:
        rate = float(config.bus.rate_hz)
        if rate > limit:
            warnings.append(f"rate lowered from {rate:.1f} to {limit:.1f} Hz: the bus limit for "
                            f"{len(joints)} servos at {baud:.0f} bps")
            rate = limit
    else:
        rate = float(rate_hz)
        if not (rate > 0 and math.isfinite(rate)):
            empty.problems = [Problem("rate", "", f"rate must be a positive number of Hz, not "
                                                  f"{rate_hz}")]
            return empty
        if rate > limit:
            empty.problems = [Problem("rate", "", f"rate {rate:g} Hz exceeds the bus limit of "
                                                  f"{limit:.1f} Hz for {len(joints)} servos at "
                                                  f"{baud:.0f} bps (goal + speed frame and one "
                                                  "read per frame)")]
            return empty
    # frames
    t_src = (traj.time_s - traj.time_s[0]) * factor
    values = _filled(traj.values)
    lo = np.array([config.joints[n].min_deg for n in joints])
    hi = np.array([config.joints[n].max_deg for n in joints])
    values = np.clip(values, lo, hi)
    n_nan = int(np.isnan(traj.values).sum())
    if n_nan:
        warnings.append(f"{n_nan} NaN sample(s) held at the previous value")
    duration = float(t_src[-1]) if len(t_src) else 0.0
    n = math.floor(duration * rate + 1e-9) + 1
    times = np.arange(n) / rate
    gap = duration - times[-1]
    if gap > 0.25 / rate:
        times = np.append(times, duration)  # end exactly on the final pose
    elif gap > 0:
        times[-1] = duration  # a rounding remainder: stretch the last step a little
    goals = interp_nan_aware(t_src, values, times) if len(t_src) > 1 else values[:1].copy()
    goals = np.clip(goals, lo, hi)
    speeds = np.zeros_like(goals)
    if len(times) > 1:
        speeds[1:] = np.abs(np.diff(goals, axis=0)) / np.diff(times)[:, None]
        speeds[0] = speeds[1]
    speeds = np.clip(speeds, DPS_PER_SPEED_UNIT, [config.joints[n].max_speed_dps for n in joints])
    rpf = reads_per_frame(rate, baud, len(joints), rt)
    if rpf == 0 and joints:
        warnings.append(f"no position read fits in a {1e3 / rate:.0f} ms frame next to the "
                        f"command (a read takes {rt * 1e3:.1f} ms here): the feedback log stays "
                        "empty during the stream; a slow USB adapter? see the connect warning")
    return PlaybackPlan(joints, times, goals, speeds, rate, limit, rpf, factor, warnings)


# -- scheduling -------------------------------------------------------------------------
@contextlib.contextmanager
def realtime_priority(enabled: bool, warnings: list[str], priority: int = 10) -> Iterator[None]:
    """Run the calling thread under SCHED_FIFO while the block runs, if the OS permits.

    A loaded host delays a sleeping thread's wake-up by milliseconds; a real-time thread is
    woken on time. The loop never busy-waits, so this cannot starve the machine. When not
    permitted (no CAP_SYS_NICE / rtprio limit, or not Linux) a warning is added instead.
    """
    if not enabled:
        yield
        return
    try:
        old_policy = os.sched_getscheduler(0)
        old_param = os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        warnings.append(f"real-time priority not available ({exc}); using normal scheduling")
        yield
        return
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, old_policy, old_param)


# -- watchdog ---------------------------------------------------------------------------
class Watchdog:
    """Calls `on_stall` once if `pet()` is not called for `timeout_s` (wall clock)."""

    def __init__(self, timeout_s: float, on_stall: Callable[[], None]) -> None:
        self.timeout_s = timeout_s
        self._on_stall = on_stall
        self._last = time.monotonic()
        self._done = threading.Event()
        self.fired = False
        self._thread = threading.Thread(target=self._run, name="replay-watchdog", daemon=True)

    def start(self) -> Watchdog:
        """Start watching (a daemon thread)."""
        self._last = time.monotonic()
        self._thread.start()
        return self

    @property
    def message(self) -> str:
        """What a fired watchdog did, for the replay result."""
        return (f"watchdog: the command stream stalled for more than "
                f"{self.timeout_s * 1e3:.0f} ms")

    def pet(self) -> None:
        """The stream is alive: reset the stall timer."""
        self._last = time.monotonic()

    def stop(self) -> None:
        """Stop watching."""
        self._done.set()
        if self._thread.is_alive():
            self._thread.join(1.0)

    def _run(self) -> None:
        while not self._done.wait(self.timeout_s / 4):
            if time.monotonic() - self._last > self.timeout_s:
                self.fired = True
                try:
                    self._on_stall()
                finally:
                    self._done.set()


# -- playing ---------------------------------------------------------------------------
class _Stop(Exception):
    def __init__(self, status: str, message: str) -> None:
        self.status = status
        self.message = message
        super().__init__(message)


def _traj(times: np.ndarray, joints: tuple[str, ...], values: np.ndarray,
          meta: dict[str, Any]) -> AngleTrajectory:
    return AngleTrajectory(times.copy(), joints, values.copy(), meta)


def _period_stats(sent: np.ndarray, nominal: np.ndarray, targets: np.ndarray,
                  stats: TimingStats) -> None:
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
    joints = plan.joints
    meta = {"rate_hz": plan.rate_hz, "robot": type(robot).__name__,
            "stretch_factor": plan.stretch_factor}
    empty = np.zeros((0, len(joints)))
    stats = TimingStats(frames_planned=len(plan.times), reads_per_frame=plan.reads_per_frame,
                        period_s=1.0 / plan.rate_hz if plan.rate_hz else 0.0)

    def result(status: str, message: str, upto: int = 0, cmd: np.ndarray | None = None,
               fb: np.ndarray | None = None) -> PlaybackResult:
        m = {**meta, "status": status, "message": message}
        t = plan.times[:upto]
        return PlaybackResult(status, message,
                              _traj(t, joints, empty if cmd is None else cmd[:upto], m),
                              _traj(t, joints, empty if fb is None else fb[:upto], m),
                              plan.rate_hz, stats, plan.warnings, plan.stretch_factor)

    if plan.refused:
        return result("refused", "; ".join(p.text for p in plan.problems))
    if not start_speed_dps > 0:
        return result("refused", f"start speed must be positive, not {start_speed_dps}")
    clock: Clock = Clock()
    if not realtime:
        clock = VirtualClock(time.monotonic())
        if not robot.use_clock(clock):
            return result("refused", "realtime=False needs the simulated robot: a real robot "
                                     "can only be played in real time")
    if robot.estopped:
        return result("refused", "emergency stop is active: switch torque on first")
    try:
        with realtime_priority(rt_priority and realtime, plan.warnings):
            return _play(robot, plan, config, clock, stats, result, progress, stop_event,
                         start_speed_dps, watchdog_s)
    finally:
        if not realtime:
            robot.use_clock(Clock())


def _safe_stop(robot: Robot) -> str:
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


def _approach(robot: Robot, plan: PlaybackPlan, config: RobotConfig, clock: Clock,
              stop: Callable[[], None], start_speed_dps: float) -> None:
    """Move to the first frame at a capped speed, all joints arriving together, and wait."""
    joints = plan.joints
    present: dict[str, float] = {}
    for _ in range(3):
        present.update(robot.read_present([j for j in joints if j not in present]))
        if len(present) == len(joints):
            break
    missing = [j for j in joints if j not in present]
    if missing:
        raise RobotError(f"cannot read the present position of {', '.join(missing)}")
    stop()  # a stop during the reads above must not be undone by switching torque on
    robot.torque(True, joints, rearm=False)
    start = {j: float(plan.goals[0, i]) for i, j in enumerate(joints)}
    caps = {j: min(start_speed_dps, config.joints[j].max_speed_dps) for j in joints}
    duration = max(abs(start[j] - present[j]) / caps[j] for j in joints)
    if duration < 1e-3:
        robot.write_goals(start, {j: DPS_PER_SPEED_UNIT for j in joints})
        return
    speeds = {j: max(DPS_PER_SPEED_UNIT, abs(start[j] - present[j]) / duration) for j in joints}
    robot.write_goals(start, speeds)
    allowed = duration * 1.5 + 1.0
    t_end = clock.now() + allowed
    poll = 0.05
    t_next = clock.now() + min(duration, poll)
    while True:
        clock.sleep_until(t_next)
        stop()
        now = clock.now()
        got = robot.read_present(joints)
        far = [j for j in joints if j not in got or abs(got[j] - start[j]) > START_TOLERANCE_DEG]
        if not far:
            return
        if now > t_end:
            detail = ", ".join(f"{j} at {got[j]:.1f}° (goal {start[j]:.1f}°)" if j in got
                               else f"{j} unread" for j in far)
            raise RobotError(f"start pose not reached within {allowed:.1f} s: {detail}")
        t_next = now + poll


def _play(robot: Robot, plan: PlaybackPlan, config: RobotConfig, clock: Clock,
          stats: TimingStats, result: Callable[..., PlaybackResult], progress: Progress | None,
          stop_event: threading.Event | None, start_speed_dps: float,
          watchdog_s: float | None) -> PlaybackResult:
    joints = plan.joints
    n = len(plan.times)
    cmd = np.full((n, len(joints)), np.nan)
    fb = np.full((n, len(joints)), np.nan)
    sent = np.full(n, np.nan)
    targets = np.full(n, np.nan)
    period = 1.0 / plan.rate_hz
    watchdog: Watchdog | None = None
    k = -1
    wall0: float | None = None
    cpu0 = 0.0

    def check_stop() -> None:
        if watchdog is not None and watchdog.fired:
            raise _Stop("fault", watchdog.message)
        if robot.estopped:
            raise _Stop("stopped", "emergency stop: torque switched off")
        if stop_event is not None and stop_event.is_set():
            raise _Stop("stopped", "stopped on request; torque left on, holding the last goal")

    try:
        t_a = time.monotonic()
        _approach(robot, plan, config, clock, check_stop, start_speed_dps)
        stats.approach_s = time.monotonic() - t_a
        missed = dict.fromkeys(joints, 0)
        last_ok = dict.fromkeys(joints, clock.now())
        read_timeout = robot.read_timeout_s()
        if plan.reads_per_frame and read_timeout > period - READ_GUARD_S:
            plan.warnings.append(f"a position read may take up to {read_timeout * 1e3:.0f} ms "
                                 f"(its reply timeout), more than a {period * 1e3:.0f} ms "
                                 "frame: nothing is read back during the stream")
        rr = 0
        wd_timeout = watchdog_s if watchdog_s is not None else max(0.25, 10 * period)
        watchdog = Watchdog(wd_timeout, robot.emergency_stop).start()
        wall0, cpu0 = time.monotonic(), time.thread_time()
        t0 = clock.now() + period
        for k in range(n):
            target = t0 + plan.times[k]
            targets[k] = target
            if not clock.virtual and k < n - 1 and clock.now() > target + period:
                stats.frames_skipped += 1  # too late: drop it rather than burst to catch up
                watchdog.pet()
                continue
            clock.sleep_until(target)
            check_stop()
            goals = {j: float(plan.goals[k, i]) for i, j in enumerate(joints)}
            speeds = {j: float(plan.speeds[k, i]) for i, j in enumerate(joints)}
            t_send = clock.now()
            robot.write_goals(goals, speeds)
            sent[k] = t_send
            watchdog.pet()
            cmd[k] = plan.goals[k]
            stats.frames_sent += 1
            present: dict[str, float] | None = None
            if plan.reads_per_frame:
                present = {}
                # read round-robin while a read's whole timeout fits before the next frame
                frame_end = target + period - READ_GUARD_S
                for _ in range(plan.reads_per_frame):
                    t_read = max(time.monotonic(), robot.bus_free_at())
                    if not clock.virtual and t_read + read_timeout > frame_end:
                        break
                    j = joints[rr]
                    rr = (rr + 1) % len(joints)
                    got = robot.read_present([j], deadline=None if clock.virtual else frame_end)
                    if j in got:
                        present[j] = got[j]
                        missed[j] = 0
                        last_ok[j] = clock.now()
                        stats.reads_ok += 1
                        fb[k, joints.index(j)] = got[j]
                        continue
                    missed[j] += 1
                    stats.reads_failed += 1
                    silent = clock.now() - last_ok[j]
                    if missed[j] >= MAX_MISSED_READS and silent >= MISSED_FOR_S:
                        raise RobotError(f"{j}: servo id {config.joints[j].id} missed "
                                         f"{missed[j]} reads in a row ({silent:.2f} s "
                                         "without an answer)")
            if progress is not None:
                progress(k, n, goals, present)
        _period_stats(sent, plan.times, targets, stats)
        msg = (f"played {stats.frames_sent} frame{'' if stats.frames_sent == 1 else 's'} at "
               f"{plan.rate_hz:.1f} Hz"
               + (f" ({stats.frames_skipped} late frames dropped)" if stats.frames_skipped else ""))
        return result("completed", msg, n, cmd, fb)
    except _Stop as stop:
        message = stop.message
        if stop.status == "fault":
            message = f"{message}; {_safe_stop(robot)}"
        return _finish(stop.status, message, k, sent, plan, targets, stats, result, cmd, fb)
    except EmergencyStopped as exc:
        if watchdog is not None and watchdog.fired:  # the watchdog's stop refused the frame
            return _finish("fault", f"{watchdog.message}; {_safe_stop(robot)}", k, sent, plan,
                           targets, stats, result, cmd, fb)
        return _finish("stopped", str(exc), k, sent, plan, targets, stats, result, cmd, fb)
    except RobotError as exc:
        return _finish("fault", f"{exc}; {_safe_stop(robot)}", k, sent, plan, targets,
                       stats, result, cmd, fb)
    except BaseException:
        _safe_stop(robot)
        raise
    finally:
        if watchdog is not None:
            watchdog.stop()
        if wall0 is not None:  # the result holds this `stats`: a stopped stream's CPU counts too
            stats.stream_wall_s = time.monotonic() - wall0
            stats.stream_cpu_s = time.thread_time() - cpu0


def _finish(status: str, message: str, k: int, sent: np.ndarray, plan: PlaybackPlan,
            targets: np.ndarray, stats: TimingStats, result: Callable[..., PlaybackResult],
            cmd: np.ndarray, fb: np.ndarray) -> PlaybackResult:
    upto = max(0, k + 1) if k >= 0 and not np.isnan(sent[k]) else max(0, k)
    _period_stats(sent[:upto], plan.times[:upto], targets[:upto], stats)
    return result(status, message, upto, cmd, fb)
