"""Video capture speed: end-to-end extraction vs MediaPipe's own inference-only rate, same run.

Video: the first KARD clips (640x480) joined into one long MPEG-4 file in a temp folder, so
start-up is amortised the way a real session recording amortises it. Per round:
- inference only: frames decoded and converted to RGB *outside* the timer; only
  `PoseLandmarker.detect_for_video` is timed (same bundle, VIDEO mode), in this process;
- end to end: `extract_skeleton` (child process: spawn, import, model, decode, pose, stream)
  + `kinematics.arm_angles` + `write_angles_csv`, wall clock.
Rounds alternate so a busy neighbour on the machine hits both sides alike. Peak memory is the
extraction child's own ru_maxrss. Writes benchmarks/results/video.md.
Run: /work/venv/bin/python benchmarks/bench_video.py [--frames N] [--rounds R]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
KARD = REPO.parent / "shared" / "data" / "kard-rgb-video"
RESULTS = REPO / "benchmarks" / "results" / "video.md"


def make_video(path: Path, frames: int) -> int:
    """Join KARD clips into one 640x480 25 fps MPEG-4 video of about `frames` frames."""
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25, (640, 480))
    n = 0
    for clip in sorted(KARD.glob("*.mp4")):
        cap = cv2.VideoCapture(str(clip))
        while n < frames:
            ok, bgr = cap.read()
            if not ok:
                break
            w.write(bgr)
            n += 1
        cap.release()
        if n >= frames:
            break
    w.release()
    return n


def inference_only(path: Path) -> dict[str, float]:
    """MediaPipe's own rate: only detect_for_video timed; decode/convert excluded."""
    import cv2
    import mediapipe as mp
    from mediapipe.tasks.python import BaseOptions, vision

    from zeno_session.capture.pose_model import load_model
    from zeno_session.capture.video import offline_env

    env = offline_env(os.environ)  # MediaPipe runs in this process: no network (video.py)
    os.environ.clear()
    os.environ.update(env)

    opts = vision.PoseLandmarkerOptions(
        base_options=BaseOptions(model_asset_buffer=load_model()),
        running_mode=vision.RunningMode.VIDEO, num_poses=1)
    t = time.perf_counter()
    lm = vision.PoseLandmarker.create_from_options(opts)
    create = time.perf_counter() - t
    cap = cv2.VideoCapture(str(path))
    fps = cap.get(cv2.CAP_PROP_FPS)
    n, spent, found = 0, 0.0, 0
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        img = mp.Image(image_format=mp.ImageFormat.SRGB, data=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        t = time.perf_counter()
        res = lm.detect_for_video(img, round(n * 1000 / fps))
        spent += time.perf_counter() - t
        found += bool(res.pose_world_landmarks)
        n += 1
    lm.close()
    return {"frames": n, "fps": n / spent, "create_s": create, "found": found}


def end_to_end(path: Path, out: Path) -> dict[str, float]:
    from zeno_session.capture.video import extract_skeleton
    from zeno_session.kinematics import arm_angles
    from zeno_session.trajectory import write_angles_csv

    t = time.perf_counter()
    skel = extract_skeleton(path, log_path=out.with_suffix(".log"))
    t_pose = time.perf_counter()
    traj = arm_angles(skel)
    write_angles_csv(traj, out)
    wall = time.perf_counter() - t
    tm = skel.meta["timings"]
    n = len(skel)
    return {"frames": n, "fps": n / wall, "steady_fps": n / tm["loop_s"],
            "child_infer_fps": n / tm["inference_s"],
            "startup_s": tm["wall_s"] - tm["loop_s"], "import_s": tm["import_s"],
            "create_s": tm["create_s"], "first_frame_s": tm["first_frame_s"],
            "angles_write_s": time.perf_counter() - t_pose,
            "peak_mb": skel.meta["peak_rss_mb"], "found": skel.meta["frames_with_person"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1200)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    if not KARD.is_dir():
        print(f"KARD videos not found at {KARD}", file=sys.stderr)
        return 1
    rows, inf, e2e = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "kard_joined.mp4"
        n = make_video(video, args.frames)
        for r in range(args.rounds):
            a = inference_only(video)
            b = end_to_end(video, Path(tmp) / "angles.csv")
            inf.append(a)
            e2e.append(b)
            rows.append(f"| {r + 1} | {a['fps']:.1f} | {b['fps']:.1f} | {b['steady_fps']:.1f} | "
                        f"{b['child_infer_fps']:.1f} | "
                        f"{b['fps'] / a['fps']:.2f} | {b['startup_s']:.2f} | {b['peak_mb']:.0f} |")
            print(rows[-1], flush=True)
    ratio = statistics.median(b["fps"] / a["fps"] for a, b in zip(inf, e2e, strict=True))
    peak = max(b["peak_mb"] for b in e2e)
    parent_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    last = e2e[-1]
    text = "\n".join([
        "# Video capture benchmark",
        "",
        f"{n} frames, 640x480, 25 fps (KARD clips joined, MPEG-4 part 2), "
        f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average at start {os.getloadavg()[0]:.2f}.",
        "",
        "| round | MediaPipe inference only (fps) | end to end (fps) | end to end, steady "
        "(fps) | inference inside the child (fps) | ratio | start-up (s) | "
        "extraction peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"- **End to end / inference only = {ratio:.2f}** (median; target >= 0.85). End to end "
        "is the wall clock of extract_skeleton (spawn, import, model, decode, BGR->RGB, pose, "
        "streaming) + arm_angles + write_angles_csv; 'steady' leaves out start-up; 'inside "
        "the child' is frames / time spent in detect_for_video during the end-to-end run.",
        f"- Start-up (spawn + import + bundle + create + first frame): {last['startup_s']:.2f} s; "
        f"of which import {last['import_s']:.2f} s, model build + create "
        f"{last['create_s']:.2f} s, first frame {last['first_frame_s'] * 1000:.0f} ms.",
        f"- arm_angles + CSV write: {last['angles_write_s'] * 1000:.0f} ms for {n} frames.",
        f"- Peak RSS of the extraction child: {peak:.0f} MB (target <= 600 MB); "
        f"benchmark parent (holds MediaPipe for the inference-only pass): {parent_mb:.0f} MB.",
        f"- Person found: {last['found']}/{n} frames (end to end), "
        f"{inf[-1]['found']}/{n} (inference only).",
        "",
    ])
    from zeno_session.atomic import atomic_write_text

    atomic_write_text(RESULTS, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
