"""`zeno-session replay`: play an angle trajectory on the robot (SPEC §7)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("replay", help="play an angle trajectory on the robot (SPEC §7) [not built yet]", description="play an angle trajectory on the robot (SPEC §7)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 4")
