"""Readers for recorded skeleton files (SPEC §2), format detection from content, generic CSV.

Formats (exact layouts in `../shared/data/README.md`, joint mappings in `docs/capture.md`):

- ``kinect2``  Labanotation KinectReader CSV: 100 ns timestamp + 25 joints × (x, y, z, state),
  trailing comma. State 0 → NaN, 1 (inferred) → confidence 0.5, 2 (tracked) → 1.
- ``msrc12``   MSRC-12 Kinect v1: space-separated µs timestamp + 20 joints × (x, y, z, w);
  all-zero rows (no skeleton yet) → NaN frames.
- ``msr3d``    MSR Action3D ``skeleton3D.txt``: 20 lines of ``x y z c`` per frame, own joint
  order, no timestamps (assumed `MSR3D_RATE_HZ`, recorded in meta).
- ``utkinect`` UTKinect ``joints_*.txt``: frame number + 20 joints × xyz; frame numbers are a
  30 Hz clock (`UTKINECT_CLOCK_HZ`); of rows sharing a frame number the first is kept (the
  sensor's own frame: a mean of rows from different tracking instants is no frame at all).
- ``generic``  the app's own CSV: header ``time_s,joint,x,y,z,confidence``, one row per frame
  and joint, empty cell = NaN.

Every reader raises `InputError(path, what)` for bad input and never returns fake zeros.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from zeno_session.atomic import atomic_write_json, atomic_write_text
from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton
from zeno_session.errors import InputError
from zeno_session.inputfile import (
    BINARY_PROBE,
    check_input_text,
    decode_input_text,
    read_input_bytes,
)
from zeno_session.trajectory import COLUMNS as ANGLE_COLUMNS
from zeno_session.trajectory import _meta_path as _angle_meta_path

SKELETON_FORMATS: tuple[str, ...] = ("kinect2", "msrc12", "msr3d", "utkinect", "generic")
VIDEO_FORMATS: tuple[str, ...] = ("video", "camera")
FORMATS: tuple[str, ...] = (*SKELETON_FORMATS, *VIDEO_FORMATS)

#: MSR Action3D files carry no timestamps; the dataset is described as about 15 frames/s.
MSR3D_RATE_HZ = 15.0
#: UTKinect frame numbers count frames of the 30 Hz Kinect RGB/depth stream.
UTKINECT_CLOCK_HZ = 30.0

#: Kinect v2 JointType order (Labanotation KinectReader).
KINECT2_JOINTS: tuple[str, ...] = (
    "spine_base", "spine_mid", "neck", "head",
    "left_shoulder", "left_elbow", "left_wrist", "left_hand",
    "right_shoulder", "right_elbow", "right_wrist", "right_hand",
    "left_hip", "left_knee", "left_ankle", "left_foot",
    "right_hip", "right_knee", "right_ankle", "right_foot",
    "spine_shoulder", "left_hand_tip", "left_thumb", "right_hand_tip", "right_thumb",
)
#: Kinect SDK v1 JointType order (MSRC-12 and UTKinect).
KINECT1_JOINTS: tuple[str, ...] = (
    "hip_center", "spine", "shoulder_center", "head",
    "left_shoulder", "left_elbow", "left_wrist", "left_hand",
    "right_shoulder", "right_elbow", "right_wrist", "right_hand",
    "left_hip", "left_knee", "left_ankle", "left_foot",
    "right_hip", "right_knee", "right_ankle", "right_foot",
)
#: MSR Action3D line order within a frame (from the dataset's drawskt.m bones; README §2).
MSR3D_JOINTS: tuple[str, ...] = (
    "left_shoulder", "right_shoulder", "shoulder_center", "spine",
    "left_hip", "right_hip", "hip_center",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot", "right_foot", "head",
)

GENERIC_HEADER: tuple[str, ...] = ("time_s", "joint", "x", "y", "z", "confidence")
_JOINT_NAME = re.compile(r"^[a-z][a-z0-9_]*$")



# -- reading bytes ------------------------------------------------------------------------
def _read_bytes(path: Path) -> bytes:
    return read_input_bytes(path, "a skeleton file")


def _text(path: Path, raw: bytes, what: str) -> str:
    return decode_input_text(path, raw, f"a {what}")


def _text_bytes(path: Path, raw: bytes, what: str) -> bytes:
    return check_input_text(path, raw, f"a {what}")


def _numbers(path: Path, data: bytes, delimiter: str | None, what: str, *,
             trailing_comma: bool = False) -> np.ndarray:
    """Parse a table of numbers; ragged or non-numeric rows → InputError naming the line.

    pandas' C parser does the work (about twice numpy's speed); anything it finds odd (a
    short row shows up as NaN) is re-parsed by numpy's stricter loadtxt for the message.
    """
    import pandas as pd  # deferred: slow to import, fast to parse

    try:
        # single spaces + skipinitialspace is pandas' fastest whitespace mode; tabs or other
        # oddities fall through to loadtxt below
        fast = pd.read_csv(io.BytesIO(data), sep=delimiter or " ", header=None, dtype=float,
                           engine="c", skip_blank_lines=True,
                           skipinitialspace=delimiter is None).to_numpy()
        trailing = trailing_comma or delimiter is None  # "x y z  " ends in an empty field
        while trailing and fast.shape[1] > 1 and np.isnan(fast[:, -1]).all():
            fast = fast[:, :-1]
        if fast.size and np.isfinite(fast).all():
            return fast
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        pass
    if trailing_comma:
        data = data.replace(b",\r\n", b"\n").replace(b",\n", b"\n").rstrip()
        data = data[:-1] if data.endswith(b",") else data
    try:
        table = np.loadtxt(io.StringIO(data.decode("utf-8", "replace")), delimiter=delimiter,
                           dtype=float, ndmin=2)
    except ValueError as exc:
        raise InputError(path, f"not a {what}: {_parse_error(str(exc))}") from None
    if table.size == 0:
        raise InputError(path, f"no data rows, not a {what}")
    if not np.all(np.isfinite(table)):
        raise InputError(path, f"non-finite numbers in a {what}")
    return table


def _parse_error(msg: str) -> str:
    """numpy's loadtxt message, in the user's terms (1-based line numbers)."""
    m = re.search(r"number of columns changed from (\d+) to (\d+) at row (\d+)", msg)
    if m:
        return (f"line {m.group(3)} has {m.group(2)} values, earlier lines {m.group(1)} "
                "(truncated or corrupt?)")
    m = re.search(r"could not convert string '(.{0,30}).*? at row (\d+), column (\d+)", msg, re.S)
    if m:
        return f"line {int(m.group(2)) + 1}, field {m.group(3)}: not a number ({m.group(1)!r}…)"
    return (msg.splitlines()[0] if msg else "unparsable")[:120]


def _first_data_line(text: str) -> str:
    for line in text.splitlines():
        if line.strip():
            return line.strip()
    return ""


# -- detection ----------------------------------------------------------------------------
def detect_format(path: str | os.PathLike[str]) -> str:
    """Name the format of `path` from its content (never its name): one of `FORMATS` minus camera.

    Raises `InputError` when the content matches no known format.
    """
    path = Path(path)
    head = read_input_bytes(path, "a skeleton or video file", limit=BINARY_PROBE)
    from zeno_session.capture.video import is_video_file

    if is_video_file(path):
        return "video"
    if b"\x00" in head:
        raise InputError(path, "binary data: not a known skeleton format nor a known video "
                               "container")
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:  # not just a multi-byte character cut at the 64 KiB boundary
            raise InputError(path, "not text (not UTF-8) and not a known video container") from None
        text = head[: exc.start].decode("utf-8-sig")
    line = _first_data_line(text)
    header = [f.strip().lower() for f in line.split(",")]
    if header[0] == "time_s":
        if len(header) > 1 and all(f in ANGLE_COLUMNS for f in header[1:]):
            raise InputError(path, "is an arm-angle CSV (SPEC §3), not a skeleton source")
        return "generic"
    fmt = _format_of_line(line)
    if fmt is None:
        raise InputError(path, "content matches no known skeleton format (Kinect v2 CSV, MSRC-12, "
                               f"MSR Action3D, UTKinect, generic CSV) nor a video: "
                               f"first line {line[:60]!r}")
    return fmt


def _format_of_line(line: str) -> str | None:
    if "," in line:
        fields = line.split(",")
        if fields and fields[-1].strip() == "":
            fields = fields[:-1]
        if len(fields) == 1 + 4 * 25 and _all_numbers(fields):
            return "kinect2"
        return None
    fields = line.split()
    if not _all_numbers(fields):
        return None
    if len(fields) == 1 + 4 * 20:
        return "msrc12"
    if len(fields) == 1 + 3 * 20:
        return "utkinect"
    if len(fields) == 4:
        return "msr3d"
    return None


def _all_numbers(fields: list[str]) -> bool:
    try:
        for f in fields:
            float(f)
    except ValueError:
        return False
    return bool(fields)


# -- the readers ----------------------------------------------------------------------------
def read_kinect2(path: str | os.PathLike[str]) -> Skeleton:
    """Labanotation KinectReader CSV (Kinect v2, 25 joints, 100 ns timestamps, tracking states)."""
    path = Path(path)
    what = "Kinect v2 (Labanotation) CSV"
    raw = _text_bytes(path, _read_bytes(path), what)
    # every line ends with a trailing comma: an empty 102nd field, dropped by _numbers
    data = _numbers(path, raw, ",", what, trailing_comma=True)
    if data.shape[1] != 1 + 4 * 25:
        raise InputError(path, f"{data.shape[1]} fields per line, a {what} has 101")
    ticks = data[:, 0]
    block = data[:, 1:].reshape(-1, 25, 4)
    state = block[:, :, 3]
    if not np.all(np.isin(state, (0.0, 1.0, 2.0))):
        raise InputError(path, "tracking state must be 0, 1 or 2 in a Kinect v2 CSV")
    pos = block[:, :, :3].copy()
    pos[state == 0] = np.nan
    conf = np.select([state == 2, state == 1], [1.0, 0.5], 0.0)
    t = (ticks - ticks[0]) * 1e-7
    return _finish(path, t, KINECT2_JOINTS, pos, conf, "kinect2",
                   {"time_unit": "100 ns sensor ticks", "first_tick": int(ticks[0]),
                    "confidence": "tracking state 2 -> 1.0, 1 (inferred) -> 0.5, 0 -> NaN"})


def read_msrc12(path: str | os.PathLike[str]) -> Skeleton:
    """MSRC-12 Kinect v1 sequence (space-separated, µs timestamp, 20 joints × x y z w)."""
    path = Path(path)
    what = "MSRC-12 Kinect v1 file"
    data = _numbers(path, _text_bytes(path, _read_bytes(path), what), None, what)
    if data.shape[1] != 1 + 4 * 20:
        raise InputError(path, f"{data.shape[1]} numbers per row, a {what} has 81")
    us = data[:, 0]
    block = data[:, 1:].reshape(-1, 20, 4)
    empty = np.all(block == 0.0, axis=(1, 2))          # no skeleton yet: the whole row is 0
    pos = block[:, :, :3].copy()
    zero_joint = np.all(pos == 0.0, axis=2)
    pos[zero_joint] = np.nan
    conf = np.where(zero_joint, 0.0, np.clip(block[:, :, 3], 0.0, 1.0))
    t = (us - us[0]) * 1e-6
    return _finish(path, t, KINECT1_JOINTS, pos, conf, "msrc12",
                   {"time_unit": "microseconds", "first_timestamp": int(us[0]),
                    "empty_frames": int(empty.sum())})


def read_msr3d(path: str | os.PathLike[str], rate_hz: float = MSR3D_RATE_HZ) -> Skeleton:
    """MSR Action3D ``skeleton3D.txt`` (20 lines of ``x y z c`` per frame, no timestamps)."""
    path = Path(path)
    what = "MSR Action3D skeleton3D file"
    data = _numbers(path, _text_bytes(path, _read_bytes(path), what), None, what)
    if data.shape[1] != 4:
        raise InputError(path, f"{data.shape[1]} numbers per line, a {what} has 4")
    if data.shape[0] % 20:
        raise InputError(path, f"{data.shape[0]} lines is not a whole number of 20-joint frames "
                               "(truncated?)")
    block = data.reshape(-1, 20, 4)
    pos = block[:, :, :3].copy()
    zero_joint = np.all(pos == 0.0, axis=2)
    pos[zero_joint] = np.nan
    # the 4th value is undocumented (0, 1 and fractions occur on plausible positions), so it
    # is kept as confidence but does not blank positions
    conf = np.where(zero_joint, 0.0, np.clip(block[:, :, 3], 0.0, 1.0))
    t = np.arange(block.shape[0]) / rate_hz
    return _finish(path, t, MSR3D_JOINTS, pos, conf, "msr3d",
                   {"assumed_rate_hz": rate_hz,
                    "time_note": "no timestamps in MSR Action3D; times assume a constant rate"})


def read_utkinect(path: str | os.PathLike[str], clock_hz: float = UTKINECT_CLOCK_HZ) -> Skeleton:
    """UTKinect ``joints_*.txt`` (frame number + 20 joints × xyz).

    Of several rows with one frame number the first is kept: it is the sensor's own frame,
    while a mean of rows that may come from different tracking instants is a pose nobody
    held. The dropped rows are counted in ``meta["duplicate_rows_dropped"]``.
    """
    path = Path(path)
    what = "UTKinect joints file"
    data = _numbers(path, _text_bytes(path, _read_bytes(path), what), None, what)
    if data.shape[1] != 1 + 3 * 20:
        raise InputError(path, f"{data.shape[1]} numbers per row, a {what} has 61")
    frames = data[:, 0]
    if np.any(np.diff(frames) < 0):
        raise InputError(path, "frame numbers are not sorted")
    pos_rows = data[:, 1:].reshape(-1, 20, 3)
    uniq, first, counts = np.unique(frames, return_index=True, return_counts=True)
    pos = pos_rows[first].copy()
    zero_joint = np.all(pos == 0.0, axis=2)
    pos[zero_joint] = np.nan
    conf = np.where(zero_joint, 0.0, 1.0)
    t = (uniq - uniq[0]) / clock_hz
    return _finish(path, t, KINECT1_JOINTS, pos, conf, "utkinect",
                   {"frame_clock_hz": clock_hz, "first_frame_number": int(uniq[0]),
                    "frame_numbers": uniq.astype(int).tolist(), "rows": int(data.shape[0]),
                    "duplicate_rows_dropped": int((counts - 1).sum()),
                    "duplicate_policy": "first row of a repeated frame number kept"})


def _check_field_counts(path: Path, raw: bytes, n_fields: int) -> None:
    """Every non-blank line of a CSV must have `n_fields` fields (a cut line has fewer)."""
    arr = np.frombuffer(raw, dtype=np.uint8)
    ends = np.flatnonzero(arr == 10)
    if ends.size == 0 or ends[-1] != arr.size - 1:
        ends = np.append(ends, arr.size)
    commas = np.concatenate([[0], np.cumsum(arr == 44)])
    starts = np.concatenate([[0], ends[:-1] + 1])
    per_line = commas[ends] - commas[starts]
    nonspace = np.concatenate([[0], np.cumsum(arr > 32)])
    blank = nonspace[ends] - nonspace[starts] == 0
    bad = ~blank & (per_line != n_fields - 1)
    if bad.any():
        n = int(np.argmax(bad))
        raise InputError(path, f"line {n + 1}: {per_line[n] + 1} fields, expected {n_fields} "
                               "(truncated?)")


def _generic_slow(path: Path, text: str) -> tuple[np.ndarray, Any]:
    """Cell-by-cell check of a generic CSV that the fast parser refused: raises InputError."""
    import pandas as pd

    df = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False,
                     skip_blank_lines=True, skipinitialspace=True, engine="c")
    raw = df.to_numpy(dtype=object)
    for col in (0, 2, 3, 4, 5):
        cells = pd.Series(raw[:, col]).str.strip()
        vals = pd.to_numeric(cells, errors="coerce").to_numpy(dtype=float)
        bad = np.isnan(vals) & ~cells.str.lower().isin(("", "nan")).to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"line {i + 2}, column {GENERIC_HEADER[col]}: not a number: "
                                   f"{str(raw[i, col])[:30]!r}")
    raise InputError(path, "not a generic skeleton CSV (unparsable)")


def read_generic(path: str | os.PathLike[str]) -> Skeleton:
    """The generic skeleton CSV of SPEC §2 (``time_s,joint,x,y,z,confidence``, long format)."""
    import pandas as pd  # deferred: pandas' C parser keeps this fast, but it is slow to import

    path = Path(path)
    what = "generic skeleton CSV"
    raw = _read_bytes(path)
    text = _text(path, raw, what)
    header = tuple(c.strip() for c in _first_data_line(text).split(","))
    if header != GENERIC_HEADER:
        raise InputError(path, f"header must be {','.join(GENERIC_HEADER)}; found "
                               f"{','.join(header)[:80]!r}")
    _check_field_counts(path, raw, 6)
    try:  # fast path: pandas' C parser straight to floats
        df = pd.read_csv(io.StringIO(text), dtype={c: float for c in GENERIC_HEADER if c != "joint"}
                         | {"joint": str}, na_values=["", "nan", "NaN"], keep_default_na=False,
                         skip_blank_lines=True, skipinitialspace=True, engine="c")
        df.columns = [c.strip() for c in df.columns]
        numeric = df[["time_s", "x", "y", "z", "confidence"]].to_numpy(dtype=float)
        names = df["joint"].fillna("").str.strip()
    except (ValueError, TypeError, pd.errors.ParserError):
        numeric, names = _generic_slow(path, text)  # finds the bad cell and raises
    if len(numeric) == 0:
        raise InputError(path, "no data rows")
    if np.isnan(numeric[:, 0]).any():
        i = int(np.argmax(np.isnan(numeric[:, 0])))
        raise InputError(path, f"line {i + 2}: empty time_s")
    if np.isinf(numeric).any():
        i = int(np.argmax(np.isinf(numeric).any(axis=1)))
        raise InputError(path, f"line {i + 2}: infinite value")
    t_rows = numeric[:, 0]
    if np.any(np.diff(t_rows) < 0):
        i = int(np.argmax(np.diff(t_rows) < 0)) + 1
        raise InputError(path, f"line {i + 2}: time_s goes backwards")
    c = numeric[:, 4]
    out = ~np.isnan(c) & ((c < 0.0) | (c > 1.0))
    if out.any():
        i = int(np.argmax(out))
        raise InputError(path, f"line {i + 2}: confidence {c[i]} is outside [0, 1]")
    ji, uniques = pd.factorize(names)          # joints in order of first appearance
    joints = tuple(str(j) for j in uniques)
    for j in joints:
        if not _JOINT_NAME.match(j):
            i = int(np.argmax(names.to_numpy() == j))
            raise InputError(path, f"line {i + 2}: bad joint name {j[:30]!r} (lower snake case)")
    new_frame = np.concatenate([[True], np.diff(t_rows) > 0])
    fi = np.cumsum(new_frame) - 1
    times = t_rows[new_frame]
    key = fi * len(joints) + ji
    if np.unique(key).size != key.size:
        i = int(np.argmax(np.bincount(key)[key] > 1))
        raise InputError(path, f"line {i + 2}: joint {names[i]!r} appears twice in one frame")
    pos = np.full((times.size, len(joints), 3), np.nan)
    conf = np.zeros((times.size, len(joints)))
    pos[fi, ji] = numeric[:, 1:4]
    conf[fi, ji] = np.where(np.isnan(c), 1.0, c)
    bad = np.isnan(pos).any(axis=2)
    pos[bad] = np.nan
    conf[bad] = 0.0
    meta: dict[str, Any] = {}
    meta_file = meta_path(path)
    if meta_file.is_file():
        import json

        try:
            loaded = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):  # an optional sidecar: ignored
            loaded = None
        if isinstance(loaded, dict):
            meta = {k: v for k, v in loaded.items() if k not in ("source", "format", "frames")}
            meta["recorded_from"] = {k: loaded.get(k) for k in ("source", "format")}
        else:
            meta = {"meta_error": f"unreadable {meta_file.name}"}
    return _finish(path, times, joints, pos, conf, "generic", meta)


def _finish(path: Path, t: np.ndarray, joints: tuple[str, ...], pos: np.ndarray,
            conf: np.ndarray, fmt: str, extra: dict[str, Any]) -> Skeleton:
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 2
        raise InputError(path, f"frame {bad}: time does not increase")
    missing = [j for j in REQUIRED_JOINTS if j not in joints]
    if missing:
        raise InputError(path, f"lacks required joint(s) {', '.join(missing)}")
    meta = {"source": str(path), "format": fmt, "frames": int(t.size), **extra}
    return Skeleton(t, joints, pos, conf, meta)


READERS = {
    "kinect2": read_kinect2, "msrc12": read_msrc12, "msr3d": read_msr3d,
    "utkinect": read_utkinect, "generic": read_generic,
}


def read_skeleton_file(path: str | os.PathLike[str], format: str = "auto") -> Skeleton:
    """Read a recorded skeleton file in `format` (or detected from content with "auto")."""
    path = Path(path)
    fmt = detect_format(path) if format == "auto" else format
    if fmt not in READERS:
        if fmt == "video":
            raise InputError(path, "is a video, not a skeleton file")
        raise InputError(path, f"unknown skeleton format {fmt!r}; one of {', '.join(READERS)}")
    return READERS[fmt](path)


# -- generic CSV writing ------------------------------------------------------------------------
def meta_path(path: str | os.PathLike[str]) -> Path:
    """The `<name>.meta.json` sidecar of a CSV: the angle CSV's own rule, so the two agree."""
    return _angle_meta_path(Path(path))


