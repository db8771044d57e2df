"""`ZenoApp`: the operator's session app (SPEC §11) and `run_app()`, what `zeno-session` runs.

The app owns what outlives a screen: the open session (an engine object), the robot, and
the background jobs. Jobs are plain functions run in thread workers (`run_job`); each ends
in its own typed message (`messages.TrainerCaptured`, `messages.Scored`, …) sent to the
screen that started it, and every failure goes through the one `on_worker_state_changed`
handler, which shows a clear message (`errors.describe_error`), sends the screen
`messages.JobFailed` and keeps the session. E-stop is an app binding, so it works from
every screen.

No screen uses Textual's Header: in 8.2.8 it sets its title in a callback that raises
NoMatches (ending the app) when its screen is switched away before the callback runs, as
quick keys do; each screen's banner line names the app and the session instead.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from textual import events
from textual.app import App, SystemCommand
from textual.binding import Binding, BindingType
from textual.message import Message
from textual.message_pump import MessagePump
from textual.screen import Screen
from textual.widgets import Input
from textual.worker import Worker, WorkerState

from zeno_session import gc_pause
from zeno_session.errors import describe_error
from zeno_session.tui.dialogs import ErrorScreen, HelpScreen, bindings_markdown
from zeno_session.tui.driver import Driver
from zeno_session.tui.messages import JobFailed, JobProgress, RobotConnected

if TYPE_CHECKING:
    from zeno_session.adapt import Proposal, RolloutParams
    from zeno_session.session.session import Session
    from zeno_session.session.trial import Trial

R = TypeVar("R")
#: a job: fn(progress(done, total, text), cancel_event) -> result
Job = Callable[[Callable[[float, float, str], None], threading.Event], R]

#: seconds between two progress messages of one job (the last one always goes out)
PROGRESS_INTERVAL = 0.05
#: on quit, how long to wait for an e-stopped replay to record its take
QUIT_WAIT_S = 3.0
#: after a SIGTERM/SIGHUP/SIGINT, the process ends by this time even if the app does not
SIGNAL_EXIT_S = 5.0


@dataclass
class AppConfig:
    """What the app is built on; tests inject their own (paths, fake services)."""

    sessions_root: Path | None = None
    assets_dir: Path | None = None
    #: robot_factory(session) -> an unconnected robot; None = the engine's (simulated/serial)
    robot_factory: Callable[..., Any] | None = None
    #: play the robot trajectory in real time (False = as fast as the simulator allows)
    realtime: bool = True
    #: what the setup screen starts with (`zeno-session app --robot --port --baud --config`)
    robot: str = "sim"
    port: str | None = None
    baud: int | None = None
    robot_config: Path | None = None

    def resolved_sessions_root(self) -> Path:
        from zeno_session.paths import sessions_dir

        return self.sessions_root or sessions_dir()

    def resolved_assets(self) -> Path:
        from zeno_session.paths import assets_dir

        return self.assets_dir or assets_dir()


class ZenoApp(App[int]):
    """Keyboard-driven operator app over the session engine."""

    CSS_PATH = "app.tcss"
    TITLE = "zeno-session"
    SUB_TITLE = "robot-assisted imitation sessions"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f1", "help", "Help", tooltip="What this step is for and every key on it"),
        Binding("f9", "estop", "E-STOP", priority=True, id="estop",
                tooltip="Emergency stop: torque off at once (works on every screen)"),
        Binding("x", "estop_key", "E-STOP", priority=True, show=False, id="estop-x",
                tooltip="Emergency stop (when no text field has focus, or the robot moves)"),
        Binding("ctrl+c", "estop_ctrl_c", "E-STOP", priority=True, show=False,
                tooltip="Ctrl+C is an emergency stop here, as in the CLI (Ctrl+Q quits)"),
        Binding("f2", "history", "History", tooltip="All trials of this session"),
        Binding("ctrl+q", "quit", "Quit", tooltip="Leave the app (the session is saved)"),
    ]

    def get_driver_class(self) -> Any:
        """Textual's terminal driver, with the e-stop keys acted on in its input thread."""
        return estop_driver(super().get_driver_class(), self)

    def __init__(self, config: AppConfig | None = None) -> None:
        super().__init__()
        self.config = config or AppConfig()
        self.driver = Driver(self.config.resolved_sessions_root(), self.config.resolved_assets(),
                             self.config.robot_factory, self.config.realtime,
                             self.config.robot_config)
        self.session: Session | None = None  # the engine's open session
        self.trial: Trial | None = None  # the engine's current trial
        self.trainer_source: tuple[str, str] = self.driver.default_trainer("wave")
        self.subject_source: tuple[str, str] = ("file", "")
        #: params chosen on the DMP screen for the next replay
        self.rollout_params: RolloutParams | None = None
        self.pending_edit: Proposal | None = None  # a proposal being edited on the DMP screen
        self.robot: Any = None
        self._robot_moving = False
        self._jobs: dict[str, tuple[Worker[Any], threading.Event, MessagePump]] = {}
        self._replay_stop = threading.Event()
        self.errors_shown: list[str] = []  # every error message shown (tests read it)

    # -- start -------------------------------------------------------------------
    def on_mount(self) -> None:
        from zeno_session.tui.setup import SetupScreen

        self.push_screen(SetupScreen())
        gc_pause.freeze_startup_heap()

    def on_unmount(self) -> None:
        gc_pause.pause(self, False)

    @property
    def robot_moving(self) -> bool:
        """True while a replay runs (x is an e-stop then). Automatic garbage collection is
        off meanwhile (`gc_pause`): a collection holds the GIL, and the terminal input
        thread could not send the e-stop byte until it ends."""
        return self._robot_moving

    @robot_moving.setter
    def robot_moving(self, moving: bool) -> None:
        self._robot_moving = bool(moving)
        gc_pause.pause(self, self._robot_moving)

    # -- session and navigation --------------------------------------------------------
    def defaults(self) -> dict[str, str]:
        """What the setup form starts with: the embedded default session."""
        from zeno_session.tui.driver import DEFAULT_SUBJECT

        kind, source = self.trainer_source
        return {"subject_code": DEFAULT_SUBJECT, "operator": "", "source_kind": kind,
                "source": source, "robot": self.config.robot, "port": self.config.port or "",
                "baud": str(self.config.baud or "")}

    def recordings_dir(self) -> Path:
        return self.driver.recordings_dir()

    def start_session(self, choice: Any) -> None:
        """Create the session from the setup form, connect the robot, open the first trial.

        A robot that does not answer (a wrong port) is reported now; the session goes on
        and the replay screen tries again when the operator plays.
        """
        try:
            session = self.driver.create_session(choice.subject_code, choice.operator,
                                                 choice.robot, choice.port, choice.baud)
        except Exception as exc:
            self.show_error(*describe_error(exc))
            return
        self._adopt(session)
        self.trainer_source = (choice.source_kind, choice.source)
        self.subject_source = ("file", self.driver.default_subject(choice.gesture,
                                                                   choice.source))
        self.new_trial(choice.gesture, choice.hand, choice.weight_lb)
        self.connect_robot()

    def reopen_session(self, folder: Path) -> None:
        """Reopen an earlier session and go to where its last trial stopped."""
        try:
            session = self.driver.open_session(folder)
        except Exception as exc:
            self.show_error(*describe_error(exc))
            return
        self._adopt(session)
        try:
            trials = session.trials
            if not trials:
                self.new_trial("wave", "right", 0.0)
                self.connect_robot()
                return
            self.trial = trials[-1]
            self.trainer_source = self.driver.default_trainer(self.trial.gesture)
            self.subject_source = ("file", self.driver.default_subject(self.trial.gesture))
            step = self.trial.next_step() or "score"
        except Exception as exc:  # a damaged trial.json: say which, keep the app
            self.show_error(*describe_error(exc))
            return
        self.goto(step)
        self.connect_robot()

    def _adopt(self, session: Session) -> None:
        if self.robot is not None and not self.robot_moving:
            with contextlib.suppress(Exception):
                self.robot.close()
        self.session = session
        self.robot = None
        self.rollout_params = None
        self.pending_edit = None

    def connect_robot(self) -> None:
        """Connect the session's robot in a worker (a serial bus pings every servo, with
        timeouts); a robot that does not answer is reported, the session goes on."""
        if self.robot is not None or self.job_running("connect") or self.session is None:
            return
        session = self.session
        self.run_job("connect", lambda progress, cancel: self.driver.make_robot(session),
                     self, done=lambda robot, _cancelled: RobotConnected(session, robot))

    def on_robot_connected(self, event: RobotConnected) -> None:
        if event.session is self.session:
            self.robot = event.robot
        else:  # the operator opened another session meanwhile
            with contextlib.suppress(Exception):
                event.robot.close()

    def new_trial(self, gesture: str, hand: str, weight_lb: float, *,
                  reuse_trainer: bool = False, pending_edit: Proposal | None = None) -> None:
        """Start a new trial; with `reuse_trainer` it reuses the last trial's trainer + DMP.

        `pending_edit` is a proposal whose parameters the DMP screen opens for editing.
        """
        previous = self.trial
        if self.session is None:
            return
        try:
            trial = self.session.new_trial(gesture, hand=hand, weight_lb=weight_lb)
            if reuse_trainer and previous is not None and previous.used_take("dmp"):
                trial.reuse_trainer(previous)
        except Exception as exc:
            self.show_error(*describe_error(exc))
            return
        self.trial = trial
        self.rollout_params = None
        self.pending_edit = pending_edit
        self.goto("dmp" if reuse_trainer else "trainer")

    def goto(self, step: str) -> None:
        """Show the screen of a trial step (trainer, dmp, robot/replay, subject, score)."""
        from zeno_session.tui.demo import DemoScreen
        from zeno_session.tui.dmp_screen import DmpScreen
        from zeno_session.tui.imitation import ImitationScreen
        from zeno_session.tui.replay import ReplayScreen
        from zeno_session.tui.score_screen import ScoreScreen

        screens = {"trainer": DemoScreen, "dmp": DmpScreen, "robot": ReplayScreen,
                   "replay": ReplayScreen, "subject": ImitationScreen, "score": ScoreScreen}
        self.switch_screen(screens[step]())

    # -- jobs --------------------------------------------------------------------
    def run_job(self, job: str, fn: Job[R], owner: MessagePump | None = None, *,
                done: Callable[[R, bool], Message] | None = None,
                cancel: threading.Event | None = None) -> threading.Event:
        """Run `fn` in a thread worker named `job`; its messages go to `owner` (the screen
        that started it, or the app): progress, then `done(result, cancelled)`, the job's
        own typed message (`done` None: `fn` returns that message itself).

        Returns the cancel event (`cancel`, or a new one; also set by `cancel_job(job)`).
        """
        owner = owner or self.screen
        cancel = cancel or threading.Event()
        last = [0.0]

        def progress(done: float, total: float, text: str = "") -> None:
            now = time.monotonic()
            if done < total and now - last[0] < PROGRESS_INTERVAL:
                return
            last[0] = now
            owner.post_message(JobProgress(job, done, total, text))

        def body() -> R:
            result = fn(progress, cancel)
            message = result if done is None else done(result, cancel.is_set())
            if not isinstance(message, Message):  # a bug: shown by the worker-error handler
                raise TypeError(f"job {job} ended without its message: {message!r}")
            owner.post_message(message)
            return result

        worker = self.run_worker(body, name=job, group=job, description=job, thread=True,
                                 exclusive=True, exit_on_error=False)
        self._jobs[job] = (worker, cancel, owner)
        return cancel

    def job_running(self, job: str) -> bool:
        entry = self._jobs.get(job)
        return entry is not None and entry[0].state in (WorkerState.PENDING, WorkerState.RUNNING)

    def cancel_job(self, job: str) -> bool:
        """Ask a running job to stop (cooperatively); True if there was one."""
        entry = self._jobs.get(job)
        if not entry or entry[0].state not in (WorkerState.PENDING, WorkerState.RUNNING):
            return False
        entry[1].set()
        return True

    def on_worker_state_changed(self, event: Worker.StateChanged) -> None:
        """The one place worker errors are shown: a clear message, the session is kept."""
        if event.worker.name == "replay" and event.state in (
                WorkerState.SUCCESS, WorkerState.ERROR, WorkerState.CANCELLED):
            self.robot_moving = False
            if self.screen_stack:  # none while the app closes: nothing to refresh
                self.refresh_bindings()
        if event.state != WorkerState.ERROR:
            return
        error = event.worker.error
        if error is None:
            return
        title, text = describe_error(error)
        entry = self._jobs.get(event.worker.name)
        if entry is not None:
            entry[2].post_message(JobFailed(event.worker.name, error, title, text))
        if event.worker.name == "preview":
            return  # a live re-plot that failed: the DMP screen's status line says why
        self.show_error(title, text)

    def show_error(self, title: str, text: str) -> None:
        """Show `text` in a modal (never raises, never leaves the session). While the app
        closes (mounted, no screen left) it is logged only: there is no screen to show it on."""
        self.errors_shown.append(text)
        self.log.error(title, text)
        if self.screen_stack:
            self.push_screen(ErrorScreen(title, text))

    # -- robot -------------------------------------------------------------------
    def replay_stop_event(self) -> threading.Event:
        """A fresh stop event for the next replay (e-stop sets it)."""
        self._replay_stop = threading.Event()
        return self._replay_stop

    def action_estop(self) -> None:
        """Emergency stop: stop the stream and turn torque off, from any screen, at any time."""
        self._replay_stop.set()
        robot = self.robot
        stopped = False
        where = type(self.screen).__name__
        from textual.command import CommandPalette

        if isinstance(self.screen, CommandPalette):  # keys typed next must reach the screen
            self.screen.dismiss()
        if robot is not None:
            try:
                robot.emergency_stop()
                stopped = True
            except Exception as exc:  # the stop must never crash the app
                self.show_error("E-stop", f"the stop request failed: {exc}")
        if self.session is not None:
            with contextlib.suppress(Exception):  # logging must not block the stop
                self.session.log("emergency_stop", screen=where,
                                 robot_moving=self.robot_moving)
        self.notify("EMERGENCY STOP — torque off" if stopped else "E-STOP (no robot connected)",
                    severity="error", timeout=6)

    async def action_quit(self) -> None:
        """Leave the app: a moving robot is stopped first, running jobs are cancelled."""
        if self.robot_moving:
            self.action_estop()
            replay = self._jobs.get("replay")
            if replay is not None:  # the loop ends the replay at once; let its take be written
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(replay[0].wait(), QUIT_WAIT_S)
        for worker, cancel, _owner in self._jobs.values():
            if worker.state in (WorkerState.PENDING, WorkerState.RUNNING):
                cancel.set()
        if self.robot is not None:
            with contextlib.suppress(Exception):
                self.robot.close()
        self.exit(0)

    def action_estop_key(self) -> None:
        self.action_estop()

    def action_estop_ctrl_c(self) -> None:
        self.action_estop()
        self.notify("Ctrl+C is an emergency stop; Ctrl+Q leaves the app", timeout=4)

    async def on_event(self, event: events.Event) -> None:
        """`x` stops a moving robot whatever has focus.

        Textual drops a printable key from every binding above a focused text field (its
        `check_consume_key`), so the `x` binding alone never fires while an Input has focus
        (the command palette's search field, a DMP field). While the robot moves, `x` is
        taken here, before any widget sees it.
        """
        if (isinstance(event, events.Key) and event.key == "x" and self.robot_moving
                and not event.is_forwarded):
            event.stop()
            event.prevent_default()
            self.action_estop()
            return
        await super().on_event(event)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "estop_key":
            # `x` types into a text field, unless the robot moves: then it always stops
            return self.robot_moving or not isinstance(self.focused, Input)
        return True

    # -- help, history, palette ----------------------------------------------------------
    def action_help(self) -> None:
        screen = self.screen
        if isinstance(screen, HelpScreen):
            return
        title = getattr(screen, "HELP_TITLE", type(screen).__name__)
        text = getattr(screen, "HELP", "") or ""
        self.push_screen(HelpScreen(title, text, bindings_markdown(screen)))

    def action_history(self) -> None:
        from zeno_session.tui.history import HistoryScreen

        if isinstance(self.screen, HistoryScreen):
            return
        if self.session is None:
            self.notify("No session is open yet.", severity="warning")
            return
        self.push_screen(HistoryScreen())

    def get_system_commands(self, screen: Screen[Any]) -> Any:
        """The palette offers the current screen's actions first, then the app's own."""
        seen = set()
        for active in screen.active_bindings.values():
            b = active.binding
            if not b.description or not active.enabled or b.description in seen:
                continue
            seen.add(b.description)
            node = active.node

            def run(action: str = b.action, node: Any = node) -> None:
                self.call_later(self.run_action, action, node)

            yield SystemCommand(b.description, b.tooltip or b.description, run)
        for cmd in super().get_system_commands(screen):
            if cmd.title not in seen and cmd.title != "Quit":
                yield cmd


