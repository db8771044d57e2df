"""Modal screens shared by every step: F1 help, the error message, the file picker."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from textual import events
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical, VerticalScroll
from textual.screen import ModalScreen, Screen
from textual.widgets import DirectoryTree, Input, Label, Static


def estop_hint() -> Static:
    """The banner's right end: the e-stop keys, on every screen, whatever the footer fits."""
    return Static("[b]F9[/]/[b]x[/] E-STOP", id="estop-hint")


def bindings_markdown(screen: Screen) -> str:
    """A Markdown table of the keys active on `screen` (its own and the app's)."""
    rows: list[str] = []
    widget_rows: list[str] = []  # focus moves and a widget's keys (cursor, copy) go last
    seen = set()
    own = {b.action for b in screen.BINDINGS if isinstance(b, Binding)}
    for active in screen.active_bindings.values():
        b = active.binding
        if not b.description or (b.action, b.description) in seen:
            continue
        seen.add((b.action, b.description))
        keys = screen.app.get_key_display(b)
        row = f"| `{keys}` | {b.description} | {b.tooltip or ''} |"
        mine = active.node is screen.app or (active.node is screen and b.action in own)
        (rows if mine else widget_rows).append(row)
    return "| key | action | what it does |\n|---|---|---|\n" + "\n".join(rows + widget_rows)


class HelpScreen(ModalScreen[None]):
    """F1: what the current step is for, and every key that works on it."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,f1,q", "dismiss", "Close help")]

    def __init__(self, title: str, text: str, keys_md: str) -> None:
        super().__init__()
        self._title = title
        self._text = text
        self._keys = keys_md

    def compose(self) -> ComposeResult:
        from rich.markdown import Markdown  # a Rich renderable: far cheaper than the widget

        with VerticalScroll(id="help-box"):
            yield Static(Markdown(f"# {self._title}\n\n{self._text}\n\n## Keys\n\n{self._keys}"
                                  "\n\n`ctrl+p` opens the command palette with the same "
                                  "actions. Press `escape` to close this help."))

    def on_mount(self) -> None:
        box = self.query_one("#help-box")
        box.border_subtitle = "escape closes · ↑ ↓ scroll"  # said where the eye is, not at the end
        box.focus()  # so the arrows scroll a long help at once


class ErrorScreen(ModalScreen[None]):
    """A clear, one-paragraph error; the session stays as it was. Any of enter/escape closes."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape,enter,q", "dismiss", "Close")]

    def __init__(self, title: str, text: str) -> None:
        super().__init__()
        self.title_text = title
        self.text = text

    def compose(self) -> ComposeResult:
        with Vertical(id="error-box"):
            yield Label(self.title_text, id="error-title")
            yield Static(self.text, id="error-text", markup=False)
            yield Label("The session is unchanged. Press enter to go back.", classes="hint")


class FilePicker(ModalScreen[Path | None]):
    """Pick a recording: arrow keys in the tree, enter on a file; or type a path and enter."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "dismiss_none", "Cancel")]

    def __init__(self, root: Path, title: str = "Pick a file") -> None:
        super().__init__()
        self.root = root if root.is_dir() else Path.cwd()
        self.title_text = title

    def compose(self) -> ComposeResult:
        with Vertical(id="picker-box"):
            yield Label(self.title_text, id="picker-title")
            yield Input(placeholder="or type a path and press enter", id="picker-path",
                        select_on_focus=False)  # the first typed key stays
            yield DirectoryTree(self.root, id="picker-tree")

    def on_mount(self) -> None:
        self.query_one("#picker-box").border_subtitle = (
            "↑ ↓ enter: pick · type a path, enter · escape cancels")
        self.query_one(DirectoryTree).focus()

    def on_key(self, event: events.Key) -> None:
        """Typing while the tree has focus goes to the path field (else it is lost)."""
        field = self.query_one("#picker-path", Input)
        char = event.character
        if (isinstance(self.focused, DirectoryTree) and char and char.isprintable()
                and char != " "):
            event.stop()
            event.prevent_default()
            field.focus()
            field.insert_text_at_cursor(char)

    def on_directory_tree_file_selected(self, event: DirectoryTree.FileSelected) -> None:
        event.stop()
        self.dismiss(Path(event.path))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        text = event.value.strip()
        if text:
            self.dismiss(Path(text).expanduser())

    def action_dismiss_none(self) -> None:
        self.dismiss(None)
