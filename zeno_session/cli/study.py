"""`zeno-session study`: the thesis validation study over sessions (SPEC §9)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("study", help="the thesis validation study over sessions (SPEC §9) [not built yet]", description="the thesis validation study over sessions (SPEC §9)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.cli.main import NotBuiltError

    raise NotBuiltError("see issue 7")
