"""`zeno-session angles`: SOURCE -> arm joint angle CSV (SPEC §2-3)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("angles", help="SOURCE -> arm joint angle CSV (SPEC §2-3) [not built yet]", description="SOURCE -> arm joint angle CSV (SPEC §2-3)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 3")
