"""`batch angles` on Dask (SPEC §12): items vs ignored vs failed, the numbers of `angles`, the
resume rule, a killed batch resumed, exit codes, an external scheduler, and `study --workers`.

Most tests share one LocalCluster of two workers on 127.0.0.1 (started once, always closed);
the CLI tests that must own their cluster start it through the command.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.paths import REPO
from helpers.study import study_sessions, write_session

from zeno_session.batch import AngleSettings, run_batch
from zeno_session.cli.main import main
from zeno_session.trajectory import read_angles_csv

REC = REPO / "assets" / "recordings"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)}


@pytest.fixture(scope="module")
def client():
    from zeno_session.batch import dask_client

    with dask_client(workers=2) as (c, _label):
        yield c


def _tree(root: Path) -> Path:
    """Four skeleton recordings (two formats, one in a subfolder), a README, an image, a
    damaged Kinect file (recognised, then broken at line 4) and an angle CSV (not a source)."""
    (root / "sub").mkdir(parents=True)
    kinect = REC / "labanotation-kinect-v2"
    shutil.copy(kinect / "Ges01_wavehand.csv", root / "wave.csv")
    shutil.copy(kinect / "Ges04_comehere.csv", root / "sub" / "come.csv")
    shutil.copy(kinect / "Ges06_chickenwing.csv", root / "sub" / "chicken.csv")
    shutil.copy(next((REC / "msr-action3d").iterdir()), root / "msr.txt")
    (root / "README.md").write_text("# recordings of 2026\n")
    (root / "photo.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))
    lines = (kinect / "Ges03_drawlines.csv").read_text().splitlines()[:3]
    (root / "sub" / "broken.csv").write_text("\n".join([*lines, "1,2,x,,,"]) + "\n")
    _untracked_left(root / "noleft.csv")
    (root / "angles.csv").write_text("time_s,right_alpha,right_beta,right_gamma,right_theta\n"
                                     "0,1,2,3,4\n")
    return root


def _untracked_left(path: Path) -> None:
    """A generic skeleton CSV whose left elbow and wrist are never tracked (no sidecar)."""
    import dataclasses

    import numpy as np

    from zeno_session.capture import load_skeleton, write_skeleton_csv

    sk = load_skeleton(REC / "labanotation-kinect-v2" / "Ges01_wavehand.csv")
    pos, conf = sk.positions.copy(), sk.confidence.copy()
    for j in ("left_elbow", "left_wrist"):
        pos[:, sk.joints.index(j)] = np.nan
        conf[:, sk.joints.index(j)] = 0.0
    write_skeleton_csv(dataclasses.replace(sk, positions=pos, confidence=conf, meta={}), path,
                       write_meta=False)


GOOD = ["msr.txt", "noleft.csv", "sub/chicken.csv", "sub/come.csv", "wave.csv"]


def test_good_items_done_damaged_failed_unrecognised_ignored(tmp_path, client):
    root, out = _tree(tmp_path / "in"), tmp_path / "out"
    report = run_batch(root, out, client=client)
    doc = json.loads((out / "batch.json").read_text())
    assert doc["done"] == GOOD and doc["skipped"] == []
    assert [f["source"] for f in doc["failed"]] == ["sub/broken.csv"]
    assert doc["failed"][0]["error"].startswith("sub/broken.csv: ")
    assert "line 4" in doc["failed"][0]["error"] and "\n" not in doc["failed"][0]["error"]
    assert doc["ignored"] == ["README.md", "angles.csv", "photo.png"]
    assert doc["workers"] == 2 and doc["elapsed_s"] > 0 and doc["remaining"] == 0
    assert report.failed == doc["failed"]
    assert doc["warnings"] == ["noleft.csv: the left arm is never tracked (its shoulder, elbow "
                               "or wrist is missing in every frame); its columns are left out"]
    made = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert made == sorted(["batch.json", "msr.csv", "msr.meta.json", "noleft.csv",
                           "noleft.meta.json", "sub/chicken.csv",
                           "sub/chicken.meta.json", "sub/come.csv", "sub/come.meta.json",
                           "wave.csv", "wave.meta.json"])  # nothing for the broken file


def test_numbers_are_those_of_the_angles_command(tmp_path, client):
    root, out = _tree(tmp_path / "in"), tmp_path / "out"
    opts = ["--side", "right", "--rate", "native", "--smooth", "savgol", "--max-gap", "0.1"]
    run_batch(root, out, AngleSettings(side="right", rate_hz=None, smooth="savgol",
                                       max_gap_s=0.1), client=client)
    for source in GOOD:
        alone = tmp_path / "alone.csv"
        assert main(["angles", str(root / source), "-o", str(alone), *opts]) == 0
        batch_csv = out / Path(source).with_suffix(".csv")
        assert batch_csv.read_bytes() == alone.read_bytes(), source
        meta = json.loads(batch_csv.with_suffix(".meta.json").read_text())
        assert meta["batch"]["source"] == source
        assert meta["batch"]["settings"] == {"format": "auto", "side": "right", "rate_hz": None,
                                             "smooth": "savgol", "max_gap_s": 0.1}


def test_resume_skips_only_outputs_of_the_same_bytes_and_settings(tmp_path, client):
    root, out = _tree(tmp_path / "in"), tmp_path / "out"
    run_batch(root, out, client=client)
    again = run_batch(root, out, client=client)
    assert again.done == [] and sorted(again.skipped) == GOOD
    assert [f["source"] for f in again.failed] == ["sub/broken.csv"]  # tried again, fails again
    # other bytes (one more decimal in the first MSR value), a lost CSV, a damaged sidecar
    msr = root / "msr.txt"
    text = msr.read_text()
    first = text.split()[0]
    msr.write_text(text.replace(first, first + "1", 1))
    (out / "wave.csv").unlink()
    (out / "sub" / "come.meta.json").write_text("{ not json")
    third = run_batch(root, out, client=client)
    assert sorted(third.done) == ["msr.txt", "sub/come.csv", "wave.csv"]
    assert sorted(third.skipped) == ["noleft.csv", "sub/chicken.csv"]
    # other versions of the engine (a new pose model comes with a new mediapipe): redone
    meta_path = out / "sub" / "chicken.meta.json"
    meta = json.loads(meta_path.read_text())
    assert set(meta["batch"]["engine"]) == {"zeno_session", "mediapipe"}
    meta["batch"]["engine"]["mediapipe"] = "0.0.1"
    meta_path.write_text(json.dumps(meta))
    assert run_batch(root, out, client=client).done == ["sub/chicken.csv"]
    # other settings: everything again
    fourth = run_batch(root, out, AngleSettings(rate_hz=20.0), client=client)
    assert sorted(fourth.done) == GOOD and fourth.skipped == []
    assert read_angles_csv(out / "wave.csv").rate_hz == pytest.approx(20.0)


def test_each_worker_imports_the_engine_once(tmp_path, client):
    root, out = _tree(tmp_path / "in"), tmp_path / "out"
    report = run_batch(root, out, client=client)
    worked = [r for r in report.results if r.status == "done"]
    assert worked and all(r.worker_imports == 1 for r in worked)
    assert len({r.worker_pid for r in worked}) <= 2 < len(worked) + 1
    assert os.getpid() not in {r.worker_pid for r in worked}


def test_outdir_inside_root_never_becomes_input(tmp_path, client):
    root = _tree(tmp_path / "in")
    out = root / "angles_out"
    run_batch(root, out, client=client)
    second = run_batch(root, out, client=client)
    sources = second.skipped + second.done + [f["source"] for f in second.failed]
    assert not any(s.startswith("angles_out") for s in sources + second.ignored)
    assert sorted(second.skipped) == GOOD


def test_an_output_that_would_overwrite_an_input_fails_that_item(tmp_path, client):
    # OUTDIR is ROOT's parent and ROOT holds a folder named like ROOT: in/in/wave.txt -> in/wave.csv
    root = tmp_path / "in"
    (root / "in").mkdir(parents=True)
    shutil.copy(REC / "labanotation-kinect-v2" / "Ges01_wavehand.csv", root / "wave.csv")
    shutil.copy(REC / "labanotation-kinect-v2" / "Ges04_comehere.csv", root / "in" / "wave.txt")
    before = (root / "wave.csv").read_bytes()
    report = run_batch(root, tmp_path, client=client)
    assert [f["source"] for f in report.failed] == ["in/wave.txt"]
    assert "never overwrites an input" in report.failed[0]["error"]
    assert (root / "wave.csv").read_bytes() == before


def test_same_output_name_from_two_sources_fails_the_second(tmp_path, client):
    root = tmp_path / "in"
    root.mkdir()
    shutil.copy(REC / "labanotation-kinect-v2" / "Ges01_wavehand.csv", root / "a.csv")
    shutil.copy(next((REC / "msr-action3d").iterdir()), root / "a.txt")
    report = run_batch(root, tmp_path / "out", client=client)
    assert report.done == ["a.csv"]
    assert [f["source"] for f in report.failed] == ["a.txt"]
    assert "also the output of a.csv" in report.failed[0]["error"]


# {tmp} is the test's folder (holding a file "file"), {root} a tree of recordings in it
BATCH_ERRORS = [
    (["batch", "angles", "{tmp}/nope", "-o", "{tmp}/o"], "no such folder"),
    (["batch", "angles", "{tmp}/file", "-o", "{tmp}/o"], "is a file"),
    (["batch", "angles", "{root}", "-o", "{root}"], "ROOT itself"),
    (["batch", "angles", "{root}", "-o", "{tmp}/file"], "is a file"),
    (["batch", "angles", "{root}", "-o", "{tmp}/o", "--workers", "0"], "at least 1"),
    (["batch", "angles", "{root}", "-o", "{tmp}/o", "--format", "camera"], "invalid choice"),
    (["batch", "angles", "{root}", "-o", "{tmp}/o", "--workers", "1",
      "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
    (["batch"], "required"),
]


@pytest.mark.parametrize(("argv", "message"), BATCH_ERRORS,
                         ids=[" ".join(argv) for argv, _ in BATCH_ERRORS])
def test_exit_codes_and_one_line_errors(tmp_path, capsys, argv, message):
    root = _tree(tmp_path / "in")
    (tmp_path / "file").write_text("x")
    argv = [a.format(tmp=tmp_path, root=root) for a in argv]
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err
    assert exc.value.code == 2, (argv, err)
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "o").exists()


def test_a_scheduler_nobody_listens_on_is_one_error_line(tmp_path, capsys, monkeypatch):
    root = _tree(tmp_path / "in")
    # exit 2, one line (after a short connect timeout)
    monkeypatch.setattr("zeno_session.batch.CONNECT_TIMEOUT_S", 2.0)
    code = main(["batch", "angles", str(root), "-o", str(tmp_path / "o2"), "--scheduler",
                 "tcp://127.0.0.1:9", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: tcp://127.0.0.1:9: cannot connect") and \
        err.count("\n") == 1
    assert not (tmp_path / "o2").exists()


def test_cli_exit_1_with_a_failed_item_then_0_without_it(tmp_path, capsys):
    root, out = _tree(tmp_path / "in"), tmp_path / "out"
    assert main(["batch", "angles", str(root), "-o", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "failed: sub/broken.csv: " in err and "5 done" in err and "1 failed" in err
    assert "warning: noleft.csv: the left arm is never tracked" in err
    assert "batch: " in err and "left" in err  # the progress lines (stderr is no terminal)
    (root / "sub" / "broken.csv").unlink()
    assert main(["batch", "angles", str(root), "-o", str(out), "--workers", "1",
                 "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "left |" not in err and "5 skipped" in err


def test_progress_bar_redraws_in_place_on_a_terminal_only():
    import io

    from zeno_session.batch import BatchReport, ItemResult
    from zeno_session.cli.batch import ProgressBar

    report = BatchReport(total=3)
    tty, pipe = io.StringIO(), io.StringIO()
    bars = [ProgressBar(tty, tty=True), ProgressBar(pipe, tty=False, every_s=3600)]
    for bar in bars:
        bar(report)
    report.add(ItemResult("a", "done"))
    report.add(ItemResult("b", "failed", "b: bad"))
    for bar in bars:
        bar(report)
    report.add(ItemResult("c", "skipped"))
    for bar in bars:
        bar(report)
        bar.close()
    assert tty.getvalue().count("\r") == 3 and tty.getvalue().endswith("\n")
    assert "2/3 | 1 done, 1 failed, 1 left" in tty.getvalue()
    lines = pipe.getvalue().splitlines()  # the first line, then only the last (every_s)
    assert "\r" not in pipe.getvalue() and len(lines) == 2
    assert lines[0].startswith("batch: 0/3 | 0 done, 0 failed, 3 left")
    assert lines[1].startswith("batch: 3/3 | 1 done, 1 skipped, 1 failed, 0 left")


def _wait(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.mark.shared_data
def test_a_killed_batch_leaves_whole_files_and_resumes(tmp_path, shared_data):
    root, out = tmp_path / "in", tmp_path / "out"
    root.mkdir()
    for p in sorted((shared_data / "msr-action3d").glob("*.txt"))[:40]:
        shutil.copy(p, root / p.name)
    sources = sorted(p.name for p in root.iterdir() if p.suffix == ".txt")
    argv = [sys.executable, "-m", "zeno_session", "batch", "angles", str(root), "-o", str(out),
            "--workers", "1", "--quiet"]
    proc = subprocess.Popen(argv, env=ENV, start_new_session=True, stderr=subprocess.PIPE)
    try:
        _wait(lambda: len(list(out.glob("*.meta.json"))) >= 5 or proc.poll() is not None,
              120, "the first outputs")
        os.killpg(proc.pid, signal.SIGKILL)  # the batch and its workers, as a power cut would
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
        proc.stderr.close()
    first = {p.name for p in out.glob("*.csv")}
    # complete at the kill: the CSV and its sidecar (the set renames the CSV first, so a kill
    # between the two renames, likelier the busier the host, leaves a CSV to be redone)
    complete = {p.name[: -len(".meta.json")] + ".csv" for p in out.glob("*.meta.json")}
    assert 5 <= len(first) < len(sources), "the batch was not killed mid-run"
    for csv in out.glob("*.csv"):  # every file under its own name is whole
        assert len(read_angles_csv(csv)) > 1
    done = subprocess.run(argv, env=ENV, capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()
    doc = json.loads((out / "batch.json").read_text())
    assert sorted(doc["done"] + doc["skipped"]) == sources and doc["failed"] == []
    assert len(doc["skipped"]) >= len(first & complete) >= 5  # whole outputs are not redone
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]  # leftovers removed
    for name in sources[:: len(sources) // 4]:  # a sample against the angles command
        alone = tmp_path / "alone.csv"
        assert main(["angles", str(root / name), "-o", str(alone)]) == 0
        assert (out / name.replace(".txt", ".csv")).read_bytes() == alone.read_bytes()


def test_scheduler_address_runs_on_an_existing_cluster(tmp_path, capsys):
    """`dask scheduler` + `dask worker` started here on 127.0.0.1, always stopped."""
    sched_file = tmp_path / "scheduler.json"
    base = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*base, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    try:
        _wait(lambda: sched_file.is_file() and sched_file.stat().st_size > 0, 60, "scheduler")
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [*base, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
             "--host", "127.0.0.1", "--local-directory", str(tmp_path / "w")],
            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(1, timeout=60)
        root, out = _tree(tmp_path / "in"), tmp_path / "out"
        code = main(["batch", "angles", str(root), "-o", str(out), "--scheduler", address,
                     "--quiet"])
        assert code == 1, capsys.readouterr().err  # the damaged file
        doc = json.loads((out / "batch.json").read_text())
        assert doc["scheduler"] == address and doc["workers"] == 1 and doc["done"] == GOOD
        with Client(address, timeout=30) as c:  # the batch's plugin capped its lone worker
            from zeno_session.batch import threads_per_worker

            caps = c.run(lambda: os.environ.get("OPENCV_FFMPEG_THREADS"))
            assert list(caps.values()) == [str(threads_per_worker(1))]
        alone = tmp_path / "alone.csv"
        assert main(["angles", str(root / "sub" / "come.csv"), "-o", str(alone)]) == 0
        assert (out / "sub" / "come.csv").read_bytes() == alone.read_bytes()
        # study reads session folders through the same cluster
        sessions = study_sessions(tmp_path / "sessions")
        assert main(["study", str(sessions), "-o", str(tmp_path / "r.xlsx"), "--json",
                     "--scheduler", address]) == 0
        assert len(json.loads(capsys.readouterr().out)["tests"]) == 10
    finally:
        for p in reversed(procs):
            with_timeout_stop(p)


def with_timeout_stop(proc: subprocess.Popen) -> None:
    """SIGTERM the process group, SIGKILL after 10 s."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


