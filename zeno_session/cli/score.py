"""`zeno-session score`: DTW scores of a subject vs the robot trajectory (SPEC §5)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("score", help="DTW scores of a subject vs the robot trajectory (SPEC §5) [not built yet]", description="DTW scores of a subject vs the robot trajectory (SPEC §5)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 2")
