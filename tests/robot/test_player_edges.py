"""The player at its edges (found by mutation testing, docs/testing.md): the watchdog's
checks and its thread, the approach's polls, tolerance and timeout, the late-frame rule and
the read guard at their boundaries, what each frame hands the robot, the missed-read limit,
the logs and messages of every way a replay ends, `safe_stop`'s words, `period_stats`, and the
plan's rate checks, frame times, clamping and speeds.

No test depends on the machine's speed (the one wall-clock check is that a watchdog's stop()
returns within its 1 s bound). A stream is driven on a `ManualClock`: a real-time clock to the
player (so the late-frame rule and the read guard apply) whose time moves only when the player
sleeps or the test moves it. It starts at 2**30 s and the frames run at 64 Hz, so every
deadline (2**30 + k/64) is an exact binary fraction and "exactly one period late" is exact.
Expected values are worked out by hand in each test from SPEC §7 / docs/robot.md:
approach within 1.5°, timeout 1.5 x the expected time + 1 s, a frame more than one period
late dropped (never the last), a read started only if its timeout ends READ_GUARD_S (1 ms)
before the next frame, a servo lost after 5 missed reads over 0.5 s.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import threading
import time

import numpy as np
import pytest
from helpers.robot import CFG, RIGHT, nine_joint_wave, sim_robot
from helpers.trajectories import ramp

from zeno_session.robot import player as player_mod
from zeno_session.robot import stream as stream_mod
from zeno_session.robot.base import Clock, EmergencyStopped, VirtualClock
from zeno_session.robot.control_table import DPS_PER_SPEED_UNIT
from zeno_session.robot.limits import Problem
from zeno_session.robot.plan import MAX_RATE_HZ, plan_playback, reads_per_frame
from zeno_session.robot.player import period_stats, play_trajectory, safe_stop
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.robot.sim import SimulatedRobot
from zeno_session.robot.stream import (
    READ_GUARD_S,
    Stopped,
    Stream,
    TimingStats,
    Watchdog,
    approach,
)
from zeno_session.trajectory import AngleTrajectory, arm_columns

LEFT = arm_columns("left")
BASE = 2.0 ** 30  # > any monotonic reading (34 years of uptime), exact in binary
RATE = 64.0  # period 1/64 s: exact in binary
P = 1.0 / RATE


class ManualClock(Clock):
    """A real-time clock to the player whose time moves only by `sleep_until` or the test."""

    virtual = False

    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


class NsClock(VirtualClock):
    """A virtual clock that counts whole nanoseconds, as `time.monotonic_ns` does."""

    def __init__(self) -> None:
        super().__init__(0.0)
        self.ns = 0

    def now(self) -> float:
        return self.ns / 1e9

    def sleep_until(self, t: float) -> None:
        self.ns = max(self.ns, round(t * 1e9))


class Recorder(SimulatedRobot):
    """Logs every read (clock time, joints asked, deadline) and write (time, goals, speeds)."""

    def __init__(self, config, **kw) -> None:
        super().__init__(config, **kw)
        self.read_log: list[tuple[float, tuple[str, ...] | None, float | None]] = []
        self.write_log: list[tuple[float, dict, dict | None]] = []

    def read_present(self, joints=None, *, deadline=None):
        self.read_log.append((self.clock.now(), None if joints is None else tuple(joints),
                              deadline))
        return super().read_present(joints, deadline=deadline)

    def write_goals(self, goals_deg, speeds_dps=None):
        self.write_log.append((self.clock.now(), dict(goals_deg),
                               None if speeds_dps is None else dict(speeds_dps)))
        super().write_goals(goals_deg, speeds_dps)


def left_ramp(robot: SimulatedRobot, duration: float = 1.0):
    """A left-arm ramp starting exactly where `robot` reads back (inside every limit): the
    approach then has nothing to move and leaves the clock where it was."""
    here = robot.read_present(LEFT)
    return ramp(duration=duration, start=tuple(here[j] for j in LEFT), cols=LEFT)


def make_stream(robot: SimulatedRobot, traj, progress=None, **kw) -> Stream:
    """A 64 Hz stream of `traj` on `robot` (already on a ManualClock at BASE); the watchdog
    (wall clock) is set far out of the way unless `watchdog_s` is given."""
    plan = plan_playback(traj, CFG, rate_hz=kw.pop("rate_hz", RATE), baud=robot.baud,
                         read_time_s=robot.read_time_s())
    assert not plan.refused, plan.problems
    kw.setdefault("watchdog_s", 60.0)
    return Stream(robot, plan, CFG, robot.clock, TimingStats(), progress=progress, **kw)


def run(stream: Stream) -> Stream:
    """setup, every update, close (always), as the player runs a stream."""
    try:
        stream.setup()
        for k in range(len(stream.plan.times)):
            stream.update(k)
    finally:
        stream.close()
    return stream


def manual_stream(robot: SimulatedRobot, traj, progress=None) -> Stream:
    return run(make_stream(robot, traj, progress))


def on_manual_clock(cls=SimulatedRobot, **kw):
    robot = cls(CFG, clock=ManualClock(BASE), **kw)
    robot.connect()
    return robot


def target(k: int) -> float:
    """Frame k's deadline on the manual clock: t0 = BASE + one period, then k periods."""
    return BASE + P + k * P


# -- records and the watchdog -------------------------------------------------------------
def test_timing_stats_to_dict_holds_every_field_and_the_cpu_fraction():
    stats = TimingStats(frames_sent=7, stream_wall_s=2.0, stream_cpu_s=0.5)
    d = stats.to_dict()
    assert set(d) == {f.name for f in dataclasses.fields(TimingStats)} | {"cpu_fraction"}
    assert d["frames_sent"] == 7 and d["cpu_fraction"] == 0.25  # 0.5 s CPU in 2 s
    assert TimingStats().to_dict()["cpu_fraction"] == 0.0  # no wall time: not a division


def test_stopped_says_why_as_any_exception_does():
    stop = Stopped("fault", "watchdog: the command stream stalled")
    assert (stop.status, stop.message) == ("fault", "watchdog: the command stream stalled")
    assert str(stop) == "watchdog: the command stream stalled"


class _FakeTime:
    def __init__(self, t: float) -> None:
        self.t = t

    def monotonic(self) -> float:
        return self.t


class _Waits:
    """Stands in for the watchdog's Event: each wait(dt) moves the fake time on by dt."""

    def __init__(self, clock: _FakeTime) -> None:
        self.clock, self.asked, self.flag = clock, [], False

    def wait(self, dt: float) -> bool:
        self.asked.append(dt)
        if not self.flag:
            self.clock.t += dt
        return self.flag

    def set(self) -> None:
        self.flag = True


def test_the_watchdog_checks_four_times_a_timeout_and_fires_once_past_it(monkeypatch):
    """timeout 1 s, checked every 0.25 s: at 1.0 s exactly the stream has not yet been silent
    for more than the timeout; the check at 1.25 s fires, once, and the watchdog ends. The
    timer runs from start(), not from when the watchdog was made."""
    fake = _FakeTime(100.0)
    monkeypatch.setattr(stream_mod, "time", fake)
    fired_at: list[float] = []
    wd = Watchdog(1.0, lambda: fired_at.append(fake.t))
    waits = _Waits(fake)
    wd._done = waits
    fake.t = 150.0  # made long before it is started
    wd.start()
    wd._thread.join(5.0)
    assert not wd._thread.is_alive()
    assert fired_at == [151.25] and wd.fired
    assert waits.asked == [0.25] * 6  # five checks, then the wait that sees it done
    assert wd.message == "watchdog: the command stream stalled for more than 1000 ms"


