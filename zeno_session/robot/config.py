"""The robot configuration (`assets/zeno.toml`): bus settings, joints, groups (SPEC §7).

Configuration as data: each joint maps a SPEC §3 joint angle (degrees, zero = arm hanging
down) to its servo by `servo_deg = offset_deg + direction * joint_deg`, where servo degrees
span the RX-28's 0..300° joint-mode range. Loading validates everything and reports the
first problem as `InputError(path, ...)`.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zeno_session.errors import InputError
from zeno_session.robot.control_table import (
    BAUD_TOLERANCE,
    MAX_SPEED_DPS,
    POSITION_RANGE_DEG,
    servo_baud,
)
from zeno_session.robot.protocol import read_roundtrip_s
from zeno_session.trajectory import COLUMNS

#: every joint name a config may hold: the SPEC §3 angle columns plus the torso
JOINT_NAMES: tuple[str, ...] = (*COLUMNS, "torso")
#: the shipped config's name inside the assets folder (`$ZENO_ASSETS` or `<repo>/assets`)
CONFIG_NAME = "zeno.toml"


def baud_problem(baud: int) -> str | None:
    """Why `baud` cannot drive RX-28 servos (outside 7343..1M, or no register value within
    3 %: the servo runs at 2 Mbps / (value + 1)), or None when it can."""
    if not 7343 <= baud <= 1_000_000:
        return f"{baud} is outside the RX-28's 7343..1000000 bps"
    value, bps, err = servo_baud(baud)
    if err > BAUD_TOLERANCE:
        return (f"{baud} is not a rate the RX-28 can run at (2 Mbps / (value + 1); nearest: "
                f"{bps:.0f} bps, register value {value}, {100 * err:.1f} % off)")
    return None


@dataclass(frozen=True)
class JointConfig:
    """One joint: servo id, joint->servo mapping, limits (joint degrees) and speed cap."""

    id: int
    offset_deg: float
    direction: int
    min_deg: float
    max_deg: float
    max_speed_dps: float
    rest_deg: float = 0.0

    def to_servo_deg(self, joint_deg: float) -> float:
        """Joint angle (SPEC §3 degrees) to servo degrees (0..300)."""
        return self.offset_deg + self.direction * joint_deg

    def to_joint_deg(self, servo_deg: float) -> float:
        """Servo degrees back to the joint angle."""
        return (servo_deg - self.offset_deg) * self.direction

    def clamp(self, joint_deg: float) -> float:
        """The joint angle limited to [min_deg, max_deg]."""
        return min(self.max_deg, max(self.min_deg, joint_deg))


@dataclass(frozen=True)
class BusConfig:
    """Serial bus settings and the timing assumptions the player budgets with."""

    port: str = "/dev/ttyUSB0"
    baud: int = 1_000_000
    return_delay_us: float = 500.0
    latency_ms: float = 1.0
    timeout_ms: float | None = None  # None: computed from wire time + delay + latency
    retries: int = 2
    status_return_level: int = 2
    #: the one control rate: goals go out at this rate whatever the trajectory's own rate or
    #: tau (lowered, with a warning, only when the baud rate cannot carry it)
    rate_hz: float = 50.0

    def read_time_s(self, baud: float | None = None) -> float:
        """Expected time of one present-position READ round trip at `baud` (default: ours)."""
        return read_roundtrip_s(baud or self.baud, 2, self.return_delay_us, self.latency_ms)


@dataclass(frozen=True)
class RobotConfig:
    """A whole robot: bus, joints by name, named groups, and where it was loaded from."""

    bus: BusConfig
    joints: dict[str, JointConfig]
    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    source: str = "<memory>"

    def joint_for_id(self, servo_id: int) -> str | None:
        """The joint name driven by `servo_id`, if any."""
        for name, j in self.joints.items():
            if j.id == servo_id:
                return name
        return None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for session.json)."""
        return {"source": self.source, "bus": vars(self.bus).copy(),
                "joints": {n: vars(j).copy() for n, j in self.joints.items()},
                "groups": {g: list(m) for g, m in self.groups.items()}}


