"""What a report shows, read from a session folder (SPEC §13): typed records, no drawing.

Only the takes in use are shown (the robot command and feedback, the subject's angles, the
score), with every proposal and decision of each trial. Reading never writes to the folder.
A damaged file does not stop the report: what it would have given is left out and described
in `problems` (without its path). Nothing that can name a person is carried: no operator,
no notes, no recording file names, no folder names; the subject code is the only identifier.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zeno_session.adapt import Proposal, RolloutParams
from zeno_session.errors import InputError
from zeno_session.session import store
from zeno_session.session.records import Decision, ScoreFile, TrialSetup, typed_take
from zeno_session.trajectory import AngleTrajectory, read_angles_csv


@dataclass(frozen=True)
class TrialReport:
    """One trial as the report shows it (the takes in use)."""

    number: int
    gesture: str
    hand: str
    weight_lb: float | None
    created: str
    takes: dict[str, int | None]
    n_takes: dict[str, int]
    command: AngleTrajectory | None = None
    feedback: AngleTrajectory | None = None
    subject: AngleTrajectory | None = None
    score: Any = None  # zeno_session.score.Score
    params: RolloutParams | None = None
    requested: RolloutParams | None = None
    limit_notes: tuple[str, ...] = ()
    robot_status: str = ""
    robot_message: str = ""
    scored: str = ""
    #: what the score compared the subject with: "feedback" (measured) or "command"
    scored_against: str = ""
    library: str = ""
    proposals: tuple[Proposal, ...] = ()
    decisions: tuple[Decision, ...] = ()
    problems: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        """"wave, right hand, 5 lb"."""
        load = "" if self.weight_lb is None else f", {self.weight_lb:g} lb"
        return f"{self.gesture}, {self.hand} hand{load}"

    def decision_for(self, proposal: Proposal) -> Decision | None:
        """The last decision recorded on `proposal` (None: not decided)."""
        found = [d for d in self.decisions if d.proposal_id == proposal.id]
        return found[-1] if found else None


@dataclass(frozen=True)
class SessionReport:
    """A session as the report shows it: the subject code, dates and the trials."""

    subject_code: str
    created: str
    normalize: str
    trials: tuple[TrialReport, ...]
    problems: tuple[str, ...] = ()

    @property
    def scored(self) -> list[TrialReport]:
        """Trials with a readable score, in order."""
        return [t for t in self.trials if t.score is not None]


def _used(tdir: Path, step: str, used: dict[str, Any]) -> tuple[Any, int]:
    """The typed take of `step` in use (None) and how many complete takes the step has."""
    takes = store.list_takes(tdir, step)
    n = used.get(step)
    return typed_take(next((t for t in takes if t.number == n), None)), len(takes)


def _angles(take: Any, file: str, what: str, problems: list[str]) -> AngleTrajectory | None:
    """The trajectory in the take's `file` (an attribute: `command_file`, ...), if any."""
    path = getattr(take, file, None)
    if path is None or not path.is_file():
        return None
    try:
        return read_angles_csv(path)
    except InputError as exc:
        problems.append(f"{what} (take {take.number}) cannot be read: {exc.message}")
        return None


def _arm(traj: AngleTrajectory | None, hand: str) -> AngleTrajectory | None:
    if traj is None:
        return None
    return traj.arm(hand) if hand in traj.arms else traj


def _records(tdir: Path, kind: str, problems: list[str]) -> list[dict[str, Any]]:
    damaged: list[InputError] = []
    out = store.decision_files(tdir, kind, damaged)
    for exc in damaged:
        number = Path(exc.source).stem.split("_")[-1]
        problems.append(f"{kind} {number} cannot be read: {exc.message}")
    return out


def read_trial(n: int, tdir: Path) -> TrialReport:
    """Trial `n` from its folder; `InputError` only when trial.json itself is unreadable."""
    setup = TrialSetup.from_record(store.read_json(tdir / store.TRIAL_FILE))
    used = setup.used or {}
    if not isinstance(used, dict):
        raise InputError(tdir / store.TRIAL_FILE, "its 'used' is not a mapping of step to take")
    problems: list[str] = []
    takes: dict[str, int | None] = {}
    counts: dict[str, int] = {}
    rec: dict[str, Any] = {}
    for step in store.STEPS:
        rec[step], counts[step] = _used(tdir, step, used)
        takes[step] = rec[step].number if rec[step] else None
    hand = str(setup.hand if setup.hand is not None else "right")
    robot = rec["robot"]
    score = None
    scored = against = ""
    if rec["score"] is not None:
        try:
            doc = ScoreFile.read(rec["score"].score_file)
            score = doc.score
            scored = str(rec["score"].completed or "")
            against = str(doc.robot_series or "")
        except (InputError, KeyError, TypeError, ValueError) as exc:
            why = exc.message if isinstance(exc, InputError) else f"incomplete ({exc})"
            problems.append(f"score (take {rec['score'].number}) cannot be read: {why}")
    proposals = []
    for d in _records(tdir, "proposal", problems):
        try:
            proposals.append(Proposal.from_dict(d))
        except (KeyError, TypeError, ValueError) as exc:
            problems.append(f"a proposal is incomplete ({exc})")
    weight = setup.weight_lb
    return TrialReport(
        number=n, gesture=str(setup.gesture if setup.gesture is not None else ""), hand=hand,
        weight_lb=None if weight is None else float(weight),
        created=str(setup.created or ""), takes=takes, n_takes=counts,
        command=_arm(_angles(robot, "command_file", "robot command", problems), hand),
        feedback=_arm(_angles(robot, "feedback_file", "robot feedback", problems), hand),
        subject=_arm(_angles(rec["subject"], "angles_file", "subject angles", problems), hand),
        score=score,
        params=robot.rollout_params() if robot else None,
        requested=(RolloutParams.from_dict(dict(robot.requested_params))
                   if robot and robot.requested_params else None),
        limit_notes=tuple(str(x) for x in (robot.limit_notes if robot else None) or ()),
        robot_status=str(robot.status or "") if robot else "",
        robot_message=str(robot.playback_message or "") if robot else "",
        scored=scored, scored_against=against, library=setup.library_label,
        proposals=tuple(proposals),
        decisions=tuple(Decision.from_record(d) for d in _records(tdir, "decision", problems)),
        problems=tuple(problems))


def read_session(session_dir: str | os.PathLike[str]) -> SessionReport:
    """The report's view of a session folder (`InputError` if it is not one)."""
    folder = Path(session_dir)
    info = store.read_session_info(folder)  # also refuses a folder of a newer format
    if "subject_code" not in info:
        raise InputError(folder / store.SESSION_FILE, "has no 'subject_code'")
    trials: list[TrialReport] = []
    problems: list[str] = []
    for n, tdir in store.trial_dirs(folder):
        try:
            trials.append(read_trial(n, tdir))
        except InputError as exc:
            problems.append(f"trial {n} cannot be read: {exc.message}")
        except (AttributeError, KeyError, TypeError, ValueError) as exc:  # JSON of a wrong shape
            problems.append(f"trial {n} cannot be read: a file has an unexpected shape "
                            f"({type(exc).__name__}: {exc})")
    return SessionReport(subject_code=str(info["subject_code"]),
                         created=str(info.get("created", "")),
                         normalize=str((info.get("score") or {}).get("normalize") or "robot"),
                         trials=tuple(trials), problems=tuple(problems))


def problems_of(report: SessionReport) -> list[str]:
    """Every problem met while reading, each prefixed by its trial."""
    return [*report.problems,
            *(f"trial {t.number}: {p}" for t in report.trials for p in t.problems)]


