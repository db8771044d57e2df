"""The player's stream loop (SPEC §7): approach the start pose, then one update per frame.

`Stream` is a control loop in pypot's setup/update shape: `setup` moves the robot to the
first frame at a capped speed and starts the watchdog; `update(k)` waits for frame k's
absolute deadline (a frame already a period late is dropped, not queued), sends its goals and
moving speeds, and reads present positions round-robin as the bus budget allows. Every wait
ends in `check_stop`, which raises `Stopped` on an emergency stop, a stop request or a fired
watchdog; a servo that stays silent raises `RobotError`. The logs (`cmd`, `fb`, send times)
and `TimingStats` are filled as it goes, so whoever ends the stream keeps what was recorded.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from zeno_session.errors import RobotError
from zeno_session.robot.base import Clock, Robot
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.control_table import DPS_PER_SPEED_UNIT
from zeno_session.robot.plan import PlaybackPlan

#: a read is started only if its whole timeout ends this long before the next frame is due
#: (half duplex: a frame never starts while a status packet may still come)
READ_GUARD_S = 0.001
DEFAULT_START_SPEED_DPS = 30.0
#: a joint counts as at the start pose within this many degrees
START_TOLERANCE_DEG = 1.5
#: a servo that misses this many reads in a row, over at least MISSED_FOR_S, is lost
MAX_MISSED_READS = 5
MISSED_FOR_S = 0.5

Progress = Callable[[int, int, dict[str, float], dict[str, float] | None], None]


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


class Stopped(Exception):
    """The stream ended before its last frame: `status` "stopped" or "fault", and why."""

    def __init__(self, status: str, message: str) -> None:
        self.status = status
        self.message = message
        super().__init__(message)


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


def approach(robot: Robot, plan: PlaybackPlan, config: RobotConfig, clock: Clock,
             check_stop: Callable[[], None], start_speed_dps: float) -> None:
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
    check_stop()  # a stop during the reads above must not be undone by switching torque on
    robot.torque(True, joints, rearm=False)
    start = {j: float(plan.goals[0, i]) for i, j in enumerate(joints)}
    caps = {j: min(start_speed_dps, config.joints[j].max_speed_dps) for j in joints}
    duration = max(abs(start[j] - present[j]) / caps[j] for j in joints)
    if duration < 1e-3:
        robot.write_goals(start, {j: DPS_PER_SPEED_UNIT for j in joints})
        return
    speeds = {j: max(DPS_PER_SPEED_UNIT, abs(start[j] - present[j]) / duration) for j in joints}
    robot.write_goals(start, speeds)
    _wait_at_start(robot, start, clock, check_stop, duration)


def _wait_at_start(robot: Robot, start: dict[str, float], clock: Clock,
                   check_stop: Callable[[], None], duration: float) -> None:
    """Poll until every joint is within START_TOLERANCE_DEG of `start` (bounded in time)."""
    joints = list(start)
    allowed = duration * 1.5 + 1.0
    t_end = clock.now() + allowed
    poll = 0.05
    t_next = clock.now() + min(duration, poll)
    while True:
        clock.sleep_until(t_next)
        check_stop()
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


class Stream:
    """One playback's stream: `setup()`, `update(k)` for every frame, `close()` (always)."""

    def __init__(self, robot: Robot, plan: PlaybackPlan, config: RobotConfig, clock: Clock,
                 stats: TimingStats, *, progress: Progress | None = None,
                 stop_event: threading.Event | None = None,
                 start_speed_dps: float = DEFAULT_START_SPEED_DPS,
                 watchdog_s: float | None = None) -> None:
        self.robot, self.plan, self.config, self.clock, self.stats = (robot, plan, config,
                                                                      clock, stats)
        self.progress, self.stop_event = progress, stop_event
        self.start_speed_dps, self.watchdog_s = start_speed_dps, watchdog_s
        n, n_joints = len(plan.times), len(plan.joints)
        self.cmd = np.full((n, n_joints), np.nan)  # goals as sent
        self.fb = np.full((n, n_joints), np.nan)  # present positions read back
        self.sent = np.full(n, np.nan)  # when each frame went out (clock time)
        self.targets = np.full(n, np.nan)  # when each frame was due
        self.period = 1.0 / plan.rate_hz
        self.watchdog: Watchdog | None = None
        self.k = -1  # the frame being (or last) handled
        self._last = n - 1  # index of the final frame (never dropped: it ends on the pose)
        self._t0 = 0.0
        self._rr = 0
        self._missed = dict.fromkeys(plan.joints, 0)
        self._last_ok: dict[str, float] = {}
        self._read_timeout = 0.0
        self._wall0: float | None = None
        self._cpu0 = 0.0

    def check_stop(self) -> None:
        """Raise `Stopped` if the watchdog fired, the robot was e-stopped or a stop was asked."""
        if self.watchdog is not None and self.watchdog.fired:
            raise Stopped("fault", self.watchdog.message)
        if self.robot.estopped:
            raise Stopped("stopped", "emergency stop: torque switched off")
        if self.stop_event is not None and self.stop_event.is_set():
            raise Stopped("stopped", "stopped on request; torque left on, holding the last goal")

    def setup(self) -> None:
        """Approach the start pose, then arm the watchdog and start the frame clock."""
        t_a = time.monotonic()
        approach(self.robot, self.plan, self.config, self.clock, self.check_stop,
                 self.start_speed_dps)
        self.stats.approach_s = time.monotonic() - t_a
        self._last_ok = dict.fromkeys(self.plan.joints, self.clock.now())
        self._read_timeout = self.robot.read_timeout_s()
        if self.plan.reads_per_frame and self._read_timeout > self.period - READ_GUARD_S:
            self.plan.warnings.append(
                f"a position read may take up to {self._read_timeout * 1e3:.0f} ms (its reply "
                f"timeout), more than a {self.period * 1e3:.0f} ms frame: nothing is read "
                "back during the stream")
        timeout = self.watchdog_s if self.watchdog_s is not None else max(0.25, 10 * self.period)
        self.watchdog = Watchdog(timeout, self.robot.emergency_stop).start()
        self._wall0, self._cpu0 = time.monotonic(), time.thread_time()
        self._t0 = self.clock.now() + self.period

    def update(self, k: int) -> None:
        """Frame k: wait for its deadline (or drop it when a period late), send, read back."""
        self.k = k
        plan, clock, stats, watchdog = self.plan, self.clock, self.stats, self.watchdog
        if watchdog is None:
            raise RuntimeError("Stream.update() before setup()")
        target = self._t0 + plan.times[k]
        self.targets[k] = target
        if not clock.virtual and k < self._last and clock.now() > target + self.period:
            stats.frames_skipped += 1  # too late: drop it rather than burst to catch up
            watchdog.pet()
            return
        clock.sleep_until(target)
        self.check_stop()
        joints = plan.joints
        row, speed_row = plan.goals[k], plan.speeds[k]
        goals = {j: float(row[i]) for i, j in enumerate(joints)}
        speeds = {j: float(speed_row[i]) for i, j in enumerate(joints)}
        t_send = clock.now()
        self.robot.write_goals(goals, speeds)
        self.sent[k] = t_send
        watchdog.pet()
        self.cmd[k] = row
        stats.frames_sent += 1
        present = self._read_back(k, target + self.period - READ_GUARD_S) \
            if plan.reads_per_frame else None
        if self.progress is not None:
            self.progress(k, self._last + 1, goals, present)

    def _read_back(self, k: int, frame_end: float) -> dict[str, float]:
        """Read joints round-robin while a read's whole timeout fits before `frame_end`."""
        robot, clock, stats, joints = self.robot, self.clock, self.stats, self.plan.joints
        missed, last_ok, fb_row = self._missed, self._last_ok, self.fb[k]
        virtual, timeout = clock.virtual, self._read_timeout
        present: dict[str, float] = {}
        for _ in range(self.plan.reads_per_frame):
            t_read = max(time.monotonic(), robot.bus_free_at())
            if not virtual and t_read + timeout > frame_end:
                break
            i = self._rr
            j = joints[i]
            self._rr = (i + 1) % len(joints)
            got = robot.read_present([j], deadline=None if virtual else frame_end)
            if j in got:
                present[j] = fb_row[i] = got[j]
                missed[j] = 0
                last_ok[j] = clock.now()
                stats.reads_ok += 1
                continue
            missed[j] += 1
            stats.reads_failed += 1
            silent = clock.now() - last_ok[j]
            if missed[j] >= MAX_MISSED_READS and silent >= MISSED_FOR_S:
                raise RobotError(f"{j}: servo id {self.config.joints[j].id} missed "
                                 f"{missed[j]} reads in a row ({silent:.2f} s without "
                                 "an answer)")
        return present

    def frames_logged(self) -> int:
        """How many frames (from the first) the logs cover: up to the last one handled,
        counting it only if it was sent."""
        k = self.k
        return max(0, k + 1) if k >= 0 and not np.isnan(self.sent[k]) else max(0, k)

    def close(self) -> None:
        """Stop the watchdog and record the stream's wall and CPU time (a stopped stream's
        CPU counts too)."""
        if self.watchdog is not None:
            self.watchdog.stop()
        if self._wall0 is not None:
            self.stats.stream_wall_s = time.monotonic() - self._wall0
            self.stats.stream_cpu_s = time.thread_time() - self._cpu0
