"""`zeno-session replay`: play a SPEC §3 angle trajectory on the robot and log it (SPEC §7).

Writes the command log (goals as sent) and the feedback log (present positions read back,
empty where not read) as SPEC §3 CSVs, atomically, with a `.meta.json` sidecar holding the
status and timing figures. `--dry-run` only checks limits, speeds and the bus rate.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from zeno_session.cli.options import add_robot_options, robot_spec


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `replay` subcommand and its options."""
    p = sub.add_parser(
        "replay", help="play an angle trajectory on the robot (SPEC §7)",
        description="Play a SPEC §3 angle trajectory on the robot (simulated by default) and "
                    "write the command and feedback logs. Ctrl-C is an emergency stop "
                    "(torque off).")
    p.add_argument("trajectory", metavar="TRAJ.csv", help="angle trajectory (SPEC §3 CSV)")
    add_robot_options(p)
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="command rate override (default: the robot config's [bus] rate_hz, 50 Hz, "
                        "capped to the bus limit)")
    p.add_argument("--dry-run", action="store_true",
                   help="check limits, speeds and the bus rate only; move nothing")
    p.add_argument("--fast", action="store_true",
                   help="simulated robot only: run as fast as possible (same logs)")
    p.add_argument("--stretch", action="store_true",
                   help="slow a too-fast trajectory down to the joints' max speeds instead of "
                        "refusing it")
    p.add_argument("--start-speed", type=float, default=None, metavar="DPS",
                   help="speed cap for the move to the start pose (default 30 deg/s)")
    p.add_argument("--rt-priority", action="store_true",
                   help="stream under real-time scheduling (SCHED_FIFO) if the OS permits: "
                        "steadier timing on a busy computer")
    p.add_argument("-o", "--out", metavar="OUTDIR",
                   help="write OUTDIR/command.csv and OUTDIR/feedback.csv")
    p.add_argument("--command-log", metavar="FILE", help="command log path")
    p.add_argument("--feedback-log", metavar="FILE", help="feedback log path")
    p.set_defaults(func=run)
    return p


def _log_paths(args: argparse.Namespace) -> tuple[Path, Path]:
    traj = Path(args.trajectory)
    if args.out:
        out = Path(args.out)
        cmd, fb = out / "command.csv", out / "feedback.csv"
    else:
        cmd = traj.with_name(traj.stem + ".command.csv")
        fb = traj.with_name(traj.stem + ".feedback.csv")
    cmd = Path(args.command_log) if args.command_log else cmd
    fb = Path(args.feedback_log) if args.feedback_log else fb
    return cmd, fb


def run(args: argparse.Namespace) -> int:
    """Plan or play the trajectory and write the logs; 0 completed, 1 stopped, 2 errors."""
    from zeno_session.atomic import check_outputs
    from zeno_session.capture.readers import meta_path
    from zeno_session.errors import InputError, RobotError
    from zeno_session.robot.factory import open_robot
    from zeno_session.robot.loop import ReplayLogs, play, stop_on_signals
    from zeno_session.robot.plan import plan_playback
    from zeno_session.robot.stream import DEFAULT_START_SPEED_DPS
    from zeno_session.trajectory import read_angles_csv

    spec = robot_spec(args)
    config = spec.load_config()
    traj = read_angles_csv(args.trajectory)
    if args.fast and spec.kind != "sim":
        raise InputError("--fast", "only with --robot sim (a real robot plays in real time)")
    if args.rate is not None and not 0 < args.rate <= 1000:
        raise InputError("--rate", f"must be a rate in Hz above 0 (and at most 1000), "
                                   f"not {args.rate:g}")
    if args.start_speed is not None and not args.start_speed > 0:
        raise InputError("--start-speed", "must be a positive speed in deg/s")
    start_speed = args.start_speed or DEFAULT_START_SPEED_DPS
    baud = args.baud or config.bus.baud
    cmd_path, fb_path = _log_paths(args)
    if not args.dry_run:  # before anything moves: a replay whose logs cannot be kept is refused
        check_outputs([(opt, f) for opt, p in (("--command-log", cmd_path),
                                               ("--feedback-log", fb_path))
                       for f in (p, meta_path(p))],
                      [args.trajectory, meta_path(args.trajectory), config.source])

    if args.dry_run:
        plan = plan_playback(traj, config, rate_hz=args.rate, stretch=args.stretch, baud=baud)
        for w in plan.warnings:
            print(f"warning: {w}")
        if plan.refused:
            raise InputError(args.trajectory, "would be refused: "
                             + "; ".join(p.text for p in plan.problems))
        print(f"ok: {len(plan.times)} frames over {plan.times[-1]:.2f} s at {plan.rate_hz:.1f} Hz "
              f"({', '.join(plan.joints)}); bus limit {plan.bus_limit_hz:.1f} Hz at {baud} bps, "
              f"{plan.reads_per_frame} position read(s) per frame")
        return 0

    # the control loop runs in its own process: if this process is killed it stops the robot
    # and writes the logs itself
    robot = open_robot(spec, config)
    robot.connect()
    for w in robot.warnings:
        print(f"warning: {w}", file=sys.stderr)
    logs = ReplayLogs(cmd_path, fb_path)
    try:
        # Ctrl-C, `kill` from a supervisor, a closed terminal: an emergency stop (one byte
        # to the loop, sent from the handler itself); the replay then ends `stopped`
        with stop_on_signals() as signals:
            result = play(robot, traj, config, rate_hz=args.rate, realtime=not args.fast,
                          stretch=args.stretch, start_speed_dps=start_speed,
                          rt_priority=args.rt_priority, logs=logs)
    finally:
        robot.close()
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if result.status == "refused":
        raise InputError(args.trajectory, f"refused: {result.message}")
    if result.status == "fault":
        raise RobotError(f"{result.message} (logs so far: {cmd_path}, {fb_path})")
    if signals and result.status == "stopped":
        import signal as _signal

        result.message += f" ({_signal.Signals(signals[0]).name})"
    t = result.timing
    print(f"{result.status}: {result.message}")
    if not args.fast:
        print(f"timing: period error median {t.median_period_error_ms:.2f} ms, "
              f"p99 {t.p99_period_error_ms:.2f} ms; {t.reads_ok} reads ok, "
              f"{t.reads_failed} failed; CPU {100 * t.cpu_fraction:.1f} % of a core")
    print(f"wrote {cmd_path} and {fb_path}")
    return 0 if result.status == "completed" else 1
