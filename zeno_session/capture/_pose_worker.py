"""Child process that runs MediaPipe Pose on a video file or camera and streams landmarks back.

Started by `zeno_session.capture.video` as `python -m zeno_session.capture._pose_worker FD` with
its fd 1 and fd 2 already pointing at a log file, so MediaPipe's native log lines never reach
the terminal (they would corrupt a Textual screen). Protocol, all messages framed as a 4-byte
big-endian length + pickle:
- parent → child on stdin: one job dict, then control bytes: b"s" = stop and finish normally,
  b"c" or end-of-file = cancel (end-of-file also means the parent died: never orphaned).
- child → parent on fd FD: ("start", info), ("frames", batch)..., then exactly one of
  ("done", info), ("cancelled", {}), ("error", kind, message).
Camera and file share one frame loop; they differ only in what `cv2.VideoCapture` opens and
where the timestamp comes from (container fps vs the monotonic clock).
"""

from __future__ import annotations

import os
import queue
import re
import sys
import threading
import time
import traceback
from collections.abc import Generator, Iterator
from typing import Any

import numpy as np

from zeno_session.framing import recv, send

N_LANDMARKS = 33
_BATCH_FRAMES = 10
_BATCH_SECONDS = 0.2


class WorkerError(Exception):
    """A failure the parent turns into a user-facing error; `kind` says which."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.message = message


class Control:
    """Reads the parent's control bytes on a daemon thread: stop or cancel flags."""

    def __init__(self, fd: int) -> None:
        self.stop = threading.Event()
        self.cancel = threading.Event()
        threading.Thread(target=self._run, args=(fd,), daemon=True).start()

    def _run(self, fd: int) -> None:
        while True:
            try:
                b = os.read(fd, 1)
            except OSError:
                b = b""
            if b == b"s":
                self.stop.set()
            elif b in (b"c", b""):
                self.cancel.set()
                return


def to_rgb(frame: np.ndarray) -> np.ndarray:
    """OpenCV frame (BGR, BGRA, greyscale, 8- or 16-bit) → contiguous HxWx3 uint8 RGB."""
    import cv2

    if frame.dtype == np.uint16:
        frame = (frame >> 8).astype(np.uint8)
    elif frame.dtype != np.uint8:
        frame = np.clip(frame, 0, 255).astype(np.uint8)
    if frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[:, :, 0]
    if frame.ndim == 2:
        rgb = cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
    elif frame.shape[2] == 4:
        rgb = cv2.cvtColor(frame, cv2.COLOR_BGRA2RGB)
    elif frame.shape[2] == 3:
        rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    else:
        raise WorkerError("decode", f"unsupported frame shape {frame.shape}")
    return np.ascontiguousarray(rgb)


def frames(cap: Any, live: bool, fps: float | None) -> Iterator[tuple[float, np.ndarray]]:
    """(time s, frame) pairs until the source ends: the one loop for files and cameras.

    Files: t = index / fps (container rate), else the decoder's position when the container
    has no usable rate. Cameras: seconds on the monotonic clock since the first frame.
    """
    import cv2

    i, t0, last = 0, None, -1.0
    while True:
        ok, frame = cap.read()
        if not ok or frame is None:
            return
        if live:
            now = time.monotonic()
            t0 = now if t0 is None else t0
            t = now - t0
        elif fps:
            t = i / fps
        else:
            t = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        if t <= last:  # never repeat a time (clock granularity, broken container positions)
            t = last + 1e-3
        last = t
        i += 1
        yield t, frame


