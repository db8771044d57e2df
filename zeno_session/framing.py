"""Length-prefixed pickle messages over a pipe: the one wire format between the app or CLI and
its child processes (the MediaPipe pose worker, the robot control loop).

A frame is a 4-byte big-endian length followed by that many bytes of pickle. Both sides are
our own processes started from the same installed package, so pickle is safe here.
"""

from __future__ import annotations

import os
import pickle
import struct
from typing import Any

_HEAD = struct.Struct(">I")


def encode(msg: Any) -> bytes:
    """One message as a frame (length + pickle)."""
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEAD.pack(len(data)) + data


def send(fd: int, msg: Any) -> None:
    """Write one framed message to `fd` (blocking until all of it is written)."""
    view = memoryview(encode(msg))
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, n - got)
        if not b:
            return None
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def recv(fd: int) -> Any:
    """Read one framed message from `fd` (blocking); None at end of file."""
    head = _read_exact(fd, _HEAD.size)
    if head is None:
        return None
    body = _read_exact(fd, _HEAD.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def take(buf: bytearray) -> Any:
    """Remove and return the first complete message in `buf` (bytes read without blocking);
    None while it holds less than a whole frame."""
    if len(buf) < _HEAD.size:
        return None
    n = _HEAD.unpack(buf[:_HEAD.size])[0]
    if len(buf) < _HEAD.size + n:
        return None
    body = bytes(buf[_HEAD.size:_HEAD.size + n])
    del buf[:_HEAD.size + n]
    return pickle.loads(body)
