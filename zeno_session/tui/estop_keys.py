"""The e-stop keys found in the terminal's raw bytes, in the driver's input thread.

Textual's parser holds an Esc back for ~0.1 s to see whether a sequence follows, and then
reports Esc + x (two keys typed together, or one SSH packet) as alt+x, which is no e-stop
key. So the input thread looks at each chunk it reads before the parser does: F9 (CSI 20 ~,
with or without modifiers) always, and x or Ctrl+C (byte 3: the app reads the terminal in
raw mode) while the robot moves. Pasted text with an x in it stops a moving robot too: a
false stop is the safe side. The parsed keys are still handled as before (a second stop is
harmless); this only makes the first one independent of the parser.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
from collections.abc import Callable
from typing import Any

from zeno_session.robot import estop_trace

#: F9 as xterm-like terminals send it (CSI 20 ~; CSI 20 ; modifiers ~ with shift, ctrl...)
F9_BYTES = re.compile(rb"\x1b\[20(?:;\d+)?~")


def estop_in_bytes(data: bytes, moving: bool) -> bool:
    """True when a chunk read from the terminal holds an e-stop key: F9 at any time, x or
    Ctrl+C while the robot moves."""
    if F9_BYTES.search(data):
        return True
    return moving and (b"x" in data or b"\x03" in data)


def scan_terminal_reads(driver_class: type, fileno: int,
                        on_read: Callable[[bytes], None]) -> bool:
    """Have `on_read(chunk)` see every chunk the driver's input thread reads from `fileno`,
    before its parser; False (nothing changed) if the driver does not read with `os.read`.

    Textual's Linux driver binds `os.read` of its module when its input thread starts; that
    module's `os` becomes a stand-in whose `read` of the terminal calls `on_read` (errors in
    it never reach the driver) and which is `os` for everything else.
    """
    module = sys.modules.get(getattr(driver_class.run_input_thread, "__module__", ""))
    current = getattr(module, "os", None)
    if module is None or not (current is os or isinstance(current, _ReadHook)):
        return False
    module.os = _ReadHook(fileno, on_read)  # type: ignore[attr-defined]
    return True


class _ReadHook:
    """`os`, except that `read(fileno, n)` hands what it read to a callback first."""

    def __init__(self, fileno: int, on_read: Callable[[bytes], None]) -> None:
        self._fileno = fileno
        self._on_read = on_read

    def __getattr__(self, name: str) -> Any:
        return getattr(os, name)

    def read(self, fd: int, n: int) -> bytes:
        data = os.read(fd, n)
        if fd == self._fileno and data:
            estop_trace.mark(f"key_read:{data!r}".replace(" ", ""))
            with contextlib.suppress(Exception):
                self._on_read(data)
        return data
