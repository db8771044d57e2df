"""Session folder layout on disk (SPEC §8): atomic files, numbered takes, append-only events.

    <session>/session.json            subject code, operator, created, app version, robot, capture
    <session>/events.jsonl            append-only log of operator actions (one JSON per line)
    <session>/scores.csv              one row per scored subject take (rebuilt after each score)
    <session>/session.xlsx            workbook (rebuilt by export)
    <session>/trial_001/trial.json    gesture, hand, loads, library gesture, which takes are used
    <session>/trial_001/<step>/take_01/take.json + data files, step in STEPS

A take folder is complete only once its `take.json` exists; it is written last (atomically),
so a crash mid-step leaves an incomplete folder that is ignored on reopen and whose number
is never reused. Nothing here deletes data; only stale temporary files are removed.
`TrialSetup` is trial.json typed (read, and written back key for key); the takes' own
records are in `records`.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zeno_session.atomic import _nan_to_none, append_line, atomic_write_json
from zeno_session.errors import InputError
from zeno_session.inputfile import parse_json

if TYPE_CHECKING:
    from zeno_session.adapt import RolloutParams

#: the steps of a trial, in SPEC §1 order; each has its own numbered takes
STEPS: tuple[str, ...] = ("trainer", "dmp", "robot", "subject", "score")
SESSION_FILE = "session.json"
EVENTS_FILE = "events.jsonl"
TRIAL_FILE = "trial.json"
TAKE_FILE = "take.json"
SCORES_FILE = "scores.csv"
WORKBOOK_FILE = "session.xlsx"
#: the data files inside a take folder (`records` gives each take's own)
ANGLES_FILE, SKELETON_FILE, MODEL_FILE = "angles.csv", "skeleton.csv", "model.json"
COMMAND_FILE, SENT_FILE, FEEDBACK_FILE = "command.csv", "sent.csv", "feedback.csv"
PLAYBACK_FILE, SCORE_FILE = "playback.json", "score.json"
#: a trial's proposals and the operator's decisions: decisions/proposal_NN.json, decision_NN.json
DECISIONS_DIR = "decisions"
FORMAT_VERSION = 1

_TRIAL_RE = re.compile(r"trial_(\d{3,})")
_TAKE_RE = re.compile(r"take_(\d{2,})")
_TRIAL_NAME, _TAKE_NAME = "trial_{:03d}", "take_{:02d}"


def now_iso() -> str:
    """UTC timestamp with milliseconds, e.g. 2026-12-14T16:05:01.123Z."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from `path`, or `InputError` naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    except ValueError:
        raise InputError(path, "not text (not UTF-8), not JSON") from None
    data = parse_json(path, text)  # also JSON nested too deeply: one line
    if not isinstance(data, dict):
        raise InputError(path, "expected a JSON object")
    return data


def check_format(path: Path, info: dict[str, Any]) -> None:
    """`InputError` when a session.json's `format_version` is newer than this build reads
    (or not a number): the folder may hold what an older reader would get wrong."""
    version = info.get("format_version", 1)
    if not isinstance(version, int) or isinstance(version, bool) or version > FORMAT_VERSION:
        raise InputError(path, f"session format {version!r} is newer than this app reads "
                               f"({FORMAT_VERSION}); update zeno-session")


@dataclass(frozen=True)
class TakeRecord:
    """One complete take on disk: its step, number, folder and manifest."""

    step: str
    number: int
    folder: Path
    manifest: dict[str, Any] = field(default_factory=dict)

    def file(self, name: str) -> Path:
        return self.folder / name


def emit_manifest(values: dict[str, Any], order: tuple[str, ...] | None, extra: Mapping[str, Any],
          written: Any) -> dict[str, Any]:
    """A manifest: with a known key `order`, those keys in that order (a null kept), then
    any other value set since; without one, the `values` that `written(key, value)`
    accepts; keys this version does not know (`extra`) where they were, else last."""
    if order is None:
        out = {k: v for k, v in values.items() if written(k, v)}
    else:
        out = {k: values[k] if k in values else extra[k] for k in order
               if k in values or k in extra}
        out.update((k, v) for k, v in values.items() if k not in out and v is not None)
    out.update((k, v) for k, v in extra.items() if k not in out)
    return out


