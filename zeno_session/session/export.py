"""scores.csv and session.xlsx, rebuilt from what is on disk in a session folder (SPEC §8).

scores.csv has one row per scored subject take; its leading columns are fixed (the study
reads them): `summary.SCORE_COLUMNS`, i.e. the thesis Table 5.1 set (Type of Motion, Human Weight,
Weight Lifted, Speed, Theta, Gamma, Beta, Alpha) framed by session/subject/trial/take/used
and followed by the weighted score and timing; more columns follow. session.xlsx holds a
"Trials" sheet (the same rows), a "Summary" sheet (the weighted score per trial, as a
table and a chart), a "Session" sheet (session.json), an "Events" sheet and one sheet per
trial with the robot command, the robot's measured positions (feedback.csv, what a score
compares with when it is there) and the subject's angles (takes in use) and a
robot-vs-subject chart per joint (`charts`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zeno_session.atomic import atomic_write_bytes, atomic_write_text
from zeno_session.errors import InputError
from zeno_session.session import store
from zeno_session.session.records import ScoreFile, TrialSetup, typed_take
from zeno_session.session.summary import (  # the scores.csv contract
    COLUMNS,
    score_row,
    setup_summary,
)
from zeno_session.trajectory import read_angles_csv

Progress = Callable[[float, float], None]


@dataclass(frozen=True)
class Problem:
    """Something in a session folder that could not be exported: the trial (None for the
    session's own files), the file relative to the folder (never an absolute path: the
    workbook travels) and what is wrong and what was left out."""

    trial: int | None
    file: str
    message: str

    def text(self) -> str:
        """One line: `trial 2, trial_002/subject/take_01/angles.csv: missing; left out`."""
        return f"{'' if self.trial is None else f'trial {self.trial}, '}{self.file}: {self.message}"


@dataclass
class _Found:
    """Problems met while reading one session folder, named relative to it."""

    folder: Path
    items: list[Problem] = field(default_factory=list)

    def add(self, trial: int | None, path: Path, message: str) -> None:
        try:
            name = path.relative_to(self.folder).as_posix()
        except ValueError:
            name = path.name
        self.items.append(Problem(trial, name, message))

    def error(self, trial: int | None, exc: InputError, what: str) -> None:
        """An InputError from a reader: its file and message (without the path) and `what`
        happened because of it."""
        self.add(trial, Path(exc.source), f"{exc.message}; {what}")


@dataclass
class _Trial:
    """One trial's trial.json and complete takes of every step, read once (typed as used)."""

    number: int
    folder: Path
    setup: TrialSetup
    takes: dict[str, dict[int, store.TakeRecord]]

    def take(self, step: str, number: Any) -> Any:
        """The typed take `number` of `step`, None if there is none."""
        return typed_take(self.takes[step].get(number))

    def used(self, step: str) -> Any:
        number = self.setup.used_take(step)
        return self.take(step, number) if number is not None else None


def _read_folder(folder: Path, found: _Found) -> tuple[dict[str, Any], list[_Trial]]:
    """session.json (refused when damaged or of a newer format) and every readable trial;
    a trial folder without a readable trial.json, a damaged take.json and an interrupted
    take are described in `found`."""
    info = store.read_session_info(folder)
    trials = []
    for n, tdir in store.trial_dirs(folder, all_numbered=True):
        tfile = tdir / store.TRIAL_FILE
        if not tfile.is_file():
            found.add(n, tfile, "missing (gesture, hand and load unknown); the trial is left "
                                "out, its takes stay in the folder")
            continue
        try:
            setup = TrialSetup.from_record(store.read_json(tfile))
        except InputError as exc:
            found.error(n, exc, "the trial is left out, its takes stay in the folder")
            continue
        if not setup.well_formed():
            found.add(n, tfile, "a field holds a value of the wrong kind (not written by this "
                                "program); the trial is left out, its takes stay in the folder")
            continue
        takes: dict[str, dict[int, store.TakeRecord]] = {}
        for step in store.STEPS:
            damaged: list[InputError] = []
            takes[step] = {t.number: t for t in store.list_takes(tdir, step, damaged)}
            for exc in damaged:
                found.error(n, exc, "the take is left out")
            for p in store.incomplete_takes(tdir, step):
                found.add(n, p, f"incomplete take (no {store.TAKE_FILE}: the step was "
                                "interrupted); left out")
        trials.append(_Trial(n, tdir, setup, takes))
    return info, trials


