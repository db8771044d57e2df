"""Typed, frozen records of a trial's takes and decisions (SPEC §8): what crosses layers.

Each take folder holds a manifest (`take.json`, see `store`); the app, the CLI and the
exports read a take through one of these records instead of by key: `TrainerTake`,
`DmpTake`, `RobotTake`, `SubjectTake`, `ScoreTake`, and the operator's `Decision`.
`from_record(store.TakeRecord)` reads a manifest, `to_manifest()` gives it back in the order
its keys were read or given (keys this version does not know are kept in `extra`, so a newer
folder's manifest round-trips); a step makes a new take with `new(number, folder, **fields)`
(the manifest keeps the fields in the order given) or derives one from another take
(`reused_as`, `copied_as`, `retake_as`, `played_as`). `ScoreFile` and `Playback` are the
take's score.json and playback.json; `TrialSetup` (a trial's trial.json, kept in `store`
beside the folder layout) is re-exported here.
Only this module and `store` know manifest keys and the file names inside a take.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from zeno_session.errors import InputError
from zeno_session.session.store import (  # the file names inside a take (re-exported)
    ANGLES_FILE,
    COMMAND_FILE,
    FEEDBACK_FILE,
    MODEL_FILE,
    PLAYBACK_FILE,
    SCORE_FILE,
    SENT_FILE,
    SKELETON_FILE,
    TakeRecord,
    TrialSetup,
    emit_manifest,
    read_json,
)

if TYPE_CHECKING:
    from zeno_session.adapt import RolloutParams
    from zeno_session.dmp import FitParams
    from zeno_session.score import Score, ScoreParams

#: a robot series a score compares with (score.json's robot_series) -> the robot take's file
SERIES_FILES = {"command": COMMAND_FILE, "feedback": FEEDBACK_FILE}
_BASE = ("number", "folder", "extra", "order")
T = TypeVar("T", bound="_Take")


def _key(name: str) -> str:
    """A field's manifest key (`from_` is `from`)."""
    return name.rstrip("_")


_STEP_TAKE = ("step", "take")


@functools.cache
def _field_keys(cls: type) -> dict[str, str]:
    """A take class's fields (but the base ones) -> their manifest keys, worked out once."""
    return {f.name: _key(f.name) for f in fields(cls) if f.name not in _BASE}


@functools.cache
def _field_names(cls: type) -> dict[str, str]:
    """A take class's manifest keys -> their fields (`from` -> `from_`), worked out once."""
    return {k: n for n, k in _field_keys(cls).items()}


@functools.cache
def _defaults(cls: type) -> dict[str, Any]:
    """A take class's field defaults (each field but number and folder has one)."""
    return {f.name: f.default if f.default_factory is MISSING else f.default_factory()
            for f in fields(cls) if f.name not in _BASE}


