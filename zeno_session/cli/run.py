"""`zeno-session run`: the whole session chain headless, writing a session folder (SPEC §8).

One trial per `--subject` (in order): trainer demonstration (a recording, or a library
gesture) → DMP → robot rollout and replay (simulated by default) → subject → score. With
`--adapt`, each trial's proposal is accepted automatically (logged as such) and becomes the
next trial's parameters. Every input is checked before the folder is made; a failure later
leaves the completed trials in the folder (nothing lost) and exits 2 naming the problem.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

from zeno_session.cli.options import add_robot_options, robot_spec
from zeno_session.errors import InputError, RobotError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "run", help="the whole session chain headless, writing a session folder (SPEC §8)",
        description="Run trainer capture → DMP → robot replay → subject capture → score for "
                    "each --subject, writing a complete session folder.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--trainer", metavar="SRC",
                     help="trainer demonstration: a skeleton recording or a video")
    src.add_argument("--gesture-name", metavar="NAME",
                     help="use a library gesture (user library, then the bundled one)")
    p.add_argument("--gesture-version", type=int, metavar="N",
                   help="library gesture version (default: newest)")
    p.add_argument("--subject", metavar="SRC", action="append", required=True,
                   help="subject imitation recording or video; repeat for several trials")
    p.add_argument("--gesture", metavar="NAME",
                   help="gesture name for the trials (default: --gesture-name or the trainer "
                        "file's name)")
    p.add_argument("--hand", choices=("right", "left"), default="right",
                   help="the arm that performs the gesture (default right)")
    p.add_argument("--trainer-arm", choices=("right", "left"),
                   help="the trainer's arm to learn from (default: --hand, or the library "
                        "gesture's hand)")
    p.add_argument("--weight-lb", type=float, default=0.0, help="load lifted, lb (default 0)")
    p.add_argument("--body-weight-lb", type=float, default=None,
                   help="the subject's body weight, lb (optional)")
    p.add_argument("--subject-id", default="S01",
                   help="pseudonym code, e.g. S01 (letters, digits, - or _; at least one "
                        "digit; default S01)")
    p.add_argument("--operator", default="", help="operator label (free text, one line)")
    add_robot_options(p, config_aliases=("--robot-config",))
    p.add_argument("--fast", action="store_true",
                   help="simulated replay on a virtual clock (no real-time wait)")
    p.add_argument("--adapt", action="store_true",
                   help="apply each trial's adaptation proposal to the next trial")
    p.add_argument("--no-stretch", action="store_true",
                   help="refuse a rollout that is too fast for the robot instead of slowing it")
    p.add_argument("--format", default="auto",
                   help="recording format (default auto: detected from the content)")
    p.add_argument("--rate", type=float, default=30.0, help="resample rate Hz (default 30)")
    p.add_argument("--smooth", default="none",
                   help="smoothing: none (default), savgol or one-euro")
    p.add_argument("--joints", default="beta,theta",
                   help="joints of the weighted score: beta,theta (default, thesis §4.2.2), "
                        "all, auto (by the robot's variance) or a list such as alpha,theta")
    p.add_argument("--normalize", choices=("robot", "zscore", "none"), default=None,
                   help="score normalisation (default: the scorer's, robot)")
    p.add_argument("--root", metavar="DIR",
                   help="make the session folder inside DIR (named <time>_<subject-id>)")
    p.add_argument("--out", metavar="DIR",
                   help="the session folder to write (must not exist or be empty)")
    p.add_argument("--quiet", action="store_true", help="print only the session folder")
    p.add_argument("--preset", choices=("thesis",),
                   help="thesis: the DMP of Table 3.1 and the thesis' scoring (beta+theta, its "
                        "DTW, no window); what it leaves open is printed and logged")
    p.set_defaults(func=run)
    return p


def _default_gesture(args: argparse.Namespace) -> str:
    if args.gesture:
        return args.gesture
    if args.gesture_name:
        return args.gesture_name
    stem = Path(args.trainer).stem.lower()
    return re.sub(r"[^a-z0-9_-]+", "_", stem).strip("_")[:48] or "gesture"


def _check_sources(args: argparse.Namespace) -> None:
    """Fail before any folder is made when a recording is missing or unreadable."""
    from zeno_session.capture import FORMATS, detect_format
    from zeno_session.capture.preprocess import SMOOTHERS

    if args.format != "auto" and args.format not in FORMATS:
        raise InputError("--format", f"unknown format {args.format!r}; one of auto, "
                                     f"{', '.join(FORMATS)}")
    if args.smooth not in SMOOTHERS:
        raise InputError("--smooth", f"one of {', '.join(SMOOTHERS)}, not {args.smooth!r}")

    paths = ([args.trainer] if args.trainer else []) + list(args.subject)
    for s in paths:
        p = Path(s)
        if not p.exists():
            raise InputError(p, "no such file")
        if args.format == "auto":
            detect_format(p)


def _check_options(args: argparse.Namespace) -> None:
    """Refuse bad option values before any folder is made (same rules as the engine)."""
    from zeno_session.score import parse_joints
    from zeno_session.session.codes import validate_gesture, validate_weight_lb

    validate_gesture(_default_gesture(args), source="--gesture")
    validate_weight_lb("--weight-lb", args.weight_lb)
    if args.body_weight_lb is not None:
        validate_weight_lb("--body-weight-lb", args.body_weight_lb, body=True)
    try:
        joints = parse_joints(args.hand, args.joints)
    except ValueError as exc:
        raise InputError("--joints", str(exc)) from None
    if args.preset == "thesis":
        from zeno_session.preset import check_stated, thesis_score

        check_stated("--joints", joints, [f"{args.hand}_beta", f"{args.hand}_theta"],
                     thesis_score().stated["joints"][1])


def _discard_if_empty(session: Any, created: bool) -> bool:
    """Remove a session folder in which no step completed (nothing to keep); True if so."""
    import shutil

    from zeno_session.session import store

    if any(t.used_take(step) for t in session.trials for step in store.STEPS):
        return False
    folder = session.folder
    if created:
        shutil.rmtree(folder, ignore_errors=True)
    else:
        for child in folder.iterdir():
            if child.is_dir():
                shutil.rmtree(child)
            else:
                child.unlink()
    return True


def _options_without_paths(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed options as logged in the folder, paths reduced to their last part (a path
    can carry a person's name; the recordings are identified by name and SHA-256)."""
    def name(v: Any) -> Any:
        if isinstance(v, list):
            return [name(x) for x in v]
        return Path(v).name if isinstance(v, str) and ("/" in v or "\\" in v) else v

    return {k: name(v) for k, v in sorted(vars(args).items()) if not callable(v)}


