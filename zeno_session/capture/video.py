"""RGB video files and live cameras → `Skeleton` through MediaPipe Pose, offline (SPEC §2).

MediaPipe runs in a child process (`_pose_worker`) started with `subprocess`, its fd 1 and
fd 2 sent to a log file from the first instruction, so native log lines never reach the
terminal or a Textual screen. (`subprocess` rather than `multiprocessing` spawn: spawn fails
inside a running Textual app, whose captured stderr has no file descriptor.) The child streams
landmarks back in batches; this side reports progress, honours cancel/stop events and turns
the world landmarks into a Skeleton.

Frame: MediaPipe world landmarks are metres with the origin at the hip midpoint, +x image
right, +y *down*, +z away from the camera. We rotate them 180° about the camera axis,
(x, y, z) → (−x, −y, z): +x towards the image's left, +y up, +z away from the camera. That is
a proper rotation (right-handed stays right-handed) and is the Kinect camera-space convention
of every recorded skeleton here, so the subject's right shoulder has the larger x.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import select
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zeno_session.capture.skeleton import Skeleton
from zeno_session.errors import InputError

# BlazePose 33-landmark topology, in model order; "left"/"right" are the subject's sides.
LANDMARK_NAMES: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky", "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)
# MediaPipe world (x right, y down, z away) → ours (x left, y up, z away): 180° about z.
WORLD_TO_OURS = np.array([-1.0, -1.0, 1.0])
# Fewer frames with a person than this fraction → the source is rejected (InputError).
MIN_PERSON_FRACTION = 0.2
FRAME_CONVENTION = ("MediaPipe world landmarks rotated 180 deg about the camera axis: "
                    "metres, origin at the hip midpoint, +x towards the image left, +y up, "
                    "+z away from the camera")
# what opencv-contrib-python (libGL) and mediapipe 1.x (libEGL, libGLESv2) load from the system
SYSTEM_LIBRARIES = "libGL.so.1, libEGL.so.1 and libGLESv2.so.2"
SYSTEM_PACKAGES = "libgl1 libegl1 libgles2"
# where MediaPipe's own HTTP(S) requests go: the discard port on loopback (see offline_env)
NO_NETWORK_PROXY = "http://127.0.0.1:9"
_CAMERA_RE = re.compile(r"camera:(\d+)")
_STOP_WAIT_S = 3.0
_LOG_MAX_BYTES = 4 << 20  # the log is rotated to <name>.1 past this size


class Cancelled(Exception):
    """Extraction was cancelled through the `cancel` event; the child process is gone."""


@dataclass(frozen=True)
class CaptureSpec:
    """What `cv2.VideoCapture` opens: a file path or camera index; `live` = camera timing."""

    target: int | str
    live: bool
    label: str  # how errors and metadata name the source ("camera:0" or the path)


def camera_index(source: str | os.PathLike[str] | int) -> int | None:
    """The OpenCV device index if `source` names a camera (an int or "camera:N"), else None."""
    if isinstance(source, bool):
        return None
    if isinstance(source, int):
        return source
    m = _CAMERA_RE.fullmatch(source.strip()) if isinstance(source, str) else None
    return int(m.group(1)) if m else None


def parse_source(source: str | os.PathLike[str] | int) -> CaptureSpec:
    """A camera (int or "camera:N") or a video file path, checked to exist and be a video."""
    if isinstance(source, bool):
        raise InputError(str(source), "not a video file or camera index")
    cam = camera_index(source)
    if cam is not None:
        if cam < 0:
            raise InputError(str(source), "camera index must be >= 0")
        return CaptureSpec(cam, True, f"camera:{cam}")
    text = os.fspath(source)  # type: ignore[arg-type]
    path = Path(text)
    if not path.exists():
        raise InputError(path, "file not found")
    if not path.is_file():
        raise InputError(path, "is a directory, not a video file" if path.is_dir()
                         else "not a regular file")
    if path.stat().st_size == 0:
        raise InputError(path, "empty file")
    if not is_video_file(path):
        raise InputError(path, "not a video file (content is no known video container)")
    return CaptureSpec(str(path), False, str(path))


def is_video_file(path: str | os.PathLike[str]) -> bool:
    """True when the file's first bytes are a known video container (MP4/MOV, AVI, MKV/WebM,
    MPEG-PS/TS, FLV, ASF/WMV, Ogg, Y4M); judged by content, never by the file name."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError:
        return False
    if len(head) < 12:
        return False
    box = head[4:8]
    if box == b"ftyp" or (box in (b"moov", b"mdat", b"free", b"wide", b"skip")
                          and int.from_bytes(head[:4], "big") >= 8):
        return True  # ISO base media: MP4, MOV, 3GP, M4V
    if head[:4] == b"RIFF" and head[8:12] in (b"AVI ", b"AVIX"):
        return True
    if head[:4] == b"\x1a\x45\xdf\xa3":  # EBML: Matroska / WebM
        return True
    if head[:4] in (b"\x00\x00\x01\xba", b"\x00\x00\x01\xb3"):  # MPEG program / video stream
        return True
    if head[0] == 0x47 and len(head) > 376 and head[188] == 0x47 and head[376] == 0x47:
        return True  # MPEG transport stream: sync byte every 188 bytes
    if head[:3] == b"FLV" or head[:4] == b"OggS" or head[:9] == b"YUV4MPEG2":
        return True
    return head[:16] == bytes.fromhex("3026b2758e66cf11a6d900aa0062ce6c")  # ASF / WMV


