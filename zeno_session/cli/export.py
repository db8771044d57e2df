"""`zeno-session export`: rebuild session.xlsx (and scores.csv) from a session folder (SPEC §8)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from zeno_session.errors import InputError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("export", help="rebuild session.xlsx from a session folder (SPEC §8)",
                       description="Rebuild the workbook (Trials, Summary with the weighted "
                                   "score chart, Session, Events and one sheet per trial with "
                                   "a robot-vs-subject chart per joint) from what is on disk "
                                   "in a session folder.")
    p.add_argument("session_dir", metavar="SESSION_DIR", help="a session folder")
    p.add_argument("-o", "--output", metavar="FILE.xlsx",
                   help="workbook to write (default SESSION_DIR/session.xlsx)")
    p.add_argument("--scores-csv", action="store_true",
                   help="also rebuild SESSION_DIR/scores.csv")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.atomic import check_outputs, output_set
    from zeno_session.session import store
    from zeno_session.session.export import export_xlsx, write_scores_csv

    folder = Path(args.session_dir)
    store.read_session_info(folder)  # a folder export can read, before any output is checked
    out = Path(args.output) if args.output else folder / "session.xlsx"
    if out.is_dir():
        raise InputError(out, "is a folder; give a file name ending in .xlsx")
    if out.suffix.lower() != ".xlsx":
        raise InputError(out, "the workbook name must end in .xlsx")
    scores = folder / "scores.csv"
    check_outputs([("-o", out), ("--scores-csv", scores if args.scores_csv else None)],
                  folders=[folder],
                  derived=[folder / "session.xlsx", *([scores] if args.scores_csv else [])])
    problems: list[str] = []
    with output_set():  # scores.csv and the workbook land together, or neither changes
        if args.scores_csv:
            write_scores_csv(folder)
        out = export_xlsx(folder, out, problems=problems)
    for text in problems:
        print(f"warning: {folder}: {text}", file=sys.stderr)
    print(out)
    return 0
