"""What every step screen shares: the banner line, status line, footer and joint plots."""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar, cast

import numpy as np
from rich.markup import escape
from textual.app import ComposeResult
from textual.containers import Grid, Horizontal
from textual.screen import Screen
from textual.widgets import Footer, Static

from zeno_session.errors import InputError, RobotError, describe_error
from zeno_session.trajectory import JOINT_PLAIN_NAMES
from zeno_session.tui.dialogs import estop_hint
from zeno_session.tui.messages import JobFailed
from zeno_session.tui.plot import LinePlot, Series

if TYPE_CHECKING:
    from zeno_session.session.session import Session
    from zeno_session.session.trial import Trial
    from zeno_session.tui.app import ZenoApp

JOINTS: tuple[str, ...] = ("alpha", "beta", "gamma", "theta")
JOINT_NAMES = JOINT_PLAIN_NAMES


def series_of(traj: Any, column: str, label: str, color: str = "") -> Series | None:
    """One column of an AngleTrajectory as a plot series (None when absent)."""
    if traj is None or column not in getattr(traj, "columns", ()):
        return None
    return Series(label, np.asarray(traj.time_s, float), np.asarray(traj.column(column), float),
                  color)


F = TypeVar("F", bound=Callable[..., Any])


def guarded(fn: F) -> F:
    """Run a screen handler; bad input or a robot fault (a damaged file on disk, a lost
    port) becomes the app's error message instead of an exception that ends the app."""
    @functools.wraps(fn)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(self, *args, **kwargs)
        except (InputError, RobotError, OSError) as exc:
            self.app.show_error(*describe_error(exc))
            return None
    return wrapper  # type: ignore[return-value]


class JointPlots(Grid):
    """Four plots, one per joint of one arm, in a 2 x 2 grid."""

    DEFAULT_CSS = """
    JointPlots { grid-size: 2 2; grid-gutter: 0 1; height: 1fr; min-height: 12; }
    JointPlots LinePlot { height: 1fr; }
    """

    def __init__(self, arm: str = "right", *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.arm = arm

    def compose(self) -> ComposeResult:
        for j in JOINTS:
            yield LinePlot(f"{self.arm}_{j} ({JOINT_NAMES[j]})", id=f"plot-{j}")

    def show(self, layers: list[tuple[Any, str, str]], arm: str | None = None) -> None:
        """Draw (trajectory, label, colour) layers on each joint plot of `arm`."""
        if arm:
            self.arm = arm
        for j in JOINTS:
            col = f"{self.arm}_{j}"
            series = [s for traj, label, color in layers
                      if (s := series_of(traj, col, label, color)) is not None]
            self.query_one(f"#plot-{j}", LinePlot).set_series(
                series, title=f"{col} ({JOINT_NAMES[j]})")


#: the trial's steps in order, as the banner names them (screen class attribute STEP)
STEPS: tuple[str, ...] = ("Trainer demonstration", "DMP", "Robot replay", "Subject imitation",
                          "Score")


class StepScreen(Screen[None]):
    """A step of the trial: banner (step, session, trial, gesture), body, status, footer."""

    HELP_TITLE = ""
    HELP = ""
    #: which of STEPS this screen is
    STEP = ""
    #: what the operator can do after a job of this screen failed (markup)
    FAIL_HINT = ""

    def compose(self) -> ComposeResult:
        with Horizontal(id="banner-row"):
            yield Static(self.banner(), id="banner")
            yield estop_hint()
        yield from self.body()
        yield Static("", id="status")
        yield Footer()

    def body(self) -> ComposeResult:
        yield from ()

    @property
    def zapp(self) -> ZenoApp:
        """The app, typed (every step screen runs in a `ZenoApp`)."""
        return cast("ZenoApp", self.app)

    @property
    def session(self) -> Session:
        """The app's open session: a step screen is only shown while one is open."""
        session = self.zapp.session
        if session is None:
            raise RuntimeError(f"{type(self).__name__} shown without an open session")
        return session

    @property
    def trial(self) -> Trial:
        """The app's current trial: a step screen is only shown while one is open."""
        trial = self.zapp.trial
        if trial is None:
            raise RuntimeError(f"{type(self).__name__} shown without an open trial")
        return trial

    def banner(self) -> str:
        app = self.zapp
        s, t = app.session, app.trial
        step = (f"[reverse] step {STEPS.index(self.STEP) + 1}/{len(STEPS)} {self.STEP} [/]  "
                if self.STEP in STEPS else "")
        if s is None:
            return step + "no session"
        text = f"{step}[b]{s.subject_code}[/b]"
        if t is not None:
            try:
                text += (f" · trial {t.number}: [b]{t.gesture}[/b], {t.hand} hand, "
                         f"{t.weight_lb:g} lb")
            except Exception:
                text += f" · trial {t.number}"
        robot = (s.info.get("robot") or {}).get("kind", "sim")
        text += " · robot: " + ("simulated" if robot == "sim" else f"serial {robot}")
        return text + f" · session {s.session_id}"

    def advance(self, step: str) -> None:
        """Go to `step` now if this screen is on top, else as soon as it is again."""
        if self.app.screen is self:
            self.zapp.goto(step)
        else:
            self._pending_step = step

    def on_screen_resume(self) -> None:
        step = getattr(self, "_pending_step", None)
        if step:
            self._pending_step = None
            self.zapp.goto(step)

    def recording_stop(self, kind: str) -> threading.Event | None:
        """A fresh 'finish recording' event for a live camera capture (None otherwise)."""
        self._recording = threading.Event() if kind == "camera" else None
        return self._recording

    def action_finish(self) -> None:
        """End a live camera recording; the frames so far are kept and saved as the take."""
        rec = getattr(self, "_recording", None)
        if rec is None or not self.zapp.job_running(getattr(self, "JOB", "")):
            self.status("no live camera recording is running (F8 ends one)")
            return
        rec.set()
        self.status("finishing the recording — the frames so far are kept …")

    def status(self, text: str) -> None:
        """Show a one-line status (markup allowed)."""
        self.query_one("#status", Static).update(text)

    def on_job_failed(self, event: JobFailed) -> None:
        hint = f" — {self.FAIL_HINT}" if self.FAIL_HINT else ""
        self.status(f"[b red]failed[/]: {escape(event.text)}{hint}")
        self.job_ended(event.job)

    def job_ended(self, job: str) -> None:
        """Hook: a job of this screen ended (finished, cancelled or failed)."""