def _fmt(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else float(f"{v:.6g}")
    return v


def score_rows(session_dir: str | os.PathLike[str], *,
               problems: list[str] | None = None) -> list[dict[str, Any]]:
    """One row per scored subject take (its latest score), trials and takes in order.

    What cannot be read (a score.json, a trial.json) gives no row; it is described in
    `problems` (when a list is given) so the caller can say so instead of losing it silently.
    """
    folder = Path(session_dir)
    found = _Found(folder)
    info, trials = _read_folder(folder, found)
    rows = _rows(folder, info, trials, found)
    if problems is not None:
        problems.extend(p.text() for p in found.items)
    return rows


def _rows(folder: Path, info: dict[str, Any], trials: list[_Trial],
          found: _Found) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for td in trials:
        try:
            rows.extend(_trial_rows(folder, info, td, found))
        except (AttributeError, KeyError, TypeError, ValueError):
            found.add(td.number, td.folder / store.TRIAL_FILE,
                      "a field of it (or of a take.json) holds a value of the wrong kind (not "
                      "written by this program); no rows for this trial")
    return rows


def _trial_rows(folder: Path, info: dict[str, Any], td: _Trial,
                found: _Found) -> list[dict[str, Any]]:
    """The score rows of one trial (see `score_rows`)."""
    rows: list[dict[str, Any]] = []
    n = td.number
    summary = setup_summary(n, td.setup)
    session = {"session": info.get("session_id", folder.name),
               "subject": info.get("subject_code", ""), "app_version": info.get("app_version")}
    latest: dict[int, Any] = {}
    for sc in map(typed_take, td.takes["score"].values()):
        latest[sc.number_of("subject")] = sc  # later takes win
    for sn in sorted(latest):
        sc = latest[sn]
        try:
            doc = ScoreFile.read(sc.score_file)
            robot = td.take("robot", sc.number_of("robot"))
            dmp = td.take("dmp", robot.dmp_take) if robot else None
            trainer = td.take("trainer", dmp.trainer_take) if dmp else None
            rows.append(score_row(session, summary, sc, doc,
                                  used=td.setup.used_take("subject") == sn, robot=robot,
                                  dmp=dmp, trainer=trainer,
                                  subject=td.take("subject", sn)))
        except InputError as exc:
            found.error(n, exc, f"no row for subject take {sn}")
        except (AttributeError, KeyError, TypeError, ValueError):
            found.add(n, sc.score_file, "not a score this program wrote (a field holds "
                      f"a value of the wrong kind); no row for subject take {sn}")
    return rows


def format_scores_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def write_scores_csv(session_dir: str | os.PathLike[str]) -> Path:
    """Rebuild `<session>/scores.csv` atomically (no fsync: it is derived, `export` rebuilds it)."""
    folder = Path(session_dir)
    path = folder / store.SCORES_FILE
    # derived from the folder (rebuilt by `export`), so atomic but not fsync'ed
    atomic_write_text(path, format_scores_csv(score_rows(folder)), fsync=False)
    return path


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.extend(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, list):
        out.append((prefix, json.dumps(d)))
    else:
        out.append((prefix, d))
    return out


def export_xlsx(session_dir: str | os.PathLike[str], path: str | os.PathLike[str] | None = None,
                *, progress: Progress | None = None,
                cancel: threading.Event | None = None,
                problems: list[str] | None = None) -> Path:
    """Write the session workbook (default `<session>/session.xlsx`) atomically.

    Damaged or missing files inside the folder do not stop the export: what they would have
    given is left out, and each is described (trial, file relative to the folder, what was
    left out) on a "Problems" sheet and appended to `problems` (when a list is given).
    A session.json that cannot be read, or of a newer format, is refused (InputError).
    """
    from openpyxl import Workbook

    folder = Path(session_dir)
    out = Path(path) if path is not None else folder / store.WORKBOOK_FILE
    if out.suffix.lower() != ".xlsx":
        raise InputError(out, "the workbook name must end in .xlsx")
    found = _Found(folder)
    info, trials = _read_folder(folder, found)
    rows = _rows(folder, info, trials, found)
    # read every trial's data before the (streaming, write-only) workbook is opened
    sheets = []
    for i, tr in enumerate(trials):
        if cancel is not None and cancel.is_set():
            raise InputError(out, "export cancelled; nothing written")
        sheets.append(_trial_data(tr, found))
        if progress:
            progress(i + 1, len(trials))
    event_problems: list[str] = []
    events = store.read_events(folder, event_problems)
    for text in event_problems:
        found.add(None, folder / store.EVENTS_FILE, text)
    from zeno_session.session.charts import add_score_chart, score_block

    wb = Workbook(write_only=True)
    ws = wb.create_sheet("Trials")
    ws.append(list(COLUMNS))
    for r in rows:
        ws.append([_fmt(r.get(c)) for c in COLUMNS])
    # second, so a reader of the first sheet (the study) still finds the Trials table
    ws = wb.create_sheet("Summary")
    block = score_block(rows)
    for r in block:
        ws.append(r)
    add_score_chart(ws, block, 1, (info.get("score") or {}).get("normalize"))
    ws = wb.create_sheet("Session")
    ws.append(["key", "value"])
    for k, v in _flatten(info):
        ws.append([k, _fmt(v) if not isinstance(v, bool) else str(v)])
    ws = wb.create_sheet("Events")
    ws.append(["time", "action", "trial", "details"])
    for ev in events:
        rest = {k: v for k, v in ev.items() if k not in ("time", "action", "trial")}
        ws.append([_fmt(_cell(ev.get("time"))), _fmt(_cell(ev.get("action"))),
                   _fmt(_cell(ev.get("trial"))), json.dumps(rest, ensure_ascii=False)[:32000]])
    for data in sheets:
        _trial_sheet(wb, *data)
    if found.items:
        ws = wb.create_sheet("Problems")
        ws.append(["trial", "file", "problem"])
        for p in found.items:
            ws.append([p.trial, p.file, p.message])
    buf = io.BytesIO()
    wb.save(buf)
    try:
        atomic_write_bytes(out, buf.getvalue(), fsync=out.parent.resolve() != folder.resolve())
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror or exc}") from None
    if problems is not None:
        problems.extend(p.text() for p in found.items)
    return out


