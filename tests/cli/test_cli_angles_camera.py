"""`angles` on a live camera: the notice and the duration start with the first frames; a
duration or Ctrl-C ends the recording and keeps it; a failed camera prints one line only."""

from __future__ import annotations

import os
import signal
import time

from zeno_session.cli.angles import _recording_stop
from zeno_session.cli.main import main


def test_duration_starts_with_the_first_frames_and_sets_the_stop_event(capsys):
    with _recording_stop(True, 0.05) as (stop, started):
        assert stop is not None and started is not None
        assert not stop.wait(0.2)               # no frames yet: the clock has not started
        assert capsys.readouterr().err == ""    # nor the notice
        started(10, None)
        started(20, None)                       # later batches change nothing
        assert stop.wait(2.0)
    assert capsys.readouterr().err.count("recording from the camera: 0.05 s") == 1


def test_ctrl_c_stops_the_recording_instead_of_killing_it():
    previous = signal.getsignal(signal.SIGINT)
    with _recording_stop(True, None) as (stop, _):
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 2
        while not stop.is_set() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert stop.is_set()
    assert signal.getsignal(signal.SIGINT) is previous


def test_files_get_no_stop_event():
    with _recording_stop(False, 3.0) as (stop, started):
        assert stop is None and started is None


def test_missing_camera_is_one_error_line(tmp_path, capsys):
    out = tmp_path / "live.csv"
    assert main(["angles", "camera:97", "--duration", "1", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "error: camera:97: cannot open camera 97\n" and not out.exists()
