"""Skeleton sources (SPEC §2): recorded Kinect files, generic skeleton CSV, video and cameras.

The one pipeline the CLI, the session engine and the app use:
`load_skeleton` (any source → `Skeleton`), `preprocess` (gaps, rate, smoothing) and
`angles_from_source` (source → preprocessed skeleton + SPEC §3 `AngleTrajectory`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zeno_session.capture.preprocess import preprocess
from zeno_session.capture.readers import (
    FORMATS,
    detect_format,
    read_skeleton_file,
    write_skeleton_csv,
)
from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton
from zeno_session.capture.video import camera_index
from zeno_session.dictfields import DictFields
from zeno_session.errors import InputError

__all__ = [
    "FORMATS",
    "REQUIRED_JOINTS",
    "CaptureSettings",
    "Skeleton",
    "angles_from_source",
    "camera_index",
    "detect_format",
    "drop_untracked_arms",
    "load_skeleton",
    "preprocess",
    "untracked_arm_warning",
    "write_skeleton_csv",
]

Progress = Callable[[int, int | None], Any] | None


@dataclass(frozen=True)
class CaptureSettings(DictFields):
    """How a recording becomes angles (SPEC §2): the keyword arguments of
    `angles_from_source` that a session records (`kwargs()` passes them on)."""

    format: str = "auto"
    side: str = "both"
    rate_hz: float = 30.0
    smooth: str = "none"
    max_gap_s: float = 0.3

    def kwargs(self) -> dict[str, Any]:
        """`angles_from_source` keyword arguments (all but `format`, its second argument)."""
        return {"side": self.side, "rate_hz": self.rate_hz, "smooth": self.smooth,
                "max_gap_s": self.max_gap_s}


def load_skeleton(source: str | os.PathLike[str] | int, format: str = "auto", *,
                  progress: Progress = None, cancel: Any = None,
                  stop: Any = None) -> Skeleton:
    """Read any skeleton source: a recorded file, a video file or a camera ("camera:0" or 0).

    `format` is one of `FORMATS` or "auto" (detected from the file's content). Video and
    camera sources go through MediaPipe (`zeno_session.capture.video`), which reports
    `progress(done, total)` and stops when `cancel` (a threading/multiprocessing Event) is set;
    `stop` (an Event) ends a live recording and keeps the frames so far. Bad input raises
    `InputError`.
    """
    if format != "auto" and format not in FORMATS:
        raise InputError(str(source), f"unknown format {format!r}; one of auto, "
                                      f"{', '.join(FORMATS)}")
    cam = camera_index(source)
    if format == "camera" and cam is None and isinstance(source, str) and source.isdigit():
        cam = int(source)  # "--format camera 0": a bare number names the device
    if format == "camera" or (format == "auto" and cam is not None):
        if cam is None:
            raise InputError(str(source), "a camera source is an integer device index or "
                                          "'camera:N'")
        return _video(cam, progress, cancel, stop)
    path = Path(source)  # type: ignore[arg-type]
    fmt = detect_format(path) if format == "auto" else format
    if fmt == "video":
        if format == "video" and not path.is_file():
            detect_format(path)  # raises the right "no such file" / "directory" error
        return _video(path, progress, cancel, stop)
    return read_skeleton_file(path, fmt)


def _video(source: Path | int, progress: Progress, cancel: Any, stop: Any = None) -> Skeleton:
    from zeno_session.capture import video  # looked up at call time (tests replace it)

    return video.extract_skeleton(source, progress=progress, cancel=cancel, stop=stop)


def angles_from_source(source: str | os.PathLike[str] | int, format: str = "auto", *,
                       side: str = "both", rate_hz: float | None = 30.0, smooth: str = "none",
                       max_gap_s: float = 0.3, progress: Progress = None,
                       cancel: Any = None, stop: Any = None) -> tuple[Skeleton, Any]:
    """Source → (preprocessed `Skeleton`, SPEC §3 `AngleTrajectory`) with all steps in meta.

    `rate_hz=None` keeps the native frames; with `smooth="none"` the angles are those of the
    raw frames (only gaps ≤ `max_gap_s` filled).
    """
    from zeno_session.kinematics import arm_angles

    raw = load_skeleton(source, format, progress=progress, cancel=cancel, stop=stop)
    if len(raw) < 2:
        raise InputError(str(source), f"only {len(raw)} frame(s); need at least 2")
    sk = preprocess(raw, rate_hz=rate_hz, max_gap_s=max_gap_s, smooth=smooth)
    if len(sk) < 2:
        why = "the native frames leave" if rate_hz is None else f"{rate_hz:g} Hz leaves"
        raise InputError(str(source), f"{why} {len(sk)} sample(s) of this {raw.duration:.2f} s "
                                      "recording (untracked ends trimmed); need at least 2")
    traj = arm_angles(sk, side)
    if not traj.values.size or np.isnan(traj.values).all():
        raise InputError(str(source), "no frame in which the shoulders, elbows, wrists and hips "
                                      "needed for the arm angles are tracked")
    meta = {k: v for k, v in sk.meta.items() if k != "frame_numbers"}
    traj = traj.with_meta(skeleton=meta)
    return sk, traj


def drop_untracked_arms(traj: Any) -> tuple[Any, list[str]]:
    """(`traj` without an arm that is never tracked — all its angles NaN —, the arms left
    out): a file listing such an arm with empty columns is one `fit` refuses. The arms left
    out are recorded in meta (`untracked_arms`)."""
    untracked = [a for a in traj.arms if np.isnan(traj.arm(a).values).all()]
    if not untracked:
        return traj, []  # (all arms untracked is refused by angles_from_source)
    kept = tuple(c for c in traj.columns if c.split("_", 1)[0] not in untracked)
    return traj.select(kept).with_meta(untracked_arms=untracked), untracked


def untracked_arm_warning(arm: str) -> str:
    """What `angles` and `batch` say about an arm `drop_untracked_arms` left out."""
    return (f"the {arm} arm is never tracked (its shoulder, elbow or wrist is missing in every "
            "frame); its columns are left out")
