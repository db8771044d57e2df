"""The RX-28 control table and its unit conversions, each register declared once (pypot style).

A `Register` names an address, a size in bytes, its access and write range, and the conversion
between raw servo units and SI-ish units (degrees, deg/s, volts, °C). Everything else in the
package reads addresses and conversions from here, never from literals.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

#: servo position range: 0..1023 ticks = 0..300 degrees (joint mode)
POSITION_MAX_TICKS = 1023
POSITION_RANGE_DEG = 300.0
DEG_PER_TICK = POSITION_RANGE_DEG / POSITION_MAX_TICKS
#: Moving Speed unit in joint mode: 0.111 rpm = 0.666 deg/s (0 means "no speed control")
DPS_PER_SPEED_UNIT = 0.111 * 6.0
SPEED_MAX_UNITS = 1023
MAX_SPEED_DPS = SPEED_MAX_UNITS * DPS_PER_SPEED_UNIT
#: model number the RX-28 reports at address 0
RX28_MODEL_NUMBER = 28


def ticks_to_deg(ticks: int) -> float:
    """Servo position ticks (0..1023) to servo degrees (0..300)."""
    return ticks * DEG_PER_TICK


def deg_to_ticks(deg: float) -> int:
    """Servo degrees to the nearest position tick (halves up), clamped to 0..1023."""
    return max(0, min(POSITION_MAX_TICKS, math.floor(deg * POSITION_MAX_TICKS
                                                     / POSITION_RANGE_DEG + 0.5)))


def speed_units_to_dps(units: int) -> float:
    """Moving/Present Speed magnitude (bits 0-9) to degrees per second."""
    return (units & 0x3FF) * DPS_PER_SPEED_UNIT


def dps_to_speed_units(dps: float) -> int:
    """Degrees per second to a Moving Speed value, at least 1 (0 would mean full speed)."""
    return max(1, min(SPEED_MAX_UNITS, round(abs(dps) / DPS_PER_SPEED_UNIT)))


def signed_speed_dps(raw: int) -> float:
    """Present Speed (bit 10 = CW direction) to signed deg/s, CCW positive."""
    mag = speed_units_to_dps(raw)
    return -mag if raw & 0x400 else mag


def signed_load_pct(raw: int) -> float:
    """Present Load (bits 0-9 magnitude in 0.1 %, bit 10 = CW) to signed percent."""
    mag = (raw & 0x3FF) / 10.23
    return -mag if raw & 0x400 else mag


def baud_from_value(value: int) -> float:
    """Baud Rate register value to bits per second (2 Mbps / (value + 1))."""
    return 2_000_000 / (value + 1)


#: largest mismatch between host and servo baud that 8N1 framing tolerates reliably
BAUD_TOLERANCE = 0.03


def servo_baud(baud: float) -> tuple[int, float, float]:
    """(Baud Rate register value, the servo's real bps, relative error) nearest to `baud`."""
    value = max(0, min(254, round(2_000_000 / baud - 1)))
    bps = baud_from_value(value)
    return value, bps, abs(bps - baud) / baud


def _identity(x: float) -> float:
    return x


@dataclass(frozen=True)
class Register:
    """One control-table entry: address, size, access, write range and raw<->unit conversion."""

    name: str
    address: int
    size: int
    access: str  # "R" or "RW"
    eeprom: bool
    lo: int = 0
    hi: int = 0
    unit: str = ""
    to_unit: Callable[[int], float] = _identity
    from_unit: Callable[[float], int] | None = None

    def check_raw(self, raw: int) -> int:
        """The raw value if it is writable and in range, else ValueError."""
        if self.access != "RW":
            raise ValueError(f"{self.name} is read-only")
        if not self.lo <= raw <= self.hi:
            raise ValueError(f"{self.name} must be in {self.lo}..{self.hi}, not {raw}")
        return raw

    def encode(self, raw: int) -> bytes:
        """Little-endian bytes of a raw value, range-checked."""
        return self.check_raw(int(raw)).to_bytes(self.size, "little")

    def decode(self, data: bytes, offset: int = 0) -> int:
        """The raw value of this register inside `data` read from `offset`'s address."""
        start = self.address - offset
        return int.from_bytes(data[start:start + self.size], "little")


def _r(name: str, address: int, size: int, access: str, lo: int = 0, hi: int = 0, unit: str = "",
       to_unit: Callable[[int], float] = _identity,
       from_unit: Callable[[float], int] | None = None) -> Register:
    return Register(name, address, size, access, address < 24, lo, hi, unit, to_unit, from_unit)


REGISTERS: tuple[Register, ...] = (
    _r("model_number", 0, 2, "R"),
    _r("firmware_version", 2, 1, "R"),
    _r("id", 3, 1, "RW", 0, 253),
    _r("baud_rate", 4, 1, "RW", 0, 254, "bps", baud_from_value),
    _r("return_delay_time", 5, 1, "RW", 0, 254, "us", lambda v: 2.0 * v, lambda us: round(us / 2)),
    _r("cw_angle_limit", 6, 2, "RW", 0, 1023, "deg", ticks_to_deg, deg_to_ticks),
    _r("ccw_angle_limit", 8, 2, "RW", 0, 1023, "deg", ticks_to_deg, deg_to_ticks),
    _r("temperature_limit", 11, 1, "RW", 0, 150, "C"),
    _r("min_voltage_limit", 12, 1, "RW", 50, 250, "V", lambda v: v / 10, lambda v: round(v * 10)),
    _r("max_voltage_limit", 13, 1, "RW", 50, 250, "V", lambda v: v / 10, lambda v: round(v * 10)),
    _r("max_torque", 14, 2, "RW", 0, 1023, "%", lambda v: v / 10.23, lambda p: round(p * 10.23)),
    _r("status_return_level", 16, 1, "RW", 0, 2),
    _r("alarm_led", 17, 1, "RW", 0, 127),
    _r("alarm_shutdown", 18, 1, "RW", 0, 127),
    _r("torque_enable", 24, 1, "RW", 0, 1),
    _r("led", 25, 1, "RW", 0, 1),
    _r("cw_compliance_margin", 26, 1, "RW", 0, 254),
    _r("ccw_compliance_margin", 27, 1, "RW", 0, 254),
    _r("cw_compliance_slope", 28, 1, "RW", 1, 254),
    _r("ccw_compliance_slope", 29, 1, "RW", 1, 254),
    _r("goal_position", 30, 2, "RW", 0, 1023, "deg", ticks_to_deg, deg_to_ticks),
    _r("moving_speed", 32, 2, "RW", 0, 1023, "deg/s", speed_units_to_dps, dps_to_speed_units),
    _r("torque_limit", 34, 2, "RW", 0, 1023, "%", lambda v: v / 10.23, lambda p: round(p * 10.23)),
    _r("present_position", 36, 2, "R", unit="deg", to_unit=ticks_to_deg),
    _r("present_speed", 38, 2, "R", unit="deg/s", to_unit=signed_speed_dps),
    _r("present_load", 40, 2, "R", unit="%", to_unit=signed_load_pct),
    _r("present_voltage", 42, 1, "R", unit="V", to_unit=lambda v: v / 10),
    _r("present_temperature", 43, 1, "R", unit="C"),
    _r("registered", 44, 1, "RW", 0, 1),
    _r("moving", 46, 1, "R"),
    _r("lock", 47, 1, "RW", 1, 1),
    _r("punch", 48, 2, "RW", 0, 1023),
)

REG: dict[str, Register] = {r.name: r for r in REGISTERS}
#: size of the whole table (bytes), for emulators and dumps
TABLE_SIZE = max(r.address + r.size for r in REGISTERS)

#: the block the player writes every frame: goal position then moving speed (4 bytes at 30)
GOAL_BLOCK = (REG["goal_position"], REG["moving_speed"])
GOAL_BLOCK_SIZE = sum(r.size for r in GOAL_BLOCK)
#: the block read for a state snapshot: present position .. moving (36..46, 11 bytes)
STATE_BLOCK_START = REG["present_position"].address
STATE_BLOCK_SIZE = REG["moving"].address + REG["moving"].size - STATE_BLOCK_START
