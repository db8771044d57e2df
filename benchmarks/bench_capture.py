"""Capture speed: skeleton file parsing (frames/s) and SPEC §3 angles for 10,000 frames.

Targets (issue 3): parsing ≥ 50,000 frames/s, angles for 10,000 frames ≤ 50 ms. Files are
built from the real recordings in ../shared/data (or the bundled assets), tiled to tens of
thousands of frames with increasing timestamps. Side by side: pandas' C CSV parser reading
the same file into a bare array (no validation, no Skeleton) as the reference parser.
Writes benchmarks/results/capture.md.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from zeno_session.capture import load_skeleton, preprocess  # noqa: E402
from zeno_session.capture.readers import write_skeleton_csv  # noqa: E402
from zeno_session.kinematics import arm_angles  # noqa: E402

DATA = REPO.parent / "shared" / "data"
ASSETS = REPO / "assets" / "recordings"
OUT = REPO / "benchmarks" / "results" / "capture.md"


CPU: list[float] = []  # CPU seconds of the last best_of (less sensitive to a busy machine)


def best_of(fn: Callable[[], object], repeat: int = 5) -> float:
    """Best wall time of `repeat` runs; the best CPU time goes to CPU[0]."""
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU[:] = [min(cpu)]
    return min(times)


def tile_lines(lines: list[str], copies: int, step: float, sep: str, trailing: str = "") -> str:
    """Repeat data lines `copies` times, shifting the first field (the clock) each time."""
    first = [float(line.split(sep, 1)[0]) for line in lines]
    span = first[-1] - first[0] + step
    out = []
    for k in range(copies):
        for line, t in zip(lines, first, strict=True):
            rest = line.split(sep, 1)[1]
            out.append(f"{int(t + k * span)}{sep}{rest}{trailing}")
    return "\n".join(out) + "\n"


def build_files(tmp: Path) -> dict[str, tuple[Path, str | None]]:
    """name -> (file, pandas separator or None when pandas cannot read it as a table)."""
    base = DATA if (DATA / "README.md").is_file() else None
    laban = (base / "labanotation-kinect-v2" if base else ASSETS / "labanotation-kinect-v2")
    files: dict[str, tuple[Path, str | None]] = {}
    lines = [ln.rstrip(",") for ln in (laban / "Ges01_wavehand.csv").read_text().splitlines()]
    p = tmp / "kinect2.csv"
    p.write_text(tile_lines(lines, 200, 333333, ",", ","))
    files["Kinect v2 (Labanotation) CSV"] = (p, ",")
    msr_dir = base / "msr-action3d" if base else ASSETS / "msr-action3d"
    msr = sorted(msr_dir.glob("*skeleton3D.txt"))[0].read_text()
    p = tmp / "msr.txt"
    p.write_text(msr * (30000 // (msr.count("\n") // 20) + 1))
    files["MSR Action3D skeleton3D"] = (p, r"\s+")
    if base:
        lines = (base / "msrc-12" / "P1_1_1_p19.csv").read_text().splitlines()
        p = tmp / "msrc.csv"
        p.write_text(tile_lines(lines, 25, 33000, " "))
        files["MSRC-12 Kinect v1"] = (p, r"\s+")
        lines = (base / "utkinect-action3d" / "joints_s04_e02.txt").read_text().splitlines()
        p = tmp / "utk.txt"
        p.write_text(tile_lines(lines, 25, 4, " "))
        files["UTKinect joints"] = (p, r"\s+")
    sk = load_skeleton(laban / "Ges01_wavehand.csv")
    reps = 10000 // len(sk) + 1
    t = np.arange(len(sk) * reps) / 30.0
    big = type(sk)(t, sk.joints, np.tile(sk.positions, (reps, 1, 1)),
                   np.tile(sk.confidence, (reps, 1)), {})
    p = tmp / "generic.csv"
    write_skeleton_csv(big, p, write_meta=False)
    files["generic skeleton CSV (25 joints)"] = (p, None)
    return files


def main() -> int:
    import pandas as pd

    rows = []
    ok = True
    with tempfile.TemporaryDirectory() as d:
        files = build_files(Path(d))
        for name, (path, sep) in files.items():
            sk = load_skeleton(path)
            n = len(sk)
            ours = best_of(lambda path=path: load_skeleton(path), 3)
            ours_cpu = CPU[0]
            peer = ""
            if sep is not None:
                kw = {"sep": sep, "header": None, "engine": "c" if sep == "," else "python"}
                if sep != ",":
                    kw = {"sep": " ", "header": None, "skipinitialspace": True, "engine": "c"}
                pt = best_of(lambda path=path, kw=kw: pd.read_csv(path, **kw).to_numpy(), 3)
                peer = f"{n / pt:,.0f} ({n / CPU[0]:,.0f})"
            mb = path.stat().st_size / 1e6
            rows.append((name, n, f"{mb:.1f}", f"{n / ours:,.0f} ({n / ours_cpu:,.0f})", peer))
            if "generic" not in name:
                ok &= n / ours >= 50000
        laban = (DATA / "labanotation-kinect-v2") if (DATA / "README.md").is_file() \
            else ASSETS / "labanotation-kinect-v2"
        sk = load_skeleton(laban / "Ges01_wavehand.csv")
        reps = 10000 // len(sk) + 1
        t = np.arange(len(sk) * reps) / 30.0
        big = type(sk)(t, sk.joints, np.tile(sk.positions, (reps, 1, 1)),
                       np.tile(sk.confidence, (reps, 1)), {}).frames(slice(0, 10000))
        arm_angles(big)
        t_angles = best_of(lambda: arm_angles(big), 7)
        c_angles = CPU[0]
        t_pre = best_of(lambda: preprocess(big, rate_hz=30.0), 3)
        t_sg = best_of(lambda: preprocess(big, rate_hz=30.0, smooth="savgol"), 3)
        t_oe = best_of(lambda: preprocess(big, rate_hz=30.0, smooth="one-euro"), 3)
    ok &= t_angles <= 0.050
    lines = [
        "# Capture benchmark",
        "",
        f"Python {platform.python_version()}, numpy {np.__version__}, pandas {pd.__version__}, "
        f"{platform.machine()}, {platform.system()}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f} at the end; best of 3 (parsing) / 7 (angles) runs.",
        "",
        "Figures are wall-clock; in brackets the same from CPU time (what an idle core gives).",
        "",
        "| file (tiled real recording) | frames | MB | ours: file → Skeleton, frames/s "
        "| pandas read_csv → bare array, frames/s |",
        "|---|---|---|---|---|",
        *(f"| {a} | {b} | {c} | {d} | {e or '–'} |" for a, b, c, d, e in rows),
        "",
        "Target: ≥ 50,000 frames/s for the sensor formats (the generic CSV has one row per "
        "joint, 25 rows per frame, and is reported for information).",
        "",
        "| step, 10,000 frames × 25 joints | time (ms) | target |",
        "|---|---|---|",
        f"| `arm_angles` (both arms, SPEC §3, singular hold) | {t_angles * 1000:.1f} "
        f"({c_angles * 1000:.1f} CPU) | ≤ 50 |",
        f"| `preprocess` gaps + 30 Hz resampling | {t_pre * 1000:.1f} | – |",
        f"| … + Savitzky–Golay | {t_sg * 1000:.1f} | – |",
        f"| … + One-Euro | {t_oe * 1000:.1f} | – |",
        "",
        f"All targets met: {'yes' if ok else 'NO'}",
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