@dataclass(frozen=True)
class _Take:
    """What every take has: its number and folder, when it was made, and unknown keys."""

    STEP: ClassVar[str] = ""
    #: fields left out of the manifest while None (the others are written, None included)
    OPTIONAL: ClassVar[frozenset[str]] = frozenset()

    number: int
    folder: Path
    format_version: int | None = None
    created: str | None = None
    completed: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False, kw_only=True)
    #: the manifest's keys in order (read, or given to `new`): a key stored as null is
    #: written back, and the file is written again key for key as it was
    order: tuple[str, ...] | None = field(default=None, compare=False, kw_only=True)

    @classmethod
    def from_record(cls: type[T], rec: TakeRecord) -> T:
        """The typed take of a `store.TakeRecord` (its manifest read by key here only)."""
        names, defaults = _field_names(cls), _defaults(cls)
        m = rec.manifest
        values = dict(defaults)
        extra = {}
        for k, v in m.items():
            if k in names:
                values[names[k]] = v
            elif k not in _STEP_TAKE:
                extra[k] = v
        # filled in without the dataclass __init__ (a frozen one sets each of its ~20 fields
        # through object.__setattr__; reading every take of a folder is the hot path)
        take = object.__new__(cls)
        take.__dict__.update(values, number=rec.number, folder=rec.folder, extra=extra,
                             order=tuple(m))
        return take

    @classmethod
    def new(cls: type[T], number: int, folder: Path, **values: Any) -> T:
        """A take a step makes: its manifest holds `values` (fields) in the order given
        (a None given is written as null), after its step and number."""
        return cls(number, folder, order=("step", "take", *map(_key, values)), **values)

    def _values(self) -> dict[str, Any]:
        out: dict[str, Any] = {"step": self.STEP, "take": self.number}
        out.update((_key(f.name), getattr(self, f.name)) for f in fields(self)
                   if f.name not in _BASE)
        return out

    def has(self, key: str) -> bool:
        """True when the manifest it was read from holds `key` (null included)."""
        return key in (self.order if self.order is not None else self.to_manifest())

    def to_manifest(self) -> dict[str, Any]:
        """The manifest this record stands for (what `store.complete_take` writes)."""
        optional = {_key(n) for n in self.OPTIONAL} | {"format_version", "created", "completed"}
        return emit_manifest(self._values(), self.order, self.extra,
                     lambda k, v: v is not None or k not in optional)

    def _keys(self) -> tuple[str, ...]:
        return self.order if self.order is not None else tuple(self.to_manifest())

    def stamped(self: T, now: str) -> T:
        """The take as its step completes it: created `now` unless it has a time already."""
        if self.created is not None:
            return self
        return replace(self, created=now,
                       order=("created", *(k for k in self._keys() if k != "created")))

    def file(self, name: str) -> Path:
        return self.folder / name


@dataclass(frozen=True)
class _CaptureTake(_Take):
    """A capture (trainer or subject): where it came from and what it holds."""

    OPTIONAL: ClassVar[frozenset[str]] = frozenset({
        "kind", "source", "source_name", "sha256", "format", "settings", "frames",
        "duration_s", "nan_fraction"})

    kind: str | None = None  # recording, camera, library, reused
    source: str | None = None
    source_name: str | None = None
    sha256: str | None = None
    format: str | None = None
    settings: Mapping[str, Any] | None = None
    frames: int | None = None
    duration_s: float | None = None
    nan_fraction: float | None = None

    @property
    def angles_file(self) -> Path:
        return self.file(ANGLES_FILE)

    @property
    def skeleton_file(self) -> Path:
        return self.file(SKELETON_FILE)


@dataclass(frozen=True)
class TrainerTake(_CaptureTake):
    """The trainer's demonstration: a capture, a library gesture or another trial's take."""

    STEP: ClassVar[str] = "trainer"
    OPTIONAL: ClassVar[frozenset[str]] = _CaptureTake.OPTIONAL | {"library", "provenance",
                                                                  "from_"}

    arm: str | None = None
    library: Mapping[str, Any] | None = None  # {name, version, folder, bundled}
    provenance: Mapping[str, Any] | None = None
    from_: Mapping[str, Any] | None = None  # {trial, take} of a reused take

    @property
    def source_label(self) -> str | None:
        """How a screen names the demonstration: its file, else its library gesture."""
        return self.source_name or (self.library or {}).get("name")

    def library_gesture(self) -> tuple[str, int | None] | None:
        """(name, version) of the library gesture this take was copied from, else None."""
        lib = self.library or {}
        if self.kind != "library" or not lib.get("name"):
            return None
        return str(lib["name"]), lib.get("version")

    @property
    def reused_from(self) -> tuple[int, int] | None:
        """(trial, take) this take was copied from, for a reused take."""
        src = self.from_ or {}
        if self.kind != "reused" or not src.get("trial"):
            return None
        return int(src["trial"]), int(src.get("take") or 0)

    def reused_as(self, number: int, folder: Path, trial: int, arm: str) -> TrainerTake:
        """This take copied into another trial as its take `number` (`arm`: the arm when
        this one records none); its source (file, hash, format) goes along when known."""
        known = {k: getattr(self, k) for k in ("source", "source_name", "sha256", "format")
                 if self.has(k)}
        return TrainerTake.new(number, folder, kind="reused",
                               from_={"trial": trial, "take": self.number},
                               arm=self.arm if self.has("arm") else arm,
                               library=self.library, **known)


