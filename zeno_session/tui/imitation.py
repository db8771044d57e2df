"""Subject imitation screen: capture the subject's imitation with a progress bar, then score.

Video is processed by the capture module in a child process; this screen only shows its
progress and can cancel it (escape), so the app stays responsive throughout.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.markup import escape
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.widgets import Input, Label, ProgressBar

from zeno_session.tui.dialogs import FilePicker
from zeno_session.tui.driver import VIDEO_SUFFIXES
from zeno_session.tui.messages import JobProgress, SubjectCaptured
from zeno_session.tui.pose import PoseView, take_pose
from zeno_session.tui.step import JointPlots, StepScreen, guarded


class ImitationScreen(StepScreen):
    """Step 4: the subject's imitation becomes joint angles (a new take on each retake)."""

    STEP = "Subject imitation"
    FAIL_HINT = "[b]F3[/] picks another file · [b]F5[/] tries again"
    HELP_TITLE = "Subject imitation"
    HELP = (
        "The subject imitates the robot; their movement is read from the source below (a "
        "recorded skeleton file, a video file processed by MediaPipe in a child process, or "
        "`camera:N`).\n\n"
        "- **F5** captures (a retake adds a new take; the old ones are kept).\n"
        "- **F3** picks the file.\n"
        "- **escape** cancels a running capture (video extraction stops at once).\n"
        "- **F8** ends a live camera recording and keeps the frames recorded so far.\n"
        "- **F4** goes back to the robot replay.\n"
        "- **F6** goes back to the score of the take in use (after a cancelled retake).\n"
        "- **F7** plays or pauses the subject's stick figure; with the figure focused (tab), "
        "**space** does too and **←/→** step it a frame.\n\n"
        "When the capture ends, the score is computed and shown."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f5", "capture", "Capture", tooltip="Capture the subject's imitation and score it"),
        Binding("f3", "pick_file", "Pick file", tooltip="Choose the subject's recording"),
        Binding("escape", "cancel", "Cancel", tooltip="Stop the running capture"),
        Binding("f8", "finish", "Finish rec.", tooltip="End a live camera recording and keep it"),
        Binding("f4", "back", "Robot", tooltip="Back to the robot replay"),
        Binding("f6", "score", "Score", tooltip="Back to the score of the subject take in use"),
        Binding("f7", "pose", "Play pose", tooltip="Play or pause the subject's stick figure"),
    ]
    JOB = "subject"

    def body(self) -> ComposeResult:
        _kind, source = self.zapp.subject_source
        with Horizontal(id="subject-source"):
            yield Label("Subject source ")
            yield Input(source, placeholder="recording, video file or camera:0", id="source")
        yield ProgressBar(total=100, show_eta=True, id="progress")
        with Horizontal(classes="plots-row"):
            yield JointPlots(self.trial.hand, id="plots")
            yield PoseView("subject pose", id="pose")

    @guarded
    def on_mount(self) -> None:
        trial = self.trial
        layers = []
        if trial.used_take("robot") is not None:
            layers.append((trial.command(), "robot", "cyan"))
        if trial.used_take("subject") is not None:
            layers.append((trial.subject_angles(), "subject", "green"))
        self.query_one(JointPlots).show(layers)
        self.show_pose()
        self.query_one("#source", Input).focus()
        self.status("F5 captures the subject from the source above (F3 picks a file)")

    @on(Input.Submitted, "#source")
    def _submitted(self, event: Input.Submitted) -> None:
        self.action_capture()

    @guarded
    def action_capture(self) -> None:
        app = self.zapp
        if app.job_running(self.JOB):
            self.status("a capture is already running (escape cancels it)")
            return
        source = self.query_one("#source", Input).value.strip()
        if not source:
            self.status("[b red]no source[/]: type a path or press F3")
            return
        kind = "camera" if source.startswith("camera:") else (
            "video" if Path(source).suffix.lower() in VIDEO_SUFFIXES else "file")
        if kind == "camera":
            source = source.split(":", 1)[1]
        app.subject_source = (kind, source)
        stop = self.recording_stop(kind)
        self.query_one(ProgressBar).update(total=None, progress=0)
        what = "F8 finishes the recording, escape cancels" if stop else "escape cancels"
        self.status(f"capturing the subject from [b]{escape(source)}[/] … ({what})")
        app.run_job(self.JOB, app.driver.subject_job(self.trial, kind, source, stop), self,
                    done=SubjectCaptured)

    def on_job_progress(self, event: JobProgress) -> None:
        if event.job != self.JOB:
            return
        bar = self.query_one(ProgressBar)
        if event.total:
            bar.update(total=event.total, progress=event.done)
            self.status(f"processing … frame {event.done:.0f} of {event.total:.0f} "
                        "(escape cancels)")
        elif getattr(self, "_recording", None) is not None:
            self.status(f"recording … frame {event.done:.0f} (F8 finishes the recording, "
                        "escape cancels)")
        else:
            self.status(f"processing … frame {event.done:.0f} (escape cancels)")

    @guarded
    def on_subject_captured(self, event: SubjectCaptured) -> None:
        if event.cancelled or event.take is None:
            self.query_one(ProgressBar).update(total=100, progress=0)
            self.status("capture cancelled; nothing was saved. F5 captures again")
            return
        self.query_one(ProgressBar).update(total=100, progress=100)
        self.status(f"subject take {event.take.number} saved; scoring …")
        self.advance("score")

    @guarded
    def show_pose(self) -> None:
        """The subject take in use as a stick figure (nothing before the first take)."""
        found = take_pose(self.trial, "subject")
        if found is not None:
            self.query_one(PoseView).show_take([(found[0], "subject", "green")],
                                               note=f"from the {found[1]}")

    def action_pose(self) -> None:
        self.query_one(PoseView).action_toggle()

    def action_pick_file(self) -> None:
        app = self.zapp

        def picked(path: Path | None) -> None:
            if path is not None:
                self.query_one("#source", Input).value = str(path)

        app.push_screen(FilePicker(app.recordings_dir(), "Subject recording"), picked)

    def action_cancel(self) -> None:
        if self.zapp.cancel_job(self.JOB):
            self.status("cancelling the capture …")
        else:
            self.status("nothing to cancel")

    def job_ended(self, job: str) -> None:
        if job == self.JOB:  # a failed capture: the bar no longer claims to be working
            self.query_one(ProgressBar).update(total=100, progress=0)

    def action_back(self) -> None:
        if self.zapp.job_running(self.JOB):
            self.status("cancel the capture first (escape)")
            return
        self.zapp.goto("robot")

    @guarded
    def action_score(self) -> None:
        if self.zapp.job_running(self.JOB):
            self.status("cancel the capture first (escape)")
            return
        if self.trial.used_take("subject") is None:
            self.status("no subject take yet: [b]F5[/] captures one")
            return
        self.zapp.goto("score")