@dataclass(frozen=True)
class TrialSetup:
    """A trial's trial.json: its set-up (gesture, hand, loads, planned params, library
    gesture) and which take of each step is in use (`used`) or was ever seen (`known_takes`)."""

    format_version: int | None = None
    trial: int | None = None
    gesture: str | None = None
    hand: str | None = None
    weight_lb: float | None = None
    body_weight_lb: float | None = None
    created: str | None = None
    planned_params: Mapping[str, Any] | None = None
    params_origin: Mapping[str, Any] | None = None
    library: Mapping[str, Any] | None = None
    used: Mapping[str, int | None] | None = None
    known_takes: Mapping[str, list[int]] | None = None
    note: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False, kw_only=True)
    order: tuple[str, ...] | None = field(default=None, compare=False, kw_only=True)

    @classmethod
    def from_record(cls, d: Mapping[str, Any]) -> TrialSetup:
        names = _SETUP_FIELDS
        kw = {n: d[n] for n in names if n in d}
        return cls(**kw, extra={k: v for k, v in d.items() if k not in names},
                   order=tuple(d))

    def to_manifest(self) -> dict[str, Any]:
        values = {n: getattr(self, n) for n in _SETUP_FIELDS}
        return emit_manifest(values, self.order, self.extra, lambda k, v: True)

    def has(self, key: str) -> bool:
        """True when the trial.json it was read from holds `key` (null included)."""
        return key in (self.order if self.order is not None else self.to_manifest())

    def well_formed(self) -> bool:
        """False when a field holds a value of the wrong kind (not written by this program):
        `used` not a mapping, or the gesture or hand not text."""
        return ((not self.has("used") or isinstance(self.used, dict))
                and all(not self.has(k) or isinstance(getattr(self, k), str)
                        for k in ("gesture", "hand")))

    def used_take(self, step: str) -> int | None:
        """The number of the take of `step` in use (None: none, or not a number)."""
        n = (self.used or {}).get(step)
        return n if isinstance(n, int) and not isinstance(n, bool) else None

    def rollout_params(self) -> RolloutParams:
        """The rollout params it was set up with (ideal when none are recorded)."""
        from zeno_session.adapt import RolloutParams

        return RolloutParams.from_dict(self.planned_params)

    @property
    def library_label(self) -> str:
        """"wave v2" for a trial on a library gesture, else ""."""
        lib = self.library or {}
        return f"{lib['name']} v{lib.get('version')}" if lib.get("name") else ""

    def using(self, step: str, number: int) -> TrialSetup:
        """The set-up with take `number` of `step` in use (and known)."""
        known = {k: list(v) for k, v in (self.known_takes or {}).items()}
        seen = known.setdefault(step, [])
        if number not in seen:
            seen.append(number)
        return replace(self, used={**(self.used or {}), step: number}, known_takes=known)

    def reconciled(self, complete: Mapping[str, list[int]]) -> TrialSetup | None:
        """After a crash: each complete take (`complete`: step -> numbers, oldest first) not
        yet known becomes known and the one in use; None when nothing changes."""
        known = {k: list(v) for k, v in (self.known_takes or {}).items()}
        used = dict(self.used or {})
        changed = False
        for step, numbers in complete.items():
            seen = known.setdefault(step, [])
            was = set(seen)
            for n in numbers:
                if n not in was:
                    seen.append(n)
                    used[step] = n
                    changed = True
        return replace(self, used=used, known_takes=known) if changed else None


#: trial.json's keys, the fields of `TrialSetup` (worked out once)
_SETUP_FIELDS = tuple(f.name for f in fields(TrialSetup) if f.name not in ("extra", "order"))


def list_takes(trial_dir: Path, step: str,
               damaged: list[InputError] | None = None) -> list[TakeRecord]:
    """Complete takes of one step, oldest first (folders without take.json are skipped).

    A take.json that cannot be read (not written by us: writes are atomic) is skipped too,
    and its error appended to `damaged` when a list is given.
    """
    out: list[TakeRecord] = []
    step_dir = trial_dir / step
    if not step_dir.is_dir():
        return out
    # os.scandir: the entry's type comes with the listing (no stat per folder); the folders
    # of every take are listed each time a session is read
    for entry in os.scandir(step_dir):
        m = _TAKE_RE.fullmatch(entry.name)
        if not m or not entry.is_dir():
            continue
        child = step_dir / entry.name
        if not (child / TAKE_FILE).is_file():
            continue
        try:
            manifest = read_json(child / TAKE_FILE)
        except InputError as exc:
            if damaged is not None:
                damaged.append(exc)
            continue
        out.append(TakeRecord(step, int(m.group(1)), child, manifest))
    return sorted(out, key=lambda t: t.number)


def meta_file(name: str) -> str:
    """The sidecar of a data file (`command.csv` -> `command.meta.json`, as `trajectory`
    writes it)."""
    return f"{name.removesuffix('.csv')}.meta.json"


def take_dir(trial_dir: Path, step: str, number: int) -> Path:
    """Where take `number` of `step` is (or would be) in a trial folder."""
    return trial_dir / step / _TAKE_NAME.format(number)


