"""Reports a person reads (SPEC §13): the session's PDF for the clinician's file.

`read_session` turns a session folder into typed records (`model`); `write_report` draws
them with matplotlib (imported only here, Agg backend) and writes the PDF atomically. The
workbook's native charts are built by `zeno_session.session.export`; both share the
colours of `style`.
"""

from __future__ import annotations

import os
from pathlib import Path

from zeno_session.errors import InputError
from zeno_session.report.model import SessionReport, TrialReport, problems_of, read_session

__all__ = ["SessionReport", "TrialReport", "problems_of", "read_session", "write_report"]


def write_report(session_dir: str | os.PathLike[str], path: str | os.PathLike[str] | None = None,
                 *, paper: str = "a4", problems: list[str] | None = None) -> Path:
    """Write the session's PDF (default `<session>/report.pdf`) atomically; returns its path.

    Files inside the folder that cannot be read are left out of the report and described
    in `problems` (when a list is given). `paper` is "a4" or "letter".
    """
    from zeno_session.atomic import atomic_write_bytes, check_writable
    from zeno_session.report.pdf import PAPER, pdf_bytes

    folder = Path(session_dir)
    if paper not in PAPER:
        raise InputError("paper", f"must be one of {', '.join(PAPER)}, not {paper!r}")
    report = read_session(folder)
    out = Path(path) if path is not None else folder / "report.pdf"
    if out.suffix.lower() != ".pdf":
        raise InputError(out, "the report's name must end in .pdf")
    check_writable(out)
    data = pdf_bytes(report, paper)
    try:
        atomic_write_bytes(out, data)
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror or exc}") from None
    if problems is not None:
        problems.extend(problems_of(report))
    return out
