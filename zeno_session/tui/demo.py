"""Trainer demonstration screen: capture the ideal gesture, look at its joint angles, accept."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.markup import escape
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.widgets import ProgressBar

from zeno_session.tui.dialogs import FilePicker
from zeno_session.tui.driver import VIDEO_SUFFIXES
from zeno_session.tui.messages import DmpFitted, JobProgress, TrainerCaptured
from zeno_session.tui.pose import PoseView, take_pose
from zeno_session.tui.step import JointPlots, StepScreen, guarded


class DemoScreen(StepScreen):
    """Step 1: the trainer's demonstration becomes joint angles (a new take on each retake)."""

    STEP = "Trainer demonstration"
    FAIL_HINT = "[b]F3[/] picks another file · [b]r[/] tries again"
    HELP_TITLE = "Trainer demonstration"
    HELP = (
        "The trainer's gesture is read from the chosen source (a bundled gesture, a recorded "
        "skeleton file, a video through MediaPipe, or a camera) and turned into the four arm "
        "angles of SPEC §3, drawn here over time.\n\n"
        "- **a** accepts it and goes on to the DMP (learned now unless the bundled gesture "
        "already carries one).\n"
        "- **r** records it again from the same source (a retake: the old take is kept).\n"
        "- **f3** picks another file and captures from it.\n"
        "- **escape** cancels a capture that is running (video extraction stops).\n"
        "- **f8** ends a live camera recording and keeps the frames recorded so far.\n"
        "- **space** plays or pauses the stick figure (front and side), **←/→** step it a "
        "frame (while it has the focus; tab moves it there)."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("a", "accept", "Accept", tooltip="Use this demonstration and learn the DMP"),
        Binding("r", "retake", "Retake", tooltip="Capture the trainer again (old take kept)"),
        Binding("f3", "pick_file", "Other file", tooltip="Capture from another recording"),
        Binding("escape", "cancel", "Cancel capture", tooltip="Stop the running capture"),
        Binding("f8", "finish", "Finish recording",
                tooltip="End a live camera recording and keep it"),
    ]
    JOB = "trainer"

    def body(self) -> ComposeResult:
        yield ProgressBar(total=100, show_eta=False, id="progress")
        with Horizontal(classes="plots-row"):
            yield JointPlots(self.zapp.trial.hand if self.zapp.trial else "right", id="plots")
            yield PoseView("trainer pose", id="pose")

    @guarded
    def on_mount(self) -> None:
        self.query_one(PoseView).focus()
        trial = self.zapp.trial
        if trial is not None and trial.used_take("trainer") is not None:
            self.show_take()
        else:
            self.capture()

    # -- capture -------------------------------------------------------------------------
    @guarded
    def capture(self) -> None:
        app = self.zapp
        if app.job_running(self.JOB):
            self.status("a capture is already running (escape cancels it)")
            return
        kind, source = app.trainer_source
        if not source.strip():
            self.status(f"no bundled recording of [b]{escape(self.trial.gesture)}[/]: press "
                        "[b]f3[/] to pick the trainer's file")
            return
        stop = self.recording_stop(kind)
        self.query_one(ProgressBar).update(total=100, progress=0)
        hint = " — [b]F8[/] finishes the recording" if stop is not None else ""
        self.status(f"capturing the trainer from [b]{escape(source)}[/] ({kind}) …{hint}")
        app.run_job(self.JOB, app.driver.trainer_job(self.trial, kind, source, stop), self,
                    done=TrainerCaptured)

    def on_job_progress(self, event: JobProgress) -> None:
        if event.job == self.JOB:
            bar = self.query_one(ProgressBar)
            if event.total:
                bar.update(total=event.total, progress=event.done)
                self.status(f"capturing … {event.done:.0f}/{event.total:.0f} frames")
            else:
                self.status(f"recording … frame {event.done:.0f} (F8 finishes the recording, "
                            "escape cancels)")

    @guarded
    def on_dmp_fitted(self, event: DmpFitted) -> None:
        self.advance("dmp")

    @guarded
    def on_trainer_captured(self, event: TrainerCaptured) -> None:
        bar = self.query_one(ProgressBar)
        bar.update(total=100, progress=0 if event.cancelled else 100)
        self.show_take()
        if event.cancelled:
            self.status("capture cancelled, nothing saved; the previous take (if any) is "
                        "still in use — [b]r[/] captures again")

    @guarded
    def show_take(self) -> None:
        trial = self.trial
        take = trial.trainer_take()
        if take is None:
            self.status("no trainer take yet: press [b]r[/] to capture")
            return
        angles = trial.trainer_angles()
        arm = take.arm or trial.hand
        if arm not in angles.arms and angles.arms:
            arm = angles.arms[0]
        self.query_one(JointPlots).show([(angles, "trainer", "cyan")], arm=arm)
        found = take_pose(trial, "trainer")
        if found is not None:
            self.query_one(PoseView).show_take([(found[0], "trainer", "cyan")],
                                               note=f"from the {found[1]}")
        src = take.source_label
        nan = take.nan_fraction
        extra = f", {100 * nan:.0f}% untracked" if isinstance(nan, float) else ""
        self.status(f"trainer take {take.number} from [b]{escape(str(src))}[/]: "
                    f"{len(angles)} samples, {angles.duration:.1f} s{extra}.  "
                    "[b]a[/] accept · [b]r[/] retake")

    # -- actions -------------------------------------------------------------------------
    @guarded
    def action_accept(self) -> None:
        app = self.zapp
        if app.job_running(self.JOB):
            self.status("wait for the capture to finish (or escape to cancel)")
            return
        trial = self.trial
        take = trial.used_take("trainer")
        if take is None:
            self.status("nothing to accept yet: capture first ([b]r[/])")
            return
        trial.session.log("trainer_accepted", trial=trial.number, take=take.number)
        if trial.used_take("dmp") is None or "dmp" in trial.stale_steps():
            app.run_job("fit", lambda progress, cancel: trial.fit(cancel=cancel), self,
                        done=lambda take, _cancelled: DmpFitted(take))
            self.status("learning the DMP …")
        else:
            self.advance("dmp")

    def action_retake(self) -> None:
        self.capture()

    def action_pick_file(self) -> None:
        app = self.zapp

        def picked(path: Path | None) -> None:
            if path is None:
                return
            kind = "video" if path.suffix.lower() in VIDEO_SUFFIXES else "file"
            app.trainer_source = (kind, str(path))
            self.capture()

        app.push_screen(FilePicker(app.recordings_dir(), "Trainer recording"), picked)

    def action_cancel(self) -> None:
        if self.zapp.cancel_job(self.JOB):
            self.status("cancelling the capture …")
        else:
            self.status("nothing to cancel")
