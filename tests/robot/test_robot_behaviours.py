"""Robot behaviours no other test pinned down (issue 18): each alarm kind stopping the
robot (simulated, and serial on the pty servo emulator), the approach timeout, and the
player's late-frame rule (a frame more than one period late is dropped, never sent in a
burst; the last frame is always sent)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers.robot import CFG, emulated_serial_robot, nine_joint_wave, sim_robot
from helpers.trajectories import ramp

from zeno_session.robot import protocol as p
from zeno_session.robot.player import play_trajectory
from zeno_session.robot.sim import SimulatedRobot

# the error bits that mean alarm shutdown (protocol.ALARM_ERRORS), with their AX bit
ALARMS = [("input_voltage", 0x01), ("overheating", 0x04), ("overload", 0x20)]


def test_the_alarm_kinds_are_the_shutdown_bits():
    assert {name for name, _bit in ALARMS} == p.ALARM_ERRORS
    assert all(p.decode_errors(bit) == (name,) for name, bit in ALARMS)


@pytest.mark.parametrize(("kind", "_bit"), ALARMS)
def test_each_alarm_kind_stops_the_simulated_robot(kind, _bit):
    robot = sim_robot()
    res = play_trajectory(robot, ramp(), CFG, realtime=False,
                          progress=lambda i, *_: robot.inject_alarm("right_beta", [kind])
                          if i == 10 else None)
    assert res.status == "fault"
    assert f"reports {p.describe_errors([kind])}" in res.message and "right_beta" in res.message
    assert res.message.endswith("robot stopped (torque off)")
    assert robot.estopped and not any(s.torque_on for s in robot.status().values())
    assert len(res.command) == 11  # frames 0..10 logged, frame 11's write hit the alarm


@pytest.mark.parametrize(("kind", "bit"), ALARMS)
def test_each_alarm_kind_stops_the_serial_robot(kind, bit):
    with emulated_serial_robot(CFG) as (robot, emu):
        res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=50,
                              progress=lambda i, *_: emu.servo(3).set_alarm(bit) if i == 5
                              else None)
        assert res.status == "fault", res.message
        assert p.describe_errors([kind]) in res.message and "right_gamma" in res.message  # id 3
        assert res.message.endswith("; robot stopped (torque off)")
        assert 6 <= len(res.command) < len(nine_joint_wave())
        robot.bus.ping(1)  # the broadcast torque-off has been handled by now
        assert not any(s.torque_on for s in emu.servos.values())


def test_a_warning_bit_is_not_an_alarm_on_the_serial_robot():
    """angle_limit (0x02) is not an alarm-shutdown bit: the stream goes on."""
    with emulated_serial_robot(CFG) as (robot, emu):
        res = play_trajectory(robot, nine_joint_wave(), CFG, rate_hz=50,
                              progress=lambda i, *_: emu.servo(3).set_alarm(0x02) if i == 5
                              else None)
        assert res.ok, res.message


class StuckJoint(SimulatedRobot):
    """A simulated robot whose `stuck` joint never leaves its position (a blocked arm)."""

    stuck = "right_beta"

    def read_present(self, joints=None, **kw):
        got = super().read_present(joints, **kw)
        if self.stuck in got:
            got[self.stuck] = 0.0
        return got


def test_the_approach_times_out_and_stops_the_robot():
    """Start pose 30° away at 20°/s: a 1.5 s approach, allowed 1.5 x 1.5 + 1 = 3.25 s; a
    joint that never gets there is a fault naming it, torque off, nothing streamed."""
    robot = StuckJoint(CFG)
    robot.connect()
    res = play_trajectory(robot, ramp(start=(30.0, 30.0, 0.0, 15.0)), CFG, realtime=False,
                          start_speed_dps=20.0)
    assert res.status == "fault"
    assert res.message.startswith("start pose not reached within 3.2 s: right_beta at 0.0° "
                                  "(goal 30.0°)")
    assert res.message.endswith("robot stopped (torque off)")
    assert robot.estopped and not any(s.torque_on for s in robot.status().values())
    assert len(res.command) == 0 and res.timing.frames_sent == 0


def test_late_frames_are_dropped_not_burst_and_the_last_is_sent():
    """A 0.1 s stall at frame 10 of a 50 Hz stream (period 20 ms): the frames whose time
    passed by more than a period are dropped (logged as NaN), the stream goes on at its
    rate, and the last frame is sent whatever happens."""
    robot = sim_robot()
    traj = ramp(duration=1.0)
    res = play_trajectory(robot, traj, CFG, rate_hz=50,
                          progress=lambda i, *_: time.sleep(0.1) if i == 10 else None)
    assert res.ok, res.message
    t = res.timing
    assert t.frames_sent + t.frames_skipped == t.frames_planned == len(traj)
    # 0.1 s = 5 periods: frames 11..14 are > 1 period late (a loaded host may drop more)
    assert t.frames_skipped >= 3
    dropped = np.flatnonzero(np.isnan(res.command.values[:, 0]))
    assert len(dropped) == t.frames_skipped and {11, 12, 13} <= set(dropped.tolist())
    assert not np.isnan(res.command.values[-1]).any()  # the last frame
    np.testing.assert_allclose(res.command.values[-1], traj.values[-1], atol=1e-9)
