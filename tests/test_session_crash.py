"""Nothing is lost (SPEC §8): a session process killed with SIGKILL mid-write reopens with
every completed step intact and can continue.

A real child process runs trials; it is killed with `kill -9` (a) exactly inside an atomic
write — its N-th `os.replace` announces itself and waits, the temp file written but not yet
renamed — and (b) at an arbitrary moment of a busy loop. The parent then reopens the
folder, checks every complete take reads back, and finishes the session.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_session import synthetic_recording

from zeno_session.dmp import DMP
from zeno_session.score import Score
from zeno_session.session import Session, store
from zeno_session.trajectory import read_angles_csv

CHILD = textwrap.dedent("""
    import os, sys, time
    folder, trainer, subject, kill_at = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    real_replace = os.replace
    calls = [0]
    def replace(src, dst):
        calls[0] += 1
        if calls[0] == kill_at:
            print("REPLACING", dst, flush=True)
            time.sleep(60)  # the parent kills us here: temp file written, not renamed
        return real_replace(src, dst)
    os.replace = replace
    from zeno_session.session import Session
    s = Session.create(None, "S01", folder=folder)
    print("READY", flush=True)
    for i in range(1000):
        t = s.new_trial("raise", "right", 5.0 * (i % 4))
        t.capture_trainer(trainer); t.fit(); t.rollout(); t.replay(realtime=False)
        t.capture_subject(subject); t.score()
        p = t.propose(); s.decide(p, "accept")
        print("TRIAL", t.number, flush=True)
""")


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    d = tmp_path_factory.mktemp("crash_recs")
    return synthetic_recording(d / "trainer.csv"), synthetic_recording(d / "subj.csv",
                                                                       duration=4.0)


def _start(folder: Path, recs, kill_at: int) -> subprocess.Popen:
    script = folder.parent / "child.py"
    script.write_text(CHILD)
    return subprocess.Popen([sys.executable, str(script), str(folder), str(recs[0]),
                             str(recs[1]), str(kill_at)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "ZENO_DEBUG": "1"})


def _wait_for(proc: subprocess.Popen, prefix: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise AssertionError(f"child ended before {prefix!r} (rc {proc.poll()})")
        if line.startswith(prefix):
            return line.strip()
    raise AssertionError(f"no {prefix!r} within {timeout} s")


def _kill(proc: subprocess.Popen) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    proc.stdout.close()


def _check_intact(folder: Path) -> int:
    """Every complete take of every trial reads back; returns the number of complete takes."""
    n = 0
    for _num, tdir in store.trial_dirs(folder):
        data = store.read_json(tdir / store.TRIAL_FILE)
        for step in store.STEPS:
            for take in store.list_takes(tdir, step):
                n += 1
                if step in ("trainer", "subject"):
                    assert len(read_angles_csv(take.file("angles.csv")))
                    if take.manifest.get("kind") == "recording":
                        assert take.file("skeleton.csv").stat().st_size > 0
                elif step == "dmp":
                    DMP.load(take.file("model.json"))
                elif step == "robot":
                    assert len(read_angles_csv(take.file("command.csv")))
                    if take.manifest.get("status") == "played":
                        assert len(read_angles_csv(take.file("feedback.csv")))
                else:
                    Score.from_dict(json.loads(take.file("score.json").read_text())["score"])
            used = data["used"][step]
            assert used is None or used in [t.number for t in store.list_takes(tdir, step)]
    return n


def _finish(folder: Path, recs) -> Session:
    """Reopen and complete the session: the interrupted trial, then one more."""
    s = Session.open(folder)
    assert not list(folder.rglob(".*.tmp"))
    for t in s.trials:
        step = t.next_step()
        while step is not None:
            if step == "trainer":
                t.capture_trainer(recs[0])
            elif step == "dmp":
                t.fit()
            elif step == "robot":
                t.rollout()
            elif step == "replay":
                t.replay(realtime=False)
            elif step == "subject":
                t.capture_subject(recs[1])
            elif step == "score":
                t.score()
            step = t.next_step()
    t = s.new_trial("raise", "right", 0.0)
    t.capture_trainer(recs[0])
    t.fit()
    t.rollout()
    t.replay(realtime=False)
    t.capture_subject(recs[1])
    t.score()
    s.export_xlsx()
    return s


@pytest.mark.parametrize("kill_at", [2, 16, pytest.param(9, marks=pytest.mark.slow),
                                     pytest.param(31, marks=pytest.mark.slow)])
def test_kill_9_inside_an_atomic_write(tmp_path, recs, kill_at):
    folder = tmp_path / "session"
    proc = _start(folder, recs, kill_at)
    try:
        line = _wait_for(proc, "REPLACING")
    finally:
        _kill(proc)
    target = Path(line.split(" ", 1)[1])
    temps = list(target.parent.glob(f".{target.name}.*.tmp"))
    assert temps, "the kill landed inside the write: its temp file is there"
    before = _check_intact(folder)
    s = _finish(folder, recs)
    assert _check_intact(folder) > before
    rows = (folder / "scores.csv").read_text().splitlines()
    assert len(rows) - 1 == sum(1 for t in s.trials if t.used_take("score"))
    reopened = [e for e in s.events() if e["action"] == "session_reopened"]
    assert len(reopened) == 1
    # the reopen (which cleared every temp file, see _finish) reports the interrupted one
    assert reopened[0]["removed_temp_files"] >= len(temps)


def test_kill_9_at_an_arbitrary_moment(tmp_path, recs):
    folder = tmp_path / "session"
    proc = _start(folder, recs, kill_at=10**9)
    try:
        _wait_for(proc, "TRIAL")  # at least one whole trial done
        time.sleep(0.137)
    finally:
        _kill(proc)
    before = _check_intact(folder)
    assert before >= 5
    s = _finish(folder, recs)
    assert s.trials[0].next_step() is None
    assert _check_intact(folder) > before