def gesture_ref(name: str, version: int, folder: str, bundled: bool) -> dict[str, Any]:
    """How a take and trial.json name a library gesture (`folder`: relative to its library,
    an absolute path could name a person)."""
    return {"name": name, "version": version, "folder": folder, "bundled": bundled}


@dataclass(frozen=True)
class SubjectTake(_CaptureTake):
    """The subject's imitation (a capture)."""

    STEP: ClassVar[str] = "subject"


@dataclass(frozen=True)
class DmpTake(_Take):
    """A DMP learnt from a trainer take (or copied from a library gesture / another trial)."""

    STEP: ClassVar[str] = "dmp"
    OPTIONAL: ClassVar[frozenset[str]] = frozenset({"library", "from_"})

    kind: str | None = None  # fit, library, reused
    trainer_take: int | None = None
    params: Mapping[str, Any] | None = None
    arm_from: str | None = None
    arm_to: str | None = None
    library: Mapping[str, Any] | None = None
    from_: Mapping[str, Any] | None = None

    @property
    def model_file(self) -> Path:
        return self.file(MODEL_FILE)

    def fit_params(self) -> FitParams:
        """The fit parameters it was learnt with (defaults for what is not recorded)."""
        from zeno_session.dmp import FitParams

        return FitParams.from_dict(dict(self.params or {}))

    def copied_as(self, number: int, folder: Path, trainer_take: int, trial: int,
                  arm_to: str) -> DmpTake:
        """This DMP copied into another trial as its take `number`, learnt from its trainer
        take `trainer_take`: the manifest as it was (its time of creation too), renumbered,
        with where it came from (`trial`)."""
        kept = [k for k in self._keys() if k not in ("take", "completed", "format_version")]
        order = (*kept, "take", *(k for k in ("trainer_take", "from", "arm_to")
                                  if k not in kept))
        return replace(self, number=number, folder=folder, trainer_take=trainer_take,
                       from_={"trial": trial, "take": self.number}, arm_to=arm_to,
                       completed=None, format_version=None, order=order)