def test_stopping_a_watchdog_whose_stop_action_hangs_returns_within_a_second():
    entered, release = threading.Event(), threading.Event()

    def hangs() -> None:  # e.g. a torque-off stuck behind a bus that never frees
        entered.set()
        release.wait(10.0)

    wd = Watchdog(0.02, hangs).start()
    try:
        assert entered.wait(5.0)
        t0 = time.monotonic()
        wd.stop()
        took = time.monotonic() - t0
        assert took < 1.8, took  # join(1.0): bounded, whatever the stop action does
    finally:
        release.set()


def test_the_watchdog_is_a_daemon_thread_named_for_thread_dumps_and_ends_with_the_replay():
    # another test's watchdog may still be finishing on a loaded machine (its stop() waits
    # up to 1 s): only the thread this replay started counts
    before = set(threading.enumerate())
    seen: list[list[threading.Thread]] = []
    res = play_trajectory(sim_robot(), ramp(duration=0.1), CFG, realtime=False,
                          progress=lambda i, *_: seen.append(threading.enumerate())
                          if i == 1 else None)
    assert res.ok
    dogs = [t for t in seen[0] if t.name == "replay-watchdog" and t not in before]
    assert len(dogs) == 1 and dogs[0].daemon  # never keeps the interpreter alive
    assert not dogs[0].is_alive()  # stopped and joined when the replay ended


# -- the approach ---------------------------------------------------------------------------
def test_the_approach_polls_the_moved_joints_every_50_ms_until_all_are_there():
    """right_alpha 30° from where it reads, at 20 °/s (30 speed units of 0.666 °/s = 19.98
    °/s in the servo model): within 1.5° after 28.5 / 19.98 = 1.426 s, so the polls at
    0.05, 0.10, ..., 1.40 s find it far and the one at 1.45 s ends the approach. Only the
    four joints played are read (never the whole robot)."""
    robot = Recorder(CFG)
    robot.connect()
    here = robot.read_present(RIGHT)
    robot.read_log.clear()
    start = (here["right_alpha"] + 30.0, here["right_beta"], here["right_gamma"], 0.0)
    res = play_trajectory(robot, ramp(duration=0.1, start=start, speed=(0, 0, 0, 0)), CFG,
                          realtime=False, start_speed_dps=20.0)
    assert res.ok, res.message
    t_move = robot.write_log[0][0]  # the approach's goal write
    t_first_frame = robot.write_log[1][0]
    polls = [(t - t_move, j) for t, j, _ in robot.read_log[1:] if t < t_first_frame]
    assert [round(t, 9) for t, _ in polls] == [round(0.05 * k, 9) for k in range(1, 30)]
    assert all(j == RIGHT for _, j in polls)
    assert robot.read_log[0][1] == RIGHT  # the first read, before torque on
    # the stream starts one period after the last poll
    assert t_first_frame - t_move == pytest.approx(1.45 + 0.02, abs=1e-9)


def test_a_short_approach_checks_once_it_has_had_its_time():
    """A 0.6° move at 30 °/s takes 0.02 s (< one 50 ms poll): the one check is at 0.02 s,
    not at once (the joint is inside 1.5° from the start, so a check at once would pass)."""
    robot = Recorder(CFG)
    robot.connect()
    here = robot.read_present(RIGHT)
    robot.read_log.clear()
    start = (here["right_alpha"] + 0.6, here["right_beta"], here["right_gamma"], 0.0)
    res = play_trajectory(robot, ramp(duration=0.1, start=start, speed=(0, 0, 0, 0)), CFG,
                          realtime=False)
    assert res.ok, res.message
    t_move, t_first_frame = robot.write_log[0][0], robot.write_log[1][0]
    polls = [t - t_move for t, _j, _ in robot.read_log[1:] if t < t_first_frame]
    assert polls == [pytest.approx(0.6 / 30.0, abs=1e-9)]


class _ReadsAs(Recorder):
    """Reports `fixed` joints at fixed angles, and drops `unread` joints after the first read
    (the approach's first read needs every joint; its polls then miss them)."""

    def __init__(self, fixed: dict[str, float], unread: tuple[str, ...] = ()) -> None:
        super().__init__(CFG)
        self.fixed, self.unread, self.calls = fixed, unread, 0
        self.connect()

    def read_present(self, joints=None, **kw):
        got = super().read_present(joints, **kw)
        got.update({j: v for j, v in self.fixed.items() if j in got})
        self.calls += 1
        if self.calls > 1:
            for j in self.unread:
                got.pop(j, None)
        return got


@pytest.mark.parametrize(("reads", "ok"), [(3.5, True), (3.49, False)])
def test_a_joint_exactly_at_the_tolerance_counts_as_at_the_start_pose(reads, ok):
    """right_beta starts at 5.0° (the ramp's start); read back at 3.5° it is 1.5° off, which
    is within the tolerance (docs/robot.md: "within 1.5°"); at 3.49° it is not."""
    robot = _ReadsAs({"right_beta": reads})
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False)
    assert res.ok is ok, res.message
    if not ok:
        assert "start pose not reached" in res.message and "right_beta at 3.5° (goal 5.0°)" \
            in res.message


def test_the_timeout_message_names_each_joint_that_is_far_or_unread():
    """right_beta stuck at 0° with its goal at 30° (at 20 °/s: 1.5 s, allowed 1.5 x 1.5 + 1
    = 3.25 s, printed 3.2) and right_gamma unanswered after the first read."""
    robot = _ReadsAs({"right_beta": 0.0}, unread=("right_gamma",))
    res = play_trajectory(robot, ramp(start=(30.0, 30.0, 0.0, 15.0)), CFG, realtime=False,
                          start_speed_dps=20.0)
    assert res.status == "fault"
    assert res.message == ("start pose not reached within 3.2 s: right_beta at 0.0° (goal "
                           "30.0°), right_gamma unread; robot stopped (torque off)")
    assert robot.estopped and len(res.command) == 0


def test_the_approach_gives_up_only_once_more_than_the_allowed_time_has_passed():
    """The same stuck joint on a nanosecond clock (polls exactly every 0.05 s from 0): the
    poll at 3.25 s is at the limit, not past it; the fault comes at the next, 3.30 s."""
    clock = NsClock()
    robot = _ReadsAs({"right_beta": 0.0})
    robot.use_clock(clock)
    plan = plan_playback(ramp(start=(30.0, 30.0, 0.0, 15.0)), CFG)
    with pytest.raises(Exception, match=r"^start pose not reached within 3\.2 s") as err:
        approach(robot, plan, CFG, clock, lambda: None, 20.0)
    assert type(err.value).__name__ == "RobotError"
    assert clock.ns == 3_300_000_000


