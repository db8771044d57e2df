"""`zeno-session app`: the operator app with the robot chosen on the command line (SPEC §10).

`zeno-session` alone opens the app on its embedded defaults (the simulated robot);
`zeno-session app --robot serial --port /dev/ttyUSB0 --baud 1000000 --config zeno.toml` opens
the same app with those choices already on the setup screen. The options are checked before
the screen opens (one line, exit 2 on a bad one).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `app` subcommand and its options."""
    p = sub.add_parser(
        "app", help="the operator app, with the robot pre-selected (SPEC §11)",
        description="Open the operator app with the robot choices pre-selected on its setup "
                    "screen (the bare `zeno-session` opens it on the simulated robot).")
    p.add_argument("--robot", choices=("sim", "serial"), default=None,
                   help="simulated robot or the real one on a serial port (default: sim, or "
                        "serial when --port is given)")
    p.add_argument("--port", help="serial port: a device, a /dev/serial/by-id/... link, a pty")
    p.add_argument("--baud", type=int, help="bus baud rate (default: the robot config's)")
    p.add_argument("--config", metavar="TOML",
                   help="robot config (default: $ZENO_ASSETS/zeno.toml, else the checkout's "
                        "assets/zeno.toml)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Check the options, then run the app until the operator leaves it."""
    from zeno_session.errors import InputError
    from zeno_session.robot.config import baud_problem, load_robot_config

    robot = args.robot or ("serial" if args.port else "sim")
    if args.port and robot != "serial":
        raise InputError("--port", "only with --robot serial (the simulated robot has no port)")
    if args.baud is not None and baud_problem(args.baud):
        raise InputError("--baud", str(baud_problem(args.baud)))
    config = load_robot_config(args.config)  # a bad config is one line now, not in the UI
    port = args.port or (config.bus.port if robot == "serial" else None)
    if robot == "serial" and args.port and not Path(args.port).exists():
        raise InputError(args.port, "no such serial port (is the adapter plugged in?)")
    from zeno_session.tui.app import AppConfig, run_app

    return run_app(AppConfig(robot=robot, port=port, baud=args.baud,
                             robot_config=Path(args.config) if args.config else None))