def _stop_on_fault(session: Any, trial: Any, take: int, fault: dict[str, Any]) -> None:
    """A faulted replay ends the run (SPEC §7): the folder is made complete (scores.csv and
    session.xlsx written from what is on disk) and the fault is raised as the one error line
    `error: <port or robot>: trial N robot take K: <fault>`; the trial is not scored."""
    from zeno_session.session.store import port_path

    session.log("headless_run_fault", trial=trial.number, take=take, fault=fault)
    session.write_scores_csv()
    session.export_xlsx()
    # the folder names the port by its device name; the terminal is told the device's path
    raise InputError(port_path(str(fault["robot"])),
                     f"trial {trial.number} robot take {take}: {fault['message']}")


def _names_only(text: str, args: argparse.Namespace) -> str:
    """`text` with every path this run was given reduced to its name (the event is kept in
    the session folder, SPEC §8; a recording's folder may be named after the patient)."""
    from zeno_session.session.store import names_only

    given = [args.trainer, *args.subject, args.config, args.port, args.out, args.root]
    return names_only(text, tuple(p for p in given if p))


def _say(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    from zeno_session.capture import CaptureSettings
    from zeno_session.score import ScoreParams
    from zeno_session.session import Session, validate_subject_code
    from zeno_session.session.codes import validate_operator
    from zeno_session.session.summary import trial_summary

    spec = robot_spec(args)
    validate_subject_code(args.subject_id, source="--subject-id")
    validate_operator(args.operator, source="--operator")
    if args.out and args.root:
        raise InputError("--out", "give --out or --root, not both")
    if not args.rate > 0:
        raise InputError("--rate", f"must be positive, not {args.rate}")
    joints: str | tuple[str, ...] = args.joints
    if args.joints not in ("all", "auto"):
        joints = tuple(j.strip() for j in args.joints.split(",") if j.strip())
    _check_options(args)
    _check_sources(args)
    if args.gesture_name:
        from zeno_session.session.library import find_gesture

        find_gesture(args.gesture_name, version=args.gesture_version)
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(out, "exists and is not an empty folder (a session is never "
                              "written over another)")
    created = out is None or not out.exists()
    capture = CaptureSettings(format=args.format, rate_hz=args.rate, smooth=args.smooth)
    score = ScoreParams(joints=joints, normalize=args.normalize)
    session = Session.create(args.root, args.subject_id, operator=args.operator,
                             robot=spec.kind, port=spec.port, baud=spec.baud,
                             robot_config=spec.config, capture=capture, score=score,
                             folder=out)
    if args.preset == "thesis":
        from zeno_session.preset import thesis_run
        from zeno_session.score import DEFAULTS

        preset = thesis_run(args.normalize or "robot", DEFAULTS["rate_hz"], args.adapt)
        session.log("preset", **preset.to_dict())
        _say(args, preset.text())
    session.log("headless_run", options=_options_without_paths(args), adapt=args.adapt,
                fast=args.fast)
    _say(args, f"session {session.folder}")
    gesture = _default_gesture(args)
    first = None
    try:
        for i, subject in enumerate(args.subject, start=1):
            trial = session.new_trial(gesture, args.hand, args.weight_lb, args.body_weight_lb)
            if first is None:
                if args.gesture_name:
                    trial.capture_trainer(gesture_name=args.gesture_name,
                                          version=args.gesture_version, arm=args.trainer_arm)
                else:
                    trial.capture_trainer(args.trainer, arm=args.trainer_arm)
                    trial.fit()
                first = trial
            else:
                trial.reuse_trainer(first)
            trial.rollout(time_stretch=not args.no_stretch)
            played = trial.replay(realtime=not args.fast)
            for w in trial.robot_take().warning_list:
                print(f"warning: trial {i}: {w}", file=sys.stderr, flush=True)
            if (fault := trial.robot_fault()) is not None:
                _stop_on_fault(session, trial, played.number, fault)
            trial.capture_subject(subject)
            trial.score()
            sc = trial.score_result()
            ran = trial_summary(trial, sc).params
            tau, amp = ran.tau, ran.amplitude
            per = " ".join(f"{c.split('_', 1)[1]}={j.dtw:.1f}" for c, j in sc.joints.items()
                           if j.dtw is not None)
            _say(args, f"trial {i}: {Path(subject).name}: weighted {sc.weighted:.2f} "
                       f"({per}) vs the robot's {sc.params.get('robot_series', 'command')}; "
                       f"tau {tau:.2f}, amplitude {amp:.2f}; lag "
                       f"{sc.timing.get('lag_s', float('nan')):.2f} s, duration ratio "
                       f"{sc.timing.get('duration_ratio', float('nan')):.2f}")
            if args.adapt and i < len(args.subject):
                proposal = trial.propose()
                if proposal.status == "refused":
                    session.decide(proposal, "reject", note="auto (--adapt): refused proposal")
                    _say(args, f"  proposal refused, parameters kept: {proposal.reason}")
                else:
                    session.decide(proposal, "accept", note="auto (--adapt)")
                    goal = "".join(f", {c.split('_', 1)[1]} goal {v:.1f}°"
                                   for c, v in sorted(proposal.params.goal.items()))
                    goal += "".join(f", {c.split('_', 1)[1]} range ×{v:.2f}"
                                    for c, v in sorted(proposal.params.range_scale.items()))
                    _say(args, f"  next: tau {proposal.params.tau:.2f}, amplitude "
                               f"{proposal.params.amplitude:.2f}{goal} ({proposal.phase}, "
                               f"{proposal.status}): {proposal.reason}")
    except InputError as exc:
        if _discard_if_empty(session, created):
            raise
        session.log("headless_run_failed", error=_names_only(str(exc), args))
        raise InputError(exc.source, f"{exc.message} (completed steps are kept in "
                                     f"{session.folder})") from None
    except RobotError as exc:
        if _discard_if_empty(session, created):
            raise
        session.log("headless_run_failed", error=_names_only(f"robot: {exc}", args))
        raise RobotError(f"{exc} (completed steps are kept in {session.folder})") from None
    path = session.export_xlsx()
    session.log("headless_run_finished", trials=len(args.subject))
    _say(args, f"wrote {session.folder / 'scores.csv'} and {path}")
    if args.quiet:
        print(session.folder)
    return 0