def test_the_approach_reads_each_joint_three_times_then_names_the_silent_ones():
    """Before torque comes on the player needs every joint's position: up to three reads
    (the later ones asking only for what is missing). Two failed reads are survived."""
    robot = sim_robot()
    robot.fail_reads("right_beta", 3)
    robot.fail_reads("right_gamma", 3)
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False)
    assert res.status == "fault"
    assert res.message == ("cannot read the present position of right_beta, right_gamma; "
                           "robot stopped (torque off)")
    assert robot.writes == 0 and len(res.command) == 0
    robot = sim_robot()
    robot.fail_reads("right_beta", 2)
    assert play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False).ok


def test_nothing_to_move_holds_the_start_at_the_slowest_speed_on_the_played_joints_only():
    """A left-arm replay starting where the arm reads back: one approach write, the start
    pose at the slowest moving speed (1 unit = 0.666 °/s; never 0 = full speed, never the
    max); torque is switched on for the left arm only."""
    robot = Recorder(CFG)
    robot.connect()
    here = robot.read_present(LEFT)
    traj = ramp(duration=0.1, start=tuple(here[j] for j in LEFT), cols=LEFT)
    res = play_trajectory(robot, traj, CFG, realtime=False)
    assert res.ok
    _t, goals, speeds = robot.write_log[0]
    assert goals == pytest.approx(here)
    assert speeds == pytest.approx(dict.fromkeys(LEFT, DPS_PER_SPEED_UNIT))
    torque = {j: s.torque_on for j, s in robot.status().items()}
    assert torque == {j: j in LEFT for j in CFG.joints}


def test_a_move_of_exactly_1_ms_at_the_cap_is_a_move():
    """right_alpha 0.001° from its goal at a 1 °/s cap: 1 ms, not under 1 ms, so it is moved
    at the cap (1 °/s, not the slowest speed) and its arrival checked once at 1 ms."""
    robot = _ReadsAs({"right_alpha": 0.0, "right_beta": 5.0, "right_gamma": 0.0,
                      "right_theta": 20.0})
    res = play_trajectory(robot, ramp(duration=0.1, start=(0.001, 5.0, 0.0, 20.0),
                                      speed=(0, 0, 0, 0)), CFG, realtime=False,
                          start_speed_dps=1.0)
    assert res.ok, res.message
    (t_move, _goals, speeds), (t_frame, _, _) = robot.write_log[:2]
    assert speeds["right_alpha"] == pytest.approx(1.0)
    assert speeds["right_beta"] == pytest.approx(DPS_PER_SPEED_UNIT)
    polls = [t - t_move for t, _j, _d in robot.read_log[1:] if t < t_frame]
    assert polls == [pytest.approx(0.001, abs=1e-9)]


class _StopsAsTorqueComesOn(SimulatedRobot):
    """An emergency stop (from another thread) arrives just as the player switches torque
    on, after its last stop check."""

    def torque(self, on, joints=None, *, rearm=True):
        if on:
            t = threading.Thread(target=self.emergency_stop)
            t.start()
            t.join()
        super().torque(on, joints, rearm=rearm)


def test_the_approachs_torque_on_never_rearms_a_stop_that_just_arrived():
    """docs/robot.md: the approach switches torque on with `rearm=False`, so a stop that
    arrives then ends the replay, stopped, torque off, nothing sent."""
    robot = _StopsAsTorqueComesOn(CFG)
    robot.connect()
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False)
    assert res.status == "stopped", res.message
    assert robot.estopped and robot.writes == 0 and len(res.command) == 0
    assert not any(s.torque_on for s in robot.status().values())


# -- the stream on a manual real-time clock ---------------------------------------------------
def test_a_frame_exactly_one_period_late_is_sent_later_ones_dropped_the_last_always_sent():
    """Frame 6's time is made to come exactly one period late (sent), frame 11's one period
    and 1/128 s late (dropped), and the last frame's three periods late (sent: it ends on
    the final pose)."""
    robot = on_manual_clock()
    traj = left_ramp(robot)
    clock = robot.clock

    def stall(k, n, *_):
        if k == 5:
            clock.t = target(6) + P
        elif k == 10:
            clock.t = target(11) + P + P / 2
        elif k == n - 2:
            clock.t = target(n - 1) + 3 * P

    stream = manual_stream(robot, traj, stall)
    n = len(stream.plan.times)
    assert n == 65  # 1 s at 64 Hz, both ends
    dropped = np.flatnonzero(np.isnan(stream.sent)).tolist()
    assert dropped == [11] and stream.stats.frames_skipped == 1
    assert np.isnan(stream.cmd[11]).all() and np.isfinite(np.delete(stream.cmd, 11, 0)).all()
    assert stream.stats.frames_sent == n - 1
    assert stream.sent[6] == target(6) + P and stream.sent[n - 1] == target(n - 1) + 3 * P
    np.testing.assert_array_equal(stream.cmd[-1], stream.plan.goals[-1])


class _BusyBus(SimulatedRobot):
    """Each read keeps the bus busy for its whole timeout (4 ms) after the frame's write."""

    def read_timeout_s(self) -> float:
        return 0.004

    def bus_free_at(self) -> float:
        return self.clock.now() + 0.004 * self.since_write

    def write_goals(self, goals_deg, speeds_dps=None):
        super().write_goals(goals_deg, speeds_dps)
        self.since_write = 0

    def read_present(self, joints=None, *, deadline=None):
        self.since_write = getattr(self, "since_write", 0) + 1
        self.deadlines = [*getattr(self, "deadlines", []), (tuple(joints or ()), deadline)]
        return super().read_present(joints, deadline=deadline)


def test_reads_stop_where_the_next_read_would_end_inside_the_guard_round_robin():
    """A 64 Hz frame (15.625 ms) leaves reads until 14.625 ms (1 ms guard). Reads of 4 ms
    each end at 4, 8 and 12 ms; a fourth would end at 16 ms: three of the four joints are
    read per frame, continuing round-robin (frame k reads joints 3k, 3k+1, 3k+2 mod 4), each
    with the frame's read deadline; the progress callback gets the three readings."""
    robot = on_manual_clock(_BusyBus)
    traj = left_ramp(robot, duration=0.5)  # 32 periods: frame k at k/64 s
    seen: list = []
    robot.deadlines = []
    stream = manual_stream(robot, traj, lambda k, n, goals, present: seen.append(present))
    stream_reads = robot.deadlines[1:]  # after the approach's one read
    n = len(stream.plan.times)
    assert stream.plan.reads_per_frame == 4  # the budget allows 4: the guard stops at 3
    assert len(stream_reads) == 3 * n and stream.stats.reads_ok == 3 * n
    for k in range(n):
        expected = [LEFT[(3 * k + m) % 4] for m in range(3)]
        assert [j for (j,), _ in stream_reads[3 * k:3 * k + 3]] == expected, k
        assert all(d == target(k) + P - READ_GUARD_S for _, d in stream_reads[3 * k:3 * k + 3])
        assert set(seen[k]) == set(expected)
        unread = LEFT.index(LEFT[(3 * k + 3) % 4])
        assert np.isnan(stream.fb[k, unread]) and np.isfinite(np.delete(stream.fb[k], unread)).all()


class _FreeAtGuard(SimulatedRobot):
    """The bus frees exactly at the read guard (1 ms before the next frame), and a read takes
    no time: a read then ends exactly at the guard."""

    def read_timeout_s(self) -> float:
        return 0.0

    def bus_free_at(self) -> float:
        return self.clock.now() + P - READ_GUARD_S