@pytest.mark.slow
def test_a_video_item_is_the_angles_of_the_video(tmp_path, client):
    """The batch's MediaPipe child runs with the worker's thread cap; `zeno-session angles`
    (its own process, none of the cap's variables set, as from a shell) gives the same bytes."""
    from zeno_session.batch import THREAD_VARIABLES

    root, out = tmp_path / "in", tmp_path / "out"
    root.mkdir()
    video = next((REC / "kard-rgb-video").glob("*.mp4"))
    shutil.copy(video, root / "wave.mp4")
    report = run_batch(root, out, client=client)
    assert report.done == ["wave.mp4"], report.failed
    alone = tmp_path / "alone.csv"
    env = {k: v for k, v in ENV.items() if k not in THREAD_VARIABLES}
    done = subprocess.run([sys.executable, "-m", "zeno_session", "angles",
                           str(root / "wave.mp4"), "-o", str(alone)],
                          env=env, capture_output=True, timeout=240)
    assert done.returncode == 0, done.stderr.decode()
    assert (out / "wave.csv").read_bytes() == alone.read_bytes()


def test_threads_per_worker_is_a_share_of_the_cores():
    from zeno_session.batch import threads_per_worker

    assert [threads_per_worker(w, cores=2) for w in (1, 2, 3)] == [2, 1, 1]
    assert [threads_per_worker(w, cores=8) for w in (1, 3, 4, 16)] == [8, 2, 2, 1]
    assert threads_per_worker(0, cores=4) == 4  # never a division by zero


