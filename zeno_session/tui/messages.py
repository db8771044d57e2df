"""Typed messages that background jobs send to the UI (thread-safe `post_message`).

A job is a plain function `fn(progress, cancel) -> result` run in a thread worker: it
reports with `progress(done, total, text)` and stops when `cancel` (a threading.Event) is
set. It ends in exactly one message of its own type (one class per outcome, named for what
happened: `TrainerCaptured`, `Scored`, …, each with typed fields), built by the `done`
function given to `ZenoApp.run_job` and sent to the screen that started the job, which
handles it in `on_<message>`. An exception ends it in the app's single worker-error handler
instead (`app.ZenoApp.on_worker_state_changed`), which sends `JobFailed` with the exception.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from textual.message import Message

if TYPE_CHECKING:
    from zeno_session.adapt import Proposal, RolloutParams
    from zeno_session.dmp import DMP
    from zeno_session.session.records import RobotTake
    from zeno_session.session.session import Session, SessionSummary
    from zeno_session.session.store import TakeRecord
    from zeno_session.trajectory import AngleTrajectory


class JobProgress(Message):
    """A job advanced: `done` of `total` units, with a short status `text`."""

    def __init__(self, job: str, done: float, total: float, text: str = "") -> None:
        super().__init__()
        self.job = job
        self.done = done
        self.total = total
        self.text = text

    @property
    def fraction(self) -> float:
        return 0.0 if not self.total else max(0.0, min(1.0, self.done / self.total))


class JobFailed(Message):
    """Job `job` raised `error`; `title` and `text` are what the operator is told
    (`errors.describe_error`)."""

    def __init__(self, job: str, error: BaseException, title: str, text: str) -> None:
        super().__init__()
        self.job = job
        self.error = error
        self.title = title
        self.text = text


# -- one message per worker outcome -------------------------------------------------------
class RobotConnected(Message):
    """The robot of `session` answered and is connected (the app keeps it if the session is
    still the open one)."""

    def __init__(self, session: Session, robot: Any) -> None:
        super().__init__()
        self.session = session
        self.robot = robot


class SessionsListed(Message):
    """The earlier sessions under the sessions root, newest first."""

    def __init__(self, sessions: list[SessionSummary]) -> None:
        super().__init__()
        self.sessions = sessions


class _Captured(Message):
    """A capture ended: its new take, or None (and `cancelled`) when the operator stopped it."""

    def __init__(self, take: TakeRecord | None, cancelled: bool = False) -> None:
        super().__init__()
        self.take = take
        self.cancelled = cancelled


class TrainerCaptured(_Captured):
    """The trainer's demonstration became a new trainer take (or was cancelled)."""


class SubjectCaptured(_Captured):
    """The subject's imitation became a new subject take (or was cancelled)."""


class DmpFitted(Message):
    """A DMP was learned (again) from the trainer take in use: `take` is the new DMP take."""

    def __init__(self, take: TakeRecord) -> None:
        super().__init__()
        self.take = take


class DmpLoaded(Message):
    """The DMP in use, its fit error and the parameters the DMP screen starts from
    (`raised_from`: the planned tau when it was raised for the speed limits, else None)."""

    def __init__(self, model: DMP, rmse: dict[str, float], params: RolloutParams,
                 raised_from: float | None) -> None:
        super().__init__()
        self.model = model
        self.rmse = rmse
        self.params = params
        self.raised_from = raised_from


class PreviewReady(Message):
    """A live re-plot of edit number `seq`: the rollout of `params` with basis width `width`,
    its limit violations, and whether slowing down (F7) can fix them."""

    def __init__(self, seq: int, params: RolloutParams, width: float, model: DMP,
                 trajectory: AngleTrajectory | None, violations: list[str],
                 fixable: bool) -> None:
        super().__init__()
        self.seq = seq
        self.params = params
        self.width = width
        self.model = model
        self.trajectory = trajectory
        self.violations = violations
        self.fixable = fixable


class ReplayEnded(Message):
    """The robot replay ended (played, stopped or faulted): the robot take it recorded."""

    def __init__(self, take: RobotTake, cancelled: bool = False) -> None:
        super().__init__()
        self.take = take
        self.cancelled = cancelled


class Scored(Message):
    """The subject take in use was scored (`take`, a score take) and adapted (`proposal`)."""

    def __init__(self, take: TakeRecord, proposal: Proposal) -> None:
        super().__init__()
        self.take = take
        self.proposal = proposal


class Exported(Message):
    """The session workbook and its PDF report were written."""

    def __init__(self, workbook: Path, report: Path) -> None:
        super().__init__()
        self.workbook = workbook
        self.report = report


class ReportWritten(Message):
    """The session's PDF report was written."""

    def __init__(self, report: Path) -> None:
        super().__init__()
        self.report = report


class RobotSamples(Message):
    """Live replay frames since the last message: (t, commanded, present) each, degrees by
    joint column (present holds only the joints read in that frame)."""

    def __init__(self, samples: list[tuple[float, dict[str, float], dict[str, float]]]) -> None:
        super().__init__()
        self.samples = samples
