"""Nothing is lost (SPEC §8): a session process killed with SIGKILL at any write reopens with
every completed step intact, only whole files, a complete take chain, and can continue.

Every write of a session's creation and first trial is a kill point (34 atomic file writes
and 11 events.jsonl appends, listed by a clean run): a fork server (one child process that
imports the package once) forks a worker per kill point, and the worker SIGKILLs itself
exactly there — after an atomic write's temporary file is written and before its rename,
or halfway through an events.jsonl line. The test then reopens the folder and checks it
against what the clean run wrote before that point. Two more tests kill a separate process
from outside (`kill -9`): inside a chosen write, and at an arbitrary moment of a busy loop.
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
from helpers.session import scored_trial
from helpers.skeletons import synthetic_recording

from zeno_session.dmp import DMP
from zeno_session.errors import InputError
from zeno_session.score import Score
from zeno_session.session import Session, store
from zeno_session.trajectory import read_angles_csv

# Instrumented writes shared by both children: count the writes that land in the session
# folder (numba's cache files elsewhere are not the session's), and at the KILL_AT-th one
# die by SIGKILL before the rename / halfway through the appended line.
HOOKS = textwrap.dedent("""
    import json, os, signal, sys
    from pathlib import Path
    import zeno_session.session.store as _store
    STATE = {"folder": None, "kill_at": None, "n": 0, "trace": []}
    _real_replace, _real_append = os.replace, _store.append_line

    def _ours(path):
        f = STATE["folder"]
        return f is not None and Path(path).resolve().is_relative_to(f)

    def _point(kind, path, extra=""):
        k = STATE["n"]
        STATE["n"] += 1
        rel = str(Path(path).resolve().relative_to(STATE["folder"]))
        STATE["trace"].append([kind, rel, extra])
        return k == STATE["kill_at"], rel

    def replace(src, dst):
        if _ours(dst):
            die, rel = _point("replace", dst)
            if die:
                print("KILL replace", rel, flush=True)
                os.kill(os.getpid(), signal.SIGKILL)  # temp file written, not renamed
        return _real_replace(src, dst)

    def append_line(path, line, **kw):
        if _ours(path):
            die, rel = _point("append", path, json.loads(line)["action"])
            if die:
                print("KILL append", rel, flush=True)
                with open(path, "a", encoding="utf-8") as fh:  # a torn line, as a crash
                    fh.write(line[: len(line) // 2])          # mid-write leaves it
                    fh.flush()
                    os.fsync(fh.fileno())
                os.kill(os.getpid(), signal.SIGKILL)
        return _real_append(path, line, **kw)

    os.replace = replace
    _store.append_line = append_line
    from zeno_session.session import Session

    def one_trial(s, trainer, subject, i=0):
        t = s.new_trial("raise", "right", 5.0 * (i % 4))
        t.capture_trainer(trainer); t.fit(); t.rollout(); t.replay(realtime=False)
        t.capture_subject(subject); t.score()
        p = t.propose(); s.decide(p, "accept")
        return t

    def session_and_trial(folder, trainer, subject, kill_at):
        STATE.update(folder=Path(folder).resolve(), kill_at=kill_at, n=0, trace=[])
        Path(folder).mkdir(parents=True)
        one_trial(Session.create(None, "S01", folder=folder), trainer, subject)
        return STATE["trace"]
""")

FORK_SERVER = HOOKS + textwrap.dedent("""
    trainer, subject, scratch = sys.argv[1], sys.argv[2], sys.argv[3]
    print("TRACE", json.dumps(session_and_trial(scratch, trainer, subject, None)), flush=True)
    for line in sys.stdin:
        k, folder = line.split(" ", 1)
        sys.stdout.flush()
        pid = os.fork()
        if pid == 0:
            try:
                session_and_trial(folder.strip(), trainer, subject, int(k))
            finally:
                os._exit(0)  # no kill point reached
        _pid, status = os.waitpid(pid, 0)
        print("DIED", os.WTERMSIG(status) if os.WIFSIGNALED(status) else -1, flush=True)
""")

CHILD = HOOKS + textwrap.dedent("""
    import time
    folder, trainer, subject, kill_at = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    real_kill = os.kill
    os.kill = lambda pid, sig: time.sleep(60)  # announce, then wait for the parent's kill -9
    STATE.update(folder=Path(folder).resolve(), kill_at=kill_at)
    s = Session.create(None, "S01", folder=folder)
    print("READY", flush=True)
    for i in range(1000):
        one_trial(s, trainer, subject, i)
        print("TRIAL", i + 1, flush=True)
""")


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    d = tmp_path_factory.mktemp("crash_recs")
    return synthetic_recording(d / "trainer.csv"), synthetic_recording(d / "subj.csv",
                                                                       duration=4.0)


class ForkServer:
    """The child that forks one worker per kill point; `trace` is its clean run's writes."""

    def __init__(self, recs, scratch: Path) -> None:
        script = scratch / "fork_server.py"
        script.write_text(FORK_SERVER)
        self.proc = subprocess.Popen(
            [sys.executable, str(script), str(recs[0]), str(recs[1]), str(scratch / "clean")],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            env={**os.environ, "ZENO_DEBUG": "1"})
        self.trace = json.loads(_wait_for(self.proc, "TRACE", 120).split(" ", 1)[1])

    def kill_at(self, k: int, folder: Path) -> tuple[str, str]:
        self.proc.stdin.write(f"{k} {folder}\n")
        self.proc.stdin.flush()
        kill = _wait_for(self.proc, "KILL", 60).split()
        assert _wait_for(self.proc, "DIED", 30) == f"DIED {int(signal.SIGKILL)}"
        return kill[1], kill[2]

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
        self.proc.stdout.close()


@pytest.fixture(scope="module")
def server(recs, tmp_path_factory):
    srv = ForkServer(recs, tmp_path_factory.mktemp("fork_server"))
    yield srv
    srv.close()


N_CREATE_WRITES = 2  # session.json and the session_created event
N_WRITES = N_CREATE_WRITES + 43  # + the first trial's 33 atomic writes and 10 appends


def test_the_kill_points_are_every_write_of_a_trial(server):
    """The clean run's writes, so a new write in the engine gets a kill point (and a
    number here to update)."""
    kinds = [w[0] for w in server.trace]
    assert len(server.trace) == N_WRITES, server.trace
    assert kinds.count("append") == 11
    assert server.trace[0] == ["replace", "session.json", ""]
    takes = [w[1] for w in server.trace if w[1].endswith("/take.json")]
    assert takes == ["trial_001/trainer/take_01/take.json", "trial_001/dmp/take_01/take.json",
                     "trial_001/robot/take_01/take.json", "trial_001/robot/take_01/take.json",
                     "trial_001/subject/take_01/take.json", "trial_001/score/take_01/take.json"]


def _wait_for(proc: subprocess.Popen, prefix: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise AssertionError(f"child ended before {prefix!r} (rc {proc.poll()})")
        if line.startswith(prefix):
            return line.strip()
    raise AssertionError(f"no {prefix!r} within {timeout} s")


def _check_whole_files(folder: Path, torn: int = 0, *, reopened: bool = True) -> None:
    """Every file of the folder is whole: JSON parses, CSVs read back, the event log's
    lines all parse but for `torn` (the line a kill inside an append cut). Temporary files
    of interrupted writes may be there until the folder is reopened, never after."""
    for path in folder.rglob("*"):
        if not path.is_file():
            continue
        if path.name.endswith(".tmp"):
            assert not reopened, path
            continue
        if path.suffix == ".json":
            json.loads(path.read_text(encoding="utf-8"))
        elif path.name in ("angles.csv", "command.csv", "sent.csv", "feedback.csv",
                           "proposal_01_preview.csv"):
            assert len(read_angles_csv(path)), path
        elif path.suffix == ".csv":
            text = path.read_text(encoding="utf-8")
            assert text.endswith("\n") and len(text.splitlines()) >= 1, path
    lines = (folder / store.EVENTS_FILE).read_text(encoding="utf-8").split("\n")
    bad = int(lines.pop() != "")  # an unterminated last line
    for line in lines:
        try:
            json.loads(line)
        except ValueError:
            bad += 1
    assert bad == torn, lines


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


def _check_chain(s: Session) -> None:
    """The takes in use form a complete chain: no gap before the last one in use, each made
    from the take in use before it, nothing stale."""
    for t in s.trials:
        used = [t.used_take(step) for step in store.STEPS]
        present = [u is not None for u in used]
        assert present == sorted(present, reverse=True), (t.number, t.status())
        assert t.stale_steps() == [], (t.number, t.stale_steps())
        take = dict(zip(store.STEPS, used, strict=True))
        if take["dmp"]:
            assert take["dmp"].manifest["trainer_take"] == take["trainer"].number
        if take["robot"]:
            assert take["robot"].manifest["dmp_take"] == take["dmp"].number
        if take["score"]:
            assert take["score"].manifest["subject_take"] == take["subject"].number
            assert take["score"].manifest["robot_take"] == take["robot"].number


def _complete(s: Session, recs) -> None:
    """Finish every interrupted trial, step by step, as the operator would."""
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


def _finish(folder: Path, recs) -> Session:
    """Reopen and complete the session: the interrupted trial, then one more."""
    s = Session.open(folder)
    assert not list(folder.rglob(".*.tmp"))
    _complete(s, recs)
    scored_trial(s, recs[0], recs[1], weight_lb=0.0)
    s.export_xlsx()
    return s


def _expected_next_step(done: list[list[str]]) -> str | None:
    """The step the reopened trial must ask for, from the writes done before the kill."""
    takes = [w[1].split("/")[1] for w in done if w[1].endswith("/take.json")]
    order = ["trainer", "dmp", "robot", "replay", "subject", "score"]
    finished = takes.copy()
    if takes.count("robot") == 2:  # the manifest rewritten as "played" after the replay
        finished.append("replay")
    for step in order:
        if step not in finished:
            return step
    return None


@pytest.mark.parametrize("k", range(N_WRITES))
def test_kill_9_at_every_write_of_a_trial(server, tmp_path, recs, k):
    folder = tmp_path / "session"
    kind, rel = server.kill_at(k, folder)
    done, killed = server.trace[:k], server.trace[k]
    assert [kind, rel] == killed[:2]
    if kind == "replace":  # the kill landed inside the write: its temp file is there
        target = folder / rel
        assert list(target.parent.glob(f".{target.name}.*.tmp"))
    if k == 0:  # before session.json: not a session yet, and reopening says so plainly
        with pytest.raises(InputError, match="not a session folder"):
            Session.open(folder)
        return
    torn = int(kind == "append")
    _check_whole_files(folder, torn, reopened=False)
    before = _check_intact(folder)
    s = Session.open(folder)
    _check_whole_files(folder, torn)
    assert not list(folder.rglob(".*.tmp"))
    # every step whose manifest was written before the kill is complete, the rest is not
    n_takes = len({w[1] for w in done if w[1].endswith("/take.json")})
    assert _check_intact(folder) == before == n_takes
    trial_written = any(w[1] == "trial_001/trial.json" for w in done)
    assert len(s.trials) == int(trial_written)
    if trial_written:
        assert s.trials[0].next_step() == _expected_next_step(done)
    _check_chain(s)
    # the log holds exactly the events appended before the kill (a torn line skipped)
    events = [e["action"] for e in s.events()]
    assert events == [w[2] for w in done if w[0] == "append"] + ["session_reopened"]
    # the session carries on: the interrupted trial completes and a new one runs
    _complete(s, recs)
    _check_chain(s)
    assert all(t.next_step() is None for t in s.trials)
    assert [t.number for t in s.trials] == ([1] if trial_written else [])


@pytest.mark.parametrize("k", [2, 18, pytest.param(11, marks=pytest.mark.slow),
                               pytest.param(33, marks=pytest.mark.slow)])
def test_kill_9_from_outside_inside_an_atomic_write(tmp_path, recs, k):
    """A separate process announces the k-th write (after its temp file, before the
    rename) and is killed by the parent with SIGKILL there."""
    folder = tmp_path / "session"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    proc = subprocess.Popen([sys.executable, str(script), str(folder), str(recs[0]),
                             str(recs[1]), str(k)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "ZENO_DEBUG": "1"})
    try:
        line = _wait_for(proc, "KILL")
    finally:
        _kill(proc)
    kind, rel = line.split()[1:3]
    if kind == "replace":
        target = folder / rel
        temps = list(target.parent.glob(f".{target.name}.*.tmp"))
        assert temps, "the kill landed inside the write: its temp file is there"
    before = _check_intact(folder)
    s = _finish(folder, recs)
    _check_whole_files(folder, int(kind == "append"))
    _check_chain(s)
    assert _check_intact(folder) > before
    rows = (folder / "scores.csv").read_text().splitlines()
    assert len(rows) - 1 == sum(1 for t in s.trials if t.used_take("score"))
    reopened = [e for e in s.events() if e["action"] == "session_reopened"]
    assert len(reopened) == 1
    # the reopen (which cleared every temp file, see _finish) reports the interrupted one
    assert reopened[0]["removed_temp_files"] >= (kind == "replace")


def _kill(proc: subprocess.Popen) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    proc.stdout.close()


def test_kill_9_at_an_arbitrary_moment(tmp_path, recs):
    folder = tmp_path / "session"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    proc = subprocess.Popen([sys.executable, str(script), str(folder), str(recs[0]),
                             str(recs[1]), str(10**9)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "ZENO_DEBUG": "1"})
    try:
        _wait_for(proc, "TRIAL")  # at least one whole trial done
        time.sleep(0.137)
    finally:
        _kill(proc)
    before = _check_intact(folder)
    assert before >= 5
    # a kill inside an append (possible, if unlikely, at a random moment) tears its line
    torn = int(not (folder / store.EVENTS_FILE).read_text(encoding="utf-8").endswith("\n"))
    _check_whole_files(folder, torn, reopened=False)
    s = _finish(folder, recs)
    _check_whole_files(folder, torn)
    _check_chain(s)
    assert s.trials[0].next_step() is None
    assert _check_intact(folder) > before