def estop_driver(base: Any, app: ZenoApp) -> Any:
    """`base` (the terminal driver) whose input thread sends the e-stop byte to every robot
    loop the moment it reads F9 (or x / ctrl+c while the robot moves) in the terminal's raw
    bytes (`estop_keys`), and again when it parses the key, before the key goes to the app's
    event loop: a busy or stalled UI cannot delay the stop, nor can the parser's wait after an
    Esc. The app then handles the key as usual (notice, log, stop event); a second torque-off
    is harmless."""
    from zeno_session.robot import estop_trace
    from zeno_session.robot.loop import estop_all
    from zeno_session.tui.estop_keys import estop_in_bytes, scan_terminal_reads

    def on_read(data: bytes) -> None:
        if estop_in_bytes(data, app.robot_moving):
            estop_trace.mark("key_scanned")
            estop_all()

    class EstopDriver(base):  # type: ignore[misc, valid-type]
        def run_input_thread(self) -> None:
            if estop_trace.enabled():
                estop_trace.mark(f"input_thread:{threading.get_native_id()}")
                estop_trace.trace_gc()
            scan_terminal_reads(base, self.fileno, on_read)
            super().run_input_thread()

        def process_message(self, message: Any) -> None:
            if isinstance(message, events.Key) and (
                    message.key == "f9" or (message.key in ("x", "ctrl+c") and app.robot_moving)):
                estop_trace.mark("key_parsed")
                with contextlib.suppress(Exception):
                    estop_all()
            super().process_message(message)

    EstopDriver.__name__ = f"Estop{base.__name__}"
    return EstopDriver


def run_app(config: AppConfig | None = None) -> int:
    """Run the app in this terminal; returns the exit status.

    SIGTERM, SIGHUP (a closed terminal) and SIGINT e-stop every robot loop from the signal
    handler itself (one byte to each loop process: the app's event loop is not involved, so
    it works while the UI is busy), then end the app; if the app has not ended 5 s later the
    process exits anyway (the loop has already switched torque off).
    """
    import signal

    from zeno_session.robot.loop import estop_all

    app = ZenoApp(config)

    def leave(code: int) -> None:
        timer = threading.Timer(SIGNAL_EXIT_S, os._exit, args=(code,))
        timer.daemon = True
        timer.start()
        with contextlib.suppress(Exception):
            app.call_from_thread(app.exit, code)

    def on_signal(signum: int, frame: Any) -> None:
        estop_all()
        threading.Thread(target=leave, args=(128 + signum,), daemon=True).start()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        result = app.run()
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return int(result or 0)