def test_thread_env_caps_every_pool_and_keeps_a_smaller_setting():
    from zeno_session.batch import THREAD_VARIABLES, thread_env

    env = thread_env(2, {"OMP_NUM_THREADS": "1", "OPENCV_FFMPEG_THREADS": "8",
                         "MKL_NUM_THREADS": "lots", "NUMBA_NUM_THREADS": "0"})
    assert set(env) == set(THREAD_VARIABLES)
    assert env["OMP_NUM_THREADS"] == "1"  # the user's smaller value stays
    assert env["OPENCV_FFMPEG_THREADS"] == env["MKL_NUM_THREADS"] == "2"
    assert env["NUMBA_NUM_THREADS"] == env["OPENCV_FOR_THREADS_NUM"] == "2"


def test_local_workers_and_their_children_run_on_their_share_of_the_cores(client):
    """Two workers: each worker, and a process it starts the way a video's MediaPipe child is
    started (offline_env of the worker's environment), has OpenCV's pool at cores // 2."""
    from zeno_session.batch import THREAD_VARIABLES, default_workers, threads_per_worker

    want = threads_per_worker(2)

    def probe() -> tuple[dict[str, str], str]:
        import os as _os
        import subprocess as _sp
        import sys as _sys

        from zeno_session.capture.video import offline_env

        child = _sp.run([_sys.executable, "-c", "import cv2; print(cv2.getNumThreads())"],
                        env=offline_env(_os.environ), capture_output=True, text=True,
                        timeout=60)
        return {k: _os.environ.get(k, "") for k in THREAD_VARIABLES}, child.stdout.strip()

    seen = client.run(probe)
    assert len(seen) == 2
    for env, cv2_threads in seen.values():
        assert all(1 <= int(v) <= want for v in env.values()), env
        assert env["OPENCV_FOR_THREADS_NUM"] == env["OPENCV_FFMPEG_THREADS"] == str(want)
        assert int(cv2_threads) == min(want, default_workers()), cv2_threads


