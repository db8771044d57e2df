"""Did a MediaPipe upgrade move the pose output? Dump landmarks + angles per stack, then compare.

Run `dump` once in each environment (e.g. the old and the new venv), each with its own
checkout on PYTHONPATH, then `compare` the two files:

    PYTHONPATH=OLD_TREE OLD_VENV/bin/python scripts/compare_pose_stacks.py dump VIDEOS -o old.npz
    PYTHONPATH=NEW_TREE NEW_VENV/bin/python scripts/compare_pose_stacks.py dump VIDEOS -o new.npz
    python scripts/compare_pose_stacks.py compare old.npz new.npz

`dump` runs `extract_skeleton` (default model) on every video in the folder and stores the
world landmarks (masked as the product masks them, metres), the per-joint confidence and the
SPEC §3 angles, both of the raw frames and after the default preprocessing (30 Hz, gaps
<= 0.3 s filled), i.e. what `zeno-session angles` writes. `compare` prints, per joint and per
angle, the largest difference over all frames where both stacks tracked the joint, and the
frames where only one of them did. The figures are in docs/dependencies.md.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np


def image_mode_skeleton(path: Path) -> Any:
    """The Skeleton of a video with the landmarker in IMAGE mode (detector on every frame, no
    tracking from the previous frame), through the product's own conversion and masking."""
    import cv2
    import mediapipe as mp
    from mediapipe.tasks.python import BaseOptions, vision

    from zeno_session.capture import video
    from zeno_session.capture._pose_worker import _Batch, to_rgb
    from zeno_session.capture.pose_model import load_model

    if hasattr(video, "offline_env"):  # this process runs MediaPipe: no network (video.py)
        env = video.offline_env(os.environ)
        os.environ.clear()
        os.environ.update(env)

    opts = vision.PoseLandmarkerOptions(
        base_options=BaseOptions(model_asset_buffer=load_model()),
        running_mode=vision.RunningMode.IMAGE, num_poses=1)
    cap, batch = cv2.VideoCapture(str(path)), _Batch()
    fps = cap.get(cv2.CAP_PROP_FPS) or 25.0
    with vision.PoseLandmarker.create_from_options(opts) as lm:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            image = mp.Image(image_format=mp.ImageFormat.SRGB, data=to_rgb(frame))
            batch.add(len(batch) / fps, lm.detect(image))
    cap.release()
    d = batch.pack()
    return video.landmarks_to_skeleton(d["time_s"], d["world"], d["image"], d["found"])


def dump(folder: Path, out: Path, image_mode: bool = False) -> None:
    """Extract every video in `folder` with the installed stack; write one .npz."""
    import mediapipe

    from zeno_session.capture import preprocess
    from zeno_session.capture.video import extract_skeleton, is_video_file
    from zeno_session.kinematics import arm_angles

    arrays: dict[str, np.ndarray] = {"mediapipe_version": np.array(mediapipe.__version__),
                                     "numpy_version": np.array(np.__version__)}
    videos = sorted(p for p in folder.iterdir() if p.is_file() and is_video_file(p))
    for i, path in enumerate(videos):
        skel = image_mode_skeleton(path) if image_mode else extract_skeleton(path)
        raw = arm_angles(skel)
        pre = arm_angles(preprocess(skel))
        key = path.stem
        arrays[f"{key}/positions"] = skel.positions
        arrays[f"{key}/confidence"] = skel.confidence
        arrays[f"{key}/angles_raw"] = raw.values
        arrays[f"{key}/angles"] = pre.values
        arrays[f"{key}/angles_time"] = pre.time_s
        arrays["joints"] = np.array(skel.joints)
        arrays["angle_columns"] = np.array(raw.columns)
        print(f"{i + 1}/{len(videos)} {path.name}: {len(skel)} frames, "
              f"{skel.meta['frames_with_person']} with a person", file=sys.stderr)
    np.savez_compressed(out, **arrays)


