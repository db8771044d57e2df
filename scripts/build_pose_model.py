"""Rebuild assets/models/pose_landmarker_full.task from the mediapipe 0.10.21 wheel, reproducibly.

    python scripts/build_pose_model.py            # pip-downloads the wheel to a temp folder
    python scripts/build_pose_model.py --wheel mediapipe-0.10.21-cp311-...whl
    python scripts/build_pose_model.py --check    # rebuild and compare, write nothing

The wheel is only unzipped, never installed; its two BlazePose `.tflite` files are checked
against their SHA-256 (any platform's wheel holds the same files). The result must have the
SHA-256 in `zeno_session.capture.pose_model.MODEL_SHA256`; the script says whether it does and
exits 1 if not (0 if it does, 2 on bad input). Needs this project's environment (mediapipe's
metadata schemas and flatbuffers) and, without --wheel, access to PyPI.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from zeno_session.capture import pose_model  # noqa: E402
from zeno_session.errors import InputError  # noqa: E402


def download_wheel(folder: Path) -> Path:
    """`pip download` the 0.10.21 wheel for CPython 3.11 / manylinux x86-64 (no install)."""
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
           "--python-version", "3.11", "--platform", "manylinux_2_28_x86_64",
           "-d", str(folder), pose_model.SOURCE_RELEASE]
    subprocess.run(cmd, check=True, stdout=sys.stderr)
    (wheel,) = folder.glob("mediapipe-0.10.21-*.whl")
    return wheel


def main(argv: list[str] | None = None) -> int:
    """Build (and write, unless --check) the bundle; 0 = SHA-256 as shipped, 1 = differs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel", type=Path, help="a mediapipe 0.10.21 wheel (default: download)")
    ap.add_argument("-o", "--out", type=Path, default=None,
                    help="where to write (default: assets/models/pose_landmarker_full.task)")
    ap.add_argument("--check", action="store_true", help="compare only, write nothing")
    args = ap.parse_args(argv)
    out = args.out or REPO / "assets" / "models" / pose_model.MODEL_NAME
    try:
        if args.wheel is not None:
            data = pose_model.build_bundle(*pose_model.read_wheel_models(args.wheel))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                wheel = download_wheel(Path(tmp))
                data = pose_model.build_bundle(*pose_model.read_wheel_models(wheel))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except subprocess.CalledProcessError as exc:
        print(f"error: pip download failed (exit {exc.returncode})", file=sys.stderr)
        return 2
    got = pose_model.sha256(data)
    if not args.check:
        from zeno_session.atomic import atomic_write_bytes

        atomic_write_bytes(out, data)
        print(f"wrote {out} ({len(data):,} bytes)")
    same = got == pose_model.MODEL_SHA256
    print(f"sha256 {got} {'==' if same else '!='} shipped {pose_model.MODEL_SHA256}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
