"""Study inputs: session folders (their `scores.csv`) and long tables, read into observations.

A study reads any mix of
- a session folder (`session.json` + `scores.csv`, one row per take; only `used` = 1 rows),
- a folder of session folders (a `sessions/` root, scanned one level down),
- a long table CSV/XLSX with columns `subject,gesture,hand,weight_lb,joint,dtw`,
- a bare `scores.csv`/`.xlsx` in the session layout (recognised by its header).
Every cell that cannot be used becomes a `Problem` naming the file, row(s) and column;
reading goes on with the rest. Only a path that does not exist, or a folder with no
session in it, stops the study (InputError).
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zeno_session.errors import InputError
from zeno_session.study.robot import RobotMotion, robot_motion

#: joint labels of the study (the weighted score counts as a joint)
JOINTS: tuple[str, ...] = ("alpha", "beta", "gamma", "theta", "weighted")
#: the four arm joints a weighted score is made of
ARM_JOINTS: tuple[str, ...] = ("alpha", "beta", "gamma", "theta")
#: columns a long table must have
LONG_COLUMNS: tuple[str, ...] = ("subject", "gesture", "hand", "weight_lb", "joint", "dtw")
#: columns a session's scores table must have (joint columns: at least one of SESSION_JOINTS)
SESSION_COLUMNS: tuple[str, ...] = ("used", "gesture", "hand", "weight lifted")
#: session scores column (lower case) -> study joint
SESSION_JOINTS: dict[str, str] = {"theta": "theta", "gamma": "gamma", "beta": "beta",
                                  "alpha": "alpha", "weighted": "weighted"}
_HANDS = {"right": "right", "r": "right", "left": "left", "l": "left"}
_TABLE_SUFFIXES = (".xlsx", ".xlsm")


@dataclass(frozen=True, slots=True)
class Observation:
    """One DTW value: a subject's gesture with one hand, at one load, for one joint."""

    subject: str
    gesture: str
    hand: str
    weight_lb: float
    joint: str
    dtw: float
    source: str
    row: int


@dataclass(frozen=True)
class Problem:
    """An input cell, row or file the study could not use, and why."""

    source: str
    message: str
    rows: tuple[int, ...] = ()
    column: str | None = None
    kind: str = "skipped"  # or "averaged": the values were used (their mean), not skipped

    def text(self) -> str:
        """One line: `<file>: row 3, column Alpha: <message>`."""
        where = []
        if self.rows:
            shown = ", ".join(str(r) for r in self.rows[:20])
            more = f" (+{len(self.rows) - 20} more)" if len(self.rows) > 20 else ""
            where.append(f"row{'s' if len(self.rows) > 1 else ''} {shown}{more}")
        if self.column is not None:
            where.append(f"column {self.column}")
        return f"{self.source}: {', '.join(where) + ': ' if where else ''}{self.message}"

    def to_json(self) -> dict[str, object]:
        return {"source": self.source, "rows": list(self.rows), "column": self.column,
                "message": self.message, "kind": self.kind, "text": self.text()}


@dataclass
class Inputs:
    """What the readers found: observations, the problems met, and the files read.

    `robot` (only when asked for): per scores row `(source, row)`, the robot series that
    row was scored against (`RobotMotion`: per-joint variance and range).
    """

    observations: list[Observation] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    robot: dict[tuple[str, int], RobotMotion] = field(default_factory=dict)
    robot_wanted: bool = False


#: maps a function over session folders, results in order (`batch.map_in_order` on Dask)
Mapper = Callable[..., list[Any]]


def read_inputs(paths: Iterable[str | os.PathLike[str]],
                loads: Sequence[float] | None = None, *, robot: bool = False,
                mapper: Mapper | None = None) -> Inputs:
    """Read every input path (session folder, sessions root, long table) into observations.

    `loads`, when given, is the set of known loads in lb; rows at any other load are
    skipped as unknown. `robot`: also read each scored take's robot series from the session
    folders (for selection by the robot's variance); a table given directly has none, which
    is then an InputError. `mapper(func, folders, *args)` reads the session folders (in
    parallel, e.g. on Dask) with the results in folder order; each folder is read alone
    and the parts are joined in the serial order, so the result is the serial one. Raises
    InputError for a missing path or a folder with no sessions.
    """
    out = Inputs(robot_wanted=robot)
    known = None if loads is None else {float(v) for v in loads}
    steps: list[Path | Inputs] = []  # a session folder still to read, or a part already read
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            part = Inputs(robot_wanted=robot)
            folders = _session_folders(path, part)
            steps += [part, *folders]
        elif path.is_file() and robot:
            raise InputError(path, "--select-by-variance chooses the joints by the variance of "
                                   "the robot's joint angles, and a table holds no robot "
                                   "trajectories; give the session folders instead")
        elif path.is_file():
            part = Inputs(robot_wanted=robot)
            _read_table_file(path, part, known, session_code=None)
            steps.append(part)
        else:
            raise InputError(path, "no such file or folder")
    folders = [s for s in steps if isinstance(s, Path)]
    if mapper is not None and folders:
        parts = iter(mapper(read_session_folder, folders, known, robot))
    else:
        parts = (read_session_folder(f, known, robot) for f in folders)
    for step in steps:
        _join(out, next(parts) if isinstance(step, Path) else step)
    return out