def offline_env(environ: Mapping[str, str]) -> dict[str, str]:
    """`environ` for a process that runs MediaPipe: every HTTP(S) request it makes is sent to a
    closed loopback port (NO_NETWORK_PROXY), so it cannot look up or reach any host.

    Why: mediapipe 1.x sends usage logs to play.googleapis.com through the libcurl inside
    libmediapipe.so (google-ai-edge/mediapipe#6291; 0.10.21 did not) and has no switch to turn
    that off; libcurl honours the proxy variables. The child needs no network at all.
    """
    env = {k: v for k, v in environ.items() if k.lower() != "no_proxy"}
    for name in ("https_proxy", "http_proxy", "all_proxy"):
        env[name] = env[name.upper()] = NO_NETWORK_PROXY
    return env


def default_log_path() -> Path:
    """Where the child's native log goes by default: a private folder in the temp dir."""
    folder = Path(tempfile.gettempdir()) / f"zeno_session-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    return folder / "mediapipe.log"


def extract_skeleton(source: str | Path | int, *,
                     progress: Callable[[int, int | None], None] | None = None,
                     cancel: threading.Event | None = None,
                     model_path: str | Path | None = None,
                     log_path: str | Path | None = None,
                     max_frames: int | None = None,
                     min_visibility: float = 0.5,
                     stop: threading.Event | None = None) -> Skeleton:
    """MediaPipe Pose world landmarks of one person from a video file or camera, as a Skeleton.

    `source`: a video path, or a camera as int / "camera:N". `progress(done, total)` is called
    from this thread (total None for cameras without `max_frames`). `cancel` set → the child
    is ended and `Cancelled` raised; `stop` set → capture ends and the frames so far are
    returned (how a live camera recording is finished). Joints with visibility or presence
    below `min_visibility`, or outside the image, are NaN. Raises InputError for bad sources.
    """
    return run_capture(parse_source(source), progress=progress, cancel=cancel,
                       model_path=model_path, log_path=log_path, max_frames=max_frames,
                       min_visibility=min_visibility, stop=stop)


