"""`zeno-session report`: the session's PDF for the clinician's file (SPEC §13)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from zeno_session.errors import InputError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="write a session's PDF report (SPEC §13)",
                       description="Write a PDF of a session folder: a summary page (subject "
                                   "code, dates, gestures, loads, the weighted score per trial, "
                                   "the proposals and decisions), then one page per trial. "
                                   "No names or paths appear in it beyond the subject code.")
    p.add_argument("session_dir", metavar="SESSION_DIR", help="a session folder")
    p.add_argument("-o", "--output", metavar="REPORT.pdf",
                   help="PDF to write (default SESSION_DIR/report.pdf)")
    p.add_argument("--paper", choices=("a4", "letter"), default="a4",
                   help="page size (default a4)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.atomic import check_outputs
    from zeno_session.report import write_report

    folder = Path(args.session_dir)
    if args.output and Path(args.output).is_dir():
        raise InputError(args.output, "is a folder; give a file name ending in .pdf")
    if folder.is_dir():  # no output onto a file of the session (a link named .pdf, say)
        default = folder / "report.pdf"
        check_outputs([("-o", args.output or default)], folders=[folder], derived=[default])
    problems: list[str] = []
    out = write_report(folder, args.output, paper=args.paper, problems=problems)
    for text in problems:
        print(f"warning: {folder}: {text}", file=sys.stderr)
    print(out)
    return 0
