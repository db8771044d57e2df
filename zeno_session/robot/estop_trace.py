"""Timestamps of the e-stop path, hop by hop, for the loop benchmark (off by default).

With `ZENO_ESTOP_TRACE=FILE` in the environment (inherited by the robot loop process), each
hop appends one line `HOP MONOTONIC_SECONDS PID` to FILE: the app's terminal input thread
reading the key's bytes and parsing the key, the e-stop byte written to a loop, the loop
reading it, the bus lock taken, the torque-off written. `time.monotonic()` is one clock for
every process on the machine, so the hops of different processes can be subtracted.
Without the variable `mark` is one attribute check and nothing is written.
"""

from __future__ import annotations

import os
import time

_PATH = os.environ.get("ZENO_ESTOP_TRACE") or None
_fd = -1


def enabled() -> bool:
    """True when the e-stop hops are being traced (ZENO_ESTOP_TRACE is set)."""
    return _PATH is not None


def mark(hop: str, t: float | None = None) -> None:
    """Append `hop`'s time (now, or `t`) to the trace file (one unbuffered write: safe from
    any thread)."""
    global _fd
    if _PATH is None:
        return
    t = time.monotonic() if t is None else t
    try:
        if _fd < 0:
            _fd = os.open(_PATH, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        os.write(_fd, f"{hop} {t:.6f} {os.getpid()}\n".encode())
    except OSError:
        pass  # tracing must never disturb the stop


def trace_gc(min_s: float = 0.002) -> None:
    """Also mark each garbage collection of this process longer than `min_s` (`gc:GEN:MS`
    at its start): a collection holds the GIL, so no other thread of the process runs."""
    import gc

    if _PATH is None:
        return
    started = [0.0]

    def callback(phase: str, info: dict) -> None:
        if phase == "start":
            started[0] = time.monotonic()
        elif started[0] and time.monotonic() - started[0] >= min_s:
            mark(f"gc:{info['generation']}:{(time.monotonic() - started[0]) * 1e3:.1f}ms",
                 started[0])

    gc.callbacks.append(callback)
