"""The trajectory player: planning within limits and bus rate, approach, streaming, faults.

Most cases run the simulated robot on a virtual clock (`realtime=False`, instant and
deterministic); a few play in real time on the simulated robot and on the serial robot
through the pty emulator, with no timing asserts (timing goals are in the benchmark).
"""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest
from helpers.robot import CFG, RIGHT, emulated_serial_robot, nine_joint_wave, sim_robot
from helpers.trajectories import ramp

from zeno_session.robot.limits import SPEED_MARGIN, check_trajectory
from zeno_session.robot.plan import plan_playback
from zeno_session.robot.player import play_trajectory
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.robot.sim import SimulatedRobot
from zeno_session.trajectory import AngleTrajectory, arm_columns

TICK = 300 / 1023


# -- checks and plans -----------------------------------------------------------------
def test_check_trajectory_reports_limits_and_speed():
    assert check_trajectory(ramp(), CFG) == []
    t = np.array([0.0, 0.5, 1.0])
    v = np.array([[10.0, 0, 0, 10], [200.0, 0, 0, 10], [10.0, 0, 0, 10]])
    problems = check_trajectory(AngleTrajectory(t, RIGHT, v), CFG)
    assert problems[0] == "right_alpha: 200.0° at t=0.50 s is above the limit 180°"
    # clamped to 180: 170° in 0.5 s = 340 °/s > 180
    assert problems[1] == "right_alpha: 340°/s at t=0.00 s exceeds its max speed 180°/s"
    assert len(problems) == 2
    unknown = AngleTrajectory(t, ("right_wrist",), v[:, :1])
    assert "right_wrist: no such joint" in check_trajectory(unknown, CFG)[0]


def test_bus_limit_at_57600_is_enforced_and_picked():
    # hand arithmetic: 9 servos, goal+speed SYNC_WRITE = 8 + 9*5 = 53 B = 9.201 ms at 57600;
    # one READ = 16 B = 2.778 ms + 0.5 ms return delay + 1 ms latency = 4.278 ms;
    # 80 % of a frame must hold both: rate <= 0.8 / 13.479 ms = 59.35 Hz
    cols = (*RIGHT, *arm_columns("left"), "torso")
    traj = AngleTrajectory(np.arange(201) / 100.0, cols, np.full((201, 9), 10.0))
    plan = plan_playback(traj, CFG, baud=57600)  # the control rate (50 Hz) fits: kept
    assert plan.bus_limit_hz == pytest.approx(59.35, abs=0.01)
    assert plan.rate_hz == 50.0 and not plan.warnings
    fast_cfg = replace(CFG, bus=replace(CFG.bus, rate_hz=100.0))
    lowered = plan_playback(traj, fast_cfg, baud=57600)
    assert lowered.rate_hz == pytest.approx(59.35, abs=0.01)
    assert any("rate lowered from 100.0 to 59.4 Hz" in w for w in lowered.warnings)
    refused = plan_playback(traj, CFG, baud=57600, rate_hz=100)
    assert refused.refused and "exceeds the bus limit of 59.4 Hz" in refused.problems[0].text
    at50 = plan_playback(traj, CFG, baud=57600, rate_hz=50)
    # 16 ms usable - 9.2 ms command = 6.8 ms -> 1 read of 4.28 ms per frame
    assert not at50.refused and at50.reads_per_frame == 1
    at25 = plan_playback(traj, CFG, baud=57600, rate_hz=25)
    assert at25.reads_per_frame == 5  # 32 ms - 9.2 ms = 22.8 ms -> 5 reads
    fast_bus = plan_playback(traj, CFG, baud=1_000_000, rate_hz=50)
    assert fast_bus.reads_per_frame == 9