def _cell(v: Any) -> Any:
    """An event field as a cell: numbers and text as they are, anything else as JSON."""
    if v is None or (isinstance(v, (str, int, float)) and not isinstance(v, bool)):
        return v
    return json.dumps(v, ensure_ascii=False)


def _trial_data(tr: _Trial, found: _Found) -> tuple[int, TrialSetup, list]:
    """A trial's set-up and its (label, trajectory) blocks: the robot take's command and
    measured positions (feedback.csv, when the replay logged one) and the subject's angles,
    takes in use; a missing or unreadable file is left out and noted."""
    setup, n = tr.setup, tr.number
    blocks = []
    for step, label in (("robot", "robot"), ("subject", "subject")):
        number = (setup.used or {}).get(step)
        if number is None:
            continue  # the step was not done yet: nothing is missing
        take = tr.used(step)
        if take is None:
            found.add(n, store.take_dir(tr.folder, step, number) if isinstance(number, int)
                      else tr.folder / store.TRIAL_FILE,
                      f"the {label} take in use ({number!r}) is not a complete take; left out "
                      "of the trial's sheet")
            continue
        if step == "robot":  # the command, and what the servos reported when there is a log
            files = [(label, take.command_file, True),
                     ("robot measured", take.feedback_file, False)]
        else:
            files = [(label, take.angles_file, True)]
        for name, path, needed in files:
            if not path.is_file():
                if needed:
                    found.add(n, path, "missing; left out of the trial's sheet")
                continue
            try:
                traj = read_angles_csv(path)
            except InputError as exc:
                found.error(n, exc, "left out of the trial's sheet")
                continue
            if step == "subject" and setup.hand in traj.arms:
                traj = traj.arm(setup.hand)
            blocks.append((name, traj))
    return n, setup, blocks


def _trial_sheet(wb: Any, n: int, setup: TrialSetup, blocks: list) -> None:
    """Robot command, robot measured and subject angles (takes in use) side by side."""
    used = setup.used or {}
    ws = wb.create_sheet(f"Trial {n:03d}")
    ws.append([f"trial {n}", setup.gesture, setup.hand, f"load {setup.weight_lb} lb",
               f"robot take {used.get('robot')}", f"subject take {used.get('subject')}"])
    header: list[Any] = []
    for label, traj in blocks:
        header += [f"{label} time_s", *(f"{label} {c}" for c in traj.columns), None]
    ws.append(header)
    n_rows = max((len(t) for _, t in blocks), default=0)
    for i in range(n_rows):
        row: list[Any] = []
        for _label, traj in blocks:
            if i < len(traj):
                row += [float(traj.time_s[i]), *(_fmt(float(x)) for x in traj.values[i]), None]
            else:
                row += [None] * (len(traj.columns) + 2)
        ws.append(row)
    from zeno_session.session.charts import add_trial_charts

    add_trial_charts(ws, str(setup.hand if setup.has("hand") else "right"), blocks)
