"""The app's bridge to the session engine: engine calls wrapped as jobs, and the defaults.

Plain Python (no Textual): each `*_job` returns a function `fn(progress, cancel)` that the
app runs in a thread worker. Everything here is a call into `zeno_session.session.engine`
(or the robot it drives); the science lives there. The replay job also hands each frame's
commanded and present angles (which the player reports with its progress) to a callback,
so the replay screen can draw them while the robot streams.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from zeno_session.adapt import Proposal
    from zeno_session.session.session import SessionSummary
    from zeno_session.session.store import TakeRecord

Progress = Callable[[float, float, str], None]
Job = Callable[[Progress, threading.Event], Any]

#: file suffixes taken as video by the file picker and the source chooser
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")
#: subject code the embedded default proposes (a pseudonym: letters + digits)
DEFAULT_SUBJECT = "DEMO01"


class ScoredTake(NamedTuple):
    """What the score job returns: the new score take and the adaptation proposal."""

    take: TakeRecord
    proposal: Proposal


class ExportedFiles(NamedTuple):
    """What the export job returns: the session workbook and its PDF report."""

    workbook: Path
    report: Path


class Driver:
    """Engine calls for one app: where sessions and assets are, and how robots are made."""

    def __init__(self, sessions_root: Path, assets: Path,
                 robot_factory: Callable[..., Any] | None = None, realtime: bool = True,
                 robot_config: Path | None = None) -> None:
        self.sessions_root = sessions_root
        self.assets = assets
        self.robot_factory = robot_factory
        self.realtime = realtime
        self.robot_config = robot_config  # None: the default (assets/zeno.toml)

    # -- what is bundled ---------------------------------------------------------------
    def recordings_dir(self) -> Path:
        d = self.assets / "recordings"
        return d if d.is_dir() else self.assets

    def recordings(self) -> list[Path]:
        """Bundled recordings (files under assets/recordings), sorted by name."""
        d = self.assets / "recordings"
        if not d.is_dir():
            return []
        return sorted(p for p in d.rglob("*") if p.is_file() and not p.name.startswith(".")
                      and not p.name.endswith((".md", ".json", ".txt.license")))

    def bundled_gestures(self) -> list[str]:
        """Names of the gestures in the bundled library (assets/gestures/<name>/)."""
        d = self.assets / "gestures"
        if not d.is_dir():
            return []
        return sorted(p.name for p in d.iterdir() if p.is_dir() and not p.name.startswith("."))

    def gesture_sources(self, gesture: str) -> set[str]:
        """Recordings (resolved paths) the bundled `gesture`'s versions were learned from, as
        the gesture library records them (provenance.recording, relative to assets/recordings)."""
        from zeno_session.session.library import list_gestures

        return {str((self.assets / "recordings" / g.provenance["recording"]).resolve())
                for g in list_gestures(self.assets / "gestures", all_versions=True)
                if g.name == gesture and isinstance(g.provenance.get("recording"), str)}

    def _matching(self, gesture: str, role: str, exclude: set[str]) -> list[Path]:
        """Bundled recordings whose name mentions `gesture`: skeleton files before videos,
        names containing `role` first; never one in `exclude`."""
        recs = [p for p in self.recordings() if str(p.resolve()) not in exclude]
        key = gesture.replace("_", "").lower()[:4]
        pool = [p for p in recs if key and key in p.name.replace("_", "").lower()]
        return sorted(pool, key=lambda p: (p.suffix.lower() in VIDEO_SUFFIXES,
                                           role not in p.name.lower(), p.name))

    def default_trainer(self, gesture: str = "wave") -> tuple[str, str]:
        """(kind, source) for the trainer: the bundled gesture, else a bundled recording of
        it, else nothing (the operator picks a file)."""
        if gesture in self.bundled_gestures():
            return "bundled", gesture
        recs = self._matching(gesture, "trainer", set())
        return ("file", str(recs[0])) if recs else ("file", "")

    def default_subject(self, gesture: str, trainer_source: str = "") -> str:
        """A bundled recording of `gesture` for the subject's imitation: not the recording
        the trainer's demonstration came from."""
        exclude = self.gesture_sources(gesture) | {str(Path(trainer_source).resolve())
                                                   if trainer_source else ""}
        recs = self._matching(gesture, "subject", exclude)
        return str(recs[0]) if recs else ""

    # -- sessions ----------------------------------------------------------------------
    def list_sessions(self) -> list[SessionSummary]:
        """Earlier sessions under the root, newest first (for the reopen table)."""
        from zeno_session.session import Session

        return Session.list(self.sessions_root)[::-1]

    def create_session(self, subject_code: str, operator: str, robot: str, port: str | None,
                       baud: int | None) -> Any:
        from zeno_session.session import Session

        return Session.create(self.sessions_root, subject_code, operator=operator, robot=robot,
                              port=port, baud=baud, robot_config=self.robot_config)

    def open_session(self, folder: Path) -> Any:
        from zeno_session.session import Session

        return Session.open(folder)

    def make_robot(self, session: Any) -> Any:
        """The robot for `session`: the injected factory's, else the engine's (connected)."""
        if self.robot_factory is not None:
            robot = self.robot_factory(session)
        else:
            robot = session.make_robot()
        robot.connect()
        return robot

    # -- jobs --------------------------------------------------------------------------
    @staticmethod
    def _progress(progress: Progress, text: str) -> Callable[..., None]:
        def cb(done: float, total: float | None = None, *_: Any) -> None:
            progress(float(done), float(total or 0.0), text)
        return cb

    def _capture_job(self, capture: Callable[..., Any], kind: str, source: str,
                     text: str, stop: threading.Event | None = None) -> Job:
        """`capture(src, progress=, cancel=, stop=)` as a job; a capture the operator
        cancelled (video: the child was ended) returns None instead of failing. `stop` ends a
        live camera recording and keeps its frames."""
        def job(progress: Progress, cancel: threading.Event) -> Any:
            src = f"camera:{source}" if kind == "camera" else source
            try:
                return capture(src, progress=self._progress(progress, text), cancel=cancel,
                               stop=stop)
            except Exception:
                if cancel.is_set():
                    return None  # cancelled by the operator: not an error
                raise
        return job

    def trainer_job(self, trial: Any, kind: str, source: str,
                    stop: threading.Event | None = None) -> Job:
        """Capture the trainer's demonstration from a bundled gesture, a file, video or camera."""
        if kind == "bundled":
            return lambda progress, cancel: trial.capture_trainer(gesture_name=source)
        return self._capture_job(trial.capture_trainer, kind, source, "trainer", stop)

    def subject_job(self, trial: Any, kind: str, source: str,
                    stop: threading.Event | None = None) -> Job:
        """Capture the subject's imitation (video runs in the capture child process)."""
        return self._capture_job(trial.capture_subject, kind, source, "subject", stop)

    def replay_job(self, trial: Any, robot: Any,
                   on_sample: Callable[[float, dict[str, float], dict[str, float]], None],
                   rollout_params: Any = None) -> Job:
        """Roll out (when the trial has no command yet) and play it; `cancel` stops the robot."""
        def job(progress: Progress, cancel: threading.Event) -> Any:
            if rollout_params is not None or trial.used_take("robot") is None:
                trial.rollout(rollout_params)
            duration = max(trial.command().duration, 1e-9)

            def on_frame(done: float, total: float | None = None, goals: Any = None,
                         present: Any = None, *_: Any) -> None:
                progress(float(done) + 1, float(total or 0.0), "robot")
                if goals is not None and total:
                    on_sample(duration * float(done) / max(float(total) - 1, 1.0),
                              dict(goals), dict(present or {}))

            return trial.replay(robot, progress=on_frame, stop_event=cancel,
                                realtime=self.realtime)
        return job

    def score_job(self, trial: Any) -> Callable[[Progress, threading.Event], ScoredTake]:
        """Score the subject against what the robot did (`Trial.score`), then propose."""
        def job(progress: Progress, cancel: threading.Event) -> ScoredTake:
            progress(0, 2, "scoring")
            take = trial.score()
            progress(1, 2, "proposal")
            proposal = trial.propose()
            progress(2, 2, "done")
            return ScoredTake(take, proposal)
        return job

    def export_job(self, session: Any) -> Callable[[Progress, threading.Event], ExportedFiles]:
        """session.xlsx (with its charts) and report.pdf, both inside the session folder."""
        def job(progress: Progress, cancel: threading.Event) -> ExportedFiles:
            xlsx = session.export_xlsx(progress=self._progress(progress, "export"), cancel=cancel)
            return ExportedFiles(xlsx, session.write_report())
        return job

    def report_job(self, session: Any) -> Job:
        """The session's PDF report (report.pdf inside the session folder)."""
        return lambda progress, cancel: session.write_report()