_BUS_KEYS = {f for f in BusConfig.__dataclass_fields__}
#: numeric [bus] keys: (key, lowest, highest, integer?, note for the error message)
_BUS_RANGES: tuple[tuple[str, float, float, bool, str], ...] = (
    ("return_delay_us", 0, 508, False, " (the servo's range)"),
    ("latency_ms", 0, 100, False, ""),
    ("timeout_ms", 0.5, 1000, False, ""),
    ("retries", 0, 10, True, ""),
    ("rate_hz", 1, 500, False, " (the control rate)"),
)
_JOINT_REQUIRED = ("id", "offset_deg", "direction", "min_deg", "max_deg", "max_speed_dps")
_JOINT_KEYS = set(_JOINT_REQUIRED) | {"rest_deg"}


def _num(path: Path, where: str, value: Any, *, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, f"{where} must be a number, not {value!r}")
    if integer and not isinstance(value, int):
        raise InputError(path, f"{where} must be an integer, not {value!r}")
    if not math.isfinite(value):
        raise InputError(path, f"{where} must be finite")
    return value


def _parse_bus(path: Path, raw: Any) -> BusConfig:
    if not isinstance(raw, dict):
        raise InputError(path, "[bus] must be a table")
    unknown = sorted(set(raw) - _BUS_KEYS)
    if unknown:
        raise InputError(path, f"[bus]: unknown key(s) {', '.join(unknown)}; "
                               f"known: {', '.join(sorted(_BUS_KEYS))}")
    kw: dict[str, Any] = {}
    if "port" in raw:
        if not isinstance(raw["port"], str) or not raw["port"]:
            raise InputError(path, "[bus] port must be a non-empty string")
        kw["port"] = raw["port"]
    if "baud" in raw:
        baud = int(_num(path, "[bus] baud", raw["baud"], integer=True))
        problem = baud_problem(baud)
        if problem:
            raise InputError(path, f"[bus] baud {problem}")
        kw["baud"] = baud
    for key, lo, hi, integer, what in _BUS_RANGES:
        if key in raw:
            v = _num(path, f"[bus] {key}", raw[key], integer=integer)
            if not lo <= v <= hi:
                raise InputError(path, f"[bus] {key} must be {lo:g}..{hi:g}{what}")
            kw[key] = int(v) if integer else float(v)
    if "status_return_level" in raw:
        v = int(_num(path, "[bus] status_return_level", raw["status_return_level"], integer=True))
        if v not in (0, 1, 2):
            raise InputError(path, "[bus] status_return_level must be 0, 1 or 2")
        kw["status_return_level"] = v
    return BusConfig(**kw)


def _parse_joint(path: Path, name: str, raw: Any) -> JointConfig:
    where = f"[joints.{name}]"
    if not isinstance(raw, dict):
        raise InputError(path, f"{where} must be a table")
    unknown = sorted(set(raw) - _JOINT_KEYS)
    if unknown:
        raise InputError(path, f"{where}: unknown key(s) {', '.join(unknown)}; "
                               f"known: {', '.join(sorted(_JOINT_KEYS))}")
    missing = [k for k in _JOINT_REQUIRED if k not in raw]
    if missing:
        raise InputError(path, f"{where}: missing {', '.join(missing)}")
    sid = int(_num(path, f"{where} id", raw["id"], integer=True))
    if not 0 <= sid <= 253:
        raise InputError(path, f"{where} id must be 0..253, not {sid}")
    direction = raw["direction"]
    if direction not in (1, -1) or isinstance(direction, bool):
        raise InputError(path, f"{where} direction must be 1 or -1, not {direction!r}")
    offset = float(_num(path, f"{where} offset_deg", raw["offset_deg"]))
    lo = float(_num(path, f"{where} min_deg", raw["min_deg"]))
    hi = float(_num(path, f"{where} max_deg", raw["max_deg"]))
    if not lo < hi:
        raise InputError(path, f"{where} min_deg ({lo}) must be below max_deg ({hi})")
    speed = float(_num(path, f"{where} max_speed_dps", raw["max_speed_dps"]))
    if not 0 < speed <= MAX_SPEED_DPS:
        raise InputError(path, f"{where} max_speed_dps must be in (0, {MAX_SPEED_DPS:.0f}]")
    rest = float(_num(path, f"{where} rest_deg", raw.get("rest_deg", 0.0)))
    joint = JointConfig(sid, offset, int(direction), lo, hi, speed, rest)
    for label, value in (("min_deg", lo), ("max_deg", hi)):
        servo = joint.to_servo_deg(value)
        if not 0.0 <= servo <= POSITION_RANGE_DEG:
            raise InputError(path, f"{where} {label} {value:g}° maps to servo {servo:g}°, outside "
                                   f"the servo's 0..300° range (offset {offset:g}, "
                                   f"direction {direction})")
    if not lo <= rest <= hi:
        raise InputError(path, f"{where} rest_deg {rest:g} is outside min_deg..max_deg")
    return joint


