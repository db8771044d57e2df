"""Session setup screen: who, which gesture, which robot and capture source; or reopen a session.

The form is prefilled with the embedded defaults (simulated robot, the bundled trainer
recording), so F5 alone starts a demonstration session.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, cast

from rich.markup import escape
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import Screen
from textual.suggester import SuggestFromList
from textual.widget import Widget
from textual.widgets import DataTable, Footer, Input, Label, Select, Static

from zeno_session.tui.dialogs import FilePicker, estop_hint
from zeno_session.tui.driver import VIDEO_SUFFIXES
from zeno_session.tui.messages import JobFailed, SessionsListed

if TYPE_CHECKING:
    from zeno_session.tui.app import ZenoApp

GESTURES: tuple[tuple[str, str], ...] = (("Wave", "wave"), ("Tummy rub", "tummy_rub"),
                                         ("Fist bump", "fist_bump"), ("Custom…", "custom"))
LOADS: tuple[tuple[str, str], ...] = (("0 lb", "0"), ("5 lb", "5"), ("10 lb", "10"),
                                      ("15 lb", "15"), ("Custom…", "custom"))
BAUDS: tuple[int, ...] = (1_000_000, 57_600, 115_200, 500_000)
SOURCES: tuple[tuple[str, str], ...] = (("Bundled gesture / recording", "bundled"),
                                        ("Recorded skeleton file", "file"),
                                        ("Video file", "video"), ("Camera", "camera"))


@dataclass(frozen=True)
class SetupChoice:
    """Everything the setup form collects (validated)."""

    subject_code: str
    operator: str
    gesture: str
    hand: str
    weight_lb: float
    robot: str  # "sim" or "serial"
    port: str | None
    baud: int
    source_kind: str  # bundled | file | video | camera
    source: str  # a path, a bundled gesture name, or a camera index


def gesture_options(bundled: list[str]) -> list[tuple[str, str]]:
    """The thesis' gestures, then the other bundled ones, then "custom"."""
    known = [v for _, v in GESTURES]
    extra = [(b.replace("_", " ").capitalize(), b) for b in bundled if b not in known]
    return [*GESTURES[:-1], *extra, GESTURES[-1]]


def serial_ports() -> list[tuple[str, str]]:
    """(label, device) of the serial ports that exist now (pyserial's list_ports)."""
    try:
        from serial.tools import list_ports
    except ImportError:
        return []
    return [(f"{p.device} — {p.description}", p.device) for p in sorted(list_ports.comports())]


def _row(label: str, widget: Widget, classes: str = "") -> Horizontal:
    """One form line: a fixed-width label and its field."""
    return Horizontal(Label(label, classes="field-label"), widget, classes=f"field {classes}")