def _model_for(trial: Any, width: float | None, model: Any = None) -> Any:
    """The DMP in use (`model` when the screen holds it already, else read from the trial),
    refit in memory with basis width `width` when that differs (`DMP.with_width`)."""
    model = trial.model() if model is None else model
    if width is not None and abs(float(width) - float(model.params["width"])) > 1e-12:
        model = model.with_width(float(width))
    return model


def preview(trial: Any, params: Any, width: float | None = None, *,
            model: Any = None) -> tuple[Any, Any, list[str]]:
    """(model, rollout, limit violations) for `params`, with the basis width `width` if given.

    Nothing is saved and nothing moves: the DMP in use (`model` if given, so a live re-plot
    does not read model.json again) is rolled out and checked by the engine's limit check.
    """
    from zeno_session.adapt import check_params

    model = _model_for(trial, width, model)
    violations, traj = check_params(model, params, trial.session.robot_config, arm=trial.hand)
    return model, traj, list(violations)


def slow_to_limits(trial: Any, params: Any, width: float | None = None, *,
                   model: Any = None) -> Any:
    """`params` with tau enlarged just enough for the robot's speed limits (engine's rule),
    or None when slowing down alone cannot make the rollout safe."""
    from zeno_session.adapt import stretch_for_speed

    return stretch_for_speed(_model_for(trial, width, model), params,
                             trial.session.robot_config, arm=trial.hand)