def trial_dir(session_dir: Path, number: int) -> Path:
    """Where trial `number` is (or would be) in a session folder."""
    return session_dir / _TRIAL_NAME.format(number)


def _numbered(folder: Path, kind: str) -> list[tuple[int, Path]]:
    """`folder`'s `<kind>_NN.json` files with their numbers, in number order (not name
    order: `proposal_100.json` comes after `proposal_99.json`)."""
    if not folder.is_dir():
        return []
    pattern = re.compile(rf"{re.escape(kind)}_(\d+)\.json")
    return sorted((int(m.group(1)), folder / e.name) for e in os.scandir(folder)
                  if (m := pattern.fullmatch(e.name)))


def decision_files(trial_folder: Path, kind: str,
                   damaged: list[InputError] | None = None) -> list[dict[str, Any]]:
    """A trial's `kind` records ("proposal" or "decision"), oldest first (by number); one
    that cannot be read is skipped (its error appended to `damaged` when a list is given)."""
    out = []
    for _n, p in _numbered(trial_folder / DECISIONS_DIR, kind):
        try:
            out.append(read_json(p))
        except InputError as exc:
            if damaged is not None:
                damaged.append(exc)
    return out


def next_decision_file(trial_folder: Path, kind: str) -> tuple[Path, int]:
    """The next `decisions/<kind>_NN.json` of a trial and its number NN: one past the
    highest there, so a new record is read after every older one and never replaces one
    (the folder made if needed)."""
    d = trial_folder / DECISIONS_DIR
    d.mkdir(exist_ok=True)
    k = max((n for n, _p in _numbered(d, kind)), default=0) + 1
    return d / f"{kind}_{k:02d}.json", k


def preview_file(proposal_file: Path) -> Path:
    """The rollout preview saved beside a proposal (`proposal_NN_preview.csv`)."""
    return proposal_file.with_name(f"{proposal_file.stem}_preview.csv")


def incomplete_takes(trial_dir: Path, step: str) -> list[Path]:
    """Take folders left without a manifest (a step interrupted by a crash)."""
    step_dir = trial_dir / step
    if not step_dir.is_dir():
        return []
    return sorted(step_dir / e.name for e in os.scandir(step_dir)
                  if _TAKE_RE.fullmatch(e.name) and e.is_dir()
                  and not os.path.isfile(os.path.join(e.path, TAKE_FILE)))


def new_take_dir(trial_dir: Path, step: str) -> tuple[int, Path]:
    """Reserve the next take number of `step` (never reusing one, complete or not)."""
    if step not in STEPS:
        raise ValueError(f"unknown step {step!r}")
    step_dir = trial_dir / step
    step_dir.mkdir(parents=True, exist_ok=True)
    return _reserve(step_dir, _TAKE_RE, _TAKE_NAME)


def complete_take(folder: Path, manifest: dict[str, Any]) -> dict[str, Any]:
    """Mark a take complete by writing its manifest last (atomic + fsync)."""
    manifest = names_only({"format_version": FORMAT_VERSION, **manifest})  # no paths (§8)
    manifest.setdefault("completed", now_iso())
    atomic_write_json(folder / TAKE_FILE, manifest)
    return manifest


def trial_dirs(session_dir: Path, *, all_numbered: bool = False) -> list[tuple[int, Path]]:
    """Trial folders that have a trial.json (with `all_numbered`, every `trial_NNN`
    folder, with or without one), in order."""
    out = []
    for child in session_dir.iterdir():
        m = _TRIAL_RE.fullmatch(child.name)
        if m and child.is_dir() and (all_numbered or (child / TRIAL_FILE).is_file()):
            out.append((int(m.group(1)), child))
    return sorted(out)


def new_trial_dir(session_dir: Path) -> tuple[int, Path]:
    """Reserve the next trial number (never reusing a folder, even a broken one)."""
    return _reserve(session_dir, _TRIAL_RE, _TRIAL_NAME)


def _reserve(parent: Path, pattern: re.Pattern[str], name: str) -> tuple[int, Path]:
    """Make the next numbered folder in `parent` (one more than any name matching
    `pattern`, so a number is never reused); mkdir decides races."""
    used = [int(m.group(1)) for c in parent.iterdir() if (m := pattern.fullmatch(c.name))]
    n = max(used, default=0) + 1
    while True:
        folder = parent / name.format(n)
        try:
            folder.mkdir()
            return n, folder
        except FileExistsError:
            n += 1