def test_a_read_that_ends_exactly_at_the_guard_is_started():
    robot = on_manual_clock(_FreeAtGuard)
    stream = manual_stream(robot, left_ramp(robot, duration=0.1))
    n = len(stream.plan.times)
    assert stream.stats.reads_ok == 4 * n and np.isfinite(stream.fb).all()


def test_each_frame_hands_the_robot_its_goals_and_moving_speeds():
    """The ramp moves at 30, 15, -10 and 20 °/s: every streamed frame's moving speeds are
    those (never left out, which would be each joint's max speed)."""
    robot = Recorder(CFG)
    robot.connect()
    traj = ramp(duration=0.2)
    res = play_trajectory(robot, traj, CFG, realtime=False)
    assert res.ok
    frames = robot.write_log[1:]
    assert len(frames) == len(traj)
    for k, (_t, goals, speeds) in enumerate(frames):
        assert goals == pytest.approx(dict(zip(RIGHT, traj.values[k], strict=True)))
        assert speeds == pytest.approx(dict(zip(RIGHT, (30.0, 15.0, 10.0, 20.0), strict=True)))
    # a virtual clock's time is not monotonic seconds: no read deadline is passed with it
    stream_reads = [d for _t, _j, d in robot.read_log[1:]]
    assert stream_reads and all(d is None for d in stream_reads)
    assert res.timing.reads_ok == 4 * len(traj) and res.timing.reads_failed == 0


def test_stop_messages_and_the_logs_of_a_stream_stopped_midway():
    """A stop request after frame 3 ends the stream at frame 4's check: frames 0..4 have
    their due times, the frames never reached have none (NaN); the messages are the ones
    docs/robot.md gives for a stop request and for an emergency stop between frames."""
    robot = on_manual_clock()
    stop = threading.Event()
    stream = make_stream(robot, left_ramp(robot, 0.5), lambda k, *_: stop.set() if k == 3
                         else None, stop_event=stop)
    with pytest.raises(Stopped) as err:
        run(stream)
    assert (err.value.status, err.value.message) == (
        "stopped", "stopped on request; torque left on, holding the last goal")
    assert stream.targets[:5].tolist() == [target(k) for k in range(5)]
    assert np.isnan(stream.targets[5:]).all() and np.isnan(stream.sent[4:]).all()
    assert stream.frames_logged() == 4
    robot = sim_robot()
    res = play_trajectory(robot, ramp(duration=0.5), CFG, realtime=False,
                          progress=lambda k, *_: robot.emergency_stop() if k == 3 else None)
    assert (res.status, res.message) == ("stopped", "emergency stop: torque switched off")
    assert len(res.command) == 4


@pytest.mark.parametrize(("rate", "timeout"), [(16.0, 0.625), (64.0, 0.25)])
def test_the_default_watchdog_is_10_periods_but_never_under_a_quarter_second(rate, timeout):
    """docs/robot.md: "no frame for max(0.25 s, 10 periods)"; at 16 Hz 10 periods = 0.625 s,
    at 64 Hz 0.156 s, raised to 0.25 s."""
    robot = on_manual_clock()
    stream = make_stream(robot, left_ramp(robot, 0.5), rate_hz=rate, watchdog_s=None)
    try:
        stream.setup()
        assert stream.watchdog is not None and stream.watchdog.timeout_s == timeout
    finally:
        stream.close()


class _ReadTimeout(SimulatedRobot):
    """Reads time out after `timeout_s`; the bus is free as soon as a frame is written."""

    timeout_s = P

    def read_timeout_s(self) -> float:
        return self.timeout_s

    def bus_free_at(self) -> float:
        return self.clock.now()


@pytest.mark.parametrize(("timeout_s", "warned"), [(P, True), (P - READ_GUARD_S, False)])
def test_a_read_timeout_that_cannot_end_before_the_guard_is_warned_and_nothing_is_read(
        timeout_s, warned):
    """A 15.625 ms read timeout in a 15.625 ms frame cannot end 1 ms before the next frame:
    the plan says so and no read is started; one of 14.625 ms just fits."""
    robot = on_manual_clock(_ReadTimeout)
    robot.timeout_s = timeout_s
    stream = manual_stream(robot, left_ramp(robot, 0.25))
    warning = [w for w in stream.plan.warnings if w.startswith("a position read may take")]
    if warned:
        assert warning == ["a position read may take up to 16 ms (its reply timeout), more "
                           "than a 16 ms frame: nothing is read back during the stream"]
        assert stream.stats.reads_ok == 0
    else:
        assert warning == [] and stream.stats.reads_ok > 0


def test_a_replay_reports_the_cpu_time_of_its_stream():
    res = play_trajectory(sim_robot(), ramp(duration=0.2), CFG, realtime=False)
    t = res.timing
    assert isinstance(t.stream_cpu_s, float) and 0.0 <= t.stream_cpu_s <= t.stream_wall_s + 0.01
    assert t.to_dict()["cpu_fraction"] == t.cpu_fraction >= 0.0


class _SlowReads(SimulatedRobot):
    read_s = 0.05

    def read_time_s(self) -> float:
        return self.read_s


def test_with_no_read_per_frame_progress_gets_none_and_nothing_is_read():
    """A 50 ms read does not fit next to a 20 ms frame's command: no reads at all, and the
    progress callback is told so (None), not handed an empty reading."""
    robot = _SlowReads(CFG)
    robot.connect()
    seen: list = []
    res = play_trajectory(robot, ramp(duration=0.1), CFG, realtime=False,
                          progress=lambda k, n, goals, present: seen.append(present))
    assert res.ok and len(seen) == 6 and all(p is None for p in seen)
    assert res.timing.reads_per_frame == 0 and res.timing.reads_ok == 0
    assert np.isnan(res.feedback.values).all()
    assert res.warnings == ["no position read fits in a 20 ms frame next to the command (a "
                            "read takes 50.0 ms here): the feedback log stays empty during the "
                            "stream; a slow USB adapter? see the connect warning"]


def test_the_no_read_warning_gives_the_frame_in_whole_ms():
    """At 3 Hz a frame is 333.3 ms (printed 333); a 300 ms read does not fit in its 80 %
    (266.7 ms) next to the command."""
    robot = _SlowReads(CFG)
    robot.read_s = 0.3
    robot.connect()
    plan = plan_playback(ramp(duration=1.0), CFG, rate_hz=3.0, read_time_s=robot.read_time_s())
    assert plan.reads_per_frame == 0
    assert plan.warnings[0].startswith("no position read fits in a 333 ms frame next to the "
                                       "command (a read takes 300.0 ms here)")