class _Raised:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def prefetch(items: Iterator[Any], depth: int = 4) -> Generator[Any, None, None]:
    """Run `items` (decoding, BGR→RGB) on a thread, `depth` ahead, overlapping inference.

    OpenCV releases the GIL while decoding; the thread is joined when the consumer stops,
    so the capture is never released while a read is in flight.
    """
    q: queue.Queue[Any] = queue.Queue(depth)
    done = threading.Event()
    end = object()

    def put(item: Any) -> bool:
        while not done.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def fill() -> None:
        try:
            for item in items:
                if not put(item):
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            put(_Raised(exc))
        put(end)

    thread = threading.Thread(target=fill, daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is end:
                return
            if isinstance(item, _Raised):
                raise item.exc
            yield item
    finally:
        done.set()
        thread.join()


def peak_rss_mb() -> float:
    """This process's own peak resident memory (VmHWM, MB).

    Not ru_maxrss: on Linux that carries over the parent's peak across fork + exec.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _open(job: dict[str, Any]) -> tuple[Any, float | None, int | None]:
    import cv2

    target, live = job["target"], job["live"]
    cap = cv2.VideoCapture(target)
    if not cap.isOpened():
        what = f"cannot open camera {target}" if live and isinstance(target, int) else \
            "cannot open the video (OpenCV/FFmpeg could not read it)"
        raise WorkerError("open", what)
    if live:
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # newest frame, least latency (if supported)
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    fps_ok = 0.5 < fps < 1000.0 and not live
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    return cap, (fps if fps_ok else None), (count if count > 0 and not live else None)


def _landmarker(job: dict[str, Any]) -> Any:
    from mediapipe.tasks.python import BaseOptions, vision

    from zeno_session.capture.pose_model import load_model
    from zeno_session.errors import InputError

    try:
        base = BaseOptions(model_asset_buffer=load_model(job["model_path"]))  # SHA-256 checked
    except InputError as exc:  # the file changed since the parent checked it
        raise WorkerError("model", exc.message) from exc
    opts = vision.PoseLandmarkerOptions(
        base_options=base, running_mode=vision.RunningMode.VIDEO, num_poses=1,
        min_pose_detection_confidence=0.5, min_pose_presence_confidence=0.5,
        min_tracking_confidence=0.5, output_segmentation_masks=False)
    try:
        return vision.PoseLandmarker.create_from_options(opts)
    except Exception as exc:  # a bad user model: MediaPipe raises RuntimeError/ValueError
        if missing_library(exc):
            raise  # libmediapipe.so without libEGL/libGLESv2: not the model's fault
        raise WorkerError("model", f"MediaPipe cannot load the pose model: {exc}") from exc


class _Batch:
    def __init__(self) -> None:
        self.time: list[float] = []
        self.found: list[bool] = []
        self.world: list[np.ndarray] = []
        self.image: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.time)

    def add(self, t: float, result: Any) -> None:
        self.time.append(t)
        if result.pose_world_landmarks:
            img, world = result.pose_landmarks[0], result.pose_world_landmarks[0]
            self.found.append(True)
            self.world.append(np.array([(p.x, p.y, p.z) for p in world], np.float32))
            self.image.append(np.array([(p.x, p.y, p.z, p.visibility, p.presence)
                                        for p in img], np.float32))
        else:
            self.found.append(False)
            self.world.append(np.full((N_LANDMARKS, 3), np.nan, np.float32))
            self.image.append(np.full((N_LANDMARKS, 5), np.nan, np.float32))

    def pack(self) -> dict[str, np.ndarray]:
        return {"time_s": np.array(self.time), "found": np.array(self.found, bool),
                "world": np.stack(self.world), "image": np.stack(self.image)}


def run(job: dict[str, Any], out: int, control: Control) -> None:
    """Open the source, build the landmarker, stream batches; raises WorkerError on failure."""
    timings: dict[str, float] = {}
    t = time.perf_counter()
    # a file is opened first (a bad file fails fast); a camera only once the model is ready,
    # so no frames go stale in its buffer during start-up
    cap, fps, count = (None, None, None) if job["live"] else _open(job)
    try:
        import cv2
        import mediapipe as mp

        timings["import_s"] = time.perf_counter() - t
        t = time.perf_counter()
        lm = _landmarker(job)
        timings["create_s"] = time.perf_counter() - t
        try:
            if cap is None:
                cap, fps, count = _open(job)
            size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            send(out, ("start", {"fps": fps, "frame_count": count, "frame_size": size,
                                 "mediapipe_version": mp.__version__, "timings": dict(timings)}))
            stream = prefetch(_images(frames(cap, job["live"], fps), mp))
            t = time.perf_counter()
            try:
                n = _loop(lm, stream, out, control, job["max_frames"], timings)
            finally:
                stream.close()  # joins the decoding thread before the capture is released
            timings["loop_s"] = time.perf_counter() - t
        finally:
            lm.close()
    finally:
        if cap is not None:
            cap.release()
    if control.cancel.is_set():
        send(out, ("cancelled", {}))
        return
    if n == 0:
        raise WorkerError("decode", "no frame could be decoded")
    peak_mb = peak_rss_mb()
    send(out, ("done", {"frames": n, "timings": timings, "peak_rss_mb": peak_mb,
                        "stopped": control.stop.is_set()}))


def _images(items: Iterator[tuple[float, np.ndarray]], mp: Any) -> Iterator[tuple[float, Any]]:
    """(time, frame) → (time, MediaPipe SRGB image): run on the prefetch thread."""
    for t, frame in items:
        yield t, mp.Image(image_format=mp.ImageFormat.SRGB, data=to_rgb(frame))


def _loop(lm: Any, stream: Iterator[tuple[float, Any]], out: int,
          control: Control, max_frames: int | None, timings: dict[str, float]) -> int:
    """The frame loop shared by files and cameras: pose, batch, send; returns frames done."""
    n, last_ms, infer = 0, -1, 0.0
    batch, last_send = _Batch(), time.perf_counter()
    for ts, image in stream:
        if control.cancel.is_set():
            return n
        ms = max(round(ts * 1000.0), last_ms + 1)  # strictly increasing, int ms
        last_ms = ms
        t = time.perf_counter()
        result = lm.detect_for_video(image, ms)
        infer += time.perf_counter() - t
        if n == 0:
            timings["first_frame_s"] = infer
        batch.add(ts, result)
        n += 1
        if len(batch) >= _BATCH_FRAMES or time.perf_counter() - last_send > _BATCH_SECONDS:
            send(out, ("frames", batch.pack()))
            batch, last_send = _Batch(), time.perf_counter()
        if control.stop.is_set() or (max_frames is not None and n >= max_frames):
            break
    if len(batch) and not control.cancel.is_set():
        send(out, ("frames", batch.pack()))
    timings["inference_s"] = infer
    return n


_SHARED_LIB = re.compile(r"(lib[\w+-]+\.so(?:\.\d+)*)")
_LOADER_WORDS = ("cannot open shared object file", "file too short", "invalid ELF header",
                 "wrong ELF class")


def missing_library(exc: BaseException) -> str | None:
    """The shared library that the dynamic loader could not load, when `exc` is its
    ImportError/OSError (e.g. 'libGL.so.1'); None for any other exception."""
    text = str(exc)
    if not isinstance(exc, (ImportError, OSError)) or not any(w in text for w in _LOADER_WORDS):
        return None
    m = _SHARED_LIB.search(text)
    return m.group(1) if m else None


def main(argv: list[str]) -> int:
    """Entry point: read the job from stdin, run it, report the outcome on fd argv[1]."""
    out = int(argv[1])
    job = recv(0)
    if job is None:
        return 1
    control = Control(0)
    try:
        run(job, out, control)
    except BrokenPipeError:
        return 0  # the parent closed the channel (cancelled or gone): nothing to report
    except WorkerError as exc:
        send(out, ("error", exc.kind, exc.message))
    except Exception as exc:  # report anything else; the traceback goes to the log file
        traceback.print_exc()
        lib = missing_library(exc)  # OpenCV / MediaPipe without their system libraries
        if lib is not None:
            send(out, ("error", "system", f"{lib}: {exc}"))
        else:
            send(out, ("error", "internal", f"{type(exc).__name__}: {exc}"))
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