def read_session_folder(folder: Path, known: set[float] | None, robot: bool) -> Inputs:
    """One session folder read on its own (a task of a parallel read)."""
    part = Inputs(robot_wanted=robot)
    _read_session(folder, part, known)
    return part


def _join(out: Inputs, part: Inputs) -> None:
    out.observations.extend(part.observations)
    out.problems.extend(part.problems)
    out.files.extend(part.files)
    out.robot.update(part.robot)


def _session_folders(path: Path, out: Inputs) -> list[Path]:
    if (path / "scores.csv").is_file():
        return [path]
    subs, others = [], []
    for p in sorted(path.iterdir(), key=lambda p: p.name):
        if p.name.startswith(".") or not p.is_dir():
            continue
        (subs if (p / "scores.csv").is_file() else others).append(p)
    if not subs:
        raise InputError(path, "not a session folder (no scores.csv) and no session folder "
                               "with a scores.csv inside it")
    out.problems.extend(Problem(str(p), "no scores.csv (not a session, or no trial scored "
                                        "yet); folder skipped") for p in others)
    return subs


def _read_session(folder: Path, out: Inputs, known: set[float] | None) -> None:
    from zeno_session.session import store

    meta = folder / "session.json"
    code: str | None = None
    if not meta.is_file():
        out.problems.append(Problem(str(meta), "missing; the scores' subject column is used"))
    else:
        try:
            doc = store.read_json(meta)
        except InputError as exc:
            out.problems.append(Problem(str(meta), f"unreadable ({exc.message}); the scores' "
                                                   "subject column is used"))
        else:
            store.check_format(meta, doc)  # a newer folder is refused, as Session.open does
            value = doc.get("subject_code")
            if isinstance(value, str) and value.strip():
                code = value.strip()
            else:
                out.problems.append(Problem(str(meta), "no \"subject_code\"; the scores' "
                                                       "subject column is used"))
    _read_table_file(folder / "scores.csv", out, known, session_code=code, folder=folder)


def _read_table_file(path: Path, out: Inputs, known: set[float] | None,
                     session_code: str | None, folder: Path | None = None) -> None:
    source = str(path)
    try:
        rows = _xlsx_rows(path) if path.suffix.lower() in _TABLE_SUFFIXES else _csv_rows(path)
        header = next(rows, None)
    except (OSError, ValueError, csv.Error) as exc:
        out.problems.append(Problem(source, f"unreadable: {exc}"))
        return
    except Exception as exc:  # openpyxl raises its own types for a corrupt workbook
        out.problems.append(Problem(source, f"unreadable ({type(exc).__name__}): {exc}"))
        return
    if header is None:
        out.problems.append(Problem(source, "empty file (no header row)"))
        return
    names = [_cell_text(h).lower() for h in header]
    out.files.append(source)
    try:
        if "type of motion" in names and "gesture" not in names and "used" not in names:
            _thesis_rows(source, names, rows, out, known, session_code)
        elif "weight lifted" in names or "used" in names:
            _session_rows(source, names, rows, out, known, session_code, folder)
        else:
            _long_rows(source, names, rows, out, known)
    except (OSError, ValueError, csv.Error) as exc:
        out.problems.append(Problem(source, f"reading stopped: {exc}"))


def _csv_rows(path: Path) -> Iterator[list[str]]:
    with open(path, encoding="utf-8-sig", newline="") as fh:
        first = fh.readline()
        delimiter = "," if "," in first or ("\t" not in first and ";" not in first) else (
            "\t" if "\t" in first else ";")
        fh.seek(0)
        yield from csv.reader(fh, delimiter=delimiter)


def _xlsx_rows(path: Path) -> Iterator[list[object]]:
    from openpyxl import load_workbook

    wb = load_workbook(path, read_only=True, data_only=True)
    try:
        ws = wb.worksheets[0]
        for row in ws.iter_rows(values_only=True):
            yield list(row)
    finally:
        wb.close()


def _cell_text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value).strip()


class _CellError(ValueError):
    pass