def test_a_servo_missing_5_reads_over_half_a_second_is_lost_at_the_fifth():
    """Nine joints, one 8 ms read per 20 ms frame (16 ms free after the 0.53 ms command):
    each joint is read every 9 frames (0.18 s). right_beta (index 1) stops answering after
    frame 0: misses at frames 1, 10, 19, 28, 37; at the fifth it has been silent since the
    stream's start, 38 periods = 0.76 s >= 0.5 s: lost, frames 0..37 logged."""
    robot = _SlowReads(CFG)
    robot.read_s = 0.008
    robot.connect()
    res = play_trajectory(robot, nine_joint_wave(1.2), CFG, realtime=False,
                          progress=lambda k, *_: robot.fail_reads("right_beta", 999)
                          if k == 0 else None)
    assert res.timing.reads_per_frame == 1
    assert res.status == "fault"
    assert res.message == ("right_beta: servo id 2 missed 5 reads in a row (0.76 s without an "
                           "answer); robot stopped (torque off)")
    assert len(res.command) == 38 and res.timing.reads_failed == 5


class _LosesPortAfterFrame0(SimulatedRobot):
    def write_goals(self, goals_deg, speeds_dps=None):
        super().write_goals(goals_deg, speeds_dps)
        if self.writes == 2:  # the approach's write, then frame 0's
            self.inject_port_loss()


def test_a_fault_right_after_the_first_frame_keeps_that_frame_in_the_logs():
    robot = _LosesPortAfterFrame0(CFG)
    robot.connect()
    traj = ramp(duration=0.2)
    res = play_trajectory(robot, traj, CFG, realtime=False)
    assert res.status == "fault" and res.message.startswith("simulated serial port lost")
    assert len(res.command) == 1
    np.testing.assert_allclose(res.command.values[0], traj.values[0])


def test_update_before_setup_is_refused():
    robot = sim_robot()
    plan = plan_playback(ramp(duration=0.1), CFG)
    stream = Stream(robot, plan, CFG, Clock(), TimingStats())
    with pytest.raises(RuntimeError, match=r"^Stream\.update\(\) before setup\(\)$"):
        stream.update(0)
    assert robot.writes == 0


# -- safe_stop ------------------------------------------------------------------------------
NOT_SENT = ("the torque-off could not be sent ({}): the servos may still hold their last "
            "goal; switch the robot's power off if it does not go limp")


class _StopFails(SimulatedRobot):
    def emergency_stop(self) -> None:
        raise OSError("adapter unplugged")


def test_safe_stop_says_when_the_torque_off_raised_and_why():
    robot = _StopFails(CFG)
    robot.connect()
    assert safe_stop(robot) == NOT_SENT.format("adapter unplugged")
    res = play_trajectory(robot, ramp(), CFG, realtime=False,
                          progress=lambda k, *_: robot.inject_alarm("right_beta") if k == 3
                          else None)
    assert res.status == "fault"
    assert res.message.endswith("; " + NOT_SENT.format("adapter unplugged"))
    assert re.match(r"servo 2 \(right_beta\) reports ", res.message), res.message


def test_safe_stop_says_when_the_robot_could_not_send_its_stop():
    robot = sim_robot()
    robot.stop_error = "write failed: port closed"  # as a serial robot records it
    assert safe_stop(robot) == NOT_SENT.format("write failed: port closed")
    assert safe_stop(sim_robot()) == "robot stopped (torque off)"


# -- period_stats ---------------------------------------------------------------------------
def test_period_stats_by_hand_skipping_unsent_frames_and_their_neighbours():
    """Six 20 ms frames, frame 2 never sent. Period errors only between consecutive sent
    frames: (0, 1) 21 - 20 = +1 ms, (3, 4) 16 - 20 = -4 ms, (4, 5) 19 - 20 = -1 ms; the
    1 -> 3 step spans a dropped frame and is left out. |errors| 1, 4, 1 ms: median 1, max 4,
    p99 by linear interpolation 1 + 0.98 x (4 - 1) = 3.94. Lateness (sent - due) 0, 1, 5, 1,
    0 ms: median 1, max 5."""
    nominal = np.arange(6) * 0.02
    sent = np.array([0.0, 0.021, np.nan, 0.065, 0.081, 0.1])
    stats = TimingStats()
    period_stats(sent, nominal, nominal.copy(), stats)
    assert stats.median_period_error_ms == pytest.approx(1.0)
    assert stats.p99_period_error_ms == pytest.approx(3.94)
    assert stats.max_period_error_ms == pytest.approx(4.0)
    assert stats.median_lateness_ms == pytest.approx(1.0)
    assert stats.max_lateness_ms == pytest.approx(5.0)


def test_period_stats_with_two_sent_frames_and_with_none():
    stats = TimingStats()
    period_stats(np.array([1.0, 1.023]), np.array([0.0, 0.02]), np.array([1.0, 1.02]), stats)
    assert stats.max_period_error_ms == pytest.approx(3.0)  # 23 ms for a 20 ms step
    assert stats.median_period_error_ms == pytest.approx(3.0)
    assert stats.max_lateness_ms == pytest.approx(3.0)
    empty = TimingStats()
    period_stats(np.full(3, np.nan), np.arange(3) * 0.02, np.arange(3) * 0.02, empty)
    assert empty == TimingStats()  # nothing sent: nothing to say


# -- how a replay ends: its message, record and stop ----------------------------------------
def test_a_completed_replay_says_how_many_frames_and_its_logs_carry_the_record():
    res = play_trajectory(sim_robot(), ramp(duration=0.2), CFG, realtime=False)
    assert res.message == "played 11 frames at 50.0 Hz"  # 0.2 s at 50 Hz, both ends
    record = {"rate_hz": 50.0, "robot": "SimulatedRobot", "stretch_factor": 1.0,
              "status": "completed", "message": "played 11 frames at 50.0 Hz"}
    assert res.command.meta == record and res.feedback.meta == record
    one = play_trajectory(sim_robot(), ramp(duration=0.0), CFG, realtime=False)
    assert one.message == "played 1 frame at 50.0 Hz" and len(one.command) == 1
    assert one.command.values.tolist() == [[10.0, 5.0, 0.0, 20.0]]  # the one sample, as is
    assert plan_playback(ramp(duration=0.0), CFG).goals.tolist() == [[10.0, 5.0, 0.0, 20.0]]
    nan = ramp(duration=0.2)
    nan.values[3, 1] = np.nan
    held = play_trajectory(sim_robot(), nan, CFG, realtime=False)
    assert held.warnings == ["1 NaN sample(s) held at the previous value"]


def test_a_replay_on_a_real_time_clock_says_how_many_late_frames_it_dropped(monkeypatch):
    robot = on_manual_clock()
    monkeypatch.setattr(player_mod, "Clock", lambda: robot.clock)
    res = play_trajectory(robot, left_ramp(robot), CFG, rate_hz=RATE, watchdog_s=60.0,
                          progress=lambda k, *_: setattr(robot.clock, "t", target(11) + 1.5 * P)
                          if k == 10 else None)
    assert res.ok
    assert res.message == "played 64 frames at 64.0 Hz (1 late frames dropped)"  # of 65


