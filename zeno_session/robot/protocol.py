"""Dynamixel Protocol 1.0: instruction packets, status parsing, error bits, bus timing.

Pure bytes and arithmetic, no I/O: `bus.py` sends these packets over pyserial and the test
emulator parses them independently. Packet layout: instruction `FF FF ID LEN INST P.. CHK`,
status `FF FF ID LEN ERR P.. CHK`, LEN = params + 2, CHK = ~(ID + LEN + INST/ERR + sum P) & 0xFF.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from zeno_session.errors import RobotError

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 253

PING = 0x01
READ_DATA = 0x02
WRITE_DATA = 0x03
REG_WRITE = 0x04
ACTION = 0x05
SYNC_WRITE = 0x83
# RESET (0x06) is deliberately absent: it turns a servo into ID 1 at 57600 bps.

#: status error byte bits, in bit order
ERROR_BITS: tuple[tuple[int, str], ...] = (
    (0x01, "input_voltage"),
    (0x02, "angle_limit"),
    (0x04, "overheating"),
    (0x08, "range"),
    (0x10, "checksum"),
    (0x20, "overload"),
    (0x40, "instruction"),
)
#: each error bit in words, for messages (the names above are identifiers)
ERROR_WORDS: dict[str, str] = {
    "input_voltage": "input voltage out of its range",
    "angle_limit": "a goal outside its angle limits",
    "overheating": "overheating",
    "range": "a command value out of range",
    "checksum": "a corrupted instruction (checksum error)",
    "overload": "overload",
    "instruction": "an unknown instruction",
}


def describe_errors(names: Iterable[str]) -> str:
    """Error bit names in words, for a message: "input voltage out of its range, overload"."""
    return ", ".join(ERROR_WORDS.get(n, n.replace("_", " ")) for n in names)


#: errors that mean the servo is (or is about to be) in alarm shutdown: stop the robot
ALARM_ERRORS = frozenset({"overheating", "overload", "input_voltage"})

#: the RS-485 line is 8N1: ten bits per byte
BITS_PER_BYTE = 10
STATUS_OVERHEAD = 6  # FF FF ID LEN ERR CHK


class BusError(RobotError):
    """A bus fault: timeout, corrupt reply, or the port itself is gone."""


class BusTimeout(BusError):
    """No (valid) status packet arrived within the operation's bounded time."""


class CorruptPacket(BusError):
    """Bytes arrived but never formed a valid status packet (checksum, length or ID)."""


class PortLost(BusError):
    """The serial port failed (unplugged adapter, closed device); reopen to go on."""


class ServoAlarm(RobotError):
    """A servo reported error bits in its status packet."""

    def __init__(self, servo_id: int, errors: tuple[str, ...], joint: str | None = None) -> None:
        self.servo_id = servo_id
        self.errors = errors
        self.joint = joint
        who = f"servo {servo_id}" + (f" ({joint})" if joint else "")
        super().__init__(f"{who} reports {describe_errors(errors)}")


def decode_errors(error_byte: int) -> tuple[str, ...]:
    """Names of the error bits set in a status packet's error byte."""
    return tuple(name for bit, name in ERROR_BITS if error_byte & bit)


def encode_errors(names: Iterable[str]) -> int:
    """The error byte for a set of error names (inverse of `decode_errors`)."""
    table = dict((n, b) for b, n in ERROR_BITS)
    out = 0
    for n in names:
        if n not in table:
            raise ValueError(f"unknown error bit {n!r}; known: {', '.join(table)}")
        out |= table[n]
    return out


def checksum(body: bytes | bytearray) -> int:
    """Protocol 1.0 checksum of ID, LEN, INST/ERR and parameters."""
    return (~sum(body)) & 0xFF


def _check_id(servo_id: int, allow_broadcast: bool) -> None:
    if not (0 <= servo_id <= MAX_ID or (allow_broadcast and servo_id == BROADCAST_ID)):
        raise ValueError(f"servo id must be 0..{MAX_ID}, not {servo_id}")


