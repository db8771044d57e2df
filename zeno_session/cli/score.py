"""`zeno-session score`: DTW scores of a subject vs the robot trajectory (SPEC §5, §10)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from zeno_session.errors import InputError

if TYPE_CHECKING:  # the scorer (numpy) is imported only when a score is run
    from zeno_session.score import Score

#: above this the DTW matrices of a few-second trial get huge (1e9 Hz asked for 38 GiB)
MAX_RATE_HZ = 1000.0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "score", help="DTW scores of a subject vs the robot trajectory (SPEC §5)",
        description="Per-joint thesis DTW of SUBJECT.csv against ROBOT.csv (SPEC §3 angle CSVs), "
                    "the range-weighted score A_w and timing metrics. See docs/scoring.md.")
    p.add_argument("robot", metavar="ROBOT.csv", help="robot (reference) angle trajectory")
    p.add_argument("subject", metavar="SUBJECT.csv", help="subject angle trajectory")
    p.add_argument("--arm", choices=("right", "left"), default="right",
                   help="arm to score (default right)")
    p.add_argument("--joints", default="beta,theta",
                   help="joints of the weighted score: beta,theta (default, thesis §4.2.2), "
                        "all, auto (by the variance of the robot's joint angles), or a list "
                        "such as alpha,theta")
    p.add_argument("--normalize", choices=("robot", "zscore", "none"), default="robot",
                   help="robot (default): both series by the robot's mean/std; zscore: each "
                        "by its own; none: degrees. The default is our choice: the thesis "
                        "normalises before DTW but never says how, and its Table 5.1 values "
                        "(13-280) are neither raw degrees nor reproducible (docs/scoring.md)")
    p.add_argument("--window", type=int, default=None, metavar="N",
                   help="Sakoe-Chiba window half-width in samples (default: none)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="common resampling rate (default 30)")
    p.add_argument("--json", action="store_true", help="print the SPEC §10 JSON document")
    p.add_argument("--preset", choices=("thesis",),
                   help="thesis: every choice the thesis states (beta+theta, its DTW, no "
                        "window), and the ones it leaves open named in the output and in "
                        "params.preset")
    p.set_defaults(func=run)
    return p


def format_table(score: Score) -> str:
    """Human-readable per-joint table, weighted score and timing."""
    lines = [f"{'joint':<13}{'DTW':>10}{'DTW/step':>10}{'range°':>9}{'ampl.':>7}  used"]
    for col, js in score.joints.items():
        dtw = "-" if js.dtw is None else f"{js.dtw:.3f}"
        per = "-" if js.dtw_per_step is None else f"{js.dtw_per_step:.4f}"
        amp = "-" if js.amplitude_ratio is None else f"{js.amplitude_ratio:.2f}"
        lines.append(f"{col:<13}{dtw:>10}{per:>10}{js.range:>9.1f}{amp:>7}  "
                     f"{'yes' if col in score.selected_joints else 'no'}")
    lines.append(f"weighted A_w = {score.weighted:.3f}  over {', '.join(score.selected_joints)}")
    lag, ratio = score.timing.get("lag_s"), score.timing.get("duration_ratio")
    lines.append("onset lag " + ("-" if lag is None else f"{lag:+.3f} s") + ",  duration ratio "
                 + ("-" if ratio is None else f"{ratio:.3f}"))
    p = score.params
    lines.append(f"normalize={p['normalize']} window={p['window']} rate={p['rate_hz']:g} Hz "
                 f"(zeno-session {p['version']})")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from zeno_session.score import parse_joints, score_trial
    from zeno_session.trajectory import read_angles_csv

    try:
        joints = parse_joints(args.arm, args.joints)
    except ValueError as exc:
        raise InputError("--joints", str(exc)) from None
    if args.preset == "thesis":
        from zeno_session.preset import check_stated, thesis_score

        stated = thesis_score().stated
        check_stated("--joints", joints, [f"{args.arm}_beta", f"{args.arm}_theta"],
                     stated["joints"][1])
        check_stated("--window", args.window, None, stated["window"][1])
    if args.window is not None and args.window < 0:
        raise InputError("--window", f"must be >= 0 samples, not {args.window}")
    options = {}
    if args.rate is not None:
        if not 0 < args.rate <= MAX_RATE_HZ:  # also refuses nan and inf
            raise InputError("--rate", f"must be a number of Hz in (0, {MAX_RATE_HZ:g}], "
                                       f"not {args.rate}")
        options["rate_hz"] = args.rate
    robot = read_angles_csv(args.robot)
    subject = read_angles_csv(args.subject)
    score = score_trial(robot, subject, arm=args.arm, joints=args.joints, normalize=args.normalize,
                        window=args.window, robot_name=args.robot, subject_name=args.subject,
                        **options)
    preset = None
    if args.preset == "thesis":
        from zeno_session.preset import thesis_score

        preset = thesis_score(args.normalize, score.params["rate_hz"])
        score.params["preset"] = preset.to_dict()
    if args.json:
        sys.stdout.write(json.dumps(score.to_dict(), allow_nan=False) + "\n")
    else:
        sys.stdout.write(format_table(score) + "\n"
                         + (preset.text() + "\n" if preset is not None else ""))
    return 0
