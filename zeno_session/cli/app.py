"""`zeno-session app`: the operator app with the robot chosen on the command line (SPEC §10).

`zeno-session` alone opens the app on its embedded defaults (the simulated robot);
`zeno-session app --robot serial --port /dev/ttyUSB0 --baud 1000000 --config zeno.toml` opens
the same app with those choices already on the setup screen. The options are checked before
the screen opens (one line, exit 2 on a bad one).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from zeno_session.cli.options import add_robot_options, robot_spec


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `app` subcommand and its options."""
    p = sub.add_parser(
        "app", help="the operator app, with the robot pre-selected (SPEC §11)",
        description="Open the operator app with the robot choices pre-selected on its setup "
                    "screen (the bare `zeno-session` opens it on the simulated robot).")
    add_robot_options(p, default_kind=None,
                      robot_help="simulated robot or the real one on a serial port (default: "
                                 "sim, or serial when --port is given)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Check the options, then run the app until the operator leaves it."""
    from zeno_session.errors import InputError

    spec = robot_spec(args)
    if args.port and spec.kind != "serial":
        raise InputError("--port", "only with --robot serial (the simulated robot has no port)")
    config = spec.load_config()  # a bad config is one line now, not in the UI
    port = spec.port or (config.bus.port if spec.kind == "serial" else None)
    if spec.kind == "serial" and spec.port and not Path(spec.port).exists():
        raise InputError(spec.port, "no such serial port (is the adapter plugged in?)")
    from zeno_session.tui.app import AppConfig, run_app

    return run_app(AppConfig(robot=spec.kind, port=port, baud=spec.baud,
                             robot_config=spec.config))
