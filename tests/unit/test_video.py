"""MediaPipe video/camera capture: offline bundle, child process, frames, masking, errors.

Truth used: hand-made landmark arrays for the frame conversion and masking; the KARD videos
(a02 = high arm wave, a01 = horizontal arm wave, right hand, subject facing the camera) for
real detection; blank and greyscale odd-size videos written here; /proc for child cleanup.
"""

from __future__ import annotations

import hashlib
import io
import os
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers.paths import REPO
from helpers.trajectories import elevation

from zeno_session.capture import _pose_worker, pose_model, video
from zeno_session.capture.skeleton import REQUIRED_JOINTS
from zeno_session.capture.video import (
    LANDMARK_NAMES,
    Cancelled,
    CaptureSpec,
    extract_skeleton,
    is_video_file,
    landmarks_to_skeleton,
    parse_source,
    run_capture,
)
from zeno_session.errors import InputError

KARD = "kard-rgb-video"
HIGH_WAVE = "a02_s01_e02.mp4"   # 81 frames, 25 fps
FLAT_WAVE = "a01_s05_e01.mp4"   # 75 frames
RAISED_M = 0.15  # wrist this far above the shoulder = above the head (the nose is ~0.15 m up)
J = {name: i for i, name in enumerate(LANDMARK_NAMES)}


def _write_y4m_mono(path: Path, frames: list[np.ndarray], fps: int = 25) -> None:
    """A greyscale (Cmono) YUV4MPEG2 video: the one simple container that keeps odd sizes."""
    h, w = frames[0].shape
    with open(path, "wb") as fh:
        fh.write(f"YUV4MPEG2 W{w} H{h} F{fps}:1 Ip A1:1 Cmono\n".encode())
        for f in frames:
            fh.write(b"FRAME\n" + np.ascontiguousarray(f, np.uint8).tobytes())


def _raised(skel, side: str) -> np.ndarray:
    wrist, shoulder = skel.joint(f"{side}_wrist"), skel.joint(f"{side}_shoulder")
    return wrist[:, 1] > shoulder[:, 1] + RAISED_M


def _live_children() -> set[int]:
    """PIDs of processes whose parent is this test process (zombies included)."""
    me, out = os.getpid(), set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:
                out.add(int(d))
    return out


# --- content detection and source parsing (no MediaPipe) -------------------------------

def test_is_video_file_by_content(tmp_path, shared_data):
    import cv2

    assert is_video_file(shared_data / KARD / HIGH_WAVE)
    avi = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(avi), cv2.VideoWriter_fourcc(*"MJPG"), 25, (64, 48))
    w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()
    assert is_video_file(avi.rename(tmp_path / "clip.bin"))  # a video without a video name
    mkv = tmp_path / "clip.mkv"
    w = cv2.VideoWriter(str(mkv), cv2.VideoWriter_fourcc(*"FFV1"), 25, (64, 48))
    w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()
    assert is_video_file(mkv.rename(tmp_path / "clip"))  # Matroska (EBML header)
    y4m = tmp_path / "grey"
    _write_y4m_mono(y4m, [np.zeros((5, 7), np.uint8)])
    assert is_video_file(y4m)
    ts = tmp_path / "stream"  # MPEG-TS: a 0x47 sync byte at the start of every 188-byte packet
    ts.write_bytes((b"\x47" + bytes(187)) * 3)
    assert is_video_file(ts)
    csv = next((shared_data / "labanotation-kinect-v2").glob("*.csv"))
    assert not is_video_file(csv)


NOT_VIDEOS = {
    "g.txt": "G" + "x" * 600,  # a text file that merely starts with "G" (the TS sync byte)
    "fake.mp4": "time_s,joint,x,y,z,confidence\n0,nose,0,0,0,1\n",  # a video name on text
    "x.avi": b"\x89PNG\r\n\x1a\n" + bytes(64),  # a PNG under a video name
    "empty.mp4": b"",
    "missing.mp4": None,
    ".": None,  # the folder itself
}


@pytest.mark.parametrize("name", list(NOT_VIDEOS))
def test_is_not_a_video_file(tmp_path, name):
    p = tmp_path / name
    content = NOT_VIDEOS[name]
    if isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        p.write_text(content)
    assert not is_video_file(p)