def test_plan_resamples_clamps_and_holds_nan():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    v = np.array([[0.0, 0, 0, 0], [5.0, np.nan, 0, 0], [10.0, 0, 0, -5], [15.0, 0, 0, 0]])
    plan = plan_playback(AngleTrajectory(t, RIGHT, v), CFG, rate_hz=20)
    assert np.allclose(plan.times, [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3])
    assert np.allclose(plan.goals[:, 0], np.interp(plan.times, t, v[:, 0]))
    assert np.all(plan.goals[:, 3] >= 0.0)  # right_theta's min_deg is 0: clamped
    assert not np.isnan(plan.goals).any()
    assert any("clamped: right_theta" in w for w in plan.warnings)
    assert any("1 NaN sample(s) held" in w for w in plan.warnings)
    # moving speed = step to reach the frame's goal in one period: 2.5° per 50 ms = 50 °/s
    assert np.allclose(plan.speeds[1:, 0], 50.0)


def test_every_trajectory_is_streamed_at_the_control_rate():
    # two samples one second apart: streamed at 50 Hz on the straight line between them
    t = np.array([0.0, 1.0])
    v = np.array([[10.0, 0, 0, 10], [100.0, 0, 0, 10]])
    plan = plan_playback(AngleTrajectory(t, RIGHT, v), CFG)
    assert plan.rate_hz == 50.0 and len(plan.times) == 51
    assert np.allclose(plan.goals[:, 0], 10.0 + 90.0 * plan.times)
    assert np.allclose(plan.speeds[:, 0], 90.0)
    slower = replace(CFG, bus=replace(CFG.bus, rate_hz=25.0))
    assert plan_playback(ramp(rate=100.0), slower).rate_hz == 25.0


@pytest.mark.parametrize("native", [12.0, 30.0, 100.0])
def test_whatever_the_trajectorys_own_rate_it_streams_at_50_hz(native):
    other = plan_playback(ramp(rate=native), CFG)
    assert other.rate_hz == 50.0 and np.allclose(np.diff(other.times), 0.02)


def test_too_fast_is_refused_unless_stretched():
    fast = ramp(duration=1.0, speed=(360.0, 0.0, 0.0, 0.0), start=(-40.0, 0, 0, 0))
    robot = sim_robot()
    res = play_trajectory(robot, fast, CFG, realtime=False)
    assert res.status == "refused" and "exceeds its max speed 180°/s" in res.message
    assert robot.writes == 0 and len(res.command) == 0
    res = play_trajectory(robot, fast, CFG, realtime=False, stretch=True)
    assert res.status == "completed"
    assert res.stretch_factor == pytest.approx(2.0 * SPEED_MARGIN, rel=1e-6)  # 360 / 180
    assert res.rate_hz == pytest.approx(50.0)  # twice the frames, not half the rate
    assert len(res.command) == pytest.approx(2 * len(fast), abs=2)
    assert res.command.duration == pytest.approx(2.0 * SPEED_MARGIN * fast.duration, rel=1e-9)
    assert np.max(np.abs(np.diff(res.command.column("right_alpha")))
                  / np.diff(res.command.time_s)) <= 180.0 + 1e-6


# -- playing on the simulated robot -----------------------------------------------------
def test_fast_replay_tracks_the_command_one_frame_behind():
    robot = sim_robot()
    traj = ramp()
    res = play_trajectory(robot, traj, CFG, realtime=False)
    assert res.status == "completed" and res.rate_hz == pytest.approx(50.0)
    assert res.command.columns == RIGHT and len(res.command) == len(traj)
    assert np.allclose(res.command.values, traj.values)
    fb = res.feedback.values
    assert not np.isnan(fb).any()  # 1 Mbps: all 4 joints read every frame
    # present at frame k ~ goal of frame k-1 (the servo gets one period to reach each goal)
    assert np.allclose(fb[1:], res.command.values[:-1], atol=TICK + 0.1)
    assert fb[0] == pytest.approx(traj.values[0], abs=TICK)  # the approach reached the start


