"""`zeno-session run` and `export` (SPEC §10): the whole chain headless on every recording
kind in ../shared/data, adaptation between trials, one-line errors, nothing lost."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from zeno_session.cli.main import main
from zeno_session.session import Session
from zeno_session.session.summary import SCORE_COLUMNS
from zeno_session.trajectory import read_angles_csv


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "scores.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _complete(folder: Path, n_trials: int) -> None:
    """A complete session folder: session.json, every step of every trial, csv, xlsx."""
    assert json.loads((folder / "session.json").read_text())["subject_code"]
    s = Session.open(folder)
    assert len(s.trials) == n_trials
    for t in s.trials:
        assert t.next_step() is None, t.folder
    assert len(_rows(folder)) == n_trials
    assert (folder / "session.xlsx").is_file()


@pytest.mark.parametrize(("trainer", "subject"), [
    ("labanotation-kinect-v2/Ges01_wavehand.csv", "msr-action3d/a01_s02_e01_skeleton3D.txt"),
    ("msr-action3d/a01_s01_e01_skeleton3D.txt", "utkinect-action3d/joints_s01_e01.txt"),
    ("msrc-12/P1_1_1_p06.csv", "msrc-12/P1_1_1_p19.csv"),
])
def test_run_on_kinect_recordings(shared_data, tmp_path, capsys, trainer, subject):
    out = tmp_path / "session"
    rc = main(["run", "--trainer", str(shared_data / trainer), "--subject",
               str(shared_data / subject), "--fast", "--out", str(out), "--subject-id", "P-07",
               "--weight-lb", "5", "--body-weight-lb", "140", "--gesture", "wave"])
    assert rc == 0
    _complete(out, 1)
    row = _rows(out)[0]
    assert (row["subject"], row["Type of Motion"], row["Weight Lifted"], row["Human Weight"]) \
        == ("P-07", "R wave", "5.0", "140.0")
    assert float(row["Weighted"]) > 0 and float(row["Speed"]) >= 1.0
    # the weighted score is over beta and theta unless told otherwise (thesis §4.2.2)
    assert row["selected_joints"] == "right_beta right_theta"
    text = capsys.readouterr().out
    assert "trial 1:" in text and "weighted" in text and "vs the robot's feedback" in text
    score = json.loads((out / "trial_001/score/take_01/score.json").read_text())
    assert score["robot_series"] == "feedback" and row["robot_series"] == "feedback"


def test_run_thesis_preset_prints_and_logs_what_the_thesis_leaves_open(shared_data, tmp_path,
                                                                       capsys):
    out = tmp_path / "session"
    assert main(["run", "--trainer", str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt"),
                 "--subject", str(shared_data / "msr-action3d/a01_s02_e01_skeleton3D.txt"),
                 "--fast", "--out", str(out), "--preset", "thesis"]) == 0
    text = capsys.readouterr().out
    assert "preset thesis: as the thesis states" in text and "left open by the thesis" in text
    [ev] = [e for e in Session.open(out).events() if e["action"] == "preset"]
    assert ev["stated"]["dmp"]["source"].startswith("Table 3.1")
    assert ev["stated"]["joints"]["value"] == ["beta", "theta"]
    assert set(ev["open"]) >= {"normalize", "rate_hz", "basis width"}
    assert _rows(out)[0]["selected_joints"] == "right_beta right_theta"


def test_run_with_adaptation_between_trials(shared_data, tmp_path, capsys):
    msr = shared_data / "msr-action3d"
    subjects = [msr / f"a01_s0{k}_e01_skeleton3D.txt" for k in (1, 2, 3)]
    out = tmp_path / "s"
    args = ["run", "--trainer", str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv"),
            "--fast", "--adapt", "--out", str(out)]
    for p in subjects:
        args += ["--subject", str(p)]
    assert main(args) == 0
    _complete(out, 3)
    s = Session.open(out)
    decisions = [e for e in s.events() if e["action"] == "decision"]
    assert len(decisions) == 2 and all(d["note"].startswith("auto (--adapt)") for d in decisions)
    t1, t2, t3 = s.trials
    # trial 2 starts from what trial 1's proposal said (accepted), then rollout safety applies
    p1 = t1.proposals()[0]
    assert t2.planned_params == p1.params
    assert t2.used_take("robot").manifest["requested_params"] == p1.params.to_dict()
    assert t2.used_take("trainer").manifest["kind"] == "reused"
    # scores.csv's Speed is the tau each trial really ran with
    speeds = [float(r["Speed"]) for r in _rows(out)]
    ran = [t.used_take("robot").manifest["params"]["tau"] for t in (t1, t2, t3)]
    assert speeds == pytest.approx(ran, rel=1e-5)
    # and range_scale the per-joint range scales it ran with
    scales = [json.loads(r["range_scale"]) for r in _rows(out)]
    assert scales == [t.used_take("robot").manifest["params"].get("range_scale", {})
                      for t in (t1, t2, t3)]


def test_run_with_a_library_gesture(tmp_path, assets, shared_data):
    if not (assets / "gestures" / "wave").is_dir():
        pytest.skip("no bundled gestures")
    out = tmp_path / "s"
    rc = main(["run", "--gesture-name", "wave", "--subject",
               str(shared_data / "msr-action3d/a01_s05_e01_skeleton3D.txt"), "--fast",
               "--out", str(out)])
    assert rc == 0
    _complete(out, 1)
    row = _rows(out)[0]
    assert (row["library_gesture"], row["library_version"], row["gesture"]) == ("wave", "1",
                                                                               "wave")


@pytest.mark.slow
def test_run_on_video(shared_data, tmp_path, assets):
    """Video through MediaPipe: the trainer is the bundled wave, the subject a KARD video."""
    out = tmp_path / "s"
    rc = main(["run", "--gesture-name", "wave", "--subject",
               str(shared_data / "kard-rgb-video/a02_s05_e02.mp4"), "--fast", "--out", str(out)])
    assert rc == 0
    _complete(out, 1)
    man = json.loads((out / "trial_001/subject/take_01/take.json").read_text())
    assert man["format"] == "video" and man["source_name"] == "a02_s05_e02.mp4"
    assert man["frames"] > 40


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "zeno_session", *args], capture_output=True,
                          text=True)


# {trainer} is a real Kinect recording, {tmp} the test's folder
RUN_ERRORS = [
    (["--trainer", "{trainer}", "--subject", "{tmp}/missing.csv"], "no such file"),
    (["--trainer", "{trainer}", "--subject", "{trainer}", "--subject-id", "Anna"], "no digit"),
    (["--trainer", "{trainer}", "--subject", "{trainer}", "--subject-id", "../S1"], "'..'"),
    (["--gesture-name", "nosuchgesture", "--subject", "{trainer}"], "not in the gesture"),
    (["--trainer", "{trainer}", "--subject", "{trainer}", "--format", "bvh"], "unknown format"),
    (["--trainer", "{trainer}", "--subject", "{trainer}", "--smooth", "kalman"], "--smooth"),
]


@pytest.mark.parametrize(("extra", "what"), RUN_ERRORS,
                         ids=[" ".join(extra) for extra, _ in RUN_ERRORS])
def test_errors_are_one_line_and_make_no_folder(tmp_path, shared_data, extra, what):
    trainer = str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv")
    out = tmp_path / "s"
    r = _cli("run", *(a.format(trainer=trainer, tmp=tmp_path) for a in extra), "--fast",
             "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and what in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_a_subject_that_is_not_a_recording_is_named_and_makes_no_folder(tmp_path, shared_data):
    trainer = str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv")
    out = tmp_path / "s"
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(b"\x00\x01\x02 not a recording")
    r = _cli("run", "--trainer", trainer, "--subject", str(garbage), "--fast", "--out", str(out))
    assert r.returncode == 2 and str(garbage) in r.stderr and not out.exists()


def test_out_folder_is_never_written_over(tmp_path, shared_data):
    out = tmp_path / "s"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = _cli("run", "--trainer", str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv"),
             "--subject", str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt"),
             "--fast", "--out", str(out))
    assert r.returncode == 2 and "not an empty folder" in r.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_a_late_failure_keeps_the_completed_trials(tmp_path, shared_data, capsys):
    one_frame = tmp_path / "one_frame.csv"
    one_frame.write_text("time_s,joint,x,y,z,confidence\n0.0,left_shoulder,0,0,0,1\n")
    out = tmp_path / "s"
    rc = main(["run", "--trainer", str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv"),
               "--subject", str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt"),
               "--subject", str(one_frame), "--fast", "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(one_frame) in err[0] and "kept in" in err[0]
    rows = _rows(out)
    assert len(rows) == 1 and rows[0]["trial"] == "1"
    s = Session.open(out)
    assert s.trials[1].next_step() == "subject"  # trial 2 stopped where the bad file was
    assert any(e["action"] == "headless_run_failed" for e in s.events())


def test_export_rebuilds_the_workbook(tmp_path, shared_data):
    from openpyxl import load_workbook

    out = tmp_path / "s"
    come = str(shared_data / "labanotation-kinect-v2/Ges04_comehere.csv")
    assert main(["run", "--trainer", come, "--hand", "left", "--subject", come, "--fast",
                 "--out", str(out), "--quiet"]) == 0
    (out / "session.xlsx").unlink()
    (out / "scores.csv").unlink()
    r = _cli("export", str(out), "-o", str(tmp_path / "x.xlsx"), "--scores-csv")
    assert r.returncode == 0, r.stderr
    wb = load_workbook(tmp_path / "x.xlsx", read_only=True)
    header = next(wb["Trials"].iter_rows(values_only=True))
    assert header[:len(SCORE_COLUMNS)] == SCORE_COLUMNS
    row = dict(zip(header, list(wb["Trials"].iter_rows(values_only=True))[1], strict=True))
    assert row["hand"] == "left"
    assert float(_rows(out)[0]["Weighted"]) == pytest.approx(row["Weighted"], rel=1e-5)
    for bad, what in ((tmp_path / "nope", "no such session folder"),
                      (tmp_path, "not a session folder")):
        r = _cli("export", str(bad), "-o", str(tmp_path / "y.xlsx"))
        assert r.returncode == 2 and what in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _cli("export", str(out), "-o", str(tmp_path / "y.csv"))
    assert r.returncode == 2 and "must end in .xlsx" in r.stderr
    assert not (tmp_path / "y.xlsx").exists() and not (tmp_path / "y.csv").exists()


def test_a_missing_serial_port_is_one_line_and_keeps_the_folder(tmp_path, shared_data):
    out = tmp_path / "s"
    r = _cli("run", "--trainer", str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv"),
             "--subject", str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt"),
             "--robot", "serial", "--port", str(tmp_path / "ttyNOPE"), "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: robot: ") and "ttyNOPE" in lines[0]
    t = Session.open(out).trial(1)
    assert t.next_step() == "replay"  # trainer, DMP and rollout are kept
    assert json.loads((out / "session.json").read_text())["robot"]["kind"] == "serial"


# {trainer} is a real Kinect recording, {truncated} its first 5000 bytes (cut inside line 7,
# found unusable while loading)
BAD_RUN_OPTIONS = [
    (["--trainer", "{trainer}", "--weight-lb", "-3"], "--weight-lb"),
    (["--trainer", "{trainer}", "--weight-lb", "nan"], "--weight-lb"),
    (["--trainer", "{trainer}", "--body-weight-lb", "inf"], "--body-weight-lb"),
    (["--trainer", "{trainer}", "--joints", "beta,elbow"], "--joints: unknown joint 'elbow'"),
    (["--trainer", "{trainer}", "--gesture", "a/b"], "--gesture"),
    (["--trainer", "{trainer}", "--preset", "thesis", "--joints", "all"],
     "--joints: --preset thesis sets"),
    (["--trainer", "{truncated}"], "{truncated}"),
]


@pytest.mark.parametrize(("extra", "what"), BAD_RUN_OPTIONS,
                         ids=[" ".join(extra) for extra, _ in BAD_RUN_OPTIONS])
def test_bad_option_values_and_an_unusable_trainer_make_no_folder(tmp_path, shared_data,
                                                                   capsys, extra, what):
    trainer = str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv")
    subject = str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt")
    truncated = tmp_path / "truncated.csv"
    truncated.write_bytes(Path(trainer).read_bytes()[:5000])
    out = tmp_path / "s"
    extra = [a.format(trainer=trainer, truncated=truncated) for a in extra]
    what = what.format(truncated=truncated)
    assert main(["run", *extra, "--subject", subject, "--fast", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and what in err[0], err
    assert "kept in" not in err[0]  # nothing was completed, so nothing is kept
    assert not out.exists()


def test_an_empty_out_folder_given_by_the_user_stays_empty(tmp_path, shared_data, capsys):
    trainer = str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv")
    subject = str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt")
    truncated = tmp_path / "truncated.csv"
    truncated.write_bytes(Path(trainer).read_bytes()[:5000])
    out = tmp_path / "s"
    out.mkdir()
    assert main(["run", "--trainer", str(truncated), "--subject", subject, "--fast",
                 "--out", str(out)]) == 2
    assert out.is_dir() and not any(out.iterdir())


def test_export_reports_damaged_takes_and_unwritable_paths(tmp_path, shared_data, capsys):
    from openpyxl import load_workbook

    out = tmp_path / "s"
    wave = str(shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv")
    subject = str(shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt")
    assert main(["run", "--trainer", wave, "--subject", subject, "--subject", subject,
                 "--fast", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    (out / "trial_001/score/take_01/score.json").write_text("{not json")
    angles = out / "trial_002/subject/take_01/angles.csv"
    angles.write_text(angles.read_text()[:120])
    assert main(["export", str(out), "-o", str(tmp_path / "x.xlsx")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("warning: ") for e in err)
    assert "trial 1, trial_001/score/take_01/score.json: unreadable JSON" in err[0]
    assert "trial 2, trial_002/subject/take_01/angles.csv: " in err[1]
    wb = load_workbook(tmp_path / "x.xlsx", read_only=True)
    trials = list(wb["Trials"].iter_rows(values_only=True))
    assert [r[2] for r in trials[1:]] == [2]  # trial 1's row is missing, and said so
    assert len(list(wb["Problems"].iter_rows(values_only=True))) == 3
    header = list(wb["Trial 002"].iter_rows(values_only=True))[1]
    assert header[0] == "robot time_s" and not any("subject" in str(h) for h in header)
    # an output path that cannot be written: one line naming the path in the way, no file
    (tmp_path / "a_file").write_text("")
    bad = tmp_path / "a_file" / "y.xlsx"
    assert main(["export", str(out), "-o", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {tmp_path / 'a_file'}: is a file, not a folder"]
    assert main(["export", wave, "-o", str(tmp_path / "z.xlsx")]) == 2
    assert "is a file, not a session folder" in capsys.readouterr().err
    assert not (tmp_path / "z.xlsx").exists()


def test_no_path_reaches_the_folder_so_a_name_in_a_path_stays_out(tmp_path, shared_data):
    """A recording in a folder named after the patient: the session keeps file names and
    SHA-256 only (take.json, the skeleton/angles/model metadata, the logged command line)."""
    named = tmp_path / "Jane Roe"
    named.mkdir()
    rec = named / "wave.txt"
    rec.write_bytes((shared_data / "msr-action3d/a01_s01_e01_skeleton3D.txt").read_bytes())
    trainer = named / "trainer.csv"
    trainer.write_bytes((shared_data / "labanotation-kinect-v2/Ges01_wavehand.csv").read_bytes())
    out = named / "session"
    assert main(["run", "--trainer", str(trainer), "--subject", str(rec), "--fast",
                 "--out", str(out), "--quiet"]) == 0
    hits = [p.relative_to(out) for p in out.rglob("*") if p.is_file()
            and b"Jane" in p.read_bytes()]
    assert hits == []
    man = json.loads((out / "trial_001/subject/take_01/take.json").read_text())
    assert man["source"] == man["source_name"] == "wave.txt" and len(man["sha256"]) == 64
    run_event = next(e for e in Session.open(out).events() if e["action"] == "headless_run")
    opts = run_event["options"]
    assert (opts["subject"], opts["trainer"], opts["out"]) == (["wave.txt"], "trainer.csv",
                                                               "session")


# -- a robot fault ends the run (SPEC §7, issue 10) ---------------------------------------
def _first_pose(trainer: Path) -> dict[str, float]:
    """The right arm's first pose in a recording (the rollout starts there)."""
    from zeno_session.capture import angles_from_source

    _, angles = angles_from_source(trainer)
    return {c: float(v) for c, v in zip(angles.columns, angles.values[0], strict=True)
            if c.startswith("right_")}