def run_capture(spec: CaptureSpec, *,
                progress: Callable[[int, int | None], None] | None = None,
                cancel: threading.Event | None = None,
                model_path: str | Path | None = None,
                log_path: str | Path | None = None,
                max_frames: int | None = None,
                min_visibility: float = 0.5,
                stop: threading.Event | None = None) -> Skeleton:
    """`extract_skeleton` for an already parsed source (tests open a file as a camera here)."""
    from zeno_session.capture import pose_model

    if max_frames is not None and max_frames < 1:
        raise ValueError("max_frames must be >= 1")
    if not 0.0 <= min_visibility <= 1.0:
        raise ValueError("min_visibility must be in [0, 1]")
    pose_model.load_model(model_path)  # InputError now (bad file, wrong SHA-256), not in the child
    if model_path is not None:
        model_path = str(Path(model_path).resolve())
    log = Path(log_path) if log_path is not None else default_log_path()
    job = {"target": spec.target, "live": spec.live, "max_frames": max_frames,
           "model_path": model_path}
    t_start = time.perf_counter()
    with _Worker(job, log) as worker:
        info, batches, done = _collect(worker, spec, job, progress, cancel, stop)
    data = {k: np.concatenate([b[k] for b in batches]) for k in batches[0]}
    timings = {**info.get("timings", {}), **done.get("timings", {}),
               "wall_s": time.perf_counter() - t_start}
    kind = "camera" if spec.live else "video"
    meta = {"source": spec.label, "format": kind, "source_kind": kind,
            "fps": info.get("fps"), "frame_size": list(info.get("frame_size", ())),
            "mediapipe_version": info.get("mediapipe_version"),
            "model": pose_model.describe(model_path),
            "log_path": str(log), "peak_rss_mb": done.get("peak_rss_mb"), "timings": timings,
            "stopped": bool(done.get("stopped"))}
    skel = landmarks_to_skeleton(data["time_s"], data["world"], data["image"], data["found"],
                                 min_visibility=min_visibility, meta=meta)
    n, k = len(skel), int(skel.meta["frames_with_person"])
    if k == 0:
        raise InputError(spec.label, f"no person found in any of the {n} frames")
    if k < MIN_PERSON_FRACTION * n:
        raise InputError(spec.label, f"a person was found in only {k} of {n} frames "
                         f"(fewer than {MIN_PERSON_FRACTION:.0%})")
    return skel


def landmarks_to_skeleton(time_s: np.ndarray, world: np.ndarray, image: np.ndarray,
                          found: np.ndarray, *, min_visibility: float = 0.5,
                          meta: dict[str, Any] | None = None) -> Skeleton:
    """Per-frame MediaPipe output → Skeleton: rotate to +y up, mask unseen joints with NaN.

    `world` (T, 33, 3) MediaPipe world metres; `image` (T, 33, 5) normalised x, y, z,
    visibility, presence; `found` (T,) a person was detected. Confidence = visibility, 0 for
    a masked joint (as for every Skeleton: NaN position, confidence 0). A joint is masked when
    no person was found, its visibility or presence is below `min_visibility`, or its
    normalised image position lies outside [0, 1] (a guess).
    """
    found = np.asarray(found, bool)
    image = np.asarray(image, float)
    pos = np.asarray(world, float) * WORLD_TO_OURS
    vis, pres = image[..., 3], image[..., 4]
    xy = image[..., :2]
    with np.errstate(invalid="ignore"):
        inside = np.all((xy >= 0.0) & (xy <= 1.0), axis=-1)
        seen = found[:, None] & inside & (vis >= min_visibility) & (pres >= min_visibility)
    pos = np.where(seen[..., None], pos, np.nan)
    conf = np.where(seen, np.nan_to_num(vis, nan=0.0), 0.0).clip(0.0, 1.0)  # NaN => 0
    meta = {**(meta or {}), "frames": int(found.size), "frames_with_person": int(found.sum()),
            "min_visibility": min_visibility, "frame_convention": FRAME_CONVENTION,
            "landmark_model": "BlazePose GHUM 3D (MediaPipe Pose), world landmarks"}
    return Skeleton(np.asarray(time_s, float), LANDMARK_NAMES, pos, conf, meta)


