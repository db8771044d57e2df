"""`zeno-session rollout`: roll a DMP model out to an angle CSV (SPEC §4)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("rollout", help="roll a DMP model out to an angle CSV (SPEC §4) [not built yet]", description="roll a DMP model out to an angle CSV (SPEC §4)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 2")