def format_skeleton_csv(sk: Skeleton) -> str:
    """The generic CSV text of SPEC §2: one row per frame and joint, NaN as an empty cell."""
    for name in sk.joints:
        if not _JOINT_NAME.match(name):
            raise ValueError(f"joint name {name!r} is not lower snake case")
    T, J = sk.positions.shape[:2]
    t_txt = np.char.mod("%.6f", sk.time_s)
    p = sk.positions.reshape(-1, 3)
    p_txt = np.char.mod("%.6f", np.nan_to_num(p, nan=0.0))
    p_txt[np.isnan(p)] = ""
    c = np.clip(np.nan_to_num(sk.confidence, nan=0.0), 0.0, 1.0).reshape(-1)
    c_txt = np.char.mod("%.4g", c)
    names = np.array(sk.joints, dtype=object)
    lines = [",".join(GENERIC_HEADER)]
    tt = np.repeat(t_txt, J)
    jj = np.tile(names, T)
    lines.extend(f"{a},{b},{x},{y},{z},{cc}" for a, b, (x, y, z), cc
                 in zip(tt, jj, p_txt, c_txt, strict=True))
    return "\n".join(lines) + "\n"


def write_skeleton_csv(sk: Skeleton, path: str | os.PathLike[str], *,
                       write_meta: bool = True) -> None:
    """Write `sk` as the generic skeleton CSV atomically (+ `<name>.meta.json` with its meta)."""
    path = Path(path)
    atomic_write_text(path, format_skeleton_csv(sk))
    if write_meta and sk.meta:
        atomic_write_json(meta_path(path), sk.meta)