def test_a_stopped_replay_still_reports_how_it_kept_time(monkeypatch):
    """Frame 4 is sent half a period late (the clock jumps 1.5 periods after frame 3), then a
    stop request ends the replay: over frames 0..4 the lateness is 0, 0, 0, 0, 7.8125 ms
    (P/2 = 1/128 s) and so is the 3 -> 4 period error; p99 of 0, 0, 0, 7.8125 is
    0.97 x 7.8125 = 7.578125 ms (linear interpolation)."""
    robot = on_manual_clock()
    monkeypatch.setattr(player_mod, "Clock", lambda: robot.clock)
    stop = threading.Event()

    def progress(k, *_):
        if k == 3:
            robot.clock.t += 1.5 * P
        elif k == 4:
            stop.set()

    res = play_trajectory(robot, left_ramp(robot), CFG, rate_hz=RATE, watchdog_s=60.0,
                          stop_event=stop, progress=progress)
    assert res.status == "stopped" and len(res.command) == 5
    t = res.timing
    assert t.max_lateness_ms == pytest.approx(7.8125) and t.median_lateness_ms == 0.0
    assert t.max_period_error_ms == pytest.approx(7.8125)
    assert t.p99_period_error_ms == pytest.approx(7.578125) and t.median_period_error_ms == 0.0


def _wait_for_stop(robot) -> None:
    """Block (at most 5 s) until the watchdog has switched the robot off."""
    deadline = time.monotonic() + 5.0
    while not robot.estopped and time.monotonic() < deadline:
        time.sleep(0.005)
    assert robot.estopped


def test_a_stall_between_frames_is_a_watchdog_fault_and_the_robot_stopped():
    robot = sim_robot()
    res = play_trajectory(robot, ramp(), CFG, realtime=False, watchdog_s=0.05,
                          progress=lambda k, *_: _wait_for_stop(robot) if k == 3 else None)
    assert res.status == "fault"
    assert res.message == ("watchdog: the command stream stalled for more than 50 ms; "
                           "robot stopped (torque off)")
    assert len(res.command) == 4


class _WriteHook(SimulatedRobot):
    """Runs `hook(self)` before its `at`-th goal write (1 = the approach's)."""

    def __init__(self, at: int, hook) -> None:
        super().__init__(CFG)
        self.at, self.hook, self.n = at, hook, 0
        self.connect()

    def write_goals(self, goals_deg, speeds_dps=None):
        self.n += 1
        if self.n == self.at:
            self.hook(self)
        super().write_goals(goals_deg, speeds_dps)


def test_a_stall_inside_a_goal_write_is_a_watchdog_fault_not_a_stop():
    robot = _WriteHook(4, _wait_for_stop)  # the approach, frames 0 and 1, then frame 2 hangs
    res = play_trajectory(robot, ramp(), CFG, realtime=False, watchdog_s=0.05)
    assert res.status == "fault"
    assert res.message == ("watchdog: the command stream stalled for more than 50 ms; "
                           "robot stopped (torque off)")
    assert len(res.command) == 2


def test_an_emergency_stop_that_refuses_a_frame_ends_the_replay_stopped_saying_so():
    robot = _WriteHook(3, lambda r: r.emergency_stop())  # just before frame 1's write
    res = play_trajectory(robot, ramp(), CFG, realtime=False)
    assert (res.status, res.message) == ("stopped", str(EmergencyStopped(
        "emergency stop is active: torque is off; switch torque on to command the robot "
        "again")))
    assert len(res.command) == 1


def test_an_unexpected_error_still_switches_the_robot_off_and_is_raised():
    robot = sim_robot()

    def boom(k, *_):
        if k == 3:
            raise ValueError("a bug in the progress display")

    with pytest.raises(ValueError, match="a bug in the progress display"):
        play_trajectory(robot, ramp(), CFG, realtime=False, progress=boom)
    assert robot.estopped and not any(s.torque_on for s in robot.status().values())


# -- what play_trajectory plans with and refuses ---------------------------------------------
class _Bus57600(SimulatedRobot):
    """A robot whose bus runs at 57,600 bps whatever the config says (as `SerialRobot(cfg,
    port, 57600)` would)."""

    @property
    def baud(self) -> int:
        return 57600


def test_the_plan_uses_the_robots_own_baud_rate_and_the_rate_asked_for():
    """9 servos at 57,600 bps: the goal + speed SYNC_WRITE is 8 + 9 x 5 = 53 B = 9.201 ms,
    and this robot says a read takes 1.66 ms (the config's, at 1 Mbps): 80 % of a frame
    holds both up to 0.8 / 10.861 ms = 73.7 Hz, so 100 Hz is refused (at the config's 1 Mbps
    the limit would be 365 Hz). 25 Hz asked: 0.4 s in 11 frames, 40 ms apart."""
    robot = _Bus57600(CFG)
    robot.connect()
    res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=100, realtime=False)
    assert res.status == "refused" and robot.writes == 0
    assert "exceeds the bus limit of 73.7 Hz for 9 servos at 57600 bps" in res.message
    res = play_trajectory(sim_robot(), nine_joint_wave(), CFG, rate_hz=25, realtime=False)
    assert res.ok and res.rate_hz == 25.0 and len(res.command) == 11
    assert res.timing.period_s == 0.04 and res.timing.frames_planned == 11


def test_a_refused_replay_names_every_problem_and_keeps_its_record():
    """Two joints too fast (90° and 50° in 0.25 s: 360 and 200 °/s against 180): both
    named, joined by "; "."""
    robot = sim_robot()
    fast = AngleTrajectory(np.array([0.0, 0.25, 0.5]), RIGHT,
                           np.array([[0.0, 0, 0, 10], [90.0, 50, 0, 10], [90.0, 50, 0, 10]]))
    res = play_trajectory(robot, fast, CFG, realtime=False)
    assert res.status == "refused"
    assert res.message == ("right_alpha: 360°/s at t=0.00 s exceeds its max speed 180°/s; "
                           "right_beta: 200°/s at t=0.00 s exceeds its max speed 180°/s")
    assert res.timing == TimingStats()  # nothing planned: no frames, no period
    assert res.rate_hz == 0.0 and res.command.meta["rate_hz"] == 0.0
    assert res.command.meta["robot"] == "SimulatedRobot"
    assert res.command.meta["status"] == "refused" and len(res.command) == 0


@pytest.mark.parametrize("speed", [0.0, -5.0])
def test_a_start_speed_that_is_not_positive_is_refused(speed):
    robot = sim_robot()
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False, start_speed_dps=speed)
    assert (res.status, res.message) == ("refused", f"start speed must be positive, not {speed}")
    assert res.timing.frames_planned == 11 and res.timing.period_s == 0.02
    assert res.command.meta["robot"] == "SimulatedRobot" and robot.writes == 0


def test_a_slow_start_speed_under_1_deg_per_s_is_allowed():
    robot = Recorder(CFG)
    robot.connect()
    here = robot.read_present(LEFT)
    traj = ramp(duration=0.1, start=tuple(here[j] + 0.2 for j in LEFT), cols=LEFT)
    res = play_trajectory(robot, traj, CFG, realtime=False, start_speed_dps=0.5)
    assert res.ok, res.message
    # below the servo's slowest speed unit: it moves at that unit (0 would be full speed)
    assert robot.write_log[0][2] == pytest.approx(dict.fromkeys(LEFT, DPS_PER_SPEED_UNIT))


def test_a_virtual_clock_on_a_serial_robot_is_refused_with_the_record():
    serial = SerialRobot(CFG, "/dev/null-not-used", 1_000_000)
    res = play_trajectory(serial, ramp(duration=0.2), CFG, realtime=False)
    assert res.status == "refused" and res.message.startswith("realtime=False needs the sim")
    assert res.timing.frames_planned == 11 and res.command.meta["robot"] == "SerialRobot"