def test_parse_source_cameras_and_files(tmp_path, shared_data):
    assert parse_source(0) == CaptureSpec(0, True, "camera:0")
    assert parse_source("camera:3") == CaptureSpec(3, True, "camera:3")
    f = shared_data / KARD / HIGH_WAVE
    assert parse_source(f) == CaptureSpec(str(f), False, str(f))
    with pytest.raises(InputError):
        parse_source(-1)


@pytest.mark.parametrize(("name", "words"), [("missing.mp4", "not found"), (".", "directory"),
                                             ("notes.mp4", "not a video"), ("empty.mp4", "empty")])
def test_parse_source_refuses_naming_the_file(tmp_path, name, words):
    (tmp_path / "notes.mp4").write_text("hello, not a video at all\n")
    (tmp_path / "empty.mp4").write_bytes(b"")
    src = tmp_path if name == "." else tmp_path / name
    with pytest.raises(InputError, match=words) as ei:
        parse_source(src)
    assert ei.value.source == str(src)


# --- pure conversion: frame, masking, confidence ---------------------------------------

def test_landmarks_to_skeleton_frame_and_masking():
    t = np.array([0.0, 0.04, 0.08])
    world = np.random.default_rng(1).normal(size=(3, 33, 3)).astype(np.float32)
    image = np.zeros((3, 33, 5), np.float32)
    image[..., :2] = 0.5
    image[..., 3:] = 0.9                       # visibility, presence
    image[0, J["right_wrist"], 3] = 0.3        # low visibility
    image[0, J["left_wrist"], 4] = 0.2         # low presence
    image[0, J["left_ankle"], 1] = 1.3         # below the image: a guess
    image[0, J["nose"], 0] = -0.01             # left of the image
    image[2] = np.nan                          # frame 2: no person
    found = np.array([True, True, False])
    s = landmarks_to_skeleton(t, world, image, found, min_visibility=0.5)
    assert s.joints == LANDMARK_NAMES and set(REQUIRED_JOINTS) <= set(s.joints)
    # (x, y, z) -> (-x, -y, z): a 180 degree rotation about the camera axis (det +1)
    np.testing.assert_allclose(s.positions[1], world[1] * [-1, -1, 1], rtol=1e-6)
    masked = {J[n] for n in ("right_wrist", "left_wrist", "left_ankle", "nose")}
    for j in range(33):
        assert np.isnan(s.positions[0, j]).all() == (j in masked)
    assert np.isnan(s.positions[2]).all()
    assert (s.confidence[0, sorted(masked)] == 0).all()     # NaN position => confidence 0
    np.testing.assert_allclose(s.confidence[0, J["right_elbow"]], 0.9, rtol=1e-6)
    np.testing.assert_allclose(s.confidence[1], 0.9, rtol=1e-6)
    assert (s.confidence[2] == 0).all()
    assert s.meta["frames"] == 3 and s.meta["frames_with_person"] == 2
    # a stricter threshold masks more; 0 keeps every in-frame joint of a found person
    assert np.isnan(landmarks_to_skeleton(t, world, image, found, min_visibility=0.95)
                    .positions[1]).all()
    loose = landmarks_to_skeleton(t, world, image, found, min_visibility=0.0)
    assert np.isnan(loose.positions[0]).any(axis=1).sum() == 2  # only the two out of frame


def test_to_rgb_channel_orders_and_depths():
    bgr = np.zeros((3, 5, 3), np.uint8)
    bgr[..., 0], bgr[..., 2] = 10, 200                  # blue 10, red 200
    rgb = _pose_worker.to_rgb(bgr)
    assert rgb.flags.c_contiguous and rgb.shape == (3, 5, 3)
    assert (rgb[..., 0] == 200).all() and (rgb[..., 2] == 10).all()
    grey = np.arange(15, dtype=np.uint8).reshape(3, 5)
    for g in (grey, grey[..., None]):
        out = _pose_worker.to_rgb(g)
        assert out.shape == (3, 5, 3) and (out == grey[..., None]).all()
    bgra = np.dstack([bgr, np.full((3, 5), 255, np.uint8)])
    assert (_pose_worker.to_rgb(bgra) == rgb).all()
    deep = (bgr.astype(np.uint16) << 8) | 0x7F
    assert (_pose_worker.to_rgb(deep) == rgb).all()
    odd = _pose_worker.to_rgb(np.zeros((7, 9, 3), np.uint8)[:, ::2])  # non-contiguous, odd
    assert odd.shape == (7, 5, 3) and odd.flags.c_contiguous