def _diffs(a: np.ndarray, b: np.ndarray, axis_norm: bool) -> tuple[float, float, float, int]:
    """(max, 99th percentile, median) of the difference where both are finite (Euclidean for
    positions, on the circle for angles: 179° vs -179° is 2°); frames finite in only one."""
    if axis_norm:
        ok_a, ok_b = np.isfinite(a).all(-1), np.isfinite(b).all(-1)
        d = np.linalg.norm(a - b, axis=-1)
    else:
        ok_a, ok_b = np.isfinite(a), np.isfinite(b)
        d = np.abs((a - b + 180.0) % 360.0 - 180.0)
    vals = d[ok_a & ok_b]
    if not vals.size:
        return float("nan"), float("nan"), float("nan"), int((ok_a ^ ok_b).sum())
    return (float(vals.max()), float(np.percentile(vals, 99)), float(np.median(vals)),
            int((ok_a ^ ok_b).sum()))


def compare(old: Path, new: Path) -> None:
    """Print markdown tables of the per-joint and per-angle differences between two dumps."""
    a, b = np.load(old), np.load(new)
    keys = sorted({k.split("/")[0] for k in a.files if "/" in k})
    missing = [k for k in keys if f"{k}/positions" not in b.files]
    if missing:
        raise SystemExit(f"error: {new}: no data for {', '.join(missing)}")
    frames = [a[f"{k}/positions"].shape[0] for k in keys]
    if frames != [b[f"{k}/positions"].shape[0] for k in keys]:
        raise SystemExit("error: the two dumps have different frame counts")
    print(f"{a['mediapipe_version']} (numpy {a['numpy_version']}) vs {b['mediapipe_version']} "
          f"(numpy {b['numpy_version']}): {len(keys)} videos, {sum(frames)} frames\n")
    joints = [str(j) for j in a["joints"]]
    cat = {name: (np.concatenate([a[f"{k}/{name}"] for k in keys]),
                  np.concatenate([b[f"{k}/{name}"] for k in keys]))
           for name in ("positions", "confidence", "angles_raw", "angles")}
    print("| joint | max |Δ| (mm) | p99 (mm) | median (mm) | max |Δ confidence| | "
          "tracked by one stack only |")
    print("|---|---|---|---|---|---|")
    pa, pb = cat["positions"]
    ca, cb = cat["confidence"]
    for j, name in enumerate(joints):
        mx, p99, med, only = _diffs(pa[:, j], pb[:, j], axis_norm=True)
        dc = float(np.abs(ca[:, j] - cb[:, j]).max())
        print(f"| {name} | {mx * 1000:.2f} | {p99 * 1000:.2f} | {med * 1000:.2f} | {dc:.4f} | "
              f"{only} |")
    cols = [str(c) for c in a["angle_columns"]]
    for label, name in (("raw frames", "angles_raw"), ("preprocessed, 30 Hz", "angles")):
        print(f"\n| angle ({label}) | max |Δ| (deg) | p99 (deg) | median (deg) | "
              "defined by one stack only |")
        print("|---|---|---|---|---|")
        va, vb = cat[name]
        for c, col in enumerate(cols):
            mx, p99, med, only = _diffs(va[:, c], vb[:, c], axis_norm=False)
            print(f"| {col} | {mx:.2f} | {p99:.2f} | {med:.2f} | {only} |")


def main(argv: list[str] | None = None) -> int:
    """Command line: `dump FOLDER -o OUT.npz` or `compare OLD.npz NEW.npz`."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump", help="extract every video in FOLDER with this environment")
    d.add_argument("folder", type=Path)
    d.add_argument("-o", "--out", type=Path, required=True)
    d.add_argument("--image-mode", action="store_true",
                   help="diagnostic: IMAGE mode (no tracking) instead of the product's VIDEO mode")
    c = sub.add_parser("compare", help="per-joint / per-angle differences of two dumps")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        dump(args.folder, args.out, args.image_mode)
    else:
        compare(args.old, args.new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