def instruction_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """Build one instruction packet."""
    _check_id(servo_id, allow_broadcast=True)
    if len(params) > 250:
        raise ValueError("too many parameters for one packet")
    body = bytes([servo_id, len(params) + 2, instruction]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def ping_packet(servo_id: int) -> bytes:
    """PING one servo (always answered unless broadcast)."""
    return instruction_packet(servo_id, PING)


def read_packet(servo_id: int, address: int, length: int) -> bytes:
    """READ_DATA `length` bytes from `address`."""
    if not (0 <= address <= 255 and 1 <= length <= 255):
        raise ValueError("address/length out of range")
    return instruction_packet(servo_id, READ_DATA, bytes([address, length]))


def write_packet(servo_id: int, address: int, data: bytes) -> bytes:
    """WRITE_DATA `data` starting at `address`."""
    if not data:
        raise ValueError("nothing to write")
    return instruction_packet(servo_id, WRITE_DATA, bytes([address]) + bytes(data))


def sync_write_packet(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    """SYNC_WRITE (broadcast, never answered): the same `length` bytes at `address` per servo."""
    params = bytearray([address, length])
    for sid, chunk in data.items():
        _check_id(sid, allow_broadcast=False)
        if len(chunk) != length:
            raise ValueError(f"servo {sid}: {len(chunk)} bytes, expected {length}")
        params.append(sid)
        params += chunk
    return instruction_packet(BROADCAST_ID, SYNC_WRITE, bytes(params))


@dataclass(frozen=True)
class StatusPacket:
    """A decoded status packet."""

    servo_id: int
    error: int
    params: bytes

    @property
    def errors(self) -> tuple[str, ...]:
        """Names of the error bits set."""
        return decode_errors(self.error)


class StatusParser:
    """Incremental status-packet scanner that resynchronises on stray or corrupt bytes.

    Feed it whatever arrives; `next_packet()` returns the next valid packet or None. Bytes
    that cannot start a valid packet are skipped and counted in `discarded`; packets with a
    bad checksum are counted in `bad_checksums` and skipped.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.discarded = 0
        self.bad_checksums = 0

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        self._buf += data

    def clear(self) -> None:
        """Forget buffered bytes."""
        self._buf.clear()

    def needed(self) -> int:
        """A lower bound on how many more bytes the packet in progress needs (>= 1)."""
        buf = self._buf
        i = buf.find(HEADER)
        if i < 0:
            return 6
        if len(buf) - i < 4:
            return 6 - (len(buf) - i)
        length = buf[i + 3]
        return max(1, i + 4 + length - len(buf))

    def next_packet(self) -> StatusPacket | None:
        """The next valid packet in the buffer, or None until more bytes arrive."""
        buf = self._buf
        while True:
            i = buf.find(HEADER)
            if i < 0:
                # keep a trailing 0xFF: it may be the first header byte
                keep = 1 if buf[-1:] == b"\xff" else 0
                self.discarded += len(buf) - keep
                del buf[:len(buf) - keep]
                return None
            if i:
                self.discarded += i
                del buf[:i]
            if len(buf) < 4:
                return None
            sid, length = buf[2], buf[3]
            if sid == 0xFF:  # a third FF: the header starts one byte later
                self.discarded += 1
                del buf[:1]
                continue
            if length < 2 or sid > MAX_ID:
                self.discarded += 2
                del buf[:2]
                continue
            end = 4 + length
            if len(buf) < end:
                return None
            body = bytes(buf[2:end - 1])
            if checksum(body) != buf[end - 1]:
                self.bad_checksums += 1
                self.discarded += 2
                del buf[:2]  # resync: look for the next header inside
                continue
            pkt = StatusPacket(sid, buf[4], bytes(buf[5:end - 1]))
            del buf[:end]
            return pkt


# -- bus timing (SPEC §7: never stream faster than the wire carries) ----------------------
def wire_time_s(nbytes: int, baud: float) -> float:
    """Seconds `nbytes` take on the 8N1 line at `baud`."""
    return nbytes * BITS_PER_BYTE / float(baud)


def sync_write_size(n_servos: int, length: int) -> int:
    """Bytes of a SYNC_WRITE frame for `n_servos` with `length` data bytes each."""
    return 8 + n_servos * (length + 1)


def read_roundtrip_s(baud: float, nbytes: int, return_delay_us: float, latency_ms: float) -> float:
    """Expected time of one READ: instruction (8 B) + delay + status (6 + n B) + USB latency."""
    return (wire_time_s(8 + STATUS_OVERHEAD + nbytes, baud) + return_delay_us * 1e-6
            + latency_ms * 1e-3)