def test_missing_library_names_only_loader_failures():
    m = _pose_worker.missing_library
    assert m(ImportError("libGL.so.1: cannot open shared object file: No such file or "
                         "directory")) == "libGL.so.1"
    assert m(OSError("/lib/x86_64-linux-gnu/libEGL.so.1: file too short")) == "libEGL.so.1"
    assert m(OSError("libGLESv2.so.2: cannot open shared object file")) == "libGLESv2.so.2"


@pytest.mark.parametrize("exc", [OSError("No space left on device"),
                                 ImportError("cannot import name 'x'"),
                                 ValueError("libGL.so.1: cannot open shared object file")],
                         ids=repr)
def test_missing_library_is_none_for_other_failures(exc):
    assert _pose_worker.missing_library(exc) is None


# --- the shipped model bundle -----------------------------------------------------------

def test_shipped_model_sha256_matches(assets):
    path = assets / "models" / pose_model.MODEL_NAME
    data = path.read_bytes()
    assert hashlib.sha256(data).hexdigest() == pose_model.MODEL_SHA256
    assert 9_000_000 < len(data) < 10_000_000  # the one binary in the repo (full model only)
    assert pose_model.shipped_model_path() == path
    assert pose_model.load_model() == data
    # the hash recorded beside the file and in NOTICE is the one checked at load
    assert pose_model.MODEL_SHA256 in (assets / "models" / "README.md").read_text()
    assert pose_model.MODEL_SHA256 in (assets.parent / "NOTICE").read_text()


def test_shipped_model_is_the_0_10_21_models_plus_our_metadata(assets):
    """Without the wheel: the detector is byte-identical to the 0.10.21 file, the landmark
    model keeps its weights (same buffers) and carries our metadata, and the builder turns
    the two back into exactly the shipped bytes (so a rebuild from the wheel reproduces it)."""
    from mediapipe.tasks.metadata import metadata_schema_py_generated as md
    from mediapipe.tasks.metadata import schema_py_generated as sf

    data = (assets / "models" / pose_model.MODEL_NAME).read_bytes()
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert sorted(zf.namelist()) == sorted([pose_model.DETECTOR_MEMBER,
                                                pose_model.LANDMARKS_MEMBER])
        detector, lm = zf.read(pose_model.DETECTOR_MEMBER), zf.read(pose_model.LANDMARKS_MEMBER)
    assert hashlib.sha256(detector).hexdigest() == pose_model.DETECTOR_SHA256
    plain = pose_model.strip_landmark_metadata(lm)
    assert pose_model.weights_digest(plain) == pose_model.LANDMARKS_WEIGHTS_SHA256
    model, orig = sf.Model.GetRootAsModel(lm, 0), sf.Model.GetRootAsModel(plain, 0)
    assert model.BuffersLength() == orig.BuffersLength() + 1  # weights kept, one buffer added
    names = {model.Metadata(i).Name(): model.Metadata(i).Buffer()
             for i in range(model.MetadataLength())}
    raw = model.Buffers(names[b"TFLITE_METADATA"]).DataAsNumpy().tobytes()
    assert raw[4:8] == b"M001"
    meta = md.ModelMetadataT.InitFromObj(md.ModelMetadata.GetRootAsModelMetadata(raw, 0))
    norm = meta.subgraphMetadata[0].inputTensorMetadata[0].processUnits[0].options
    assert list(norm.mean) == [0.0] and list(norm.std) == [255.0]
    assert len(meta.subgraphMetadata[0].outputTensorMetadata) == orig.Subgraphs(0).OutputsLength()
    assert pose_model.build_bundle(detector, plain) == data