def test_approach_is_capped_and_all_joints_arrive_together():
    class Spy(SimulatedRobot):
        calls: list

        def write_goals(self, goals, speeds=None):
            self.calls.append((dict(goals), dict(speeds or {})))
            super().write_goals(goals, speeds)

    robot = Spy(CFG)
    robot.calls = []
    robot.connect()
    traj = ramp(start=(60.0, 30.0, 0.0, 15.0))
    res = play_trajectory(robot, traj, CFG, realtime=False, start_speed_dps=20.0)
    assert res.ok
    goals, speeds = robot.calls[0]
    assert goals == pytest.approx(dict(zip(RIGHT, (60.0, 30.0, 0.0, 15.0), strict=True)))
    # from rest (0°, read back to within a tick): the farthest joint (60°) moves at the cap,
    # the others in proportion (30° and 15° of 60°)
    assert speeds["right_alpha"] == pytest.approx(20.0, abs=0.1)
    assert speeds["right_beta"] == pytest.approx(10.0, abs=0.1)
    assert speeds["right_theta"] == pytest.approx(5.0, abs=0.1)
    assert res.timing.approach_s < 1.0  # virtual clock: the 3 s approach takes no wall time


def test_one_arm_trajectory_moves_that_arm_only():
    robot = sim_robot()
    traj = ramp(cols=arm_columns("left"))
    res = play_trajectory(robot, traj, CFG, realtime=False)
    assert res.ok and res.command.columns == arm_columns("left")
    for j in (*RIGHT, "torso"):
        assert robot.true_position(j) == CFG.joints[j].rest_deg
    assert robot.true_position("left_alpha") == pytest.approx(traj.values[-1, 0], abs=1.0)


def test_realtime_and_fast_replays_give_the_same_logs():
    traj = ramp(duration=0.4, start=(0.0, 0.0, 0.0, 0.0))
    fast = play_trajectory(sim_robot(), traj, CFG, realtime=False)
    slow = play_trajectory(sim_robot(), traj, CFG, realtime=True)
    assert fast.ok and slow.ok
    sent = ~np.isnan(slow.command.values[:, 0])  # a loaded host may drop a late frame
    assert sent.sum() == slow.timing.frames_sent >= len(traj) - 3
    assert np.array_equal(fast.command.values[sent], slow.command.values[sent])
    # the real-time reads happen a little after each deadline: the servo (≤ 30 °/s here)
    # has moved on by at most lateness × speed, plus one tick of quantisation
    late_s = slow.timing.max_lateness_ms / 1000 + 0.005
    ok = sent & ~np.isnan(slow.feedback.values[:, 0])
    assert np.allclose(fast.feedback.values[ok], slow.feedback.values[ok],
                       atol=TICK + 30.0 * late_s)
    assert fast.timing.frames_sent == len(traj) and slow.timing.stream_wall_s > 0.3


def test_progress_callback_sees_every_frame():
    seen = []
    res = play_trajectory(sim_robot(), ramp(duration=0.2), CFG, realtime=False,
                          progress=lambda i, n, c, pr: seen.append((i, n, c["right_alpha"], pr)))
    assert res.ok and [s[0] for s in seen] == list(range(11)) and seen[0][1] == 11
    assert seen[5][2] == pytest.approx(10.0 + 30.0 * 0.1)
    assert set(seen[5][3]) == set(RIGHT)


def test_missed_reads_give_nan_then_a_fault_when_a_servo_stays_silent():
    robot = sim_robot()
    res = play_trajectory(robot, ramp(duration=0.2), CFG, realtime=False,
                          progress=lambda i, *_: robot.fail_reads("right_gamma", 2) if i == 0
                          else None)
    assert res.ok
    gamma = res.feedback.column("right_gamma")
    assert np.flatnonzero(np.isnan(gamma)).tolist() == [1, 2] and res.timing.reads_failed == 2
    robot = sim_robot()
    res = play_trajectory(robot, ramp(duration=2.0), CFG, realtime=False,
                          progress=lambda i, *_: robot.fail_reads("right_beta", 999) if i == 2
                          else None)
    # silent for 0.5 s (25 frames at 50 Hz, one read of each joint per frame): lost
    assert res.status == "fault"
    assert "right_beta: servo id 2 missed 25 reads in a row (0.50 s" in res.message
    assert robot.estopped and len(res.command) == 3 + 25


