"""`zeno-session replay`: logs written atomically, dry-run, errors as one line with exit 2."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from helpers.robot import centred_emulator
from helpers.trajectories import ramp

from zeno_session.cli.main import main
from zeno_session.robot.config import load_robot_config
from zeno_session.trajectory import (
    AngleTrajectory,
    arm_columns,
    interp_nan_aware,
    read_angles_csv,
    write_angles_csv,
)


def _traj(path, *, speed=20.0, arm="right", duration=1.0, rate=30.0):
    """A ramp CSV of one arm: alpha and theta at `speed`, beta at half of it, gamma still."""
    write_angles_csv(ramp(duration, rate, speed=(speed, speed / 2, 0.0, speed),
                          cols=arm_columns(arm)), path)
    return path


def test_replay_fast_on_the_sim_writes_both_logs(tmp_path, capsys):
    traj = _traj(tmp_path / "wave.csv", arm="left")
    out = tmp_path / "out"
    assert main(["replay", str(traj), "--fast", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    # a 30 Hz trajectory is streamed at the robot's 50 Hz control rate (resampled)
    assert "completed: played 51 frames at 50.0 Hz" in stdout
    cmd = read_angles_csv(out / "command.csv")
    fb = read_angles_csv(out / "feedback.csv")
    src = read_angles_csv(traj)
    assert cmd.columns == fb.columns == arm_columns("left")
    assert np.allclose(np.diff(cmd.time_s), 0.02)
    assert np.allclose(cmd.values, interp_nan_aware(src.time_s, src.values, cmd.time_s), atol=1e-6)
    assert np.allclose(fb.time_s, cmd.time_s)
    assert not np.isnan(fb.values).any()
    assert cmd.meta["status"] == "completed" and "timing" in cmd.meta
    assert cmd.meta["warnings"] == []
    assert sorted(p.name for p in out.iterdir()) == ["command.csv", "command.meta.json",
                                                    "feedback.csv", "feedback.meta.json"]


def test_explicit_log_paths_and_default_paths(tmp_path):
    traj = _traj(tmp_path / "g.csv")
    assert main(["replay", str(traj), "--fast", "--command-log", str(tmp_path / "c.csv"),
                 "--feedback-log", str(tmp_path / "f.csv")]) == 0
    assert (tmp_path / "c.csv").is_file() and (tmp_path / "f.csv").is_file()
    assert main(["replay", str(traj), "--fast"]) == 0
    assert (tmp_path / "g.command.csv").is_file() and (tmp_path / "g.feedback.csv").is_file()


def test_dry_run_checks_without_moving(tmp_path, capsys):
    traj = _traj(tmp_path / "ok.csv")
    assert main(["replay", str(traj), "--dry-run", "--baud", "57600"]) == 0
    out = capsys.readouterr().out
    assert "ok: 51 frames over 1.00 s at 50.0 Hz" in out and "at 57600 bps" in out
    assert not (tmp_path / "ok.command.csv").exists()
    fast = _traj(tmp_path / "fast.csv", speed=400.0, duration=0.3)
    assert main(["replay", str(fast), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {fast}: would be refused: right_alpha:")
    assert "exceeds its max speed" in err and "\n" not in err
    assert main(["replay", str(fast), "--dry-run", "--stretch"]) == 0
    assert main(["replay", str(traj), "--dry-run", "--rate", "500"]) == 2
    assert "exceeds the bus limit" in capsys.readouterr().err


def test_refused_replay_writes_no_logs(tmp_path, capsys):
    fast = _traj(tmp_path / "fast.csv", speed=400.0, duration=0.3)
    assert main(["replay", str(fast), "--fast", "-o", str(tmp_path / "o")]) == 2
    assert "refused" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,needle", [
    (["--fast", "--robot", "serial"], "error: --fast: only with --robot sim"),
    (["--baud", "3000000"], "error: --baud: 3000000 is outside"),
    (["--baud", "300000"], "error: --baud: 300000 is not a rate the RX-28 can run at"),
    (["--rate", "-5"], "error: --rate: must be a rate in Hz above 0"),
    (["--start-speed", "0"], "error: --start-speed: must be a positive speed"),
    (["--config", "/nonexistent/zeno.toml"], "error: /nonexistent/zeno.toml: no such robot config"),
    (["--robot", "serial", "--port", "/dev/no-such-adapter"],
     "error: robot: cannot open /dev/no-such-adapter"),
])
def test_bad_arguments_fail_in_one_line(tmp_path, capsys, args, needle):
    traj = _traj(tmp_path / "t.csv")
    assert main(["replay", str(traj), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(needle) and err.count("\n") == 1


def test_unwritable_log_paths_are_refused_before_the_robot_moves(tmp_path, capsys):
    traj = _traj(tmp_path / "t.csv", duration=0.2)
    a_file = tmp_path / "taken"
    a_file.write_text("x", encoding="utf-8")
    (tmp_path / "adir").mkdir()
    with centred_emulator(load_robot_config()) as emu:
        for opts, needle in ((["-o", str(a_file / "sub")], f"{a_file}: is a file, not a folder"),
                             (["-o", str(a_file)], f"{a_file}: is a file, not a folder"),
                             (["--command-log", str(tmp_path / "adir")],
                              "adir: is a folder, not a file"),
                             (["-o", "/proc/zeno-logs"], "/proc: cannot write there")):
            code = main(["replay", str(traj), "--robot", "serial", "--port", emu.port, *opts])
            err = capsys.readouterr().err
            assert code == 2 and err.startswith("error: ") and needle in err, err
            assert err.count("\n") == 1
        assert emu.instructions == []  # not even a PING: refused before connecting
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "t.csv", "taken"]


def test_bad_trajectory_file_is_one_line_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,alpha\n0,1\n", encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "zeno_session", "replay", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.startswith(f"error: {bad}: header must start with 'time_s'")
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1


def test_replay_on_the_serial_robot_through_the_emulator(tmp_path, capsys):
    cfg = load_robot_config()
    traj = _traj(tmp_path / "s.csv", duration=0.3, rate=50.0)
    with centred_emulator(cfg) as emu:
        code = main(["replay", str(traj), "--robot", "serial", "--port", emu.port,
                     "--baud", "1000000", "--start-speed", "150", "-o", str(tmp_path / "o")])
        out = capsys.readouterr().out
        assert code == 0, out
        # 16 frames; a loaded host may wake the loop too late for a few (dropped, never
        # bursted, never the last): the message and the wire agree on what went out
        got = re.search(r"completed: played (\d+) frames at 50\.0 Hz(?: \((\d+) late frames "
                        r"dropped\))?", out)
        assert got, out
        played, dropped = int(got[1]), int(got[2] or 0)
        assert played + dropped == 16 and played >= 8, out
        assert len(emu.frames) == 1 + played  # the approach, then each frame played
    fb = read_angles_csv(tmp_path / "o" / "feedback.csv")
    # present positions read back over the wire (a loaded host misses some, never most)
    assert fb.columns == arm_columns("right") and np.isfinite(fb.values).mean() > 0.5


def test_serial_fault_keeps_logs_and_exits_2(tmp_path, capsys):
    cfg = load_robot_config()
    traj = _traj(tmp_path / "s.csv", duration=0.3, rate=50.0)
    with centred_emulator(cfg) as emu:
        emu.servo(2).set_alarm(0x20)  # overload on right_beta before the start
        code = main(["replay", str(traj), "--robot", "serial", "--port", emu.port,
                     "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    warning, error = err.strip().split("\n")
    assert warning == "warning: right_beta: servo id 2 reports overload"  # seen at connect
    assert error.startswith("error: robot: servo 2 (right_beta) reports overload")
    assert (tmp_path / "o" / "feedback.csv").is_file()


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_ctrl_c_is_an_emergency_stop_that_keeps_the_logs(tmp_path, sig):
    import signal
    import time

    cfg = load_robot_config()
    traj = _traj(tmp_path / "long.csv", duration=3.0, rate=50.0, speed=5.0)
    with centred_emulator(cfg) as emu:
        proc = subprocess.Popen([sys.executable, "-m", "zeno_session", "replay", str(traj),
                                 "--robot", "serial", "--port", emu.port, "--start-speed",
                                 "150", "-o", str(tmp_path / "o")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30.0
        while len(emu.frames) < 10 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)  # streaming has begun (the approach frame plus some)
        proc.send_signal(getattr(signal, sig))
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 1, (out, err)
        assert f"stopped: emergency stop: torque switched off ({sig})" in out
        assert "Traceback" not in err
        n_frames = len(emu.frames)
        time.sleep(0.1)
        assert len(emu.frames) == n_frames  # nothing after the stop
        assert not any(s.torque_on for s in emu.servos.values())
    cmd = read_angles_csv(tmp_path / "o" / "command.csv")
    assert 5 <= len(cmd) < 151 and cmd.meta["status"] == "stopped"
    assert read_angles_csv(tmp_path / "o" / "feedback.csv").time_s.size == len(cmd)


def test_clamping_is_reported_on_stderr_and_in_the_log_sidecars(tmp_path, capsys):
    t = np.array([0.0, 1.0])
    v = np.array([[10.0, 20, 30, 40], [300.0, 20, 30, 40]])  # right_alpha's limit is 180
    write_angles_csv(AngleTrajectory(t, arm_columns("right"), v), tmp_path / "lim.csv")
    assert main(["replay", str(tmp_path / "lim.csv"), "--fast", "-o", str(tmp_path / "o")]) == 0
    want = "clamped: right_alpha: 300.0° at t=1.00 s is above the limit 180°"
    assert f"warning: {want}" in capsys.readouterr().err
    cmd = read_angles_csv(tmp_path / "o" / "command.csv")
    assert want in cmd.meta["warnings"]
    assert cmd.column("right_alpha").max() == 180.0  # the log holds what was sent
