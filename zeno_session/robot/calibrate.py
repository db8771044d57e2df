"""Calibration helper for a real Zeno: find the servos, read their angles, propose offsets.

Run as `zeno-session calibrate scan|show|zero [--port P] [--baud B] [--config TOML]`
(`zeno_session.cli.calibrate`). It only reads (PING and READ); with `--limp` it switches
torque off first so the arms can be moved by hand (support them: they drop). It never
writes EEPROM. See docs/robot.md.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from zeno_session.robot import protocol as p
from zeno_session.robot.bus import DynamixelBus
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.control_table import POSITION_RANGE_DEG, REG, ticks_to_deg
from zeno_session.robot.factory import RobotSpec


@dataclass(frozen=True)
class ServoInfo:
    """What a servo reports about itself (EEPROM block 0..18)."""

    id: int
    model: int
    firmware: int
    baud_bps: float
    return_delay_us: float
    cw_limit_deg: float
    ccw_limit_deg: float
    status_return_level: int
    errors: tuple[str, ...]


def scan(bus: DynamixelBus, ids: Sequence[int] = range(0, 254)) -> list[ServoInfo]:
    """PING every id in `ids` and read the EEPROM settings of those that answer."""
    found = []
    for sid in ids:
        try:
            bus.ping(sid)
            pkt = bus.read(sid, 0, 19)
        except (p.BusTimeout, p.CorruptPacket):
            continue
        d = pkt.params

        def v(name: str, data: bytes = d) -> int:
            return REG[name].decode(data)

        found.append(ServoInfo(sid, v("model_number"), v("firmware_version"),
                               REG["baud_rate"].to_unit(v("baud_rate")),
                               REG["return_delay_time"].to_unit(v("return_delay_time")),
                               ticks_to_deg(v("cw_angle_limit")),
                               ticks_to_deg(v("ccw_angle_limit")),
                               v("status_return_level"), pkt.errors))
    return found


def read_servo_degrees(bus: DynamixelBus, config: RobotConfig) -> dict[str, float]:
    """Present servo degrees (0..300) of every configured joint that answers."""
    out = {}
    reg = REG["present_position"]
    for name, j in config.joints.items():
        try:
            pkt = bus.read(j.id, reg.address, reg.size)
        except (p.BusTimeout, p.CorruptPacket):
            continue
        out[name] = ticks_to_deg(reg.decode(pkt.params, reg.address))
    return out


def propose_offsets(servo_deg: dict[str, float], config: RobotConfig) -> list[str]:
    """TOML lines `offset_deg = ...` per joint, taking the present pose as the zero pose.

    Also flags a joint whose limits would then fall outside the servo's 0..300° range.
    """
    lines = []
    for name, j in config.joints.items():
        if name not in servo_deg:
            lines.append(f"# {name}: servo id {j.id} did not answer")
            continue
        off = round(servo_deg[name], 1)
        lines.append(f"[joints.{name}]  # id {j.id}\noffset_deg = {off}")
        for label, deg in (("min_deg", j.min_deg), ("max_deg", j.max_deg)):
            servo = off + j.direction * deg
            if not 0.0 <= servo <= POSITION_RANGE_DEG:
                lines.append(f"# warning: {label} {deg:g} would map to servo {servo:.1f}°, "
                             "outside 0..300°: narrow the limit or check the direction")
    return lines


def open_bus(spec: RobotSpec, config: RobotConfig) -> DynamixelBus:
    """The bus of the serial robot `spec` names (short timeouts: most scanned ids are empty)."""
    bus = DynamixelBus(spec.port or config.bus.port, spec.baud or config.bus.baud,
                       timeout_s=0.02, retries=1)
    bus.open()
    return bus


def limp(bus: DynamixelBus) -> None:
    """Switch every servo's torque off (broadcast) so the joints can be moved by hand."""
    bus.write(p.BROADCAST_ID, REG["torque_enable"].address, b"\x00")


def print_scan(bus: DynamixelBus, config: RobotConfig, max_id: int) -> None:
    """`calibrate scan`: every servo that answers, with its settings, and what is missing."""
    found = scan(bus, range(0, max_id + 1))
    for s in found:
        who = config.joint_for_id(s.id) or "not in the config"
        print(f"id {s.id:3d} ({who}): model {s.model}, firmware {s.firmware}, "
              f"{s.baud_bps:.0f} bps, return delay {s.return_delay_us:.0f} us, "
              f"angle limits {s.cw_limit_deg:.1f}..{s.ccw_limit_deg:.1f}°, "
              f"status return level {s.status_return_level}"
              + (f", errors {', '.join(s.errors)}" if s.errors else ""))
    missing = [f"{n} (id {j.id})" for n, j in config.joints.items()
               if j.id not in {s.id for s in found}]
    print(f"{len(found)} servo(s) at {bus.baud} bps"
          + (f"; missing from the config: {', '.join(missing)}" if missing else ""))


def print_show(bus: DynamixelBus, config: RobotConfig, once: bool) -> None:
    """`calibrate show`: servo and joint degrees of every joint, 5 times a second (or once)."""
    while True:
        deg = read_servo_degrees(bus, config)
        print("  ".join(f"{n}: servo {d:6.1f}° joint {config.joints[n].to_joint_deg(d):6.1f}°"
                        for n, d in deg.items()), flush=True)
        if once:
            return
        time.sleep(0.2)


def print_zero(bus: DynamixelBus, config: RobotConfig) -> None:
    """`calibrate zero`: the offsets that make the present pose the zero pose, as TOML."""
    print("# offsets with the robot in the zero pose (arms hanging straight down, "
          "elbows straight); paste into assets/zeno.toml")
    print("\n".join(propose_offsets(read_servo_degrees(bus, config), config)))