def test_study_with_workers_reads_the_same_as_serially(tmp_path, client):
    import functools

    from zeno_session.batch import map_in_order
    from zeno_session.study import read_inputs, run_study

    root = tmp_path / "sessions"
    for s in range(1, 9):
        takes = [{"gesture": "wave", "hand": "right", "load": load,
                  "joints": {"Theta": 10 + s + load, "Beta": 5 + s * load,
                             "Alpha": "" if s == 3 and load == 5 else 2 + s,
                             "Weighted": 7 + s}}
                 for load in (0, 5, 10)]
        write_session(root / f"s{s:02d}", f"P{s}", takes)
    (root / "empty_folder").mkdir()
    (root / "s05" / "session.json").write_text("{ broken")
    long_table = tmp_path / "long.csv"
    long_table.write_text("subject,gesture,hand,weight_lb,joint,dtw\nQ,wave,right,0,theta,3\n")
    inputs = [root, long_table, root / "s02"]
    mapper = functools.partial(map_in_order, client)
    serial = read_inputs(inputs)
    parallel = read_inputs(inputs, mapper=mapper)
    assert parallel.observations == serial.observations and len(serial.observations) > 80
    assert parallel.problems == serial.problems and len(serial.problems) >= 3
    assert parallel.files == serial.files
    a = run_study(inputs, mapper=mapper)
    b = run_study(inputs)
    assert a.tests == b.tests and a.removed == b.removed