def _fault_midway(inject):
    robot = sim_robot()
    res = play_trajectory(robot, ramp(), CFG, realtime=False,
                          progress=lambda i, *_: inject(robot) if i == 10 else None)
    return robot, res


def test_servo_alarm_mid_replay_stops_the_robot_and_keeps_the_logs():
    robot, res = _fault_midway(lambda r: r.inject_alarm("right_theta", ["overload"]))
    assert res.status == "fault"
    assert "right_theta" in res.message and "overload" in res.message
    assert "robot stopped" in res.message
    assert robot.estopped and not any(s.torque_on for s in robot.status().values())
    # frames 0..10 were sent and logged; frame 11's write hit the alarm
    assert len(res.command) == 11 and len(res.feedback) == 11
    assert not np.isnan(res.feedback.values[:11]).any()


def test_lost_port_mid_replay_is_a_fault_with_logs():
    robot, res = _fault_midway(lambda r: r.inject_port_loss())
    assert res.status == "fault" and "port lost" in res.message
    assert len(res.command) == 11 and robot.estopped


def test_stop_event_holds_the_pose_with_torque_on():
    stop = threading.Event()
    robot = sim_robot()
    res = play_trajectory(robot, ramp(), CFG, realtime=False, stop_event=stop,
                          progress=lambda i, *_: stop.set() if i == 5 else None)
    assert res.status == "stopped" and "torque left on" in res.message
    assert len(res.command) == 6
    assert all(s.torque_on for s in robot.status(RIGHT).values())


def test_emergency_stop_from_another_thread_during_a_realtime_replay():
    robot = sim_robot()
    timer = threading.Timer(0.15, robot.emergency_stop)
    timer.start()
    res = play_trajectory(robot, ramp(duration=3.0, start=(0.0, 0.0, 0.0, 0.0)), CFG)
    timer.join()
    assert res.status == "stopped" and "emergency stop" in res.message
    assert 0 < len(res.command) < 150
    assert 0 < res.timing.stream_wall_s < 3.0  # a stopped stream still reports its timing
    assert not any(s.torque_on for s in robot.status().values())


def test_watchdog_switches_torque_off_when_the_stream_stalls():
    import time

    robot = sim_robot()
    res = play_trajectory(robot, ramp(), CFG, realtime=False, watchdog_s=0.05,
                          progress=lambda i, *_: time.sleep(0.3) if i == 3 else None)
    assert res.status == "fault" and "watchdog" in res.message
    assert robot.estopped and len(res.command) == 4


def test_watchdog_fault_when_the_stall_is_inside_a_goal_write():
    import time

    class Stuck(SimulatedRobot):
        frames = 0

        def write_goals(self, goals_deg, speeds_dps=None):
            Stuck.frames += 1
            if Stuck.frames == 4:  # the approach frame, then frames 0-1 go out; frame 2 hangs
                time.sleep(0.3)
            super().write_goals(goals_deg, speeds_dps)

    robot = Stuck(CFG)
    robot.connect()
    res = play_trajectory(robot, ramp(), CFG, realtime=False, watchdog_s=0.05)
    assert res.status == "fault" and "watchdog" in res.message, res.message
    assert robot.estopped and len(res.command) == 2
    assert not any(s.torque_on for s in robot.status().values())


def test_estopped_robot_and_realtime_false_on_serial_are_refused():
    robot = sim_robot()
    robot.emergency_stop()
    assert play_trajectory(robot, ramp(), CFG, realtime=False).status == "refused"
    serial = SerialRobot(CFG, "/dev/null-not-used", 1_000_000)
    res = play_trajectory(serial, ramp(), CFG, realtime=False)
    assert res.status == "refused" and "real time" in res.message


# -- playing on the serial robot through the emulator ------------------------------------
@pytest.fixture()
def zeno_bus():
    with emulated_serial_robot(CFG) as robot_and_emu:
        yield robot_and_emu


