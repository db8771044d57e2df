"""`SerialRobot`: the Zeno robot on a real Dynamixel bus (Protocol 1.0 over pyserial).

Commands go out as one SYNC_WRITE per frame (goal position + moving speed for every joint);
present positions come back one READ per servo, because the RX-28 has no SYNC_READ. Status
error bits are checked on every reply: an alarm (overload, overheating, voltage) raises
`ServoAlarm`; a lost port raises `PortLost`. EEPROM is never written here.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping

from zeno_session.errors import RobotError
from zeno_session.robot import protocol as p
from zeno_session.robot.base import Robot, ServoState
from zeno_session.robot.bus import DynamixelBus
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.control_table import (
    GOAL_BLOCK,
    GOAL_BLOCK_SIZE,
    REG,
    RX28_MODEL_NUMBER,
    deg_to_ticks,
    dps_to_speed_units,
    ticks_to_deg,
)

#: replies this much later than the bus model says mean a slow USB adapter (a warning)
LATE_REPLY_S = 0.003
#: how long connect waits for each reply (before anything is measured; ~25 ms late works)
CONNECT_REPLY_S = 0.1
#: a READ of the EEPROM block taking this much longer than a PING means a slower bus
SLOW_BUS_MIN_S = 0.0015
_EEPROM_BLOCK = 19  # addresses 0..18: model .. alarm shutdown
_RAM_START = REG["torque_enable"].address
_RAM_SIZE = REG["moving"].address + 1 - _RAM_START  # 24..46


class SerialRobot(Robot):
    """The `Robot` interface over a `DynamixelBus` (port and baud default to the config's)."""

    def __init__(self, config: RobotConfig, port: str | None = None, baud: int | None = None, *,
                 timeout_s: float | None = None, bus: DynamixelBus | None = None) -> None:
        super().__init__(config)
        b = config.bus
        if timeout_s is None and b.timeout_ms is not None:
            timeout_s = b.timeout_ms / 1000.0
        self.bus = bus or DynamixelBus(port or b.port, baud or b.baud, timeout_s=timeout_s,
                                       retries=b.retries, return_delay_us=b.return_delay_us,
                                       latency_ms=b.latency_ms,
                                       status_return_level=b.status_return_level)
        self._latency_ms = self.bus.latency_ms
        self._srl: dict[int, int] = {}
        self._max_torque: dict[int, int] = {}

    @property
    def baud(self) -> int:
        return self.bus.baud

    def read_time_s(self) -> float:
        return self.bus.read_time_s(2)

    def read_timeout_s(self) -> float:
        return self.bus.read_timeout_s(2)

    def bus_free_at(self) -> float:
        return self.bus.busy_until

    # -- lifecycle ------------------------------------------------------------------
    def connect(self) -> None:
        """Open the port, ping every servo, read its EEPROM settings, warn on mismatches.

        Replies are waited for patiently here (`CONNECT_REPLY_S` each): a slow USB adapter
        is measured, warned about and allowed for, not taken for a missing servo. A bus
        whose replies come at a much lower baud than configured is refused.
        """
        self.bus.open()
        self.bus.latency_ms = self._latency_ms  # as configured; re-measured below
        self.bus.relearn()
        missing: list[str] = []
        self.warnings.clear()
        delays: list[float] = []
        ping_rtts: list[float] = []
        read_rtts: list[float] = []
        with self.bus.patient(CONNECT_REPLY_S):
            for name, j in self.config.joints.items():
                t = time.monotonic()
                try:
                    reply = self.bus.ping(j.id)
                except (p.BusTimeout, p.CorruptPacket):
                    missing.append(f"{j.id} ({name})")
                    continue
                ping_rtts.append(time.monotonic() - t)
                if reply.errors:
                    self.warnings.append(f"{name}: servo id {j.id} reports "
                                         f"{p.describe_errors(reply.errors)}")
                t = time.monotonic()
                try:
                    pkt = self.bus.read(j.id, 0, _EEPROM_BLOCK)
                except (p.BusTimeout, p.CorruptPacket) as exc:
                    self.warnings.append(f"{name}: could not read its settings: {exc}")
                    continue
                read_rtts.append(time.monotonic() - t)
                self._inspect(name, pkt.params)
                delays.append(REG["return_delay_time"].to_unit(pkt.params[5]))
        if missing:
            self.bus.close()
            raise RobotError(f"no answer from servo id(s) {', '.join(missing)} on "
                             f"{self.bus.port} at {self.bus.baud} bps within "
                             f"{CONNECT_REPLY_S * 1e3:.0f} ms (wiring, power, baud or id?)")
        if delays:
            self.bus.return_delay_us = max(delays)
        self._check_baud(ping_rtts, read_rtts)
        self._check_lateness()

    def _check_baud(self, ping_rtts: list[float], read_rtts: list[float]) -> None:
        """Refuse a bus whose replies take far longer per byte than the configured baud: the
        servos run slower than configured (e.g. at the factory 57,600 while 1 Mbps is set),
        which would make every later frame and read time out or pile up."""
        if not ping_rtts or not read_rtts:
            return
        extra_bytes = (8 - 6) + (_EEPROM_BLOCK - 0)  # a READ of the block vs a PING, both ways
        slope = (min(read_rtts) - min(ping_rtts)) / extra_bytes  # seconds per byte
        expected = p.wire_time_s(1, self.bus.baud)
        if slope > max(4 * expected, SLOW_BUS_MIN_S / extra_bytes):
            measured = p.BITS_PER_BYTE / slope
            self.bus.close()
            raise RobotError(
                f"the servos on {self.bus.port} answer at about {measured:,.0f} bps, but the "
                f"bus is set to {self.bus.baud:,} bps: set --baud (or [bus] baud in the robot "
                "config) to the servos' Baud Rate (the factory rate is 57,600)")

    def _check_lateness(self) -> None:
        """Warn (the timeouts already allow for it) when replies come much later than the bus
        model expects: typically the FTDI latency timer left at its 16 ms default."""
        late = self.bus.replies.median_late_s()
        if late is None or late <= LATE_REPLY_S:
            return
        expected = self.bus.read_time_s(0) - self.bus.latency_ms * 1e-3
        note = ""
        if self.bus.timeout_override_s is None:
            self.bus.latency_ms = self._latency_ms + late * 1e3
            note = (f"; reply timeouts and the read budget now allow for it (a read may take "
                    f"up to {self.bus.read_timeout_s() * 1e3:.0f} ms)")
        self.warnings.append(
            f"servo replies come {late * 1e3:.1f} ms later than the {expected * 1e3:.1f} ms the "
            f"wire takes at {self.bus.baud} bps (median of {self.bus.replies.count} replies): "
            f"is the USB adapter's latency timer at its 16 ms default? Set it to 1 ms "
            f"(docs/robot.md, calibration step 1){note}")

    def _inspect(self, name: str, eeprom: bytes) -> None:
        j = self.config.joints[name]
        model = REG["model_number"].decode(eeprom)
        if model != RX28_MODEL_NUMBER:
            self.warnings.append(f"{name}: servo id {j.id} is model {model}, not an RX-28 (28)")
        self._srl[j.id] = REG["status_return_level"].decode(eeprom)
        self._max_torque[j.id] = REG["max_torque"].decode(eeprom)
        cw = ticks_to_deg(REG["cw_angle_limit"].decode(eeprom))
        ccw = ticks_to_deg(REG["ccw_angle_limit"].decode(eeprom))
        lo, hi = sorted((j.to_servo_deg(j.min_deg), j.to_servo_deg(j.max_deg)))
        if cw == 0 and ccw == 0:
            self.warnings.append(f"{name}: servo id {j.id} is in wheel mode (both angle limits 0)")
        elif lo < cw - 0.5 or hi > ccw + 0.5:
            self.warnings.append(f"{name}: servo angle limits {cw:.1f}..{ccw:.1f}° are narrower "
                                 f"than the config's {lo:.1f}..{hi:.1f}°")

    def close(self) -> None:
        self.bus.close()

    # -- helpers --------------------------------------------------------------------
    def _answers_writes(self, servo_id: int) -> bool:
        return self._srl.get(servo_id, self.bus.status_return_level) >= 2

    def _check_reply(self, name: str, pkt: p.StatusPacket) -> None:
        if set(pkt.errors) & p.ALARM_ERRORS:
            raise p.ServoAlarm(pkt.servo_id, pkt.errors, name)

    def _write(self, name: str, address: int, data: bytes) -> None:
        sid = self.config.joints[name].id
        pkt = self.bus.write(sid, address, data, expect_status=self._answers_writes(sid))
        if pkt is not None:
            self._check_reply(name, pkt)

    # -- commands -------------------------------------------------------------------
    def torque(self, on: bool, joints: Iterable[str] | None = None, *,
               rearm: bool = True) -> None:
        names = self._joints(joints)
        if not on:
            if joints is None:
                self.bus.write(p.BROADCAST_ID, REG["torque_enable"].address, b"\x00")
            else:
                for n in names:
                    self._write(n, REG["torque_enable"].address, b"\x00")
            return
        token = self._torque_on_token(rearm)
        limit = REG["torque_limit"]

        def write_armed(n: str, address: int, data: bytes) -> None:
            # the check and the write are one step under the bus lock: an emergency stop
            # flags itself first and then waits for this lock, so either this write sees the
            # stop or the stop's torque-off follows the write (which may switch torque on)
            with self.bus.lock:
                self._check_token(token)
                self._write(n, address, data)

        # hold where each joint is before torque comes on, so nothing jumps
        present = self._read_positions_ticks(names, strict=True)
        for n in names:
            sid = self.config.joints[n].id
            # a goal write alone switches RX torque on: it is guarded like the enable
            write_armed(n, REG["goal_position"].address, REG["goal_position"].encode(present[n]))
            # after an alarm shutdown the servo stays limp until Torque Limit is rewritten
            write_armed(n, limit.address, limit.encode(self._max_torque.get(sid, 1023)))
        for n in names:
            write_armed(n, REG["torque_enable"].address, b"\x01")
        self._check_token(token, rearm=True)

    def write_goals(self, goals_deg: Mapping[str, float],
                    speeds_dps: Mapping[str, float] | None = None) -> None:
        names = self._goal_joints(goals_deg)
        data: dict[int, bytes] = {}
        for n in names:
            j = self.config.joints[n]
            ticks = deg_to_ticks(j.to_servo_deg(j.clamp(float(goals_deg[n]))))
            # always goal + speed: a goal alone would move at whatever Moving Speed holds (0 =
            # full speed after power-on), so a joint without a speed gets its max_speed_dps
            dps = j.max_speed_dps if speeds_dps is None or n not in speeds_dps else min(
                j.max_speed_dps, float(speeds_dps[n]))
            data[j.id] = ticks.to_bytes(2, "little") + dps_to_speed_units(dps).to_bytes(
                2, "little")
        # check the stop flag under the bus lock: a goal write switches RX torque back on, so
        # no frame may follow an emergency stop's torque-off (which sets the flag first)
        with self.bus.lock:
            self._check_armed()
            self.bus.sync_write(GOAL_BLOCK[0].address, GOAL_BLOCK_SIZE, data)

    def _read_positions_ticks(self, names: list[str], *, strict: bool,
                              deadline: float | None = None) -> dict[str, int]:
        out: dict[str, int] = {}
        reg = REG["present_position"]
        retries = 0 if deadline is not None else None
        for n in names:
            sid = self.config.joints[n].id
            try:
                pkt = self.bus.read(sid, reg.address, reg.size, retries=retries,
                                    deadline=deadline)
            except (p.BusTimeout, p.CorruptPacket):
                if strict:
                    raise
                continue
            self._check_reply(n, pkt)
            out[n] = reg.decode(pkt.params, reg.address)
        return out

    def read_present(self, joints: Iterable[str] | None = None, *,
                     deadline: float | None = None) -> dict[str, float]:
        names = self._joints(joints)
        ticks = self._read_positions_ticks(names, strict=False, deadline=deadline)
        return {n: self.config.joints[n].to_joint_deg(ticks_to_deg(t)) for n, t in ticks.items()}

    def emergency_stop(self) -> None:
        """Broadcast torque off twice (a single corrupted frame must not defeat the stop)."""
        self._signal_estop()
        self.stop_error = None
        try:
            for _ in range(2):
                self.bus.emergency_write(REG["torque_enable"].address, b"\x00")
        except p.BusError as exc:
            self.stop_error = str(exc)

    def ping(self) -> dict[str, bool]:
        out = {}
        for n, j in self.config.joints.items():
            try:
                self.bus.ping(j.id)
                out[n] = True
            except (p.BusTimeout, p.CorruptPacket):
                out[n] = False
        return out

    def status(self, joints: Iterable[str] | None = None) -> dict[str, ServoState]:
        out = {}
        for n in self._joints(joints):
            j = self.config.joints[n]
            pkt = self.bus.read(j.id, _RAM_START, _RAM_SIZE)

            def val(name: str, data: bytes = pkt.params) -> int:
                return REG[name].decode(data, _RAM_START)

            out[n] = ServoState(
                position_deg=j.to_joint_deg(ticks_to_deg(val("present_position"))),
                speed_dps=j.direction * REG["present_speed"].to_unit(val("present_speed")),
                load_pct=j.direction * REG["present_load"].to_unit(val("present_load")),
                voltage_v=REG["present_voltage"].to_unit(val("present_voltage")),
                temperature_c=float(val("present_temperature")),
                moving=bool(val("moving")),
                torque_on=bool(val("torque_enable")),
                errors=pkt.errors)
        return out
