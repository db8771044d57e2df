"""A pty-based bus of emulated RX-28 servos, written for the tests (not part of the package).

`ServoEmulator` opens a pseudo-terminal (`os.openpty`); the code under test opens the slave
side with pyserial like any serial port, and a thread on the master side parses Protocol 1.0
instruction packets and answers as RX-28 servos would. It shares no code with
`zeno_session.robot`: packets, checksums and the control table are re-implemented here from the
ROBOTIS e-Manual so the tests check the package against an independent model.

Servo model: present position moves toward goal at moving speed while torque is on (speed 0
= full speed), alarm bits in the Alarm Shutdown mask zero the torque limit. Optional wire
model: bytes take 10 bits/baud each on a half-duplex line, so a host that writes faster than
the line carries shows up as backlog. Fault injection: dropped replies, corrupt checksums,
delayed replies, garbage bytes, alarm bits, and closing the port.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field

DEG_PER_TICK = 300.0 / 1023.0
TICKS_PER_S_PER_UNIT = 0.111 * 6.0 / DEG_PER_TICK  # moving speed unit -> ticks/s

# writable registers: address -> (size, lo, hi); everything else is read-only
WRITABLE = {3: (1, 0, 253), 4: (1, 0, 254), 5: (1, 0, 254), 6: (2, 0, 1023), 8: (2, 0, 1023),
            11: (1, 0, 150), 12: (1, 50, 250), 13: (1, 50, 250), 14: (2, 0, 1023),
            16: (1, 0, 2), 17: (1, 0, 127), 18: (1, 0, 127), 24: (1, 0, 1), 25: (1, 0, 1),
            26: (1, 0, 254), 27: (1, 0, 254), 28: (1, 1, 254), 29: (1, 1, 254),
            30: (2, 0, 1023), 32: (2, 0, 1023), 34: (2, 0, 1023), 44: (1, 0, 1),
            47: (1, 1, 1), 48: (2, 0, 1023)}
ANGLE_LIMIT, RANGE, CHECKSUM, INSTRUCTION = 0x02, 0x08, 0x10, 0x40


def chk(body: bytes) -> int:
    return (~sum(body)) & 0xFF


class EmulatedServo:
    """One RX-28's control table and motion."""

    def __init__(self, sid: int, position: int = 512, *, model: int = 28, status_level: int = 2,
                 return_delay: int = 0, goal_turns_torque_on: bool = True) -> None:
        t = bytearray(50)
        t[0:2] = model.to_bytes(2, "little")
        t[2] = 36
        t[3] = sid
        t[4] = 1
        t[5] = return_delay
        t[6:8] = (0).to_bytes(2, "little")
        t[8:10] = (1023).to_bytes(2, "little")
        t[11], t[12], t[13] = 80, 60, 190
        t[14:16] = (1023).to_bytes(2, "little")
        t[16], t[17], t[18] = status_level, 36, 36
        t[26], t[27], t[28], t[29] = 1, 1, 32, 32
        t[30:32] = position.to_bytes(2, "little")
        t[34:36] = (1023).to_bytes(2, "little")
        t[42], t[43] = 148, 35
        t[48:50] = (32).to_bytes(2, "little")
        self.table = t
        self.pos = float(position)
        self.alarm = 0  # injected error bits (voltage, overheating, overload...)
        self.goal_turns_torque_on = goal_turns_torque_on
        self._last = time.monotonic()
        self._set16(36, position)

    @property
    def sid(self) -> int:
        return self.table[3]

    def _get16(self, a: int) -> int:
        return self.table[a] | (self.table[a + 1] << 8)

    def _set16(self, a: int, v: int) -> None:
        self.table[a] = v & 0xFF
        self.table[a + 1] = (v >> 8) & 0xFF

    @property
    def goal(self) -> int:
        return self._get16(30)

    @property
    def speed(self) -> int:
        return self._get16(32)

    @property
    def torque_on(self) -> bool:
        return bool(self.table[24])

    def update(self, now: float) -> None:
        dt = max(0.0, now - self._last)
        self._last = now
        goal = self.goal
        moving = False
        if self.table[24] and self._get16(34) > 0 and dt > 0:
            units = self.speed or 1023
            step = units * TICKS_PER_S_PER_UNIT * dt
            err = goal - self.pos
            self.pos = goal if abs(err) <= step else self.pos + (step if err > 0 else -step)
            moving = self.pos != goal
            spd = units if moving else 0
            self._set16(38, spd | (0 if err >= 0 else 0x400))
        else:
            self._set16(38, 0)
        self._set16(36, round(self.pos))
        self.table[46] = int(moving)

    def error_byte(self, extra: int = 0) -> int:
        return (self.alarm | extra) & 0x7F

    def set_alarm(self, bits: int) -> None:
        self.alarm = bits
        if bits & self.table[18]:  # alarm shutdown: torque limit 0 -> limp
            self._set16(34, 0)

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; returns extra error bits (range, angle limit)."""
        a, i = address, 0
        while i < len(data):
            if a not in WRITABLE:
                return RANGE
            size, lo, hi = WRITABLE[a]
            if i + size > len(data):
                return RANGE
            v = int.from_bytes(data[i:i + size], "little")
            if not lo <= v <= hi:
                return RANGE
            if a == 30:
                cw, ccw = self._get16(6), self._get16(8)
                if not cw <= v <= ccw:
                    return ANGLE_LIMIT
            self.table[a:a + size] = data[i:i + size]
            if a == 30 and self.goal_turns_torque_on:
                self.table[24] = 1
            a += size
            i += size
        return 0


@dataclass
class Frame:
    """A SYNC_WRITE as it came off the (modelled) wire."""

    arrived: float  # monotonic time its last byte reached the master side
    on_wire: float  # when the modelled wire had carried it (== arrived without wire model)
    data: dict[int, bytes] = field(default_factory=dict)


class ServoEmulator:
    """A bus of emulated servos behind a pty; use as a context manager."""

    def __init__(self, servos: list[EmulatedServo] | list[int], *, baud: int = 1_000_000,
                 wire_model: bool = False, record_frames: bool = True) -> None:
        self.servos: dict[int, EmulatedServo] = {}
        for s in servos:
            srv = s if isinstance(s, EmulatedServo) else EmulatedServo(int(s))
            self.servos[srv.sid] = srv
        self.baud = baud
        self.wire_model = wire_model
        self.record_frames = record_frames
        self.frames: list[Frame] = []
        self.instructions: list[tuple[int, int]] = []  # (id, instruction) of every packet
        self.packets: list[tuple[int, int, bytes]] = []  # (id, instruction, params), in order
        self.bad_packets = 0
        # fault injection
        self.drop_replies: dict[int, int] = {}  # id -> how many replies to swallow
        self.corrupt_replies: dict[int, int] = {}  # id -> how many replies with a bad checksum
        self.delay_replies: dict[int, float] = {}  # id -> extra seconds before each reply
        self.garbage_before_reply = b""
        self.stray_status_before_reply: bytes = b""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wire_free = 0.0
        self._open_pty()

    def _open_pty(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)

    # -- lifecycle --------------------------------------------------------------------
    def start(self) -> ServoEmulator:
        self._thread = threading.Thread(target=self._run, name="servo-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = self._slave = -1

    def __enter__(self) -> ServoEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def close_port(self) -> None:
        """Simulate an unplugged adapter: the pty disappears under the host."""
        with self._lock:
            for fd in (self.master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self.master = self._slave = -1

    def replug(self) -> str:
        """A new pty (a re-plugged adapter); returns its device path."""
        with self._lock:
            self._open_pty()
            self._wire_free = 0.0
        return self.port

    def servo(self, sid: int) -> EmulatedServo:
        return self.servos[sid]

    # -- thread -------------------------------------------------------------------------
    def _run(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            fd = self.master
            if fd < 0:
                time.sleep(0.005)
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(fd, 4096)
            except (OSError, ValueError):
                time.sleep(0.005)
                continue
            now = time.monotonic()
            if not data:
                continue
            on_wire = now
            if self.wire_model:
                self._wire_free = max(self._wire_free, now) + len(data) * 10 / self.baud
                on_wire = self._wire_free
            buf += data
            while True:
                pkt = self._take_packet(buf)
                if pkt is None:
                    break
                wait = on_wire - time.monotonic()
                if self.wire_model and wait > 0:
                    time.sleep(wait)
                self._handle(*pkt, arrived=now, on_wire=on_wire)

    def _take_packet(self, buf: bytearray) -> tuple[int, int, bytes, bool] | None:
        while True:
            i = buf.find(b"\xff\xff")
            if i < 0:
                del buf[:max(0, len(buf) - 1)]
                return None
            del buf[:i]
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF:
                del buf[:1]
                continue
            sid, length = buf[2], buf[3]
            if length < 2:
                del buf[:2]
                continue
            if len(buf) < 4 + length:
                return None
            body = bytes(buf[2:3 + length])
            ok = chk(body) == buf[3 + length]
            inst, params = buf[4], bytes(buf[5:3 + length])
            del buf[:4 + length]
            if not ok:
                self.bad_packets += 1
            return sid, inst, params, ok

    def _handle(self, sid: int, inst: int, params: bytes, ok: bool, *, arrived: float,
                on_wire: float) -> None:
        now = time.monotonic()
        self.instructions.append((sid, inst))
        self.packets.append((sid, inst, params))
        for s in self.servos.values():
            s.update(now)
        targets = list(self.servos.values()) if sid == 0xFE else (
            [self.servos[sid]] if sid in self.servos else [])
        if not ok:
            if sid != 0xFE and targets:
                self._reply(targets[0], targets[0].error_byte(CHECKSUM), b"")
            return
        if inst == 0x83 and sid == 0xFE and len(params) >= 2:  # SYNC_WRITE
            addr, n = params[0], params[1]
            frame = Frame(arrived, on_wire)
            for k in range(2, len(params) - n, n + 1):
                tid, chunk = params[k], params[k + 1:k + 1 + n]
                frame.data[tid] = chunk
                if tid in self.servos:
                    self.servos[tid].write(addr, chunk)
            if self.record_frames:
                self.frames.append(frame)
            return
        for s in targets:
            extra, data = 0, b""
            if inst == 0x01:
                pass
            elif inst == 0x02 and len(params) == 2:
                a, n = params
                if a + n > len(s.table):
                    extra = RANGE
                else:
                    data = bytes(s.table[a:a + n])
            elif inst == 0x03 and len(params) >= 2:
                extra = s.write(params[0], params[1:])
            else:
                extra = INSTRUCTION
            if sid == 0xFE:
                continue
            level = s.table[16]
            if inst == 0x01 or (inst == 0x02 and level >= 1) or level >= 2:
                self._reply(s, s.error_byte(extra), data)

    def _reply(self, s: EmulatedServo, err: int, data: bytes) -> None:
        sid = s.sid
        if self.drop_replies.get(sid, 0) > 0:
            self.drop_replies[sid] -= 1
            return
        body = bytes([sid, len(data) + 2, err]) + data
        packet = b"\xff\xff" + body + bytes([chk(body)])
        if self.corrupt_replies.get(sid, 0) > 0:
            self.corrupt_replies[sid] -= 1
            packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
        delay = self.delay_replies.get(sid, 0.0)
        if self.wire_model:
            delay += s.table[5] * 2e-6 + len(packet) * 10 / self.baud
        if delay > 0:
            time.sleep(delay)
        if self.wire_model:
            self._wire_free = time.monotonic()
        out = self.garbage_before_reply + self.stray_status_before_reply + packet
        with self._lock:
            if self.master >= 0:
                with contextlib.suppress(OSError):
                    os.write(self.master, out)
