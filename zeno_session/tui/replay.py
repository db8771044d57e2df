"""Robot replay screen: play the rollout, watch commanded vs present position live, stop.

The e-stop (x or F9) is an app binding and works here and on every other screen; `s` is a
soft stop of the stream. A robot fault ends the replay with a clear message; the feedback
logged so far is kept by the engine.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from rich.markup import escape
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.widgets import ProgressBar

from zeno_session.session.records import RobotTake
from zeno_session.tui.messages import JobProgress, ReplayEnded, RobotSamples
from zeno_session.tui.pose import PoseView, robot_layers, robot_live
from zeno_session.tui.step import JOINTS, JointPlots, StepScreen, guarded

if TYPE_CHECKING:
    from zeno_session.session.store import TakeRecord

SAMPLE_INTERVAL = 0.05  # at most 20 live samples a second reach the UI
REDRAW_INTERVAL = 0.1
POSE_EVERY = 2  # the live stick figure is redrawn on every 2nd redraw (5 a second)


def outcome(take: RobotTake) -> str:
    """A robot take's status and the player's message as one phrase (markup).

    The player's message usually starts with the status word ("played 246 frames …");
    it is not said twice.
    """
    state = str(take.status if take.status is not None else "planned")
    msg = str(take.playback_message or "").strip()
    if msg.lower().startswith(state.lower()):
        msg = msg[len(state):].lstrip(" :,")
    return f"[b]{escape(state)}[/]" + (f" {escape(msg)}" if msg else "")


class _Live:
    """Samples received so far: time and, per joint, commanded and present degrees."""

    def __init__(self, columns: tuple[str, ...]) -> None:
        self.columns = columns
        self.t: list[float] = []
        self.cmd: list[list[float]] = []
        self.present: list[list[float]] = []
        self._held: dict[str, float] = {}

    def add(self, t: float, cmd: dict[str, float], present: dict[str, float]) -> None:
        # the player reads joints round-robin: hold each joint's last read for the plot
        self._held.update(present)
        self.t.append(t)
        self.cmd.append([cmd.get(c, np.nan) for c in self.columns])
        self.present.append([self._held.get(c, np.nan) for c in self.columns])

    def trajectories(self) -> tuple[Any, Any]:
        from zeno_session.trajectory import AngleTrajectory

        t = np.asarray(self.t, float)
        t = t - t[0] if t.size else t
        keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.array([], bool)
        t = t[keep]
        c = np.asarray(self.cmd, float).reshape(-1, len(self.columns))[keep]
        p = np.asarray(self.present, float).reshape(-1, len(self.columns))[keep]
        return AngleTrajectory(t, self.columns, c), AngleTrajectory(t, self.columns, p)


class ReplayScreen(StepScreen):
    """Step 3: the DMP rollout on the robot (simulated by default)."""

    STEP = "Robot replay"
    FAIL_HINT = "[b]p[/] plays again · [b]b[/] back to the DMP"
    HELP_TITLE = "Robot replay"
    HELP = (
        "**p** rolls out the DMP with the parameters chosen on the DMP screen and plays it on "
        "the robot: it first moves to the start pose at a capped speed, then streams the "
        "trajectory. The plots show the commanded (cyan) and present (yellow) angle of each "
        "joint live; the bar shows progress.\n\n"
        "- **x** or **F9**: EMERGENCY STOP (torque off) — works on every screen, at any "
        "moment, also while you look at another screen.\n"
        "- **s**: stop the stream softly (the robot holds where it is).\n"
        "- **n**: on to the subject's imitation once the robot has played.\n"
        "- **b**: back to the DMP parameters.\n\n"
        "Beside the plots, the robot's arms (forward kinematics, front and side): live while "
        "it plays, then the take to replay with **space** and step with **←/→**."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("p", "play", "Play", tooltip="Roll out and play the gesture on the robot"),
        Binding("s", "stop", "Stop", tooltip="Stop the stream (soft; use x/F9 for e-stop)"),
        Binding("n", "next", "Subject", tooltip="Go on to the subject's imitation"),
        Binding("b", "back", "DMP", tooltip="Back to the DMP parameters"),
    ]
    JOB = "replay"

    def body(self) -> ComposeResult:
        yield ProgressBar(total=100, show_eta=False, id="progress")
        with Horizontal(classes="plots-row"):
            yield JointPlots(self.trial.hand, id="plots")
            yield PoseView("robot pose", id="pose")

    @guarded
    def on_mount(self) -> None:
        hand = self.trial.hand
        self._live = _Live(tuple(f"{hand}_{j}" for j in JOINTS))
        self._last_sample = 0.0
        self._buffer: list[tuple[float, dict[str, float], dict[str, float]]] = []
        self._dirty = False
        self._confirm_rearm = False
        self.set_interval(REDRAW_INTERVAL, self._redraw)
        self.show_recorded()

    @guarded
    def show_recorded(self) -> None:
        """Draw the command (and feedback) of the robot take in use, if any."""
        trial = self.trial
        take = trial.robot_take()
        if take is None:
            params = self.zapp.rollout_params or trial.planned_params
            self.status(f"ready: tau {params.tau:g}, amplitude {params.amplitude:g} — "
                        "press [b]p[/] to play on the robot")
            return
        command = trial.command()
        feedback = trial.feedback()
        self.query_one(JointPlots).show([(command, "commanded", "cyan"),
                                         (feedback, "present", "yellow")])
        self.query_one(PoseView).show_take(robot_layers(command, feedback),
                                           note="forward kinematics")
        if trial.robot_fault() is not None:  # never scored: the way on is a robot retake
            self.status(f"[b red]robot take {take.number} ended with a fault[/]: "
                        f"{outcome(take)} — [b]p[/] retakes the robot step")
            return
        warnings = take.warning_list
        note = (f" · [yellow]warning: {escape(str(warnings[0]))}[/]"
                + (f" (+{len(warnings) - 1} more in take.json)" if len(warnings) > 1 else "")
                if warnings else "")
        self.status(f"robot take {take.number}: {outcome(take)} — "
                    f"[b]p[/] play again · [b]n[/] subject{note}")

    # -- play ----------------------------------------------------------------------------
    @guarded
    def action_play(self) -> None:
        app = self.zapp
        if app.job_running(self.JOB):
            self.status("the robot is already playing (s stops, x/F9 e-stops)")
            return
        robot = app.robot
        if robot is None:
            app.connect_robot()
            self.status("connecting to the robot … press [b]p[/] again when it answers")
            return
        if getattr(robot, "estopped", False):
            if not self._confirm_rearm:
                self._confirm_rearm = True
                self.status("[b red]E-stop is active[/]: press [b]p[/] again to switch torque "
                            "on and play")
                return
            robot.torque(True)
        self._confirm_rearm = False
        self._live = _Live(self._live.columns)
        self._buffer = []
        self.query_one(ProgressBar).update(total=100, progress=0)
        params, app.rollout_params = app.rollout_params, None
        cancel = app.replay_stop_event()
        app.robot_moving = True
        app.refresh_bindings()
        self.status("[b]robot moving[/] — x/F9 EMERGENCY STOP, s stop")
        app.run_job(self.JOB, app.driver.replay_job(self.trial, robot, self._on_sample, params),
                    self, done=_replay_ended, cancel=cancel)

    def _on_sample(self, t: float, cmd: dict[str, float], present: dict[str, float]) -> None:
        """Called in the player thread for every frame: batched, 20 messages a second at most."""
        self._buffer.append((t, cmd, present))
        now = time.monotonic()
        if now - self._last_sample >= SAMPLE_INTERVAL:
            self._last_sample = now
            batch, self._buffer = self._buffer, []
            self.post_message(RobotSamples(batch))

    def on_robot_samples(self, event: RobotSamples) -> None:
        for t, cmd, present in event.samples:
            self._live.add(t, cmd, present)
        self._dirty = True

    def _redraw(self) -> None:
        if not self._dirty or len(self._live.t) < 2:
            return
        self._dirty = False
        cmd, present = self._live.trajectories()
        self.query_one(JointPlots).show([(cmd, "commanded", "cyan"), (present, "present",
                                                                      "yellow")])
        # the arms now, from the same samples (UI thread, 5 a second: the loop is not touched)
        self._pose_tick = (getattr(self, "_pose_tick", 0) + 1) % POSE_EVERY
        if self._pose_tick == 0 and self.zapp.robot_moving:  # late samples keep the take
            self.query_one(PoseView).show_live(
                robot_live(self._live.columns, self._live.cmd[-1], self._live.present[-1]),
                note=f"live · {self._live.t[-1]:.1f} s")

    def on_job_progress(self, event: JobProgress) -> None:
        if event.job == self.JOB and event.total:
            self.query_one(ProgressBar).update(total=event.total, progress=event.done)

    @guarded
    def on_replay_ended(self, event: ReplayEnded) -> None:
        app = self.zapp
        app.robot_moving = False
        app.refresh_bindings()
        take = event.take
        self.query_one(ProgressBar).update(total=100, progress=100)
        self.show_recorded()
        if take.status == "fault":
            app.show_error("Robot fault", str(take.playback_message
                                              or "the replay ended with a fault"))

    def job_ended(self, job: str) -> None:
        if job == self.JOB:
            self.zapp.robot_moving = False

    # -- other actions ---------------------------------------------------------------------
    def action_stop(self) -> None:
        if self.zapp.cancel_job(self.JOB):
            self.status("stopping the stream …")
        else:
            self.status("the robot is not playing")

    @guarded
    def action_next(self) -> None:
        trial = self.trial
        if self.zapp.job_running(self.JOB):
            self.status("wait for the replay to end (s stops it)")
            return
        if trial.robot_fault() is not None:
            self.status("[b red]the robot take in use ended with a fault[/]: it cannot be "
                        "scored — [b]p[/] retakes the robot step")
            return
        if not trial.robot_played():
            self.status("play the gesture on the robot first ([b]p[/])")
            return
        self.zapp.goto("subject")

    def action_back(self) -> None:
        if self.zapp.job_running(self.JOB):
            self.status("wait for the replay to end (s stops it)")
            return
        self.zapp.goto("dmp")


def _replay_ended(take: TakeRecord, cancelled: bool) -> ReplayEnded:
    """The replay job's message: the robot take it recorded, typed."""
    return ReplayEnded(RobotTake.from_record(take), cancelled)