def test_serial_replay_sends_every_frame_as_sync_write(zeno_bus):
    robot, emu = zeno_bus
    traj = nine_joint_wave()
    # the stream watchdog (stall -> torque off) has its own tests; here the emulator shares
    # this process, and a loaded host may stall both for longer than its 250 ms
    res = play_trajectory(robot, traj, CFG, rate_hz=50, watchdog_s=5.0)
    assert res.ok, res.message
    sent, dropped = res.timing.frames_sent, res.timing.frames_skipped
    assert sent + dropped == len(traj) and sent >= len(traj) // 2  # late ones dropped, not most
    frames = emu.frames
    assert len(frames) == 1 + sent  # the approach, then one SYNC_WRITE per frame sent

    def ticks(frame) -> dict[str, int]:
        return {n: int.from_bytes(frame.data[CFG.joints[n].id][:2], "little")
                for n in traj.columns}

    def sample(k: int) -> dict[str, int]:
        return {n: round((CFG.joints[n].offset_deg + CFG.joints[n].direction * v) * 1023 / 300)
                for n, v in zip(traj.columns, traj.values[k], strict=True)}

    # every frame on the wire carries one sample's goals for all nine servos, in the
    # trajectory's order, and the stream ends on the last sample
    k = 0
    for f in frames[1:]:
        while k < len(traj) and sample(k) != ticks(f):
            k += 1
        assert k < len(traj), f"a frame that is no later sample of the trajectory: {ticks(f)}"
        k += 1
    assert ticks(frames[-1]) == sample(len(traj) - 1)
    # a loaded host may miss reads (the emulator answers from this process), never most
    assert res.timing.reads_ok >= 0.25 * 9 * sent
    assert np.isfinite(res.feedback.values).mean() >= 0.25


def test_serial_replay_alarm_and_closed_port_are_faults_with_logs(zeno_bus):
    robot, emu = zeno_bus
    res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=50,
                          progress=lambda i, *_: emu.servo(6).set_alarm(0x04) if i == 5 else None)
    assert res.status == "fault" and "left_beta" in res.message and "overheating" in res.message
    assert res.message.endswith("; robot stopped (torque off)")
    assert 6 <= len(res.feedback) < len(nine_joint_wave())  # stopped soon after frame 5, logs kept
    robot.bus.ping(1)
    assert not any(s.torque_on for s in emu.servos.values())  # broadcast torque off arrived
    emu.servo(6).alarm = 0
    robot.torque(True)
    res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=50,
                          progress=lambda i, *_: emu.close_port() if i == 5 else None)
    assert res.status == "fault" and "failed" in res.message
    assert isinstance(robot.stop_error, str)  # the torque-off could not be sent: said so
    assert robot.stop_error and f"could not be sent ({robot.stop_error})" in res.message
    assert "the torque-off could not be sent" in res.message
    assert "robot stopped (torque off)" not in res.message
    assert 6 <= len(res.command) < len(nine_joint_wave())


def test_dropped_replies_mid_replay_leave_gaps_not_a_fault(zeno_bus):
    robot, emu = zeno_bus
    robot.bus.retries = 0
    res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=50,
                          progress=lambda i, *_: emu.drop_replies.update({3: 2}) if i == 4
                          else None)
    assert res.ok
    assert res.timing.reads_failed >= 2  # the two dropped ones (a loaded host may add some)
    assert np.isnan(res.feedback.column("right_gamma")).sum() >= 2


def test_realtime_priority_is_scoped_or_explained():
    import os

    from zeno_session.robot.stream import realtime_priority

    before = os.sched_getscheduler(0)
    warnings: list[str] = []
    with realtime_priority(True, warnings):
        inside = os.sched_getscheduler(0)
    assert os.sched_getscheduler(0) == before
    assert inside == os.SCHED_FIFO or "real-time priority not available" in warnings[0]
    with realtime_priority(False, warnings):
        assert os.sched_getscheduler(0) == before
