"""`zeno-session run`: the whole session chain headless, writing a session folder (SPEC §8)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("run", help="the whole session chain headless, writing a session folder (SPEC §8) [not built yet]", description="the whole session chain headless, writing a session folder (SPEC §8)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 5")