def file_sha256(path: Path) -> str:
    """SHA-256 of a file, read in 1 MiB blocks (the provenance of recordings and gestures)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: an absolute path inside a text (POSIX, or a Windows drive), up to a space or quote
_ABS_PATH = re.compile(r"(?<![\w.~:/\\-])(?:[A-Za-z]:[\\/]|/)(?:[^\s\\/'\"()<>,;]+[\\/])+"
                       r"[^\s\\/'\"()<>,;]*")


def _last_part(path: str) -> str:
    """A file's name; a device's name relative to /dev (`ttyUSB0`, `pts/3`)."""
    if path.startswith("/dev/") and len(path) > 5:
        return path[5:]
    parts = [p for p in re.split(r"[\\/]", path) if p]
    return parts[-1] if parts else path


def names_only(value: Any, paths: tuple[str | os.PathLike[str], ...] = ()) -> Any:
    """`value` (text, or dicts and lists of it) with each of `paths` (as given and resolved)
    and every other absolute path reduced to its last part: a session folder names files
    and devices, never where they were on this computer (a path can name a person, SPEC §8).
    """
    if isinstance(value, str):
        for p in sorted({f for q in paths for f in (os.fspath(q), str(Path(q).resolve()))},
                        key=len, reverse=True):
            if p and p in value:
                value = value.replace(p, _last_part(p))
        return _ABS_PATH.sub(lambda m: _last_part(m.group(0)), value)
    if isinstance(value, dict):
        return {k: names_only(v, paths) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [names_only(v, paths) for v in value]
    return value


def port_name(port: str | None) -> str | None:
    """A serial port as session.json records it: its device name (`/dev/ttyUSB0` ->
    `ttyUSB0`, `/dev/pts/3` -> `pts/3`, `COM3` stays), not a path elsewhere (a pty under a
    home folder names its owner: only its file name is kept)."""
    return None if port is None else _last_part(str(port))


def port_path(name: str | None) -> str | None:
    """The device a recorded port name stands for: itself if it exists (or is a path, as in
    older folders), else the first of /dev/NAME, /dev/serial/by-id/NAME,
    /dev/serial/by-path/NAME that exists, else the name as it is (the error names it)."""
    if name is None or os.path.isabs(name) or os.path.exists(name):
        return name
    for folder in ("/dev", "/dev/serial/by-id", "/dev/serial/by-path"):
        candidate = os.path.join(folder, name)
        if os.path.exists(candidate):
            return candidate
    return name


def append_event(session_dir: Path, action: str, **data: Any) -> dict[str, Any]:
    """Append one timestamped operator/engine action to events.jsonl (fsync'ed); absolute
    paths in it (a port, a recording named in an error) are reduced to their last part."""
    event = names_only({"time": now_iso(), "action": action, **data})
    append_line(session_dir / EVENTS_FILE,
                json.dumps(_nan_to_none(event), ensure_ascii=False, allow_nan=False))
    return event


def read_events(session_dir: Path, problems: list[str] | None = None) -> list[dict[str, Any]]:
    """All events; a torn last line (crash mid-append) or a corrupt line is skipped.

    With a `problems` list, each skipped line and an unreadable file is described in it
    (the line number and why), so a caller can say what it left out.
    """
    path = session_dir / EVENTS_FILE
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        if problems is not None:
            reason = "is a folder" if path.is_dir() else exc.strerror or str(exc)
            problems.append(f"cannot read ({reason}); no events shown")
        return []
    out = []
    lines = text.split("\n")
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            ev = json.loads(line)
        except (ValueError, RecursionError):
            ev = None
        if isinstance(ev, dict):
            out.append(ev)
        elif problems is not None:
            why = ("an unfinished last line (cut off while it was written)"
                   if i == len(lines) else "not a JSON object (a damaged line)")
            problems.append(f"line {i}: {why}; left out")
    return out


def remove_stale_temp_files(session_dir: Path) -> list[Path]:
    """Delete leftover `.<name>.*.tmp` files of interrupted atomic writes (never data)."""
    removed = []
    for dirpath, _dirs, files in os.walk(session_dir):
        for name in files:
            if name.startswith(".") and name.endswith(".tmp"):
                p = Path(dirpath) / name
                try:
                    p.unlink()
                    removed.append(p)
                except OSError:
                    pass
    return removed


def read_session_info(folder: Path) -> dict[str, Any]:
    """A session folder's session.json, checked as every reader of a folder needs it:
    `InputError` when the folder is missing, a file, not a session folder, or its
    session.json unreadable or of a newer format (`check_format`)."""
    if not folder.exists():
        raise InputError(folder, "no such session folder")
    if not folder.is_dir():
        raise InputError(folder, "is a file, not a session folder")
    if not is_session_dir(folder):
        raise InputError(folder, f"not a session folder (no {SESSION_FILE})")
    info = read_json(folder / SESSION_FILE)
    check_format(folder / SESSION_FILE, info)
    return info


def is_session_dir(folder: Path) -> bool:
    return (folder / SESSION_FILE).is_file()