def test_real_time_priority_is_asked_for_only_when_wanted(monkeypatch):
    """By default a replay streams under the normal scheduler (SCHED_FIFO only with
    rt_priority=True); driven here by a manual real-time clock, so no time passes."""
    robot = on_manual_clock()
    monkeypatch.setattr(player_mod, "Clock", lambda: robot.clock)
    before = os.sched_getscheduler(0)
    seen: list[int] = []
    res = play_trajectory(robot, left_ramp(robot, 0.1), CFG, watchdog_s=60.0,
                          progress=lambda *_: seen.append(os.sched_getscheduler(0)))
    assert res.ok and seen and set(seen) == {before}
    assert not any("real-time priority" in w for w in res.warnings)


def test_with_rt_priority_the_stream_runs_under_sched_fifo_or_says_why_not(monkeypatch):
    robot = on_manual_clock()
    monkeypatch.setattr(player_mod, "Clock", lambda: robot.clock)
    before = os.sched_getscheduler(0)
    seen: list[int] = []
    res = play_trajectory(robot, left_ramp(robot, 0.1), CFG, watchdog_s=60.0, rt_priority=True,
                          progress=lambda *_: seen.append(os.sched_getscheduler(0)))
    assert res.ok and os.sched_getscheduler(0) == before  # given back afterwards
    refused = [w for w in res.warnings if w.startswith("real-time priority not available")]
    assert set(seen) == {os.SCHED_FIFO} or (refused and set(seen) == {before})

    def not_permitted(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", not_permitted)  # no CAP_SYS_NICE
    robot = on_manual_clock()
    monkeypatch.setattr(player_mod, "Clock", lambda: robot.clock)
    res = play_trajectory(robot, left_ramp(robot, 0.1), CFG, watchdog_s=60.0, rt_priority=True)
    assert res.ok
    assert res.warnings == ["real-time priority not available ([Errno 1] Operation not "
                            "permitted); using normal scheduling"]


def test_a_virtual_replay_gives_the_robot_its_wall_clock_back():
    robot = sim_robot()
    assert play_trajectory(robot, ramp(duration=0.1), CFG, realtime=False).ok
    assert not robot.clock.virtual


def test_an_emergency_stopped_robot_and_a_virtual_clock_on_a_real_robot_are_refused_saying_so():
    robot = sim_robot()
    robot.emergency_stop()
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False)
    assert (res.status, res.message) == ("refused",
                                         "emergency stop is active: switch torque on first")
    assert res.command.meta["robot"] == "SimulatedRobot" and robot.writes == 0
    assert res.timing.frames_planned == 11 and res.timing.period_s == 0.02
    serial = SerialRobot(CFG, "/dev/null-not-used", 1_000_000)
    res = play_trajectory(serial, ramp(duration=0.2), CFG, realtime=False)
    assert res.message == ("realtime=False needs the simulated robot: a real robot can only be "
                           "played in real time")


# -- the plan's rate ---------------------------------------------------------------------------
@pytest.mark.parametrize("rate", [0.0, -5.0, math.inf, math.nan])
def test_a_rate_that_is_not_a_positive_number_is_refused(rate):
    plan = plan_playback(ramp(duration=0.2), CFG, rate_hz=rate)
    assert plan.problems == [Problem("rate", "", f"rate must be a positive number of Hz, "
                                                 f"not {rate}")]


def test_a_slow_rate_under_1_hz_is_allowed():
    """0.5 Hz over 2 s: frames at 0 and 2 s (the final pose)."""
    plan = plan_playback(ramp(duration=2.0), CFG, rate_hz=0.5)
    assert not plan.refused and plan.times.tolist() == [0.0, 2.0]


def test_a_control_rate_exactly_at_the_bus_limit_is_kept_without_a_warning():
    """With no USB latency a 4-servo frame (28 B = 0.28 ms at 1 Mbps) and a read (0.66 ms)
    fit 80 % of a frame up to 851 Hz, so the limit is the 500 Hz ceiling; a control rate of
    500 Hz is at the limit, not above it: kept, no "rate lowered" warning."""
    cfg = dataclasses.replace(CFG, bus=dataclasses.replace(CFG.bus, rate_hz=MAX_RATE_HZ,
                                                           latency_ms=0))
    plan = plan_playback(ramp(duration=0.1), cfg)
    assert plan.bus_limit_hz == MAX_RATE_HZ == 500.0
    assert plan.rate_hz == 500.0 and plan.warnings == []
    asked = plan_playback(ramp(duration=0.1), cfg, rate_hz=500.0)  # asked for: not refused
    assert not asked.refused and asked.rate_hz == 500.0


def test_reads_that_exactly_fill_the_free_time_all_fit():
    """400 Hz, 2 servos at 1 Mbps: 80 % of 2.5 ms = 2 ms, minus the 18 B = 0.18 ms command
    leaves 1.82 ms: exactly two reads of 0.91 ms (in floating point a hair either side of 2)."""
    assert reads_per_frame(400.0, 1_000_000, 2, 0.00091) == 2
    assert reads_per_frame(400.0, 1_000_000, 2, 0.00091 * 1.001) == 1



def test_a_rate_above_the_bus_limit_is_refused_saying_the_limit():
    """docs/robot.md: 9 servos at 57,600 bps: 53 B frame (9.201 ms) + one 4.278 ms read in
    80 % of a frame: 59.35 Hz. A refused plan still says its limit, with no frames."""
    traj = nine_joint_wave()
    plan = plan_playback(traj, CFG, baud=57600, rate_hz=100)
    assert plan.problems == [Problem(
        "rate", "", "rate 100 Hz exceeds the bus limit of 59.4 Hz for 9 servos at 57600 bps "
        "(goal + speed frame and one read per frame)")]
    assert plan.bus_limit_hz == pytest.approx(59.35, abs=0.01)
    assert (plan.rate_hz, plan.reads_per_frame, len(plan.times)) == (0.0, 0, 0)
    assert plan.goals.shape == plan.speeds.shape == (0, 9)


def test_the_bus_limit_of_a_one_joint_trajectory_counts_one_servo():
    """torso alone at 57,600 bps: 8 + 5 = 13 B = 2.257 ms + a 4.278 ms read: 0.8 / 6.535 ms
    = 122.4 Hz (two servos would give 108.1 Hz)."""
    traj = AngleTrajectory(np.array([0.0, 0.5]), ("torso",), np.array([[0.0], [5.0]]))
    plan = plan_playback(traj, CFG, baud=57600)
    assert plan.bus_limit_hz == pytest.approx(122.4, abs=0.05)


# -- the plan's frames ---------------------------------------------------------------------
def _two_samples(duration: float, a0: float = 10.0, a1: float = 11.0):
    return AngleTrajectory(np.array([0.0, duration]), RIGHT,
                           np.array([[a0, 0.0, 0.0, 10.0], [a1, 0.0, 0.0, 10.0]]))