def test_a_servo_overload_in_trial_1_ends_the_run_with_exit_2(tmp_path, capsys):
    """Issue 10 as reported: `run --robot serial`, a servo overload during trial 1's replay.
    Before, the run exited 0, scored and adapted trial 1 and "played" trial 2 with 0 frames.
    Now: exit 2, one error line naming the port and the fault, trial 1's robot take marked
    faulted and not scored, no trial 2, a complete folder that reopens and exports."""
    import threading
    import time

    from helpers.robot import emulator_at_pose
    from helpers.skeletons import synthetic_recording

    from zeno_session.errors import InputError
    from zeno_session.robot.config import load_robot_config

    cfg = load_robot_config()
    trainer = synthetic_recording(tmp_path / "trainer.csv", duration=1.5)
    subjects = [synthetic_recording(tmp_path / f"subject{k}.csv", duration=1.5 + 0.3 * k)
                for k in (1, 2)]
    out = tmp_path / "s"
    beta = cfg.joints["right_beta"].id
    # the right arm already at the gesture's first pose: a short approach, a fast test
    with emulator_at_pose(cfg, _first_pose(trainer)) as emu:
        done = threading.Event()
        alarm_at: list[int] = []

        def overload_after_ten_frames() -> None:
            while not done.is_set():
                if len(emu.frames) >= 11:  # the approach, then 10 streamed goal frames
                    alarm_at.append(len(emu.frames))
                    emu.servo(beta).set_alarm(0x20)  # overload (in the Alarm Shutdown mask)
                    return
                time.sleep(0.002)

        injector = threading.Thread(target=overload_after_ten_frames, daemon=True)
        injector.start()
        try:
            rc = main(["run", "--trainer", str(trainer), "--subject", str(subjects[0]),
                       "--subject", str(subjects[1]), "--adapt", "--robot", "serial",
                       "--port", emu.port, "--baud", "1000000", "--out", str(out)])
        finally:
            done.set()
            injector.join(1.0)
        frames_sent = len(emu.frames)
        assert not any(s.torque_on for s in emu.servos.values())  # the stop went out
    err = capsys.readouterr().err
    assert rc == 2 and alarm_at, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {emu.port}: trial 1 robot take 1: ")
    assert f"servo {beta} (right_beta) reports overload" in lines[0]
    assert "robot stopped (torque off)" in lines[0] and str(out) in lines[0]
    assert frames_sent < 11 + 20  # stopped within a few frames of the alarm

    s = Session.open(out)  # complete and reopenable
    assert [t.number for t in s.trials] == [1]  # no trial 2 was started
    t = s.trial(1)
    take = t.used_take("robot")
    assert take.manifest["status"] == "fault"
    assert take.manifest["fault"]["robot"] == emu.port.removeprefix("/dev/")  # device name
    assert "overload" in take.manifest["fault"]["message"]
    assert t.robot_fault() == take.manifest["fault"] and not t.robot_played()
    assert t.used_take("subject") is None and t.used_take("score") is None
    assert t.next_step() == "replay"  # the trial's next step is a robot retake
    assert (take.folder / "feedback.csv").is_file()  # the logs up to the fault are kept
    assert 9 <= len(read_angles_csv(take.folder / "sent.csv")) < 30
    actions = [e["action"] for e in s.events()]
    assert "headless_run_fault" in actions and "headless_run_failed" in actions
    assert "scored" not in actions and "proposal" not in actions and "decision" not in actions
    assert _rows(out) == [] and (out / "session.xlsx").is_file()
    assert main(["export", str(out), "-o", str(tmp_path / "again.xlsx")]) == 0
    # carried on by hand, the faulted take is still never scored nor adapted from
    t.capture_subject(subjects[0])
    for call in (t.score, t.propose):
        with pytest.raises(InputError, match=r"robot take 1 ended with a fault \(pts/"):
            call()
    assert t.used_take("score") is None and t.proposals() == []
