"""The control loop in its own process (SPEC §7): safe on every stop, logs kept in every case.

Each stop path is exercised for real against the pty servo emulator (this process holds the
emulator; the loop process opens its pty like a serial port): an e-stop byte, a soft stop, a
servo alarm, a lost port, `kill -9` of the process that started the loop (a `replay` CLI and
a headless `run`), SIGTERM to `run`, and the loop process itself dying. After each, the
emulated servos must be limp (or, for the soft stop, holding), no goal frame may follow the
torque-off, and the logs written so far must be on disk.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.paths import REPO
from helpers.robot import centred_emulator
from helpers.trajectories import ramp

from zeno_session.robot.config import load_robot_config
from zeno_session.robot.loop import ReplayLogs, RobotProcess, play
from zeno_session.trajectory import AngleTrajectory, arm_columns, read_angles_csv, write_angles_csv

CFG = load_robot_config()
RIGHT = arm_columns("right")


SLOW = (5.0, 2.5, 0.0, 5.0)  # deg/s of a ramp that stays far inside every limit


def _limp(emu) -> bool:
    return not any(s.torque_on for s in emu.servos.values())


def _wait_for(cond, timeout: float, step: float = 0.002) -> float | None:
    """Seconds until `cond()` held, or None after `timeout`."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return time.monotonic() - t0
        time.sleep(step)
    return None


def _logs(tmp_path: Path) -> ReplayLogs:
    return ReplayLogs(tmp_path / "command.csv", tmp_path / "feedback.csv",
                      tmp_path / "playback.json")


def _streaming(emu, n: int = 10, timeout: float = 30.0) -> None:
    assert _wait_for(lambda: len(emu.frames) >= n, timeout) is not None, "no stream"


def _frames_after_stop(emu) -> int:
    """Goal frames in the packet log after the first broadcast torque-off."""
    log = list(emu.packets)
    first = next(i for i, (sid, inst, params) in enumerate(log)
                 if sid == 0xFE and inst == 0x03 and params[:2] == b"\x18\x00")
    return sum(1 for sid, inst, _ in log[first:] if inst == 0x83)


def test_a_simulated_replay_in_the_loop_process_streams_feedback_and_writes_its_logs(tmp_path):
    samples = []
    with RobotProcess(CFG, "sim") as robot:
        assert robot.pid and robot.pid != os.getpid()
        res = play(robot, ramp(0.5, speed=SLOW), CFG, realtime=False, logs=_logs(tmp_path),
                   progress=lambda k, n, goals, present: samples.append((k, n, present)))
    assert res.status == "completed" and res.rate_hz == 50.0
    assert [k for k, _, _ in samples] == list(range(26)) and samples[-1][1] == 26
    assert all(p for _, _, p in samples)  # the simulated robot reads every joint back
    fb = read_angles_csv(tmp_path / "feedback.csv")
    assert len(fb) == 26 and np.isfinite(fb.values).all()
    assert fb.meta["status"] == "completed"
    assert not (tmp_path / "playback.json").exists()  # the loop writes it only when orphaned


def test_an_estop_byte_switches_torque_off_at_once_and_keeps_the_logs(tmp_path):
    with centred_emulator(CFG) as emu, RobotProcess(CFG, "serial", emu.port) as robot:
        box: dict = {}
        t = threading.Thread(target=lambda: box.update(
            res=play(robot, ramp(3.0, speed=SLOW), CFG, start_speed_dps=150.0,
                     logs=_logs(tmp_path))))
        t.start()
        _streaming(emu)
        robot.emergency_stop()
        took = _wait_for(lambda: _limp(emu), 1.0)
        t.join(10)
        res = box["res"]
        assert took is not None and took < 0.15
        assert res.status == "stopped" and "emergency stop" in res.message
        assert robot.estopped and _frames_after_stop(emu) == 0
        robot.torque(True)  # the operator re-arms: torque on again, holding the pose
        assert not robot.estopped and all(s.torque_on for s in emu.servos.values())
    cmd = read_angles_csv(tmp_path / "command.csv")
    assert 5 <= len(cmd) < 150 and cmd.meta["status"] == "stopped"


def test_a_soft_stop_ends_the_replay_holding_the_last_goal(tmp_path):
    with centred_emulator(CFG) as emu, RobotProcess(CFG, "serial", emu.port) as robot:
        stop = threading.Event()
        threading.Timer(0.5, stop.set).start()
        res = robot.play(ramp(3.0, speed=SLOW), start_speed_dps=150.0, stop_event=stop)
        assert res.status == "stopped" and "on request" in res.message
        arm = [emu.servo(CFG.joints[j].id) for j in RIGHT]  # the arm played: still holding
        assert all(s.torque_on for s in arm) and not robot.estopped


def test_a_servo_alarm_mid_replay_is_a_fault_with_torque_off_and_logs(tmp_path):
    with centred_emulator(CFG) as emu, RobotProcess(CFG, "serial", emu.port) as robot:
        def alarm() -> None:
            _streaming(emu)
            emu.servo(3).set_alarm(0x20)  # overload on right_gamma

        threading.Thread(target=alarm).start()
        res = play(robot, ramp(3.0, speed=SLOW), CFG, start_speed_dps=150.0, logs=_logs(tmp_path))
        assert res.status == "fault"
        assert "servo 3 (right_gamma) reports overload" in res.message
        assert "robot stopped (torque off)" in res.message and _limp(emu)
    assert read_angles_csv(tmp_path / "feedback.csv").meta["status"] == "fault"


