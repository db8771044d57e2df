"""`zeno-session angles`: SOURCE -> arm joint angle CSV (SPEC §2-3).

SOURCE is a recorded skeleton file, a video file or a camera ("camera:0"). The angle CSV
is written atomically with a `<name>.meta.json` sidecar recording every processing step;
nothing is written when the input is bad.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from zeno_session.cli.options import add_processing_options, seconds_arg

FORMAT_CHOICES = ("auto", "kinect2", "msrc12", "msr3d", "utkinect", "generic", "video", "camera")


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "angles", help="SOURCE -> arm joint angle CSV (SPEC §2-3)",
        description="Read a skeleton source (Kinect v2/v1 file, MSR Action3D, UTKinect, generic "
                    "skeleton CSV, video file or camera:N), clean it up and write the SPEC §3 "
                    "arm joint angle CSV (degrees) plus OUT.meta.json.")
    p.add_argument("source", metavar="SOURCE", help="skeleton file, video file, or camera:N")
    add_processing_options(p, FORMAT_CHOICES)
    p.add_argument("--duration", type=seconds_arg, default=None, metavar="S",
                   help="cameras: record S seconds (default: until Ctrl-C, which keeps the "
                        "recording)")
    p.add_argument("--skeleton-out", metavar="SKEL.csv",
                   help="also write the processed skeleton as generic skeleton CSV")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="angle CSV to write")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.capture import angles_from_source, camera_index, write_skeleton_csv
    from zeno_session.trajectory import write_angles_csv

    source: str | int = args.source
    _check_outputs(source, args.output, args.skeleton_out)  # before any long work
    live = args.format == "camera" or camera_index(source) is not None
    with _recording_stop(live, args.duration) as (stop, started):
        sk, traj = angles_from_source(source, args.format, side=args.side, rate_hz=args.rate,
                                      smooth=args.smooth, max_gap_s=args.max_gap, stop=stop,
                                      progress=started)
    traj = _drop_untracked_arms(args.source, traj)
    from zeno_session.atomic import output_set

    with output_set():  # the angle CSV, the skeleton CSV and their sidecars: all or none
        _write(args.output, write_angles_csv, traj)
        if args.skeleton_out:
            _write(args.skeleton_out, write_skeleton_csv, sk)
    gaps = sk.meta.get("long_gaps", [])
    held = sum(len(v) for v in traj.meta.get("singular", {}).values())
    print(f"{args.output}: {len(traj)} samples, {traj.duration:.2f} s, arms {','.join(traj.arms)}; "
          f"{len(gaps)} long gap(s), {held} singular sample(s) held", file=sys.stderr)
    return 0


def _check_outputs(source: str, output: str, skeleton_out: str | None) -> None:
    """Every file this run may write (CSVs and their .meta.json), refused early if unwritable
    or if it would overwrite the source (or its sidecar) or one another."""
    from zeno_session.atomic import check_outputs
    from zeno_session.capture import camera_index
    from zeno_session.capture.readers import meta_path

    named = [("-o", output)] + ([("--skeleton-out", skeleton_out)] if skeleton_out else [])
    inputs = [] if camera_index(source) is not None else [source, meta_path(source)]
    check_outputs([(opt, f) for opt, p in named for f in (p, meta_path(p))], inputs)


def _drop_untracked_arms(source: str, traj: Any) -> Any:
    """`traj` without an arm that is never tracked (`capture.drop_untracked_arms`), each
    warned about."""
    from zeno_session.capture import drop_untracked_arms, untracked_arm_warning

    traj, untracked = drop_untracked_arms(traj)
    for arm in untracked:
        print(f"warning: {source}: {untracked_arm_warning(arm)}", file=sys.stderr)
    return traj


def _write(path: str, writer: Callable[[Any, str], None], data: Any) -> None:
    """`writer(data, path)`; a failed write is an InputError naming `path`."""
    from zeno_session.errors import InputError

    try:
        writer(data, path)
    except OSError as exc:
        raise InputError(path, f"cannot write: {exc.strerror or exc}") from None


@contextlib.contextmanager
def _recording_stop(live: bool, duration: float | None
                    ) -> Iterator[tuple[threading.Event | None, Callable[..., None] | None]]:
    """For a live camera: (stop Event, progress callback). The first frames from the camera
    print the notice and start the `duration` timer; Ctrl-C sets the stop (frames are kept)."""
    if not live:
        yield None, None
        return
    stop = threading.Event()
    timer = threading.Timer(duration, stop.set) if duration else None
    started = threading.Event()

    def on_frames(done: int, total: int | None) -> None:
        if started.is_set():
            return
        started.set()
        print("recording from the camera: " + (f"{duration:g} s" if duration else
                                               "press Ctrl-C to stop"), file=sys.stderr)
        if timer:
            timer.daemon = True
            timer.start()

    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        yield stop, on_frames
    finally:
        if timer:
            timer.cancel()
        signal.signal(signal.SIGINT, previous)
