"""`angles` on a live camera: a duration or Ctrl-C ends the recording and keeps it."""

from __future__ import annotations

import os
import signal
import time

from zeno_session.cli.angles import _recording_stop


def test_duration_sets_the_stop_event():
    with _recording_stop(True, 0.05) as stop:
        assert stop is not None and not stop.is_set()
        assert stop.wait(2.0)


def test_ctrl_c_stops_the_recording_instead_of_killing_it():
    previous = signal.getsignal(signal.SIGINT)
    with _recording_stop(True, None) as stop:
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 2
        while not stop.is_set() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert stop.is_set()
    assert signal.getsignal(signal.SIGINT) is previous


def test_files_get_no_stop_event():
    with _recording_stop(False, 3.0) as stop:
        assert stop is None
