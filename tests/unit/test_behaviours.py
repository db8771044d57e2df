"""Behaviours no other test pinned down (issue 18): scoring recordings whose clocks do not
start at 0, the scorer's gap limit at its boundary in seconds, and the command line's exit
status 1 (a bug) and 130 (Ctrl-C), in process and with a real SIGINT."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers.trajectories import trial

from zeno_session.cli import main as cli_main
from zeno_session.cli import score as cli_score
from zeno_session.score import score_trial
from zeno_session.trajectory import AngleTrajectory, write_angles_csv


def _shifted(traj: AngleTrajectory, t0: float) -> AngleTrajectory:
    return AngleTrajectory(traj.time_s + t0, traj.columns, traj.values.copy())


# -- scoring -------------------------------------------------------------------------------
def test_a_recording_whose_clock_does_not_start_at_0_scores_the_same():
    """A camera's or Kinect's timestamps start anywhere (here 1000 s and 37.5 s): the score
    and the timing (lag of the subject's onset behind the robot's) equal the 0-based ones."""
    robot, subject = trial(), trial(t0=1.4)
    ref = score_trial(robot, subject)
    sc = score_trial(_shifted(robot, 37.5), _shifted(subject, 1000.0))
    assert sc.weighted == pytest.approx(ref.weighted, rel=1e-9)
    for name, js in ref.joints.items():
        assert sc.joints[name].dtw == pytest.approx(js.dtw, rel=1e-9, nan_ok=True)
    lag, want = sc.to_dict().get("timing", {}), ref.to_dict().get("timing", {})
    assert lag == pytest.approx(want, rel=1e-9, abs=1e-9)
    # by construction the subject starts 0.4 s after the robot (bump onset t0 = 1.4 vs 1.0)
    assert ref.to_dict()["timing"]["lag_s"] == pytest.approx(0.4, abs=1.5 / 30)


@pytest.mark.parametrize(("max_gap_s", "rate", "longest_filled"), [
    (0.3, 30.0, 9),    # 0.3 s x 30 Hz = 9 samples (8.999999999999998 in floating point)
    (0.5, 30.0, 15),   # exactly 15
    (0.3, 50.0, 15),   # the same 0.3 s at 50 Hz is 15 samples
])
@pytest.mark.parametrize("one_more", [False, True], ids=["at-the-limit", "one-sample-more"])
def test_the_gap_limit_at_its_boundary_in_seconds(max_gap_s, rate, longest_filled, one_more):
    """A run of NaN samples lasting max_gap_s (n = max_gap_s x rate samples) is filled; one
    more sample is not (SPEC §2: gaps up to 0.3 s are interpolated)."""
    n, filled = (longest_filled + 1, 0) if one_more else (longest_filled, longest_filled)
    robot = trial(rate=rate)
    subject = trial(t0=1.2, rate=rate)
    a = int(1.5 * rate)
    subject.values[a:a + n, 3] = np.nan
    sc = score_trial(robot, subject, rate_hz=rate, max_gap_s=max_gap_s)
    js = sc.joints["right_theta"]
    assert js.filled == filled, (n, js.filled)
    assert js.missing == pytest.approx(n / len(subject))
    assert math.isfinite(js.dtw) and js.path_length is not None


# -- the command line's exit status ----------------------------------------------------------
def test_a_bug_exits_1_with_one_line_and_ctrl_c_exits_130(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("the bug")

    def ctrl_c(args):
        raise KeyboardInterrupt

    monkeypatch.delenv("ZENO_DEBUG", raising=False)
    monkeypatch.setattr(cli_score, "run", boom)
    assert cli_main.main(["score", "a.csv", "b.csv"]) == 1
    err = capsys.readouterr().err
    assert err == ("error: internal error (RuntimeError): the bug "
                   "(run with ZENO_DEBUG=1 for a traceback)\n")
    monkeypatch.setenv("ZENO_DEBUG", "1")  # debugging: the traceback instead
    with pytest.raises(RuntimeError, match="the bug"):
        cli_main.main(["score", "a.csv", "b.csv"])
    monkeypatch.setattr(cli_score, "run", ctrl_c)
    assert cli_main.main(["score", "a.csv", "b.csv"]) == 130
    assert capsys.readouterr().err == "error: interrupted\n"


def _sigint_after(proc: subprocess.Popen, ready: str) -> tuple[str, str]:
    deadline = time.monotonic() + 30
    line = ""
    while ready not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
        assert line or proc.poll() is None, proc.communicate()
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=30)


def test_a_real_sigint_in_a_command_exits_130():
    """A real SIGINT (not a raised exception) reaches `main` as KeyboardInterrupt: exit 130,
    the one line, no traceback. The command is made slow by replacing its body."""
    # SIGINT's default handling, whatever this process passes on (an ignored SIGINT is
    # inherited by children, and something in a full test run leaves it ignored)
    code = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "import time, zeno_session.cli.score as s\n"
            "def slow(args):\n    print('working', flush=True)\n    time.sleep(30)\n"
            "s.run = slow\n"
            "from zeno_session.cli.main import main\n"
            "raise SystemExit(main(['score', 'a.csv', 'b.csv']))\n")
    env = {k: v for k, v in os.environ.items() if k != "ZENO_DEBUG"}
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    _out, err = _sigint_after(proc, "working")
    assert proc.returncode == 130, err
    assert err == "error: interrupted\n"


def test_sigint_during_a_real_time_replay_is_an_emergency_stop(tmp_path):
    """Ctrl-C while the simulated robot plays in real time is the replay's e-stop (docs/
    robot.md): torque off, exit 1, both logs kept — not the generic 130."""
    t = np.arange(0, 20.0, 0.02)
    vals = np.column_stack([10 + 20 * np.sin(0.3 * t), 20 + 0 * t, 0 * t, 30 + 0 * t])
    traj = tmp_path / "long.csv"
    write_angles_csv(AngleTrajectory(t, ("right_alpha", "right_beta", "right_gamma",
                                         "right_theta"), vals), traj)
    env = {k: v for k, v in os.environ.items() if k != "ZENO_DEBUG"}
    proc = subprocess.Popen([sys.executable, "-u", "-m", "zeno_session", "replay", str(traj),
                             "-o", str(tmp_path / "out")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(3.0)  # imports, then the 20 s playback is under way
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, (out, err)
    assert "emergency stop: torque switched off" in out and "Traceback" not in err
    assert (tmp_path / "out" / "command.csv").is_file()
    assert (tmp_path / "out" / "feedback.csv").is_file()