@dataclass(frozen=True)
class RobotTake(_Take):
    """A robot command (the rollout) and, once played, how its replay ended."""

    STEP: ClassVar[str] = "robot"
    OPTIONAL: ClassVar[frozenset[str]] = frozenset({
        "requested_params", "limit_notes", "retake_of", "playback_status",
        "playback_message", "played", "realtime", "warnings", "fault", "settled_s"})

    status: str | None = None  # planned, played, stopped, fault
    dmp_take: int | None = None
    params: Mapping[str, Any] | None = None
    requested_params: Mapping[str, Any] | None = None
    limit_notes: list[str] | None = None
    duration_s: float | None = None
    settled_s: float | None = None
    retake_of: int | None = None
    playback_status: str | None = None
    playback_message: str | None = None
    played: str | None = None
    realtime: bool | None = None
    warnings: list[str] | None = None
    fault: Mapping[str, Any] | None = None

    @property
    def command_file(self) -> Path:
        return self.file(COMMAND_FILE)

    @property
    def feedback_file(self) -> Path:
        return self.file(FEEDBACK_FILE)

    @property
    def sent_file(self) -> Path:
        return self.file(SENT_FILE)

    def series_file(self, series: str) -> Path:
        """The file of a robot series a score compared with ("command" or "feedback")."""
        return self.file(SERIES_FILES[series])

    def rollout_params(self) -> RolloutParams | None:
        """The params the robot ran (or will run), None when not recorded."""
        from zeno_session.adapt import RolloutParams

        return RolloutParams.from_dict(dict(self.params)) if self.params else None

    @property
    def warning_list(self) -> list[str]:
        return list(self.warnings or [])

    @staticmethod
    def fault_entry(robot: str, message: str, playback_status: str) -> dict[str, Any]:
        """The manifest's `fault` entry: the robot (its port), the message, how it ended."""
        return {"robot": robot, "message": message, "playback_status": playback_status}

    def fault_record(self) -> dict[str, Any] | None:
        """The take's fault entry when its replay faulted, else None; a take written before
        faults were recorded as such has only `status: "fault"` and the player's message."""
        if self.status != "fault":
            return None
        if isinstance(self.fault, dict):
            return self.fault
        return self.fault_entry("robot", str(self.playback_message or "fault"),
                                self.playback_status if self.has("playback_status")
                                else "fault")

    def fault_text(self) -> str | None:
        """"<robot>: <message>" of a take whose replay faulted, else None."""
        rec = self.fault_record()
        return None if rec is None else f"{rec['robot']}: {rec['message']}"

    def retake_as(self, number: int, folder: Path) -> RobotTake:
        """A new planned take `number` of this take's command (a replay of a played take)."""
        same = {k: getattr(self, k) for k in self._keys()
                if k in ("dmp_take", "params", "duration_s", "settled_s")}
        return RobotTake.new(number, folder, status="planned", retake_of=self.number, **same)

    def played_as(self, status: str, playback_status: str, message: str, played: str,
                  realtime: bool, warnings: list[str],
                  fault: Mapping[str, Any] | None) -> RobotTake:
        """This take once its replay ended (`status`: played, stopped or fault)."""
        new = ("playback_status", "playback_message", "played", "realtime", "warnings",
               "fault")
        keys = self._keys()
        return replace(self, status=status, playback_status=playback_status,
                       playback_message=message, played=played, realtime=realtime,
                       warnings=warnings, fault=fault,
                       order=(*keys, *(k for k in new if k not in keys)))

    def playback(self) -> Playback | None:
        """The take's playback.json (None before replay, or when it cannot be read)."""
        return Playback.read(self.file(PLAYBACK_FILE))


@dataclass(frozen=True)
class ScoreTake(_Take):
    """A score of a subject take against a robot take (the score itself is in score.json)."""

    STEP: ClassVar[str] = "score"
    OPTIONAL: ClassVar[frozenset[str]] = frozenset({"robot_series"})

    subject_take: int | None = None
    robot_take: int | None = None
    robot_series: str | None = None
    params: Mapping[str, Any] | None = None
    weighted: float | None = None

    @property
    def score_file(self) -> Path:
        return self.file(SCORE_FILE)

    def score(self) -> Score:
        """The `score.Score` saved with the take (`InputError` if it cannot be read)."""
        return ScoreFile.read(self.score_file).score  # type: ignore[return-value]

    def score_params(self) -> ScoreParams:
        from zeno_session.score import ScoreParams

        return ScoreParams.from_dict(dict(self.params or {}))

    def number_of(self, step: str) -> int:
        """The number of the `step` ("subject", "robot") take it compares, 0 when it records
        none (TypeError or ValueError when not a number: not written by this program)."""
        return int(getattr(self, f"{step}_take") if self.has(f"{step}_take") else 0)

    def made_from(self, subject_take: int | None, robot_take: int | None) -> bool:
        """True when this score compares exactly these subject and robot takes."""
        return self.subject_take == subject_take and self.robot_take == robot_take