def test_a_last_step_of_a_quarter_period_stretches_the_last_frame_more_adds_one():
    """At 64 Hz: 10 periods + 1/256 s (exactly a quarter period over) ends by stretching the
    tenth step to the final time (11 frames); 10 periods + half a period adds a frame (12)."""
    quarter = plan_playback(_two_samples(10 / 64 + 1 / 256), CFG, rate_hz=64)
    assert quarter.times.tolist() == [k / 64 for k in range(10)] + [10 / 64 + 1 / 256]
    half = plan_playback(_two_samples(10 / 64 + 1 / 128), CFG, rate_hz=64)
    assert half.times.tolist() == [k / 64 for k in range(11)] + [10 / 64 + 1 / 128]


def test_the_last_frame_is_exactly_on_the_trajectorys_end():
    """Timestamps 12.3 s .. 13.0 s: the trajectory lasts 13.0 - 12.3 = 0.6999999999999993 s
    in floating point, just under 35 periods at 50 Hz; the last frame is at that time, not at
    35 / 50 = 0.7 s (which it was before: the rounding went the other way)."""
    traj = AngleTrajectory(np.array([12.3, 13.0]), RIGHT, _two_samples(1.0).values)
    plan = plan_playback(traj, CFG)
    assert 13.0 - 12.3 < 0.7 and len(plan.times) == 36
    assert plan.times[-1] == 13.0 - 12.3
    assert plan.times[-2] == 34 / 50


def test_goals_are_interpolated_between_the_clamped_samples():
    """right_alpha -60° -> 0° over 1 s is played as -45° -> 0° (its limit is -45°): -22.5° at
    0.5 s; right_beta 200° -> 100° as 120° -> 100° (limit 120°): 110° at 0.5 s."""
    traj = AngleTrajectory(np.array([0.0, 1.0]), RIGHT,
                           np.array([[-60.0, 200.0, 0.0, 10.0], [0.0, 100.0, 0.0, 10.0]]))
    plan = plan_playback(traj, CFG)
    assert plan.goals[25, :2].tolist() == pytest.approx([-22.5, 110.0])
    assert plan.goals[0, :2].tolist() == [-45.0, 120.0]


def test_the_frames_of_a_trajectory_whose_clock_does_not_start_at_0():
    """Video timestamps 12.3 s .. 12.5 s: frames from 0 to 0.2 s, on the samples' values."""
    t = 12.3 + np.arange(11) / 50.0
    traj = AngleTrajectory(t, RIGHT, np.column_stack([np.arange(11.0), np.zeros(11),
                                                      np.zeros(11), np.full(11, 10.0)]))
    plan = plan_playback(traj, CFG)
    assert len(plan.times) == 11 and plan.times[-1] == pytest.approx(0.2, abs=1e-12)
    assert plan.goals[:, 0] == pytest.approx(np.arange(11.0))


def test_moving_speeds_step_by_step_never_0_and_never_over_the_max():
    """Samples 20 ms apart (50 Hz frames on the samples): right_alpha steps 1, 2, 3° = 50,
    100, 150 °/s, frame 0 taking frame 1's speed; a joint that stays put gets the slowest
    speed unit (0.666 °/s: 0 would be full speed); a two-frame plan has its step's speed."""
    traj = AngleTrajectory(np.arange(4) / 50.0, RIGHT,
                           np.array([[0.0, 0, 0, 10], [1.0, 0, 0, 10], [3.0, 0, 0, 10],
                                     [6.0, 0, 0, 10]]))
    plan = plan_playback(traj, CFG)
    assert plan.speeds[:, 0].tolist() == pytest.approx([50.0, 50.0, 100.0, 150.0])
    assert plan.speeds[:, 1].tolist() == [DPS_PER_SPEED_UNIT] * 4
    two = plan_playback(_two_samples(0.02), CFG)
    assert two.speeds[:, 0].tolist() == pytest.approx([50.0, 50.0])
    # at the speed cap within the check's rounding allowance: played, speeds capped at 180
    at_cap = AngleTrajectory(np.array([0.0, 0.25, 0.5]), RIGHT,
                             np.array([[0.0, 0, 0, 10], [45.0 * (1 + 1e-12), 0, 0, 10],
                                       [90.0 * (1 + 1e-12), 0, 0, 10]]))
    capped = plan_playback(at_cap, CFG)
    assert not capped.refused and capped.speeds[:, 0].max() == 180.0


def test_unknown_joints_and_empty_trajectories_are_refused_before_anything_else():
    wrist = AngleTrajectory(np.array([0.0, 0.5]), ("right_wrist",), np.array([[0.0], [500.0]]))
    plan = plan_playback(wrist, CFG)
    assert plan.refused and len(plan.times) == 0
    assert plan.problems == [Problem("column", "right_wrist", "right_wrist: no such joint in "
                                     f"the robot config ({CFG.source})")]
    empty = plan_playback(AngleTrajectory(np.zeros(0), RIGHT, np.zeros((0, 4))), CFG)
    assert empty.refused and empty.problems == [Problem("empty", "", "trajectory has no "
                                                                     "samples")]


def test_a_stretched_plan_says_by_how_much():
    """360 °/s against 180 (-40° to 140° in 0.5 s): stretched by 2 x SPEED_MARGIN (1.01) =
    2.020."""
    fast = ramp(duration=0.5, speed=(360.0, 0.0, 0.0, 0.0), start=(-40.0, 0, 0, 0))
    plan = plan_playback(fast, CFG, stretch=True)
    assert plan.warnings == ["time-stretched ×2.020 to respect the joints' max speeds"]


def test_a_joint_held_at_its_lower_limit_is_planned_exactly_at_it():
    """right_beta at its -10° limit for 0.3 s: interpolating -10 and -10 can round to one
    unit below (-10 x (1 - w) + -10 x w in floating point); the plan clamps again."""
    traj = AngleTrajectory(np.array([0.0, 0.3]), RIGHT,
                           np.array([[0.0, -10.0, 0.0, 10.0], [0.0, -10.0, 0.0, 10.0]]))
    plan = plan_playback(traj, CFG)
    assert len(plan.times) == 16 and (plan.goals[:, 1] >= -10.0).all()  # never below
    assert plan.goals[:, 1] == pytest.approx(np.full(16, -10.0))


def test_the_read_timeout_warning_rounds_to_whole_ms():
    """A 40.49 ms read timeout in a 40.486 ms frame (24.7 Hz): both print as 40 ms."""
    robot = on_manual_clock(_ReadTimeout)
    robot.timeout_s = 0.04049
    stream = make_stream(robot, left_ramp(robot, 0.5), rate_hz=24.7)
    try:
        stream.setup()
    finally:
        stream.close()
    assert stream.plan.warnings == ["a position read may take up to 40 ms (its reply timeout), "
                                    "more than a 40 ms frame: nothing is read back during the "
                                    "stream"]


def test_a_joint_held_at_its_upper_limit_is_planned_exactly_at_it():
    """right_beta at its 120° limit for 0.7 s: one interpolated frame rounds a unit above
    (the plan clamps it again; rounding below stays, inside the limits)."""
    traj = AngleTrajectory(np.array([0.0, 0.7]), RIGHT,
                           np.array([[0.0, 120.0, 0.0, 10.0], [0.0, 120.0, 0.0, 10.0]]))
    plan = plan_playback(traj, CFG)
    assert len(plan.times) == 36 and (plan.goals[:, 1] <= 120.0).all()  # never above
    assert plan.goals[:, 1] == pytest.approx(np.full(36, 120.0))
