"""Typed, frozen records of a trial's takes and decisions (SPEC §8): what crosses layers.

Each take folder holds a manifest (`take.json`, see `store`); the app, the CLI and the
exports read a take through one of these records instead of by key: `TrainerTake`,
`DmpTake`, `RobotTake`, `SubjectTake`, `ScoreTake`, and the operator's `Decision`.
`from_record(store.TakeRecord)` reads a manifest, `to_manifest()` gives it back (keys this
version does not know are kept in `extra`, so a newer folder's manifest round-trips).
Only this module and `store` know manifest keys and the file names inside a take.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from zeno_session.session.store import TakeRecord, read_json

if TYPE_CHECKING:
    from zeno_session.adapt import RolloutParams
    from zeno_session.dmp import FitParams
    from zeno_session.score import Score, ScoreParams

#: file names inside a take folder
ANGLES_FILE, SKELETON_FILE, MODEL_FILE = "angles.csv", "skeleton.csv", "model.json"
COMMAND_FILE, SENT_FILE, FEEDBACK_FILE = "command.csv", "sent.csv", "feedback.csv"
PLAYBACK_FILE, SCORE_FILE = "playback.json", "score.json"

_BASE = ("number", "folder", "extra", "present")
T = TypeVar("T", bound="_Take")


def _key(name: str) -> str:
    """A field's manifest key (`from_` is `from`)."""
    return name.rstrip("_")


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
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)
    #: the keys of the manifest it was read from (a key stored as null is written back)
    present: frozenset[str] | None = field(default=None, compare=False)

    @classmethod
    def from_record(cls: type[T], rec: TakeRecord) -> T:
        """The typed take of a `store.TakeRecord` (its manifest read by key here only)."""
        names = [f.name for f in fields(cls) if f.name not in _BASE]
        m = rec.manifest
        kw = {n: m[_key(n)] for n in names if _key(n) in m}
        known = {_key(n) for n in names} | {"step", "take"}
        extra = {k: v for k, v in m.items() if k not in known}
        return cls(number=rec.number, folder=rec.folder, extra=extra, present=frozenset(m),
                   **kw)

    def to_manifest(self) -> dict[str, Any]:
        """The manifest this record stands for (what `store.complete_take` writes)."""
        out: dict[str, Any] = {"step": self.STEP, "take": self.number}
        for f in fields(self):
            if f.name in _BASE:
                continue
            v, key = getattr(self, f.name), _key(f.name)
            if v is None and (key not in self.present if self.present is not None else
                              f.name in self.OPTIONAL
                              or f.name in ("format_version", "created", "completed")):
                continue
            out[key] = v
        return {**out, **self.extra}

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

    def rollout_params(self) -> RolloutParams | None:
        """The params the robot ran (or will run), None when not recorded."""
        from zeno_session.adapt import RolloutParams

        return RolloutParams.from_dict(dict(self.params)) if self.params else None

    @property
    def warning_list(self) -> list[str]:
        return list(self.warnings or [])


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
        from zeno_session.score import Score

        return Score.from_dict(read_json(self.score_file)["score"])

    def score_params(self) -> ScoreParams:
        from zeno_session.score import ScoreParams

        return ScoreParams.from_dict(dict(self.params or {}))

    def made_from(self, subject_take: int | None, robot_take: int | None) -> bool:
        """True when this score compares exactly these subject and robot takes."""
        return self.subject_take == subject_take and self.robot_take == robot_take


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


__all__ = ["TAKE_TYPES", "Decision", "DmpTake", "RobotTake", "ScoreTake", "SubjectTake",
           "TrainerTake", "typed_take"]
