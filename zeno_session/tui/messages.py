"""Typed messages that background jobs send to the UI (thread-safe `post_message`).

A job is a plain function `fn(progress, cancel) -> result` run in a thread worker: it
reports with `progress(done, total, text)` and stops when `cancel` (a threading.Event) is
set. It ends in exactly one `JobFinished`; an exception ends it in the app's single
worker-error handler instead (see `app.ZenoApp.on_worker_state_changed`).
"""

from __future__ import annotations

from typing import Any

from textual.message import Message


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


class JobFinished(Message):
    """A job returned `result` (or was cancelled: `cancelled` is True, `result` may be partial)."""

    def __init__(self, job: str, result: Any, cancelled: bool = False) -> None:
        super().__init__()
        self.job = job
        self.result = result
        self.cancelled = cancelled


class JobFailed(Message):
    """A job raised: `text` is the one-line message shown to the operator."""

    def __init__(self, job: str, text: str, error: BaseException | None = None) -> None:
        super().__init__()
        self.job = job
        self.text = text
        self.error = error


class RobotSamples(Message):
    """Live replay frames since the last message: (t, commanded, present) each, degrees by
    joint column (present holds only the joints read in that frame)."""

    def __init__(self, samples: list[tuple[float, dict[str, float], dict[str, float]]]) -> None:
        super().__init__()
        self.samples = samples