@dataclass(frozen=True)
class ScoreFile:
    """A score take's score.json: the `score.Score`, the takes it compares and the robot
    series it compared with (`robot`: `robot.series.RobotSeries.to_dict()`)."""

    score: Score | None  # None only when read with `score=False` from a file without one
    subject_take: int | None = None
    robot_take: int | None = None
    robot_series: str | None = None
    robot: Mapping[str, Any] | None = None

    def to_manifest(self) -> dict[str, Any]:
        return {"score": self.score.to_dict() if self.score is not None else None,
                "subject_take": self.subject_take,
                "robot_take": self.robot_take, "robot_series": self.robot_series,
                "robot": self.robot}

    @classmethod
    def read(cls, path: Path, *, score: bool = True) -> ScoreFile:
        """`InputError` if the file cannot be read; KeyError, TypeError or ValueError if it
        is not a score this program wrote (a field missing or of the wrong kind). With
        `score=False` a file without its score (only which takes it compared) is read too."""
        from zeno_session.score import Score

        doc = read_json(path)
        result = (Score.from_dict(doc["score"]) if score or doc.get("score") is not None
                  else None)
        return cls(result, doc.get("subject_take"), doc.get("robot_take"),
                   doc.get("robot_series"), doc.get("robot"))


@dataclass(frozen=True)
class Playback:
    """A robot take's playback.json: how its replay ended and how the loop kept time."""

    status: str | None = None
    message: str | None = None
    realtime: bool | None = None
    rate_hz: float | None = None
    warnings: list[str] = field(default_factory=list)
    stretch_factor: float | None = None
    timing: Mapping[str, Any] | None = None
    robot: str | None = None
    time: str | None = None

    def to_manifest(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @staticmethod
    def log_meta(realtime: bool, robot: str) -> dict[str, Any]:
        """What the replay's logs (sent.csv, feedback.csv) record about it in their meta."""
        return {"realtime": realtime, "robot": robot}

    @classmethod
    def read(cls, path: Path) -> Playback | None:
        """The file's record, None when it is missing or cannot be read."""
        try:
            d = read_json(path)
        except InputError:  # an unreadable summary is as good as none
            return None
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})

    def stretch(self) -> float:
        """The player's own time stretch (1 when none or not a number)."""
        try:
            return float(self.stretch_factor or 1.0)
        except (TypeError, ValueError):
            return 1.0


@dataclass(frozen=True)
class Decision:
    """The operator's accept / edit / reject of a proposal (decisions/decision_NN.json)."""

    proposal_id: str | None
    trial: int | None
    decision: str
    params: Mapping[str, Any] | None = None  # the params the next trial runs (None: reject)
    proposed: Mapping[str, Any] | None = None
    proposal_status: str | None = None
    time: str = ""
    note: str = ""
    check: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @classmethod
    def from_record(cls, d: Mapping[str, Any]) -> Decision:
        names = [f.name for f in fields(cls) if f.name != "extra"]
        kw = {n: d[n] for n in names if n in d}
        kw.setdefault("proposal_id", None)
        kw.setdefault("trial", None)
        kw["decision"] = str(d.get("decision", ""))
        return cls(**kw, extra={k: v for k, v in d.items() if k not in names})

    def to_manifest(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        if out["check"] is None:
            del out["check"]
        return {**out, **self.extra}

    def rollout_params(self) -> RolloutParams | None:
        """The accepted or edited params (None for a rejection)."""
        from zeno_session.adapt import RolloutParams

        return RolloutParams.from_dict(dict(self.params)) if self.params else None


#: step -> its record class
TAKE_TYPES: dict[str, type[_Take]] = {c.STEP: c for c in (TrainerTake, DmpTake, RobotTake,
                                                            SubjectTake, ScoreTake)}


def typed_take(rec: TakeRecord | None) -> Any:
    """The typed record of a take (its step's class), or None."""
    return None if rec is None else TAKE_TYPES[rec.step].from_record(rec)


__all__ = ["ANGLES_FILE", "COMMAND_FILE", "FEEDBACK_FILE", "MODEL_FILE", "PLAYBACK_FILE",
           "SCORE_FILE", "SENT_FILE", "SERIES_FILES", "SKELETON_FILE", "TAKE_TYPES", "Decision",
           "DmpTake", "Playback", "RobotTake", "ScoreFile", "ScoreTake", "SubjectTake",
           "TrainerTake", "TrialSetup", "gesture_ref", "typed_take"]