def test_rebuild_from_the_wheel_gives_the_shipped_sha256(tmp_path):
    """The full rebuild (scripts/build_pose_model.py) from a mediapipe 0.10.21 wheel; the wheel
    (35 MB) is not downloaded by the tests: point ZENO_MEDIAPIPE_0_10_21_WHEEL at one."""
    import subprocess
    import sys

    wheel = os.environ.get("ZENO_MEDIAPIPE_0_10_21_WHEEL")
    if not wheel:
        pytest.skip("ZENO_MEDIAPIPE_0_10_21_WHEEL not set (pip download --no-deps "
                    "mediapipe==0.10.21 gives the wheel; docs/dependencies.md)")
    script = REPO / "scripts" / "build_pose_model.py"
    out = tmp_path / "rebuilt.task"
    res = subprocess.run([sys.executable, str(script), "--wheel", wheel, "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert hashlib.sha256(out.read_bytes()).hexdigest() == pose_model.MODEL_SHA256


def test_changed_or_missing_shipped_model_is_a_clear_error(tmp_path, monkeypatch, assets,
                                                           shared_data):
    models = tmp_path / "models"
    models.mkdir()
    data = bytearray((assets / "models" / pose_model.MODEL_NAME).read_bytes())
    data[len(data) // 2] ^= 1  # one bit flipped in the weights
    (models / pose_model.MODEL_NAME).write_bytes(bytes(data))
    monkeypatch.setenv("ZENO_ASSETS", str(tmp_path))
    with pytest.raises(InputError, match=r"SHA-256 .* does not match") as ei:
        pose_model.load_model()
    assert ei.value.source == str(models / pose_model.MODEL_NAME)
    # through the public entry: refused before any child process starts
    with pytest.raises(InputError, match="does not match"):
        extract_skeleton(shared_data / KARD / HIGH_WAVE, max_frames=2)
    (models / pose_model.MODEL_NAME).unlink()
    with pytest.raises(InputError, match="shipped pose model is missing"):
        pose_model.load_model()


def test_load_model_rejects_bad_task_files(tmp_path, assets):
    bad = tmp_path / "model.task"
    bad.write_text("not a zip")
    with pytest.raises(InputError, match="not a zip"):
        pose_model.load_model(bad)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("face_detector.tflite", b"x")
    bad.write_bytes(buf.getvalue())
    with pytest.raises(InputError, match=r"missing pose_detector\.tflite"):
        pose_model.load_model(bad)
    with pytest.raises(InputError, match="not found"):
        pose_model.load_model(tmp_path / "nope.task")
    # a user's own bundle (lite, heavy: other bytes) is checked for its members, not a hash
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr(pose_model.DETECTOR_MEMBER, b"d")
        zf.writestr(pose_model.LANDMARKS_MEMBER, b"l")
    good = tmp_path / "pose_landmarker_heavy.task"
    good.write_bytes(buf.getvalue())
    assert pose_model.load_model(good) == buf.getvalue()


def test_read_wheel_models_checks_the_source_files(tmp_path):
    whl = tmp_path / "mediapipe-0.10.21-fake.whl"
    with zipfile.ZipFile(whl, "w") as zf:
        zf.writestr(pose_model.DETECTOR_FILE, b"not the model")
        zf.writestr(pose_model.LANDMARKS_FILE, b"not the model either")
    with pytest.raises(InputError, match=r"pose_detection\.tflite has SHA-256"):
        pose_model.read_wheel_models(whl)
    with pytest.raises(InputError, match="not a mediapipe wheel"):
        pose_model.read_wheel_models(tmp_path / "missing.whl")


# --- real videos through the child process ---------------------------------------------

@pytest.fixture(scope="module")
def high_wave(shared_data, tmp_path_factory):
    calls: list[tuple[int, int | None]] = []
    log = tmp_path_factory.mktemp("log") / "mediapipe.log"
    skel = extract_skeleton(shared_data / KARD / HIGH_WAVE,
                            progress=lambda d, t: calls.append((d, t)), log_path=log)
    return skel, calls, log


@pytest.mark.slow
def test_high_wave_person_frames_and_raised_right_wrist(high_wave):
    skel, calls, log = high_wave
    assert len(skel) == 81 and skel.meta["frames_with_person"] >= 79
    np.testing.assert_allclose(skel.time_s, np.arange(81) / 25.0)  # container fps, 25
    assert skel.meta["fps"] == 25.0 and skel.meta["frame_size"] == [640, 480]
    assert skel.meta["format"] == skel.meta["source_kind"] == "video"
    # the waving (right) wrist is above the head in a good share of frames; the left never
    assert _raised(skel, "right").mean() >= 0.3
    assert not _raised(skel, "left").any()
    # frame: subject faces the camera, so their right shoulder has the larger x (as Kinect);
    # y is up: shoulders above hips; world origin at the hip midpoint
    rs, ls = skel.joint("right_shoulder"), skel.joint("left_shoulder")
    hip_mid = (skel.joint("left_hip") + skel.joint("right_hip")) / 2
    assert np.nanmean(rs[:, 0] > ls[:, 0]) > 0.95
    assert np.nanmedian((rs + ls)[:, 1] / 2 - hip_mid[:, 1]) > 0.3
    assert np.nanmax(np.abs(hip_mid)) < 0.05
    width = np.nanmedian(np.linalg.norm(rs - ls, axis=1))
    assert 0.25 < width < 0.45  # adult shoulder width in metres
    # progress: increasing, total = the container's frame count, ends at (81, 81)
    done = [d for d, _ in calls]
    assert done == sorted(done) and calls[-1] == (81, 81) and calls[0][1] == 81
    # MediaPipe's native log went to the log file, not to our terminal
    assert "XNNPACK" in log.read_text()


@pytest.mark.slow
def test_horizontal_wave_stays_below_head(shared_data):
    skel = extract_skeleton(shared_data / KARD / FLAT_WAVE)
    assert skel.meta["frames_with_person"] >= 0.95 * len(skel) and len(skel) == 75
    assert _raised(skel, "right").mean() <= 0.05
    wrist = skel.joint("right_wrist")
    assert np.nanstd(wrist[:, 0]) > 0.03  # but the right wrist does move (side to side)


@pytest.mark.slow
def test_camera_code_path_on_a_file(shared_data):
    """A file opened exactly as a camera is: live timing from the clock, no frame count."""
    calls: list[tuple[int, int | None]] = []
    spec = CaptureSpec(str(shared_data / KARD / HIGH_WAVE), True, "camera:test")
    skel = run_capture(spec, max_frames=30, progress=lambda d, t: calls.append((d, t)))
    assert len(skel) == 30 and skel.meta["frames_with_person"] >= 28
    assert skel.meta["source_kind"] == "camera" and skel.meta["fps"] is None
    assert skel.time_s[0] == 0.0 and np.all(np.diff(skel.time_s) > 0)
    # clock time of processing, not 30 / 25 fps = 1.16 s: within the measured loop time
    assert skel.time_s[-1] <= skel.meta["timings"]["loop_s"] + 0.05
    assert {t for _, t in calls} == {30}  # total = max_frames for a camera


def test_missing_camera_is_input_error():
    with pytest.raises(InputError, match="cannot open camera 97") as ei:
        extract_skeleton("camera:97")
    assert ei.value.source == "camera:97"


@pytest.mark.slow
def test_cancel_mid_extraction_leaves_no_child(shared_data, monkeypatch):
    workers = []
    real = video._Worker

    class Spy(real):  # record the child so we can check it is gone
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            workers.append(self)

    monkeypatch.setattr(video, "_Worker", Spy)
    cancel = threading.Event()
    seen: list[int] = []

    def progress(done, total):
        seen.append(done)
        if done >= 20:
            cancel.set()

    before = _live_children()
    with pytest.raises(Cancelled, match="cancelled"):
        extract_skeleton(shared_data / KARD / HIGH_WAVE, progress=progress, cancel=cancel)
    assert 20 <= seen[-1] < 81
    (w,) = workers
    assert w.proc.returncode is not None  # reaped
    assert not Path(f"/proc/{w.proc.pid}").exists()
    assert _live_children() <= before
    # cancelled before the start: no frames processed, still Cancelled
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(Cancelled):
        extract_skeleton(shared_data / KARD / HIGH_WAVE, cancel=cancel)
    assert workers[-1].proc.returncode is not None


@pytest.mark.slow
def test_stop_returns_frames_so_far(shared_data):
    stop = threading.Event()

    def progress(done, total):
        if done >= 15:
            stop.set()

    skel = extract_skeleton(shared_data / KARD / HIGH_WAVE, progress=progress, stop=stop)
    assert 15 <= len(skel) < 81 and skel.meta["stopped"] is True


def test_blank_video_has_no_person(tmp_path):
    import cv2

    path = tmp_path / "blank.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (320, 240))
    for _ in range(15):
        w.write(np.full((240, 320, 3), 40, np.uint8))
    w.release()
    with pytest.raises(InputError, match="no person found in any of the 15 frames") as ei:
        extract_skeleton(path)
    assert ei.value.source == str(path)


def test_truncated_video_is_input_error(tmp_path, shared_data):
    path = tmp_path / "cut.mp4"
    path.write_bytes((shared_data / KARD / HIGH_WAVE).read_bytes()[:3000])
    assert is_video_file(path)  # the header is still there
    with pytest.raises(InputError, match=r"cannot open|no frame"):
        extract_skeleton(path)


@pytest.mark.slow
def test_greyscale_odd_size_video(tmp_path, shared_data):
    import cv2

    cap = cv2.VideoCapture(str(shared_data / KARD / HIGH_WAVE))
    frames = []
    for _ in range(25):
        ok, bgr = cap.read()
        assert ok
        frames.append(cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), (333, 251)))
    path = tmp_path / "grey.y4m"
    _write_y4m_mono(path, frames)
    skel = extract_skeleton(path)
    assert skel.meta["frame_size"] == [333, 251] and len(skel) == 25
    assert skel.meta["frames_with_person"] >= 23
    rs, ls = skel.joint("right_shoulder"), skel.joint("left_shoulder")
    assert np.nanmean(rs[:, 0] > ls[:, 0]) > 0.9


@pytest.mark.slow
def test_user_task_file_gives_same_landmarks(tmp_path, shared_data):
    task = tmp_path / "pose_landmarker.task"  # a user's own file (here: a copy of ours)
    task.write_bytes(pose_model.load_model())
    src = shared_data / KARD / HIGH_WAVE
    a = extract_skeleton(src, max_frames=8)
    b = extract_skeleton(src, max_frames=8, model_path=task)
    assert len(a) == len(b) == 8 and b.meta["model"] == str(task.resolve())
    np.testing.assert_array_equal(a.positions, b.positions)
    bad = tmp_path / "bad.task"
    bad.write_text("x")
    with pytest.raises(InputError, match="not a zip"):
        extract_skeleton(src, model_path=bad)


@pytest.mark.slow
def test_native_logs_stay_off_the_terminal(shared_data, tmp_path, capfd, monkeypatch):
    """fd 1/2 of this process see nothing from MediaPipe, even with a Textual-like stderr."""

    class Captured(io.StringIO):  # what Textual puts in sys.stderr: no file descriptor
        def fileno(self) -> int:
            return -1

    monkeypatch.setattr("sys.stderr", Captured())
    monkeypatch.setattr("sys.stdout", Captured())
    log = tmp_path / "mp.log"
    skel = extract_skeleton(shared_data / KARD / HIGH_WAVE, max_frames=5, log_path=log)
    assert len(skel) == 5
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    text = log.read_text()
    assert "XNNPACK" in text and "pose worker" in text


def test_offline_env_sends_every_request_to_a_closed_loopback_port():
    env = video.offline_env({"PATH": "/bin", "NO_PROXY": "*", "no_proxy": "*",
                             "https_proxy": "http://proxy.example:3128"})
    assert env["PATH"] == "/bin" and "NO_PROXY" not in env and "no_proxy" not in env
    for name in ("https_proxy", "HTTPS_PROXY", "http_proxy", "HTTP_PROXY", "all_proxy",
                 "ALL_PROXY"):
        assert env[name] == video.NO_NETWORK_PROXY == "http://127.0.0.1:9"


@pytest.mark.slow
def test_extraction_sends_nothing_to_the_network(shared_data, tmp_path):
    """strace of an extraction (parent, worker and their children): no connect or send to
    any address but loopback. mediapipe 1.x on its own looks up play.googleapis.com."""
    import shutil
    import subprocess
    import sys

    if shutil.which("strace") is None:
        pytest.skip("strace is not installed")
    trace = tmp_path / "trace.txt"
    code = ("from zeno_session.capture.video import extract_skeleton as x; "
            f"s = x({str(shared_data / KARD / HIGH_WAVE)!r}, max_frames=5); print(len(s))")
    res = subprocess.run(["strace", "-f", "-qq", "-e", "trace=connect,sendto,sendmsg,sendmmsg",
                          "-o", str(trace), sys.executable, "-c", code],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    if res.returncode != 0 and "ptrace" in res.stderr:
        pytest.skip(f"strace cannot trace here: {res.stderr.strip()[:200]}")
    assert res.returncode == 0 and res.stdout.strip() == "5", res.stderr[-2000:]
    calls = [ln for ln in trace.read_text().splitlines()
             if "AF_INET" in ln and "127.0.0.1" not in ln and '"::1"' not in ln]
    assert calls == []


# --- video angles against the Kinect recordings; tracking loss end to end --------------

def _raise_curve(tr) -> np.ndarray:
    """Right-arm elevation over the raised part of the take (elevation > 45°), on 50 points."""
    el = elevation(tr, "right")
    idx = np.flatnonzero(el > 45)
    seg = el[idx[0]: idx[-1] + 1]
    return np.interp(np.linspace(0, 1, 50), np.linspace(0, 1, seg.size), seg)


@pytest.mark.slow
def test_kard_video_angles_match_kinect_recordings_of_the_high_wave(high_wave, shared_data):
    """The same gesture from MediaPipe video and from depth-camera skeletons must give SPEC §3
    angles of the same sign and shape; this is what checks the world-frame conversion.

    KARD a02 and MSR Action3D a01 are both the right-hand "high arm wave", the Labanotation
    wave is a right-hand wave overhead. For every source: the right upper arm starts and ends
    hanging (< 30°), passes the horizontal, the left arm stays low; while raised it is
    abducted (beta > 0, away from the body); at rest the bent forearm points forward
    (|gamma| < 90°; with the depth axis flipped it would be ~180°). The raise-and-lower curve
    of the video correlates with the MSR takes' (> 0.8). Alpha's sign is not compared: in
    KARD the arm rises in the frontal plane, where alpha is ill-defined.
    """
    from zeno_session.capture import angles_from_source, preprocess
    from zeno_session.kinematics import arm_angles

    skel, _, _ = high_wave
    sources = {"kard a02_s01_e02": arm_angles(preprocess(skel))}
    msr = ("s01_e01", "s03_e01", "s05_e01", "s06_e01")
    for take in msr:
        path = shared_data / "msr-action3d" / f"a01_{take}_skeleton3D.txt"
        sources[f"msr {take}"] = angles_from_source(path)[1]
    laban = shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv"
    sources["labanotation wave"] = angles_from_source(laban)[1]
    for name, tr in sources.items():
        el = elevation(tr, "right")
        assert el[0] < 30 and el[-1] < 30, name
        assert np.nanmax(el) > 90 and np.nanmax(elevation(tr, "left")) < 45, name
        raised = el > 60
        assert (tr.column("right_beta")[raised] > 0).all(), name
        rest = slice(0, int(np.argmax(el > 45)))
        assert np.nanmedian(np.abs(tr.column("right_gamma")[rest])) < 90, name
    video = _raise_curve(sources["kard a02_s01_e02"])
    for take in msr:
        assert np.corrcoef(video, _raise_curve(sources[f"msr {take}"]))[0, 1] > 0.8, take


@pytest.mark.slow
def test_lost_person_is_nan_end_to_end_into_the_angle_csv(tmp_path, shared_data, capsys):
    """15 blank frames (0.6 s, longer than the 0.3 s gap limit) in a real clip: the angle CSV
    has empty cells there (never zeros), the gap is reported, the skeleton CSV is empty too."""
    import csv
    import json

    import cv2

    from zeno_session.cli.main import main

    cap = cv2.VideoCapture(str(shared_data / KARD / HIGH_WAVE))
    path = tmp_path / "lost.avi"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    for i in range(60):
        ok, frame = cap.read()
        assert ok
        out.write(np.full_like(frame, 60) if 30 <= i < 45 else frame)
    out.release()
    angles, skel_csv = tmp_path / "lost.csv", tmp_path / "lost_skel.csv"
    assert main(["angles", str(path), "-o", str(angles), "--skeleton-out", str(skel_csv)]) == 0
    capsys.readouterr()
    rows = list(csv.reader(angles.open()))[1:]
    times = np.array([float(r[0]) for r in rows])
    lost = (times > 29 / 25 + 1e-6) & (times < 45 / 25 - 1e-6)   # between the tracked frames
    assert lost.sum() >= 17
    for r, is_lost in zip(rows, lost, strict=True):
        assert all(c == "" for c in r[1:]) if is_lost else all(c != "" for c in r[1:]), r
    gaps = json.loads(angles.with_suffix(".meta.json").read_text())["skeleton"]["long_gaps"]
    assert len(gaps) == 1 and "right_wrist" in gaps[0]["joints"]
    assert gaps[0]["start_s"] == pytest.approx(29 / 25) and gaps[0]["end_s"] == pytest.approx(1.8)
    skel_rows = [r for r in csv.reader(skel_csv.open()) if r[1] == "right_wrist"][1:]
    lost_skel = [r for r in skel_rows if 1.2 < float(r[0]) < 1.76]
    assert lost_skel and all(r[2:5] == ["", "", ""] and r[5] == "0" for r in lost_skel)
