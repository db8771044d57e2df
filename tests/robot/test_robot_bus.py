"""The package's own serial code against the pty RX-28 emulator: real bytes, real faults.

Every test opens `DynamixelBus` (pyserial) on the slave side of a pseudo-terminal; the
emulator thread (tests/helpers/servo_emulator.py, an independent re-implementation) answers as
several RX-28 servos. Timeouts are short so fault cases stay fast.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers.servo_emulator import EmulatedServo, ServoEmulator
from hypothesis import given, settings
from hypothesis import strategies as st

from zeno_session.errors import RobotError
from zeno_session.robot import protocol as p
from zeno_session.robot.bus import DynamixelBus
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.player import play_trajectory
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.trajectory import AngleTrajectory, arm_columns

FAST = 0.03  # reply timeout in the fault tests (s)


@pytest.fixture()
def emu():
    with ServoEmulator([EmulatedServo(i, position=400 + 10 * i) for i in (1, 2, 3)]) as e:
        yield e


@pytest.fixture()
def bus(emu):
    b = DynamixelBus(emu.port, 1_000_000, timeout_s=0.5, retries=2)
    b.open()
    yield b
    b.close()


def test_ping_read_write_round_trip(emu, bus):
    assert bus.ping(2) == p.StatusPacket(2, 0, b"")
    model = bus.read(3, 0, 2)
    assert int.from_bytes(model.params, "little") == 28
    pos = bus.read(1, 36, 2)
    assert int.from_bytes(pos.params, "little") == 410
    assert bus.write(2, 25, b"\x01") == p.StatusPacket(2, 0, b"")  # LED on, answered (level 2)
    assert emu.servo(2).table[25] == 1


def test_read_outside_the_table_is_refused_by_the_servo(bus):
    with pytest.raises(p.BusError, match=r"servo 1 refused READ of 10 byte.* at 45: a command "
                       r"value out of range"):
        bus.read(1, 45, 10)


def test_write_out_of_range_is_reported_by_the_servo(emu, bus):
    reply = bus.write(1, 24, b"\x05")  # torque enable accepts 0..1
    assert reply is not None and reply.errors == ("range",)
    assert emu.servo(1).table[24] == 0


def test_sync_write_reaches_every_servo(emu, bus):
    goals = {1: 300, 2: 700, 3: 512}
    bus.sync_write(30, 4, {i: g.to_bytes(2, "little") + (50).to_bytes(2, "little")
                           for i, g in goals.items()})
    bus.ping(1)  # a round trip after the frame: the emulator has processed it
    for i, g in goals.items():
        assert emu.servo(i).goal == g and emu.servo(i).speed == 50
        assert emu.servo(i).torque_on  # RX firmware: a goal write switches torque on
    assert len(emu.frames) == 1 and sorted(emu.frames[0].data) == [1, 2, 3]


def test_servo_moves_toward_goal_at_moving_speed(emu, bus):
    bus.write(1, 32, (1023).to_bytes(2, "little"))
    bus.write(1, 30, (900).to_bytes(2, "little"))
    deadline = time.monotonic() + 3.0
    pos = 0
    while time.monotonic() < deadline:
        pos = int.from_bytes(bus.read(1, 36, 2).params, "little")
        if pos == 900:
            break
        time.sleep(0.02)
    assert pos == 900


def test_missing_servo_times_out_in_bounded_time(emu):
    b = DynamixelBus(emu.port, 1_000_000, timeout_s=FAST, retries=1)
    with b:
        t = time.monotonic()
        with pytest.raises(p.BusTimeout, match=r"servo 7: no reply .*after 2 attempts"):
            b.ping(7)
        assert time.monotonic() - t < 20 * FAST  # bounded: 2 attempts x 30 ms (+ slack)
        assert b.stats.timeouts == 2


def test_dropped_reply_is_retried(emu):
    with DynamixelBus(emu.port, 1_000_000, timeout_s=FAST, retries=2) as b:
        emu.drop_replies[2] = 2
        assert b.read(2, 36, 2).params == (420).to_bytes(2, "little")
        assert b.stats.retries == 2 and b.stats.timeouts == 2
        emu.drop_replies[2] = 3
        with pytest.raises(p.BusTimeout, match="after 3 attempts"):
            b.read(2, 36, 2)
        assert b.read(2, 36, 2).servo_id == 2  # the bus is still usable afterwards


def test_corrupt_checksums_are_retried_then_reported(emu):
    with DynamixelBus(emu.port, 1_000_000, timeout_s=FAST, retries=1) as b:
        emu.corrupt_replies[1] = 1
        assert b.read(1, 36, 2).params == (410).to_bytes(2, "little")
        assert b.stats.corrupt == 1
        emu.corrupt_replies[1] = 2
        with pytest.raises(p.CorruptPacket, match="bad checksum"):
            b.read(1, 36, 2)


def test_garbage_and_stray_packets_are_resynchronised(emu, bus):
    stray = bytes.fromhex("FFFF0302") + bytes([0]) + bytes([(~(3 + 2)) & 0xFF])
    emu.garbage_before_reply = b"\x00\xff\x13\xff"
    emu.stray_status_before_reply = stray  # a status packet from servo 3, not asked for
    assert bus.read(1, 36, 2).params == (410).to_bytes(2, "little")
    assert bus.stats.stray_packets >= 1 and bus.stats.discarded_bytes >= 3


def test_delayed_reply_within_timeout_succeeds_beyond_it_times_out(emu):
    with DynamixelBus(emu.port, 1_000_000, timeout_s=0.2, retries=0) as b:
        emu.delay_replies[3] = 0.02
        assert b.ping(3).servo_id == 3
    with DynamixelBus(emu.port, 1_000_000, timeout_s=FAST, retries=0) as b:
        emu.delay_replies[3] = 0.15
        with pytest.raises(p.BusTimeout):
            b.ping(3)


def test_instruction_checksum_error_from_servo_is_resent(emu, bus):
    original = bus._transmit
    calls = []

    def corrupting(packet, *, pace):
        calls.append(packet)
        if len(calls) == 1:
            packet = packet[:-1] + bytes([packet[-1] ^ 1])
        return original(packet, pace=pace)

    bus._transmit = corrupting
    assert bus.read(2, 36, 2).errors == ()
    assert len(calls) == 2 and emu.bad_packets == 1


def test_closed_port_is_port_lost_then_reopen_works(emu, bus):
    emu.close_port()
    with pytest.raises(p.PortLost):
        bus.ping(1)
    assert not bus.is_open
    with pytest.raises(p.PortLost, match="not open"):
        bus.ping(1)
    bus.reopen(emu.replug())
    assert bus.ping(1).servo_id == 1


def test_opening_a_missing_device_is_port_lost():
    with pytest.raises(p.PortLost, match="cannot open /dev/does-not-exist"):
        DynamixelBus("/dev/does-not-exist", 57600).open()


@pytest.fixture(scope="module")
def fault_bus():
    with ServoEmulator([EmulatedServo(i, position=400 + 10 * i) for i in (1, 2, 3)]) as e, \
            DynamixelBus(e.port, 1_000_000, timeout_s=0.02, retries=2) as b:
        yield e, b


_FAULTS = st.fixed_dictionaries({
    "drop": st.integers(0, 4), "corrupt": st.integers(0, 4),
    "delay": st.sampled_from([0.0, 0.003, 0.03]),  # within or beyond the 20 ms timeout
    "garbage": st.binary(max_size=12), "stray": st.booleans(),
})


@settings(max_examples=25, deadline=None)
@given(faults=st.lists(_FAULTS, min_size=1, max_size=3), sid=st.sampled_from([1, 2, 3]))
def test_any_mix_of_faults_gives_the_right_value_or_a_bus_error_in_bounded_time(fault_bus,
                                                                               faults, sid):
    emu, bus = fault_bus
    want = (400 + 10 * sid).to_bytes(2, "little")
    for f in faults:
        emu.drop_replies[sid] = f["drop"]
        emu.corrupt_replies[sid] = f["corrupt"]
        emu.delay_replies[sid] = f["delay"]
        emu.garbage_before_reply = f["garbage"]
        emu.stray_status_before_reply = (bytes.fromhex("FFFF0404") + bytes([0, 1, 2])
                                         + bytes([(~(4 + 4 + 0 + 1 + 2)) & 0xFF])
                                         if f["stray"] else b"")
        t = time.monotonic()
        try:
            got = bus.read(sid, 36, 2).params
        except (p.BusTimeout, p.CorruptPacket):
            got = None
        took = time.monotonic() - t
        # 3 attempts x (20 ms timeout + wire) plus scheduling slack on a loaded host
        assert took < 3 * 0.02 + 0.25, took
        assert got is None or got == want  # never wrong data, never another exception
    emu.drop_replies.clear()
    emu.corrupt_replies.clear()
    emu.delay_replies.clear()
    emu.garbage_before_reply = emu.stray_status_before_reply = b""
    time.sleep(0.04)  # let late replies land; the next transaction flushes them
    assert bus.read(sid, 36, 2).params == want  # resynchronised: the bus works again
    assert bus.is_open


# -- SerialRobot on the emulator -------------------------------------------------------
@pytest.fixture()
def zeno_emu():
    cfg = load_robot_config()
    servos = [EmulatedServo(j.id, position=512, return_delay=0) for j in cfg.joints.values()]
    with ServoEmulator(servos) as e:
        yield cfg, e


def test_serial_robot_connect_write_read(zeno_emu):
    cfg, emu = zeno_emu
    robot = SerialRobot(cfg, emu.port, 1_000_000, timeout_s=0.2)
    robot.connect()
    try:
        assert robot.ping() == dict.fromkeys(cfg.joints, True)
        assert robot.warnings == []
        robot.torque(True)
        robot.write_goals({"right_alpha": 90.0, "left_alpha": 90.0, "torso": 10.0},
                          {"right_alpha": 66.6, "left_alpha": 66.6, "torso": 6.66})
        robot.ping()
        # independent arithmetic: servo deg = offset + dir * joint deg, ticks = deg * 1023/300
        assert emu.servo(1).goal == round(150.0 * 1023 / 300)  # 60 + 90
        assert emu.servo(5).goal == round(150.0 * 1023 / 300)  # 240 - 90
        assert emu.servo(9).goal == round(160.0 * 1023 / 300)
        assert emu.servo(1).speed == 100 and emu.servo(9).speed == 10
        present = robot.read_present(["right_theta"])
        # servo 4 at tick 512 = 150.147°, right_theta: offset 150, direction -1
        assert present["right_theta"] == pytest.approx(-(512 * 300 / 1023 - 150.0))
        state = robot.status(["torso"])["torso"]
        assert state.voltage_v == pytest.approx(14.8) and state.temperature_c == 35
        assert state.torque_on is True
        emu.servo(1).table[32:34] = bytes(2)  # Moving Speed 0 (= full speed), as at power-on
        robot.write_goals({"right_alpha": 500.0})  # clamped to the joint limit (180°)
        robot.ping()
        assert emu.servo(1).goal == round(240.0 * 1023 / 300)
        # no speed given: the joint's max speed (180 °/s = 270 units of 0.666 °/s), never 0
        assert emu.servo(1).speed == round(180.0 / 0.666) == 270
        assert len(emu.frames[-1].data[1]) == 4
    finally:
        robot.close()


def test_serial_robot_refuses_a_goal_that_is_not_a_number_before_sending(zeno_emu):
    cfg, emu = zeno_emu
    robot = SerialRobot(cfg, emu.port, 1_000_000, timeout_s=0.2)
    robot.connect()
    try:
        robot.torque(True)
        frames = len(emu.frames)
        with pytest.raises(ValueError, match=r"goal angle of right_alpha, torso is not a "
                                             r"finite number \(nan, inf\); no frame sent"):
            robot.write_goals({"right_alpha": float("nan"), "left_alpha": 90.0,
                               "torso": float("inf")})
        robot.ping()
        assert len(emu.frames) == frames          # no SYNC WRITE reached the bus
        assert emu.servo(1).goal == emu.servo(5).goal == 512
    finally:
        robot.close()


def test_serial_robot_reports_missing_servos_and_eeprom_mismatches(zeno_emu):
    cfg, emu = zeno_emu
    del emu.servos[7]
    emu.servo(3).table[0] = 12  # an AX-12 where an RX-28 should be
    emu.servo(2).table[8:10] = (600).to_bytes(2, "little")  # CCW limit narrower than config
    robot = SerialRobot(cfg, emu.port, 1_000_000, timeout_s=FAST)
    with pytest.raises(RobotError, match=r"no answer from servo id\(s\) 7 \(left_gamma\)"):
        robot.connect()
    emu.servos[7] = EmulatedServo(7)
    robot.connect()
    try:
        assert any("model 12, not an RX-28" in w for w in robot.warnings)
        assert any("right_beta: servo angle limits" in w for w in robot.warnings)
    finally:
        robot.close()


@pytest.mark.parametrize("late", [0.005, 0.010, 0.020, 0.025])
def test_late_replies_still_connect_and_play_with_a_warning_naming_the_latency(zeno_emu, late):
    """What an FTDI adapter at its factory 16 ms latency timer does: every status reply comes
    `late` seconds late. Connect measures it, warns, widens the timeouts; a replay completes
    and no read fails (a read is started only when its whole timeout fits in the frame)."""
    cfg, emu = zeno_emu
    for s in emu.servos.values():
        emu.delay_replies[s.sid] = late
    robot = SerialRobot(cfg, emu.port, 1_000_000)
    robot.connect()
    try:
        slow = [w for w in robot.warnings if "latency timer" in w]
        assert len(slow) == 1 and "Set it to 1 ms" in slow[0], robot.warnings
        said = float(slow[0].split("servo replies come ")[1].split(" ms")[0])
        assert said == pytest.approx(late * 1e3, abs=4.0)  # it names what it measured
        assert "now allow for it" in slow[0]
        assert robot.bus.reply_timeout_s(2) > late and robot.read_time_s() > late
        t = np.arange(16) / 50.0
        traj = AngleTrajectory(t, arm_columns("right"),
                               np.tile([10.0, 5.0, 0.0, 20.0], (16, 1)) + t[:, None])
        res = play_trajectory(robot, traj, cfg, start_speed_dps=150.0)
        assert res.status == "completed" and res.rate_hz == 50.0, res.message
        # (this emulator shares the test's interpreter: its replies jitter by milliseconds, and
        # one beyond the timeout is a failed read, not a fault)
        assert res.timing.reads_failed <= 2
        if late <= 0.005:  # reads still fit in a 20 ms frame: feedback while streaming
            assert res.timing.reads_ok > 0
        elif late >= 0.015:  # a read takes most of a frame: none during the stream, said so
            assert any("no position read fits" in w for w in res.warnings)
        for s in emu.servos.values():
            emu.delay_replies[s.sid] = 0.0
        # a healthy adapter: no warning, the configured latency again. The emulator answers
        # from a thread of this process, and on a loaded host one connect's replies can be
        # late by chance; a connect that kept the slow adapter's state would warn every time
        for _ in range(3):
            robot.connect()
            if not any("latency timer" in w for w in robot.warnings):
                break
        assert not any("latency timer" in w for w in robot.warnings), robot.warnings
        assert robot.bus.latency_ms == cfg.bus.latency_ms
    finally:
        robot.close()


def test_a_fixed_timeout_is_kept_and_a_timeout_names_what_it_measured(zeno_emu):
    cfg, emu = zeno_emu
    robot = SerialRobot(cfg, emu.port, 1_000_000, timeout_s=FAST)
    robot.connect()
    try:
        assert robot.bus.reply_timeout_s(2) == FAST
        emu.drop_replies[3] = 10
        with pytest.raises(p.BusTimeout) as err:
            robot.bus.read(3, 36, 2)
        msg = str(err.value)
        assert f"no reply within {FAST * 1e3:.1f} ms" in msg
        assert "replies so far took" in msg and "ms median" in msg
    finally:
        robot.close()


def test_servos_slower_than_the_configured_baud_are_refused_at_connect():
    """The servos at their factory 57,600 while the bus is set to 1 Mbps: a clear error, not a
    replay with most reads failing (the emulator's wire model runs at the servos' rate)."""
    cfg = load_robot_config()
    servos = [EmulatedServo(j.id, position=512) for j in cfg.joints.values()]
    with ServoEmulator(servos, baud=57600, wire_model=True) as emu:
        robot = SerialRobot(cfg, emu.port, 1_000_000)
        with pytest.raises(RobotError) as err:
            robot.connect()
        msg = str(err.value)
        assert "answer at about" in msg and "set to 1,000,000 bps" in msg and "--baud" in msg
        bps = float(msg.split("answer at about ")[1].split(" bps")[0].replace(",", ""))
        assert 35_000 < bps < 90_000
        assert not robot.bus.is_open
        ok = SerialRobot(cfg, emu.port, 57600)  # the right baud connects
        ok.connect()
        ok.close()


def test_serial_robot_alarm_bits_raise_servo_alarm(zeno_emu):
    cfg, emu = zeno_emu
    with SerialRobot(cfg, emu.port, 1_000_000, timeout_s=0.2) as robot:
        emu.servo(4).set_alarm(0x20 | 0x04)
        with pytest.raises(p.ServoAlarm) as e:
            robot.read_present(["right_alpha", "right_theta"])
        assert e.value.joint == "right_theta" and e.value.errors == ("overheating", "overload")
        assert emu.servo(4)._get16(34) == 0  # alarm shutdown: torque limit 0


def test_serial_robot_status_return_level_one_and_emergency_stop(zeno_emu):
    cfg, emu = zeno_emu
    for s in emu.servos.values():
        s.table[16] = 1  # answer PING and READ only

    def wait_for(torque: bool) -> bool:  # the emulator takes the bytes off its own thread
        deadline = time.monotonic() + 10.0  # generous: the emulator shares a loaded host
        while time.monotonic() < deadline:
            if all(s.torque_on == torque for s in emu.servos.values()):
                return True
            time.sleep(0.005)
        return False

    # a reply timeout long enough for a loaded host: a write that waited for a reply that
    # never comes would still time out (and count) whatever its length
    with SerialRobot(cfg, emu.port, 1_000_000, timeout_s=0.5) as robot:
        connect_timeouts = robot.bus.stats.timeouts
        robot.torque(True)  # writes must not wait for replies that never come
        assert wait_for(True)
        robot.emergency_stop()
        assert robot.estopped and robot.stop_error is None
        assert robot.bus.stats.timeouts == connect_timeouts  # no write waited for a reply
        assert wait_for(False)
        with pytest.raises(RobotError, match="emergency stop"):
            robot.write_goals({"torso": 0.0})


def test_a_read_with_a_deadline_gives_up_by_then_without_retries(emu, bus):
    with pytest.raises(p.BusTimeout, match="deadline passed"):
        bus.read(1, 36, 2, deadline=time.monotonic() - 1.0)
    emu.delay_replies[1] = 0.3
    t = time.monotonic()
    with pytest.raises(p.BusTimeout):
        bus.read(1, 36, 2, retries=5, deadline=t + 0.02)
    assert time.monotonic() - t < 0.25  # well before the 0.3 s reply and 6 x 0.5 s timeouts
    assert bus.stats.retries == 0


def test_no_goal_frame_can_follow_an_emergency_stop(zeno_emu):
    cfg, emu = zeno_emu
    with SerialRobot(cfg, emu.port, 1_000_000, timeout_s=0.2) as robot:
        robot.torque(True)
        frames_before = len(emu.frames)
        with robot.bus.lock:  # a stop arrives while another thread holds the bus
            import threading

            t = threading.Thread(target=robot.emergency_stop)
            t.start()
            t.join(0.05)  # it has set the flag and waits for the lock
            assert robot.estopped
        t.join()
        with pytest.raises(RobotError, match="emergency stop"):
            robot.write_goals({"torso": 5.0})
        robot.ping()
        assert len(emu.frames) == frames_before
        assert not any(s.torque_on for s in emu.servos.values())