def _collect(worker: _Worker, spec: CaptureSpec, job: dict[str, Any],
             progress: Callable[[int, int | None], None] | None,
             cancel: threading.Event | None, stop: threading.Event | None,
             ) -> tuple[dict[str, Any], list[dict[str, np.ndarray]], dict[str, Any]]:
    """Read the child's messages until it finishes; progress, cancel and stop handled here."""
    info: dict[str, Any] = {}
    batches: list[dict[str, np.ndarray]] = []
    done_frames, total = 0, job["max_frames"]
    stop_sent = False
    while True:
        if cancel is not None and cancel.is_set():
            worker.cancel()
            raise Cancelled(f"{spec.label}: extraction cancelled after {done_frames} frames")
        if stop is not None and stop.is_set() and not stop_sent:
            worker.control(b"s")
            stop_sent = True
        msg = worker.poll(0.05)
        if msg is None:
            continue
        kind = msg[0]
        if kind == "start":
            info = msg[1]
            count = info.get("frame_count")
            if count is not None:
                total = count if total is None else min(total, count)
        elif kind == "frames":
            batches.append(msg[1])
            done_frames += int(msg[1]["time_s"].size)
            if progress is not None:
                progress(done_frames, total if total is None else max(total, done_frames))
        elif kind == "done":
            if progress is not None and not spec.live:
                progress(done_frames, done_frames)
            return info, batches, msg[1]
        elif kind == "cancelled":
            raise Cancelled(f"{spec.label}: extraction cancelled after {done_frames} frames")
        elif kind == "error":
            _, what, text = msg
            if what == "model":
                from zeno_session.capture.pose_model import shipped_model_path

                raise InputError(job["model_path"] or shipped_model_path(), text)
            if what in ("open", "decode"):
                raise InputError(spec.label, text)
            if what == "system":  # "<lib>: <loader message>": a missing system library
                lib, _, why = text.partition(": ")
                raise OSError(errno.ENOENT, f"cannot be loaded ({why}); MediaPipe 1.x and "
                              f"OpenCV need {SYSTEM_LIBRARIES} (Debian/Ubuntu: apt-get "
                              f"install {SYSTEM_PACKAGES}; docs/dependencies.md)", lib)
            raise RuntimeError(f"pose worker failed on {spec.label}: {text} "
                               f"(details in {worker.log})")


class _Worker:
    """The child process and its two pipes; always reaped on exit (killed if need be)."""

    def __init__(self, job: dict[str, Any], log: Path) -> None:
        self.log = log
        self._buf = bytearray()
        log.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(OSError):
            if log.stat().st_size > _LOG_MAX_BYTES:
                os.replace(log, log.with_name(log.name + ".1"))
        r, w = os.pipe()
        env = offline_env(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the folder holding zeno_session/
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        try:
            with open(log, "ab") as logf:
                logf.write(f"\n=== {time.strftime('%Y-%m-%dT%H:%M:%S')} pose worker: "
                           f"{job['target']}\n".encode())
                logf.flush()
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "zeno_session.capture._pose_worker", str(w)],
                    stdin=subprocess.PIPE, stdout=logf, stderr=logf, pass_fds=(w,), env=env,
                    close_fds=True, start_new_session=True)
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        self._r = r
        assert self.proc.stdin is not None
        self._stdin = self.proc.stdin
        try:
            self._stdin.write(self._frame(job))
            self._stdin.flush()
        except OSError:
            self.close()
            raise RuntimeError(f"pose worker did not start; see {log}") from None

    def _frame(self, obj: Any) -> bytes:
        from zeno_session.framing import encode

        return encode(obj)

    def __enter__(self) -> _Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def control(self, byte: bytes) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._stdin.write(byte)
            self._stdin.flush()

    def poll(self, timeout: float) -> Any:
        """The next complete message, or None after `timeout` s; raises if the child died."""
        msg = self._take()
        if msg is not None:
            return msg
        ready, _, _ = select.select([self._r], [], [], timeout)
        if not ready:
            return None
        chunk = os.read(self._r, 1 << 20)
        if not chunk:
            code = self.proc.wait()
            raise RuntimeError(f"pose worker exited (code {code}) without a result; "
                               f"see {self.log}")
        self._buf += chunk
        return self._take()

    def _take(self) -> Any:
        from zeno_session.framing import take

        return take(self._buf)

    def cancel(self) -> None:
        """Ask the child to stop now, then make sure it is gone (SIGTERM, then SIGKILL)."""
        self.control(b"c")
        self.close()

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._stdin.close()  # end of file = cancel for a child still running
        if self._r >= 0:  # a child still writing gets EPIPE instead of blocking on a full pipe
            os.close(self._r)
            self._r = -1
        try:
            self.proc.wait(timeout=_STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=_STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