def _number(value: object) -> float | None:
    """A cell as a float; None for an empty cell; _CellError when it is not a number."""
    if type(value) is str:  # the common case (CSV): one float() call
        try:
            x = float(value)
        except ValueError:
            if not value.strip():
                return None
            raise _CellError(f"not a number: {value.strip()!r}") from None
        if x - x != 0.0:  # inf or nan
            raise _CellError(f"not a finite number: {value!r}")
        return x
    if value is None:
        return None
    if isinstance(value, bool):
        raise _CellError(f"not a number: {value!r}")
    if isinstance(value, (int, float)):
        x = float(value)
    else:
        text = str(value).strip()
        if not text:
            return None
        try:
            x = float(text)
        except ValueError:
            raise _CellError(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise _CellError(f"not a finite number: {value!r}")
    return x


def _load(value: object, known: set[float] | None) -> float:
    x = _number(value)
    if x is None:
        raise _CellError("empty load")
    if x < 0:
        raise _CellError(f"unknown load {x:g} lb (a load is ≥ 0 lb)")
    if known is not None and x not in known:
        shown = ", ".join(f"{v:g}" for v in sorted(known))
        raise _CellError(f"unknown load {x:g} lb (known loads: {shown})")
    return x


def _dtw(value: object) -> float | None:
    x = _number(value)
    if x is not None and x < 0:
        raise _CellError(f"negative DTW distance {x:g}")
    return x


class _Collector:
    """Gathers problems of one file, merging repeats of one message into one row list."""

    def __init__(self, source: str, out: Inputs) -> None:
        self.source = source
        self.out = out
        self.grouped: dict[tuple[str | None, str], list[int]] = {}

    def add(self, row: int, column: str | None, message: str) -> None:
        self.grouped.setdefault((column, message), []).append(row)

    def flush(self) -> None:
        for (column, message), rows in self.grouped.items():
            self.out.problems.append(Problem(self.source, message, tuple(rows), column))


def _missing_columns(source: str, names: list[str], required: Sequence[str],
                     header: Sequence[str], out: Inputs) -> bool:
    missing = [h for h, low in zip(header, required, strict=True) if low not in names]
    if missing:
        out.problems.append(Problem(source, f"missing column{'s' if len(missing) > 1 else ''} "
                                            f"{', '.join(missing)}; file skipped"))
    return bool(missing)


_MOTION = re.compile(r"([RL])\s+(\S.*)", re.IGNORECASE)  # "R Hand Wave": hand, gesture


def _thesis_rows(source: str, names: list[str], rows: Iterator[Sequence[object]], out: Inputs,
                 known: set[float] | None, session_code: str | None) -> None:
    """The thesis' own sheets (Table 5.1: Type of Motion, Human Weight, Weight Lifted, Speed,
    Theta, Gamma, Beta, Alpha; one workbook per subject). "Type of Motion" holds the hand
    and the gesture ("R Hand Wave"); every row counts; the subject is the `subject` column,
    else the session code, else the file's name without its suffix."""
    motion = names.index("type of motion")
    add_subject = "subject" not in names
    subject = session_code or Path(source).stem
    bad = _Collector(source, out)

    def mapped() -> Iterator[Sequence[object]]:
        for rowno, row in enumerate(rows, start=2):
            row = [*row, *([None] * (len(names) - len(row)))]
            if not any(c is not None and c != "" for c in row):
                yield row
                continue
            text = _cell_text(row[motion])
            m = _MOTION.fullmatch(text)
            if m is None:
                bad.add(rowno, "Type of Motion", f"{text!r} does not start with the hand (R or "
                                                 "L, as in 'R Hand Wave'); row skipped")
                yield []
                continue
            yield [*row, 1, m.group(2).strip(), m.group(1)] + ([subject] if add_subject else [])
        bad.flush()

    extra = ["used", "gesture", "hand"] + (["subject"] if add_subject else [])
    _session_rows(source, [*names, *extra], mapped(), out, known, session_code)


def _session_rows(source: str, names: list[str], rows: Iterator[Sequence[object]], out: Inputs,
                  known: set[float] | None, session_code: str | None,
                  folder: Path | None = None) -> None:
    shown = ("used", "gesture", "hand", "Weight Lifted")
    if _missing_columns(source, names, SESSION_COLUMNS, shown, out):
        return
    col = {name: names.index(name) for name in (*SESSION_COLUMNS, "subject") if name in names}
    joints = [(names.index(c), c.capitalize(), j) for c, j in SESSION_JOINTS.items()
              if c in names]
    if not joints:
        out.problems.append(Problem(source, "no joint score column (Theta, Gamma, Beta, Alpha "
                                            "or Weighted); file skipped"))
        return
    if "subject" not in col and session_code is None:
        out.problems.append(Problem(source, "no subject column and no session.json subject "
                                            "code; file skipped"))
        return
    bad = _Collector(source, out)
    obs = out.observations
    width = max(max(col.values()), max(i for i, _, _ in joints)) + 1
    for rowno, row in enumerate(rows, start=2):
        if not any(c is not None and c != "" for c in row):
            continue
        if len(row) < width:
            row = [*row, *([None] * (width - len(row)))]
        try:
            used = _number(row[col["used"]])
        except _CellError as exc:
            bad.add(rowno, "used", f"{exc}; row skipped")
            continue
        if used not in (0.0, 1.0):
            bad.add(rowno, "used", "used must be 1 or 0; row skipped")
            continue
        if used == 0.0:
            continue
        subject = _cell_text(row[col["subject"]]) if "subject" in col else ""
        subject = subject or (session_code or "")
        if not subject:
            bad.add(rowno, "subject", "empty subject and no session.json subject code; "
                                      "row skipped")
            continue
        gesture = _cell_text(row[col["gesture"]])
        if not gesture:
            bad.add(rowno, "gesture", "empty gesture; row skipped")
            continue
        hand = _HANDS.get(_cell_text(row[col["hand"]]).lower())
        if hand is None:
            bad.add(rowno, "hand", f"hand must be right or left, not "
                                   f"{_cell_text(row[col['hand']])!r}; row skipped")
            continue
        try:
            load = _load(row[col["weight lifted"]], known)
        except _CellError as exc:
            bad.add(rowno, "Weight Lifted", f"{exc}; row skipped")
            continue
        for index, header, joint in joints:
            try:
                value = _dtw(row[index])
            except _CellError as exc:
                bad.add(rowno, header, f"{exc}; value skipped")
                continue
            if value is None:
                bad.add(rowno, header, "empty cell (no score); value skipped")
                continue
            obs.append(Observation(subject, gesture, hand, load, joint, value, source, rowno))
        if out.robot_wanted and folder is not None:
            _robot_row(folder, names, row, hand, source, rowno, out, bad)
    bad.flush()


def _robot_row(folder: Path, names: list[str], row: Sequence[object], hand: str, source: str,
               rowno: int, out: Inputs, bad: _Collector) -> None:
    """The robot series of one scores row (trial, score_take, robot_take columns)."""
    def take(name: str) -> int | None:
        if name not in names:
            return None
        x = _number(row[names.index(name)])
        return None if x is None else int(x)

    try:
        trial = take("trial")
        if trial is None:
            raise _CellError("no trial number")
        out.robot[(source, rowno)] = robot_motion(folder, trial, take("score_take"),
                                                  take("robot_take"), hand)
    except (_CellError, InputError) as exc:
        bad.add(rowno, "robot", f"robot trajectory: {exc}; not used for the selection and no "
                                "weighted score rebuilt for this row")


def _long_rows(source: str, names: list[str], rows: Iterator[Sequence[object]], out: Inputs,
               known: set[float] | None) -> None:
    if _missing_columns(source, names, LONG_COLUMNS, LONG_COLUMNS, out):
        return
    c_subject, c_gesture, c_hand, c_load, c_joint, c_dtw = (names.index(n) for n in LONG_COLUMNS)
    width = max(c_subject, c_gesture, c_hand, c_load, c_joint, c_dtw) + 1
    bad = _Collector(source, out)
    obs = out.observations
    for rowno, row in enumerate(rows, start=2):
        if not any(c is not None and c != "" for c in row):
            continue
        if len(row) < width:
            row = [*row, *([None] * (width - len(row)))]
        subject = _cell_text(row[c_subject])
        if not subject:
            bad.add(rowno, "subject", "empty subject; row skipped")
            continue
        gesture = _cell_text(row[c_gesture])
        if not gesture:
            bad.add(rowno, "gesture", "empty gesture; row skipped")
            continue
        hand = _HANDS.get(_cell_text(row[c_hand]).lower())
        if hand is None:
            bad.add(rowno, "hand", f"hand must be right or left, not "
                                   f"{_cell_text(row[c_hand])!r}; row skipped")
            continue
        joint = _cell_text(row[c_joint]).lower()
        if joint not in JOINTS:
            bad.add(rowno, "joint", f"joint must be one of {'|'.join(JOINTS)}, not "
                                    f"{_cell_text(row[c_joint])!r}; row skipped")
            continue
        try:
            load = _load(row[c_load], known)
        except _CellError as exc:
            bad.add(rowno, "weight_lb", f"{exc}; row skipped")
            continue
        try:
            value = _dtw(row[c_dtw])
        except _CellError as exc:
            bad.add(rowno, "dtw", f"{exc}; row skipped")
            continue
        if value is None:
            bad.add(rowno, "dtw", "empty cell; row skipped")
            continue
        obs.append(Observation(subject, gesture, hand, load, joint, value, source, rowno))
    bad.flush()