def parse_robot_config(data: dict[str, Any], source: str | os.PathLike[str] = "<memory>",
                       ) -> RobotConfig:
    """Validate an already-parsed TOML document into a `RobotConfig`."""
    path = Path(source)
    unknown = sorted(set(data) - {"bus", "joints", "groups"})
    if unknown:
        raise InputError(path, f"unknown section(s) {', '.join(unknown)}; "
                               "known: bus, joints, groups")
    bus = _parse_bus(path, data.get("bus", {}))
    raw_joints = data.get("joints")
    if not isinstance(raw_joints, dict) or not raw_joints:
        raise InputError(path, "no [joints.<name>] tables")
    joints: dict[str, JointConfig] = {}
    for name, raw in raw_joints.items():
        if name not in JOINT_NAMES:
            raise InputError(path, f"unknown joint {name!r}; joints are {', '.join(JOINT_NAMES)}")
        joints[name] = _parse_joint(path, name, raw)
    seen: dict[int, str] = {}
    for name, j in joints.items():
        if j.id in seen:
            raise InputError(path, f"duplicate servo id {j.id} ({seen[j.id]} and {name})")
        seen[j.id] = name
    raw_groups = data.get("groups", {})
    if not isinstance(raw_groups, dict):
        raise InputError(path, "[groups] must be a table of name = [joints]")
    groups: dict[str, tuple[str, ...]] = {}
    for g, members in raw_groups.items():
        if not isinstance(members, list) or not all(isinstance(m, str) for m in members):
            raise InputError(path, f"[groups] {g} must be a list of joint names")
        bad = [m for m in members if m not in joints]
        if bad:
            raise InputError(path, f"[groups] {g}: unknown joint(s) {', '.join(bad)}")
        if len(set(members)) != len(members):
            raise InputError(path, f"[groups] {g}: a joint is listed twice")
        groups[g] = tuple(members)
    return RobotConfig(bus, joints, groups, os.fspath(source))


def default_config_path() -> Path:
    """The shipped config: `$ZENO_ASSETS/zeno.toml`, else `<repo>/assets/zeno.toml`.

    `assets/` sits beside the package, not inside it, so a non-editable install has no copy:
    the single source stays `assets/zeno.toml` and such installs point ZENO_ASSETS at it.
    """
    from zeno_session.paths import assets_dir

    return assets_dir() / CONFIG_NAME


def load_robot_config(path: str | os.PathLike[str] | None = None) -> RobotConfig:
    """Load and validate a robot config TOML (default: `default_config_path()`)."""
    if path is None:
        p = default_config_path()
        if not p.is_file():
            env = os.environ.get("ZENO_ASSETS")
            where = (f"ZENO_ASSETS={env} has no {CONFIG_NAME}" if env else
                     "the package is not run from a source checkout (non-editable install?)")
            raise InputError(p, f"default robot config not found: {where}; set ZENO_ASSETS to "
                                "the project's assets/ folder or pass --config FILE")
    else:
        p = Path(path)
    if p.is_dir():
        raise InputError(p, "is a directory, not a robot config (.toml)")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(p, "no such robot config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read robot config: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(p, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(p, "TOML nested too deeply; not a robot config") from None
    return parse_robot_config(data, p)
