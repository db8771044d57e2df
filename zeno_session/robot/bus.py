"""A Dynamixel Protocol 1.0 bus on pyserial: bounded time on every operation, resync, retries.

Every transaction waits with a deadline (`select` on the port, no busy loop), checks the
reply's ID, length and checksum, skips stray bytes, retries a limited number of times, and
turns any port failure (unplugged adapter, closed device) into `PortLost`; `reopen()` brings
the port back. Transmission is paced against a model of the wire so the kernel and adapter
buffers never hold a backlog: a frame is written only when the previous one has left the line.
"""

from __future__ import annotations

import collections
import contextlib
import select
import statistics
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from zeno_session.robot import estop_trace
from zeno_session.robot import protocol as p

#: error bits with which a servo answers without data (it refused the instruction)
_REFUSED = p.encode_errors(("checksum", "instruction", "range"))
try:  # POSIX: a vanished tty raises termios.error from tcflush
    import termios

    _PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:  # pragma: no cover - Windows
    _PORT_ERRORS = (OSError,)


def _serial_errors() -> tuple[type[BaseException], ...]:
    import serial

    return (serial.SerialException, *_PORT_ERRORS)


def _reason(exc: BaseException) -> str:
    """A port error in words: termios.error's (5, 'Input/output error') and OSError's
    "[Errno 5] ..." become "Input/output error"."""
    import re

    args = getattr(exc, "args", ())
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    elif len(args) == 2 and isinstance(args[0], int) and isinstance(args[1], str):
        text = args[1]
    else:
        text = str(exc) or type(exc).__name__
    return re.sub(r"\[Errno \d+\] ", "", text)


@dataclass
class BusStats:
    """Counters a replay reports (how healthy the bus was)."""

    transactions: int = 0
    timeouts: int = 0
    retries: int = 0
    corrupt: int = 0
    stray_packets: int = 0
    discarded_bytes: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0
    pacing_wait_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class ReplyTimer:
    """How late status replies come, measured on every reply (SPEC §7 "slow adapters").

    A reply's *lateness* is its round trip minus what the wire and the servo's return delay
    explain: the USB adapter's latency timer, the OS. The reply timeout allows for the recent
    replies' 90th-percentile lateness (plus the bus's fixed margin), never less than the
    configured latency; so an FTDI adapter left at its 16 ms default still works, only slower.
    """

    def __init__(self, floor_ms: float, ceiling_s: float = 0.1) -> None:
        self.floor_s = max(0.0, floor_ms) * 1e-3
        self.ceiling_s = ceiling_s
        self.mean_s: float | None = None
        self.dev_s = 0.0
        self.count = 0
        self._recent: collections.deque[float] = collections.deque(maxlen=64)
        self._recent_rtt: collections.deque[float] = collections.deque(maxlen=64)

    def add(self, late_s: float, rtt_s: float) -> None:
        """One reply came `late_s` after the modelled wire + delay (round trip `rtt_s`)."""
        late_s = max(0.0, late_s)
        self.count += 1
        self._recent.append(late_s)
        self._recent_rtt.append(rtt_s)
        if self.mean_s is None:
            self.mean_s, self.dev_s = late_s, late_s / 2
        else:
            self.dev_s = 0.75 * self.dev_s + 0.25 * abs(late_s - self.mean_s)
            self.mean_s = 0.875 * self.mean_s + 0.125 * late_s

    def allowance_s(self) -> float:
        """What a reply timeout allows for lateness now: the 90th percentile of the recent
        replies' lateness (robust to the odd stall of a loaded computer, which a deviation
        estimate is not), never less than the configured latency."""
        if self.mean_s is None:
            return self.floor_s
        recent = sorted(self._recent)
        q90 = recent[min(len(recent) - 1, int(0.9 * len(recent)))]
        return min(self.ceiling_s, max(self.floor_s, q90))

    def median_late_s(self) -> float | None:
        """Median lateness of the recent replies (None before the first)."""
        return statistics.median(self._recent) if self._recent else None

    def describe(self) -> str:
        """The measured round trips, for a timeout message."""
        if not self._recent_rtt:
            return "no reply measured on this bus yet"
        rtt = sorted(self._recent_rtt)
        return (f"replies so far took {statistics.median(rtt) * 1e3:.1f} ms median, "
                f"{rtt[-1] * 1e3:.1f} ms max, over the last {len(rtt)} of {self.count}")


