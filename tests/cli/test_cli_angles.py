"""`zeno-session angles`: SPEC §3 CSV out, options recorded, bad input → exit 2, no output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zeno_session.capture import load_skeleton
from zeno_session.cli.main import main
from zeno_session.kinematics import arm_angles
from zeno_session.trajectory import COLUMNS, read_angles_csv

SPEC_HEADER = "time_s," + ",".join(COLUMNS)


def run(argv: list[str], capsys) -> tuple[int, str]:
    code = main(["angles", *argv])
    return code, capsys.readouterr().err


def test_wave_to_angle_csv_with_meta_and_skeleton(tmp_path, shared_data, capsys):
    src = shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv"
    out, skel = tmp_path / "wave.csv", tmp_path / "wave_skel.csv"
    code, err = run([str(src), "-o", str(out), "--skeleton-out", str(skel), "--smooth", "savgol"],
                    capsys)
    assert code == 0, err
    assert out.read_text().splitlines()[0] == SPEC_HEADER
    traj = read_angles_csv(out)
    assert traj.rate_hz == pytest.approx(30.0, rel=1e-4)
    assert traj.duration == pytest.approx(5.17, abs=0.04)
    meta = json.loads((tmp_path / "wave.meta.json").read_text())
    assert meta["skeleton"]["format"] == "kinect2"
    assert meta["skeleton"]["preprocess"]["smooth"]["method"] == "savgol"
    assert meta["skeleton"]["preprocess"]["rate_hz"] == 30.0
    assert set(meta["singular"]) == {"right_alpha", "right_gamma", "left_alpha", "left_gamma"}
    sk = load_skeleton(skel)
    assert len(sk) == len(traj) and sk.has("right_wrist") and sk.has("head")
    np.testing.assert_allclose(sk.time_s, traj.time_s, atol=1e-6)
    # the written skeleton gives back the same angles
    again = arm_angles(sk)
    np.testing.assert_allclose(again.values, traj.values, atol=0.01)  # µm rounding


def test_native_none_gives_the_raw_frames(tmp_path, shared_data, capsys):
    src = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"
    out = tmp_path / "raw.csv"
    code, err = run([str(src), "--rate", "native", "--smooth", "none", "--side", "right",
                     "-o", str(out)], capsys)
    assert code == 0, err
    traj = read_angles_csv(out)
    raw = load_skeleton(src)
    assert traj.columns == ("right_alpha", "right_beta", "right_gamma", "right_theta")
    np.testing.assert_allclose(traj.time_s, raw.time_s, atol=1e-6)
    np.testing.assert_allclose(traj.values, arm_angles(raw, "right").values, atol=1e-5)


def test_explicit_format_and_left_side(tmp_path, shared_data, capsys):
    src = shared_data / "utkinect-action3d" / "joints_s02_e02.txt"
    out = tmp_path / "utk.csv"
    code, err = run([str(src), "--format", "utkinect", "--side", "left", "--rate", "15",
                     "--max-gap", "0.5", "-o", str(out)], capsys)
    assert code == 0, err
    traj = read_angles_csv(out)
    assert traj.arms == ("left",) and traj.rate_hz == pytest.approx(15.0, rel=1e-4)
    assert traj.meta["skeleton"]["preprocess"]["max_gap_s"] == 0.5
    assert traj.meta["skeleton"]["frame_clock_hz"] == 30.0


def bad_inputs(tmp_path: Path, shared_data: Path) -> dict[str, tuple[list[str], str]]:
    laban = (shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv").read_bytes()
    files = {
        "empty.csv": b"",
        "binary.dat": bytes(range(256)) * 16,
        "truncated.csv": laban[:5000],
        "text.txt": b"not a skeleton at all\n",
        "angles.csv": (SPEC_HEADER + "\n0.000000" + ",1.0" * 8 + "\n").encode(),
    }
    cases = {}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
        cases[name] = ([str(tmp_path / name)], str(tmp_path / name))
    cases["directory"] = ([str(shared_data)], str(shared_data))
    cases["missing"] = ([str(tmp_path / "nope.csv")], str(tmp_path / "nope.csv"))
    msrc = str(shared_data / "msrc-12" / "P1_1_1_p06.csv")
    cases["wrong format"] = ([msrc, "--format", "kinect2"], msrc)
    cases["wrong format msr"] = ([msrc, "--format", "msr3d"], msrc)
    return cases


BAD_INPUTS = ("empty.csv", "binary.dat", "truncated.csv", "text.txt", "angles.csv",
              "directory", "missing", "wrong format", "wrong format msr")


def test_the_bad_inputs_are_the_listed_cases(tmp_path, shared_data):
    assert tuple(bad_inputs(tmp_path, shared_data)) == BAD_INPUTS


@pytest.mark.parametrize("label", BAD_INPUTS)
def test_bad_input_exit_2_one_line_no_output(tmp_path, shared_data, capsys, label):
    argv, named = bad_inputs(tmp_path, shared_data)[label]
    out = tmp_path / "out" / f"{label.replace(' ', '_')}.csv"
    code, err = run([*argv, "-o", str(out), "--skeleton-out", str(out) + ".skel.csv"], capsys)
    assert code == 2, (label, err)
    assert err.startswith(f"error: {named}: "), (label, err)
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not Path(str(out) + ".skel.csv").exists()
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_unwritable_outputs_exit_2_and_leave_nothing(tmp_path, shared_data, capsys):
    src = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "a_file").write_text("x")
    copy = tmp_path / "copy.txt"
    copy.write_bytes(src.read_bytes())
    out = tmp_path / "o.csv"
    blocked = tmp_path / "a_file" / "skel.csv"   # its folder is a file: cannot be created
    cases = [  # (argv, the file the one error line must name, words)
        ([str(src), "-o", str(tmp_path / "a_dir")], tmp_path / "a_dir", "is a folder, not a file"),
        ([str(src), "-o", str(out), "--skeleton-out", str(blocked)], tmp_path / "a_file",
         "is a file, not a folder"),  # the error names the file standing in the way
        ([str(src), "-o", str(out), "--skeleton-out", str(out)], out, "overwrite"),
        ([str(copy), "-o", str(copy)], copy, "is an input of this command; -o"),
    ]
    for argv, named, words in cases:
        code, err = run(argv, capsys)
        assert code == 2 and err.startswith(f"error: {named}: ") and words in err, err
        assert err.count("\n") == 1
        assert not out.exists() and not out.with_suffix(".meta.json").exists()
    assert copy.read_bytes() == src.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_dir", "a_file", "copy.txt"]


def test_a_failed_second_write_removes_the_first(tmp_path, shared_data, capsys, monkeypatch):
    # the skeleton write fails after the angle CSV (and its meta) were written: both go
    import zeno_session.capture as capture

    def broken(sk, path, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(capture, "write_skeleton_csv", broken)
    src = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"
    out, skel = tmp_path / "o.csv", tmp_path / "s.csv"
    code, err = run([str(src), "-o", str(out), "--skeleton-out", str(skel)], capsys)
    assert code == 2 and err == f"error: {skel}: cannot write: No space left on device\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra", [
    ["--rate", "fast"], ["--rate", "-30"], ["--rate", "1e6"], ["--max-gap", "-1"],
    ["--smooth", "kalman"], ["--side", "middle"], ["--format", "kinect9"]], ids=" ".join)
def test_bad_option_values_are_usage_errors(tmp_path, shared_data, capsys, extra):
    src = str(shared_data / "msrc-12" / "P1_1_1_p06.csv")
    with pytest.raises(SystemExit) as info:
        main(["angles", src, "-o", str(tmp_path / "x.csv"), *extra])
    assert info.value.code == 2
    assert not (tmp_path / "x.csv").exists()


def test_subprocess_prints_no_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\x00\x01\x02garbage" * 100)
    proc = subprocess.run([sys.executable, "-m", "zeno_session", "angles", str(bad), "-o",
                           str(tmp_path / "o.csv")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"error: {bad}: binary data")
    assert "Traceback" not in proc.stderr and not (tmp_path / "o.csv").exists()


@pytest.mark.slow
def test_video_with_no_person_is_input_error(tmp_path, capsys):
    cv2 = pytest.importorskip("cv2")
    pytest.importorskip("zeno_session.capture.video")
    path = tmp_path / "empty_room.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (320, 240))
    rng = np.random.default_rng(0)
    for _ in range(10):
        writer.write(np.full((240, 320, 3), 90, np.uint8) + rng.integers(0, 5, (240, 320, 3),
                                                                          dtype=np.uint8))
    writer.release()
    out = tmp_path / "o.csv"
    code, err = run([str(path), "-o", str(out)], capsys)
    assert code == 2 and err.startswith(f"error: {path}: ") and "person" in err
    assert not out.exists()


def test_a_rate_too_low_for_two_samples_is_input_error(tmp_path, shared_data, capsys):
    src = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"  # 3.53 s
    out = tmp_path / "o.csv"
    code, err = run([str(src), "--rate", "0.1", "-o", str(out)], capsys)
    assert code == 2 and err.startswith(f"error: {src}: 0.1 Hz leaves 1 sample")
    assert not out.exists()
    code, err = run([str(src), "--rate", "0.3", "-o", str(out)], capsys)   # 2 samples: fine
    assert code == 0 and len(read_angles_csv(out)) == 2


def test_recording_without_any_tracked_arm_is_input_error(tmp_path, shared_data, capsys):
    # an MSRC-12 file cut after its 20 all-zero rows: it parses, but nobody is in it
    rows = (shared_data / "msrc-12" / "P1_1_1_p06.csv").read_text().splitlines()[:20]
    p = tmp_path / "nobody.csv"
    p.write_text("\n".join(rows) + "\n")
    out = tmp_path / "o.csv"
    code, err = run([str(p), "-o", str(out)], capsys)
    assert code == 2 and err.startswith(f"error: {p}: no frame") and not out.exists()


@pytest.mark.slow
def test_video_from_the_shell_prints_only_the_summary_line(tmp_path, shared_data):
    """`zeno-session angles clip` in a real process: MediaPipe's native log lines (XNNPACK,
    absl W0000 …) go to the log file, the terminal sees exactly our one summary line."""
    cv2 = pytest.importorskip("cv2")
    cap = cv2.VideoCapture(str(shared_data / "kard-rgb-video" / "a02_s01_e02.mp4"))
    clip = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    for _ in range(20):
        ok, frame = cap.read()
        assert ok
        writer.write(frame)
    writer.release()
    out = tmp_path / "o.csv"
    env = {**os.environ, "TMPDIR": str(tmp_path)}   # the default log goes here
    proc = subprocess.run([sys.executable, "-m", "zeno_session", "angles", str(clip), "-o",
                           str(out)], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(f"{out}: 23 samples")
    log = next(tmp_path.glob("zeno_session-*/mediapipe.log")).read_text()
    assert "XNNPACK" in log