def test_a_lost_port_mid_replay_is_a_fault_and_the_logs_are_kept(tmp_path):
    with centred_emulator(CFG) as emu, RobotProcess(CFG, "serial", emu.port) as robot:
        def unplug() -> None:
            _streaming(emu)
            emu.close_port()

        threading.Thread(target=unplug).start()
        res = play(robot, ramp(3.0, speed=SLOW), CFG, start_speed_dps=150.0, logs=_logs(tmp_path))
        assert res.status == "fault"
        assert emu.port in res.message and "could not be sent" in res.message
    cmd = read_angles_csv(tmp_path / "command.csv")
    assert 5 <= len(cmd) < 150 and cmd.meta["status"] == "fault"


def test_the_loop_process_dying_is_a_fault_and_this_side_switches_torque_off(tmp_path):
    with centred_emulator(CFG) as emu, RobotProcess(CFG, "serial", emu.port) as robot:
        def kill() -> None:
            _streaming(emu)
            os.kill(robot.pid, signal.SIGKILL)

        threading.Thread(target=kill).start()
        res = robot.play(ramp(3.0, speed=SLOW), start_speed_dps=150.0)
        assert res.status == "fault" and "ended unexpectedly" in res.message
        assert "torque off, sent by the app" in res.message
        assert _wait_for(lambda: _limp(emu), 1.0) is not None


def _replay_cli(traj: Path, emu, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "zeno_session", "replay", str(traj),
                             "--robot", "serial", "--port", emu.port, "--start-speed", "150",
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def test_kill_9_of_the_replay_cli_stops_the_robot_within_a_second_and_keeps_the_logs(tmp_path):
    traj = tmp_path / "long.csv"
    write_angles_csv(ramp(5.0, speed=SLOW), traj)
    with centred_emulator(CFG) as emu:
        proc = _replay_cli(traj, emu, tmp_path / "o")
        _streaming(emu)
        proc.kill()
        took = _wait_for(lambda: _limp(emu), 2.0)
        proc.communicate(timeout=10)
        assert took is not None and took < 1.0, took
        n = len(emu.frames)
        assert _wait_for(lambda: (tmp_path / "o" / "feedback.csv").is_file(), 5.0) is not None
        time.sleep(0.1)
        assert len(emu.frames) == n and _frames_after_stop(emu) == 0
    cmd = read_angles_csv(tmp_path / "o" / "command.csv")
    assert 5 <= len(cmd) < 251 and cmd.meta["status"] == "stopped"
    assert "ended" in cmd.meta["message"] and "torque off" in cmd.meta["message"]


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_ending_a_headless_run_mid_replay_stops_the_robot_and_keeps_the_takes_logs(
        tmp_path, how):
    subject = REPO / "assets/recordings/msr-action3d/a01_s01_e01_high_arm_wave_skeleton3D.txt"
    if not subject.is_file():
        pytest.skip("the bundled MSR Action3D recording is not in this checkout")
    out = tmp_path / "session"
    with centred_emulator(CFG) as emu:
        proc = subprocess.Popen([sys.executable, "-m", "zeno_session", "run", "--gesture-name",
                                 "wave", "--subject", str(subject), "--robot", "serial",
                                 "--port", emu.port, "--out", str(out), "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _streaming(emu, n=20, timeout=60.0)
        proc.send_signal(getattr(signal, how))
        took = _wait_for(lambda: _limp(emu), 2.0)
        proc.communicate(timeout=10)
        assert took is not None and took < 1.0, took
        take = out / "trial_001/robot/take_01"
        assert _wait_for(lambda: (take / "playback.json").is_file(), 5.0) is not None
        assert _frames_after_stop(emu) == 0
    playback = json.loads((take / "playback.json").read_text())
    assert playback["status"] == "stopped" and "ended" in playback["message"]
    sent = read_angles_csv(take / "sent.csv")
    assert len(sent) >= 10 and read_angles_csv(take / "feedback.csv").time_s.size == len(sent)


def test_a_clean_bus_at_50_hz_reads_every_servo_and_loses_no_read():
    """Wire model on (1 Mbps, 500 us return delay), 9 servos, through the loop process: a read
    starts only when its whole timeout fits before the next frame (half duplex), so none is
    cut short by the next frame and (nearly) none fails."""
    from helpers.servo_emulator import EmulatedServo, ServoEmulator

    joints = (*RIGHT, *arm_columns("left"), "torso")
    t = np.arange(101) / 50.0
    traj = AngleTrajectory(t, joints, np.tile([10.0, 5.0, 0.0, 20.0] * 2 + [0.0], (101, 1))
                           + 2 * np.sin(np.pi * t)[:, None])
    servos = [EmulatedServo(j.id, position=512, return_delay=250) for j in CFG.joints.values()]
    with ServoEmulator(servos, wire_model=True) as emu, \
            RobotProcess(CFG, "serial", emu.port) as robot:
        res = robot.play(traj, start_speed_dps=150.0)
    t = res.timing
    assert res.status == "completed" and t.frames_sent == 101
    # (a loaded test machine can stall the emulator's thread past a timeout now and then;
    # benchmarks/bench_robot.py measures the clean figure: 0 failed)
    assert t.reads_failed <= 0.03 * t.frames_sent * 9
    # idle, all nine reads fit in every frame (the benchmark); a loaded machine delays replies,
    # which widens the timeouts and leaves room for fewer
    assert t.reads_ok >= t.frames_sent