class DynamixelBus:
    """One RS-485 bus behind a serial port (or a pty in the tests)."""

    def __init__(self, port: str, baud: int, *, timeout_s: float | None = None, retries: int = 2,
                 return_delay_us: float = 500.0, latency_ms: float = 1.0,
                 status_return_level: int = 2,
                 serial_factory: Callable[..., Any] | None = None) -> None:
        self.port = port
        self.baud = int(baud)
        self.retries = int(retries)
        self.return_delay_us = float(return_delay_us)
        self.latency_ms = float(latency_ms)
        self.status_return_level = int(status_return_level)
        self._timeout_override = timeout_s
        self._factory = serial_factory
        self._ser: Any = None
        self._lock = threading.RLock()
        self._parser = p.StatusParser()
        self._busy_until = 0.0
        self.stats = BusStats()
        self.replies = ReplyTimer(self.latency_ms)

    # -- port lifecycle --------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """True while the port is open (False after close or a `PortLost`)."""
        return self._ser is not None

    def open(self) -> None:
        """Open the port (8N1, no flow control); a missing device is a `PortLost`."""
        with self._lock:
            if self._ser is not None:
                return
            try:
                if self._factory is not None:
                    ser = self._factory(self.port, self.baud)
                else:
                    import serial

                    ser = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0.5)
                ser.timeout = 0
            except _serial_errors() as exc:
                raise p.PortLost(f"cannot open {self.port} at {self.baud} bps: "
                                 f"{_reason(exc)}") from None
            self._ser = ser
            self._parser.clear()
            self._busy_until = 0.0

    def close(self) -> None:
        """Close the port (idempotent, never raises)."""
        with self._lock:
            ser, self._ser = self._ser, None
            if ser is not None:
                with contextlib.suppress(Exception):
                    ser.close()

    def reopen(self, port: str | None = None) -> None:
        """Close and open again (optionally on another device path), e.g. after `PortLost`."""
        with self._lock:
            self.close()
            if port is not None:
                self.port = port
            self.open()

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- timing ----------------------------------------------------------------------
    def reply_timeout_s(self, reply_params: int) -> float:
        """How long to wait for a status packet once the instruction is on the wire: the
        reply's wire time, the return delay, the measured lateness (`replies`) and a margin."""
        if self._timeout_override is not None:
            return self._timeout_override
        # a fixed margin on top: 4 ms before any reply was measured, 3 ms once they are
        margin = 0.004 if self.replies.count < 8 else 0.003
        return self._reply_model_s(reply_params) + self.replies.allowance_s() + margin

    def _reply_model_s(self, reply_params: int) -> float:
        return (p.wire_time_s(p.STATUS_OVERHEAD + reply_params, self.baud)
                + self.return_delay_us * 1e-6)

    def read_timeout_s(self, nbytes: int = 2) -> float:
        """The longest a single-attempt READ of `nbytes` can take: its instruction's wire time
        and its reply timeout (a frame must not start while its reply may still come)."""
        return p.wire_time_s(8, self.baud) + self.reply_timeout_s(nbytes)

    def relearn(self) -> None:
        """Forget the measured reply lateness (at connect: the adapter may be another one)."""
        self.replies = ReplyTimer(self.latency_ms)

    @contextlib.contextmanager
    def patient(self, timeout_s: float) -> Iterator[None]:
        """Wait up to `timeout_s` for each reply inside the block (connect: replies may be
        late before any was measured); a timeout fixed at construction is kept."""
        if self._timeout_override is not None:
            yield
            return
        self._timeout_override = timeout_s
        try:
            yield
        finally:
            self._timeout_override = None

    @property
    def timeout_override_s(self) -> float | None:
        """The fixed reply timeout given at construction (None: computed from the model)."""
        return self._timeout_override

    @property
    def lock(self) -> threading.RLock:
        """The bus lock (re-entrant): hold it to make a check and a write one step."""
        return self._lock

    @property
    def busy_until(self) -> float:
        """Monotonic time at which the bytes written so far will have left the wire."""
        return self._busy_until

    def read_time_s(self, nbytes: int = 2) -> float:
        """Expected duration of one READ round trip (for budgeting, not a timeout)."""
        return p.read_roundtrip_s(self.baud, nbytes, self.return_delay_us, self.latency_ms)

    def _fail(self, exc: BaseException) -> p.PortLost:
        self.close()
        return p.PortLost(f"serial port {self.port} failed: {_reason(exc)}")

    def _transmit(self, packet: bytes, *, pace: bool) -> float:
        """Write one packet; returns when it will have left the wire (monotonic seconds)."""
        ser = self._ser
        if ser is None:
            raise p.PortLost(f"serial port {self.port} is not open")
        now = time.monotonic()
        if pace and self._busy_until > now:
            # never queue behind bytes still on the line: wait for the wire (bounded: one frame)
            wait = self._busy_until - now
            self.stats.pacing_wait_s += wait
            time.sleep(wait)
            now = time.monotonic()
        try:
            ser.write(packet)
        except _serial_errors() as exc:
            raise self._fail(exc) from None
        self.stats.bytes_sent += len(packet)
        self._busy_until = max(now, self._busy_until) + p.wire_time_s(len(packet), self.baud)
        return self._busy_until

    def _receive(self, servo_id: int, expect_params: int | None, deadline: float,
                 ) -> p.StatusPacket:
        """Wait for `servo_id`'s status packet until `deadline`; stray packets are skipped."""
        ser = self._ser
        fd = _fileno(ser)
        parser = self._parser
        while True:
            pkt = parser.next_packet()
            while pkt is not None:
                if pkt.servo_id == servo_id and (expect_params is None
                                                 or len(pkt.params) == expect_params
                                                 or pkt.error & _REFUSED):
                    return pkt
                self.stats.stray_packets += 1
                pkt = parser.next_packet()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                if parser.bad_checksums or parser.discarded:
                    raise p.CorruptPacket(f"servo {servo_id}: corrupt reply "
                                          f"({parser.bad_checksums} bad checksum(s), "
                                          f"{parser.discarded} stray byte(s))")
                raise p.BusTimeout(f"servo {servo_id}: no reply within "
                                   f"{self.reply_timeout_s(expect_params or 0) * 1e3:.1f} ms "
                                   f"({self.replies.describe()})")
            try:
                if fd is not None:
                    ready, _, _ = select.select([fd], [], [], remaining)
                    if not ready:
                        continue
                    n = max(1, ser.in_waiting)
                    data = ser.read(n)
                    if not data:
                        raise OSError("port reports data but returned none (device gone?)")
                else:  # pragma: no cover - platforms without select on serial ports
                    ser.timeout = remaining
                    data = ser.read(parser.needed())
                    ser.timeout = 0
            except _serial_errors() as exc:
                raise self._fail(exc) from None
            parser.feed(data)

    def _transaction(self, servo_id: int, packet: bytes, expect_params: int | None, *,
                     retries: int | None = None, deadline: float | None = None,
                     ) -> p.StatusPacket:
        """Send `packet` and return its status packet, retrying timeouts and corrupt replies.

        `retries` overrides the bus default; `deadline` (monotonic s) caps the whole call.
        """
        retries = self.retries if retries is None else retries
        with self._lock:
            last: p.BusError | None = None
            for attempt in range(retries + 1):
                if deadline is not None and time.monotonic() >= deadline:
                    break
                if self._ser is None:
                    raise p.PortLost(f"serial port {self.port} is not open")
                self.stats.transactions += 1
                if attempt:
                    self.stats.retries += 1
                try:
                    self._ser.reset_input_buffer()
                except _serial_errors() as exc:
                    raise self._fail(exc) from None
                self._parser = p.StatusParser()
                done = self._transmit(packet, pace=True)
                until = done + self.reply_timeout_s(expect_params or 0)
                if deadline is not None:
                    until = min(until, max(deadline, done + p.wire_time_s(
                        p.STATUS_OVERHEAD + (expect_params or 0), self.baud)))
                try:
                    pkt = self._receive(servo_id, expect_params, until)
                    got = time.monotonic()
                    self.replies.add(got - done - self._reply_model_s(len(pkt.params)),
                                     got - done + p.wire_time_s(len(packet), self.baud))
                except p.BusTimeout as exc:
                    self.stats.timeouts += 1
                    last = exc
                    continue
                except p.CorruptPacket as exc:
                    self.stats.corrupt += 1
                    last = exc
                    continue
                finally:
                    self.stats.discarded_bytes += self._parser.discarded
                if "checksum" in pkt.errors:  # the servo saw our packet corrupted: resend
                    self.stats.corrupt += 1
                    last = p.CorruptPacket(f"servo {servo_id} received a corrupt instruction")
                    continue
                return pkt
            if last is None:
                raise p.BusTimeout(f"servo {servo_id}: deadline passed before sending")
            if retries:
                raise type(last)(f"{last} (after {retries + 1} attempts)")
            raise last

    # -- instructions ---------------------------------------------------------------
    def ping(self, servo_id: int) -> p.StatusPacket:
        """PING one servo; its status packet (error bits included)."""
        return self._transaction(servo_id, p.ping_packet(servo_id), 0)

    def read(self, servo_id: int, address: int, length: int, *, retries: int | None = None,
             deadline: float | None = None) -> p.StatusPacket:
        """READ_DATA; the status packet carries exactly `length` data bytes.

        With `deadline` (monotonic seconds) the call gives up by then, however many retries.
        """
        if self.status_return_level == 0:
            raise p.BusError("status return level 0: servos do not answer READ")
        pkt = self._transaction(servo_id, p.read_packet(servo_id, address, length), length,
                                retries=retries, deadline=deadline)
        if len(pkt.params) != length:
            raise p.BusError(f"servo {servo_id} refused READ of {length} byte(s) at {address}: "
                             f"{p.describe_errors(pkt.errors)}")
        return pkt

    def write(self, servo_id: int, address: int, data: bytes, *,
              expect_status: bool | None = None) -> p.StatusPacket | None:
        """WRITE_DATA; waits for the status packet when the servo answers writes (level 2).

        `expect_status` overrides the bus-wide status return level for this servo.
        """
        packet = p.write_packet(servo_id, address, data)
        answers = self.status_return_level >= 2 if expect_status is None else expect_status
        if servo_id == p.BROADCAST_ID or not answers:
            with self._lock:
                self._transmit(packet, pace=True)
            return None
        return self._transaction(servo_id, packet, 0)

    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> float:
        """SYNC_WRITE to many servos (never answered); returns when it leaves the wire."""
        packet = p.sync_write_packet(address, length, data)
        with self._lock:
            done = self._transmit(packet, pace=True)
            self.stats.frames_sent += 1
            return done

    def emergency_write(self, address: int, data: bytes, *, lock_timeout_s: float = 0.25) -> None:
        """Broadcast WRITE from any thread, at once (e.g. torque off).

        Waits at most `lock_timeout_s` for a transaction in progress (each is bounded), then
        writes anyway: a stop must never wait on a stuck bus.
        """
        packet = p.write_packet(p.BROADCAST_ID, address, data)
        got = self._lock.acquire(timeout=lock_timeout_s)
        estop_trace.mark("bus_locked" if got else "bus_lock_timeout")
        try:
            ser = self._ser
            if ser is None:
                raise p.PortLost(f"serial port {self.port} is not open")
            try:
                ser.write(packet)
            except _serial_errors() as exc:
                raise self._fail(exc) from None
            estop_trace.mark("torque_written")
            self._busy_until = max(time.monotonic(), self._busy_until) + p.wire_time_s(
                len(packet), self.baud)
        finally:
            if got:
                self._lock.release()


def _fileno(ser: Any) -> int | None:
    try:
        return int(ser.fileno())
    except Exception:
        return None