class SetupScreen(Screen[None]):
    """Start a session (or reopen one)."""

    HELP_TITLE = "Session setup"
    HELP = (
        "Fill in who and what, then press **F5** to start. The defaults run a whole trial on "
        "the simulated robot with the bundled recordings.\n\n"
        "- **Subject code**: a pseudonym such as `S01` (letters, digits, `-`, `_`; at least one "
        "digit; never the subject's name).\n"
        "- **Gesture / hand / load**: what the trial is about (load is the weight lifted).\n"
        "- **Robot**: simulated (no hardware) or a serial port, with its baud. The port field "
        "suggests the ports found now; any path can be typed (a `/dev/serial/by-id/...` link, "
        "a pty).\n"
        "- **Trainer source**: a bundled gesture, a recorded skeleton file (F3 opens a file "
        "picker), a video file, or a camera index.\n\n"
        "The table on the right lists earlier sessions: move to one and press **F4** to reopen it."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f5", "start", "Start session", tooltip="Create the session and go to the trainer"),
        Binding("f3", "pick_file", "Pick file", tooltip="Choose the trainer recording"),
        Binding("f4", "reopen", "Reopen", tooltip="Reopen the session selected on the right"),
    ]

    def compose(self) -> ComposeResult:
        app = self.zapp
        defaults = app.defaults()
        ports = serial_ports()
        robot = defaults.get("robot") or "sim"
        port = defaults.get("port") or (ports[0][1] if ports else "")
        bauds = list(BAUDS)
        baud = int(defaults.get("baud") or BAUDS[0])
        if baud not in bauds:
            bauds.insert(0, baud)
        with Horizontal(id="banner-row"):
            yield Static("[reverse] Session setup [/]  [b]zeno-session[/] — robot-assisted "
                         "imitation sessions", id="banner")
            yield estop_hint()
        with Horizontal(id="setup-body"):
            with VerticalScroll(id="setup-form"):
                yield Label("New session — F5 starts it with these settings", classes="heading")
                yield _row("Subject code", Input(defaults["subject_code"], placeholder="e.g. S01",
                                                 id="subject", compact=True))
                yield _row("Operator", Input(defaults.get("operator", ""), compact=True,
                                             placeholder="your initials", id="operator"))
                yield _row("Gesture", Select(gesture_options(app.driver.bundled_gestures()),
                                             value="wave", allow_blank=False, id="gesture",
                                             compact=True))
                yield _row("", Input(placeholder="custom gesture name", id="gesture-custom",
                                     compact=True), classes="custom-gesture")
                yield _row("Hand", Select((("Right", "right"), ("Left", "left")), value="right",
                                          allow_blank=False, id="hand", compact=True))
                yield _row("Load", Select(LOADS, value="0", allow_blank=False, id="load",
                                          compact=True))
                yield _row("", Input(placeholder="weight in lb", id="load-custom", compact=True),
                           classes="custom-load")
                yield _row("Robot", Select((("Simulated (no hardware)", "sim"),
                                            ("Serial port", "serial")), value=robot,
                                           allow_blank=False, id="robot", compact=True))
                found = ", ".join(d for _, d in ports) or "none found"
                yield _row("Port", Input(port, id="port", compact=True,
                                         placeholder=f"a device path (found: {found})",
                                         suggester=SuggestFromList([d for _, d in ports])),
                           classes="serial")
                yield _row("Baud", Select([(f"{b} baud", b) for b in bauds], value=baud,
                                          allow_blank=False, id="baud", compact=True),
                           classes="serial")
                yield _row("Trainer source", Select(SOURCES, value=defaults["source_kind"],
                                                    allow_blank=False, id="source-kind",
                                                    compact=True))
                yield _row("", Input(defaults["source"], compact=True, id="source",
                                     placeholder="path, gesture name or camera index"))
                yield Static("", id="setup-status")
            with Vertical(id="setup-sessions"):
                yield Label("Earlier sessions — F4 or enter reopens")
                yield DataTable(id="sessions", cursor_type="row", zebra_stripes=True)
        yield Footer()

    @property
    def zapp(self) -> ZenoApp:
        return cast("ZenoApp", self.app)

    def on_mount(self) -> None:
        self._kind = str(self._val("#source-kind"))
        self._gesture = str(self._val("#gesture"))
        self._sync_visibility()
        self.refresh_sessions()
        self.query_one("#subject", Input).focus()

    def refresh_sessions(self) -> None:
        """List earlier sessions in a worker (it loads the engine), so the form shows at once."""
        app = self.zapp
        table = self.query_one("#sessions", DataTable)
        table.clear(columns=True)
        table.add_columns("session", "subject", "created", "trials")
        app.run_job("list-sessions", lambda progress, cancel: app.driver.list_sessions(), self,
                    done=lambda sessions, _cancelled: SessionsListed(sessions))

    def on_sessions_listed(self, event: SessionsListed) -> None:
        table = self.query_one("#sessions", DataTable)
        for s in event.sessions:
            created = s.created[:16].replace("T", " ")
            table.add_row(s.session_id, s.subject_code, created, str(s.n_trials),
                          key=str(s.folder))

    def on_job_failed(self, event: JobFailed) -> None:  # a broken folder must not hide the form
        if event.job == "list-sessions":
            self._status(f"cannot list sessions: {escape(event.text)}")

    # -- form --------------------------------------------------------------------
    @on(Select.Changed)
    def _select_changed(self, event: Select.Changed) -> None:
        self._sync_visibility()
        app = self.zapp
        src = self.query_one("#source", Input)
        if event.select.id == "gesture" and str(event.value) not in (self._gesture, "custom"):
            # a new gesture: its bundled demonstration (if any) becomes the trainer source
            self._gesture = str(event.value)
            kind, source = app.driver.default_trainer(self._gesture)
            self._kind = kind
            self.query_one("#source-kind", Select).value = kind
            src.value = source
            if not source:
                self._status(f"no bundled recording of {self._gesture}: pick the trainer's "
                             "file (F3), a video, or a camera")
            else:
                self._status("")
        elif event.select.id == "source-kind" and str(event.value) != self._kind:
            kind = self._kind = str(event.value)
            if kind == "bundled":
                names = app.driver.bundled_gestures()
                g = str(self._val("#gesture"))
                src.value = g if g in names else (names[0] if names else "")
            elif kind == "camera":
                src.value = "0"
            else:
                src.value = ""

    def _sync_visibility(self) -> None:
        self.query_one(".custom-gesture").display = self._val("#gesture") == "custom"
        self.query_one(".custom-load").display = self._val("#load") == "custom"
        serial = self._val("#robot") == "serial"
        for w in self.query(".serial"):
            w.display = serial

    def _val(self, selector: str) -> Any:
        return self.query_one(selector, Select).value

    def _status(self, text: str) -> None:
        self.query_one("#setup-status", Static).update(text)

    def choice(self) -> SetupChoice:
        """The validated form (raises InputError naming the field that is wrong)."""
        from zeno_session.errors import InputError
        from zeno_session.session.codes import (
            validate_operator,
            validate_subject_code,
            validate_weight_lb,
        )

        code = validate_subject_code(self.query_one("#subject", Input).value.strip())
        operator = validate_operator(self.query_one("#operator", Input).value)
        gesture = str(self._val("#gesture"))
        if gesture == "custom":
            gesture = self.query_one("#gesture-custom", Input).value.strip()
            if not gesture:
                raise InputError("gesture", "type a name for the custom gesture")
        if self._val("#load") == "custom":
            # the engine's rule (0 up to 10000 lb), not one of the app's own
            weight = validate_weight_lb("load", self.query_one("#load-custom", Input).value.strip())
        else:
            weight = float(self._val("#load"))
        robot = str(self._val("#robot"))
        port = None
        if robot == "serial":
            port = self.query_one("#port", Input).value.strip() or None
            if port is None:
                raise InputError("port", "type the serial port's path (none found? use "
                                         "Simulated)")
            if not Path(port).expanduser().exists():
                raise InputError(port, "no such serial port (is the adapter plugged in?)")
            port = str(Path(port).expanduser())
        kind = str(self._val("#source-kind"))
        source = self.query_one("#source", Input).value.strip()
        if kind == "camera":
            if not source.isdigit():
                raise InputError("trainer source", f"camera index must be a number, not {source!r}")
        elif not source:
            raise InputError("trainer source", "choose a file (F3) or a bundled gesture")
        elif kind in ("file", "video") and not Path(source).expanduser().is_file():
            raise InputError(source, "is a folder, not a file (F3 picks a file)"
                             if Path(source).expanduser().is_dir() else "no such file")
        return SetupChoice(code, operator, gesture, str(self._val("#hand")), weight, robot, port,
                           int(self._val("#baud")), kind, source)

    # -- actions -------------------------------------------------------------------
    def action_start(self) -> None:
        from zeno_session.errors import InputError

        try:
            choice = self.choice()
        except InputError as exc:
            self._status(f"[b red]{escape(exc.source)}[/]: {escape(exc.message)}")
            self.app.bell()
            return
        app = self.zapp
        app.start_session(choice)

    def action_pick_file(self) -> None:
        app = self.zapp

        def picked(path: Path | None) -> None:
            if path is None:
                return
            kind = self.query_one("#source-kind", Select)
            video = path.suffix.lower() in VIDEO_SUFFIXES
            kind.value = "video" if video else "file"
            self.query_one("#source", Input).value = str(path)

        self.app.push_screen(FilePicker(app.recordings_dir(), "Trainer recording"), picked)

    def action_reopen(self) -> None:
        table = self.query_one("#sessions", DataTable)
        if not table.row_count:
            self._status("no earlier session to reopen")
            return
        key = table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value
        app = self.zapp
        app.reopen_session(Path(str(key)))

    @on(DataTable.RowSelected, "#sessions")
    def _row_selected(self, event: DataTable.RowSelected) -> None:
        self.action_reopen()