def test_study_cli_with_workers_prints_the_serial_result(tmp_path, capsys):
    sessions = study_sessions(tmp_path / "sessions", n=8)
    assert main(["study", str(sessions), "-o", str(tmp_path / "a.xlsx"), "--json"]) == 0
    serial = json.loads(capsys.readouterr().out)
    assert main(["study", str(sessions), "-o", str(tmp_path / "b.xlsx"), "--json",
                 "--workers", "2"]) == 0
    parallel = json.loads(capsys.readouterr().out)
    serial.pop("outputs", None), parallel.pop("outputs", None)
    assert parallel == serial and len(serial["tests"]) == 10


def test_an_input_error_in_a_parallel_read_is_the_serial_error(tmp_path, client):
    import functools
    import pickle

    from zeno_session.batch import map_in_order
    from zeno_session.errors import InputError
    from zeno_session.study import read_inputs

    err = pickle.loads(pickle.dumps(InputError("a.csv", "row 2: bad")))
    assert (err.source, err.message, str(err)) == ("a.csv", "row 2: bad", "a.csv: row 2: bad")
    sessions = study_sessions(tmp_path / "sessions", n=3)
    (sessions / "sess_2" / "session.json").write_text('{"subject_code": "K2", '
                                                      '"format_version": 99}')
    with pytest.raises(InputError) as serial:
        read_inputs([sessions])
    with pytest.raises(InputError) as parallel:
        read_inputs([sessions], mapper=functools.partial(map_in_order, client))
    assert str(parallel.value) == str(serial.value) and "newer than this app" in str(serial.value)
