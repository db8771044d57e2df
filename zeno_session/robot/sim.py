"""`SimulatedRobot`: the default robot, a servo model with no hardware (SPEC §7).

Each joint's present angle moves toward its goal at the commanded moving speed while torque
is on (infinite acceleration, like the RX-28 at these loads to a first approximation), and is
reported quantised to servo ticks as a real servo would. Time comes from a `Clock`, so a
replay can run in real time or, with a `VirtualClock`, as fast as the CPU allows with the same
result. Faults (alarms, a lost port, failed reads) can be injected for tests and demos.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from zeno_session.robot import protocol as p
from zeno_session.robot.base import Clock, EmergencyStopped, Robot, ServoState
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.control_table import (
    MAX_SPEED_DPS,
    POSITION_RANGE_DEG,
    deg_to_ticks,
    dps_to_speed_units,
    speed_units_to_dps,
    ticks_to_deg,
)


@dataclass
class _Servo:
    present: float  # joint degrees, continuous
    goal: float
    speed_dps: float
    torque: bool = False
    last_t: float = 0.0
    alarm: tuple[str, ...] = ()
    failed_reads: int = 0


class SimulatedRobot(Robot):
    """A servo model behind the `Robot` interface; `time_scale` > 1 makes the servos faster."""

    def __init__(self, config: RobotConfig, *, time_scale: float = 1.0,
                 clock: Clock | None = None) -> None:
        super().__init__(config)
        if not time_scale > 0:
            raise ValueError("time_scale must be positive")
        self.time_scale = float(time_scale)
        self._clock = clock or Clock()
        self._lock = threading.RLock()
        self._connected = False
        self._port_lost = False
        now = self._clock.now()
        self._servos = {name: _Servo(j.rest_deg, j.rest_deg, 0.0, last_t=now)
                        for name, j in config.joints.items()}
        self.writes = 0
        self.reads = 0

    # -- lifecycle ------------------------------------------------------------------
    def connect(self) -> None:
        with self._lock:
            self._check_port()
            self._connected = True

    def close(self) -> None:
        with self._lock:
            self._connected = False

    def use_clock(self, clock: Clock) -> bool:
        with self._lock:
            self._advance()
            self._clock = clock
            now = clock.now()
            for s in self._servos.values():
                s.last_t = now
        return True

    @property
    def clock(self) -> Clock:
        """The clock the servo model runs on."""
        return self._clock

    # -- model ----------------------------------------------------------------------
    def _advance(self) -> None:
        now = self._clock.now()
        for s in self._servos.values():
            dt = max(0.0, now - s.last_t) * self.time_scale
            s.last_t = now
            if not s.torque or dt == 0.0:
                continue
            step = (s.speed_dps or MAX_SPEED_DPS) * dt
            err = s.goal - s.present
            s.present = s.goal if abs(err) <= step else s.present + step * (1 if err > 0 else -1)

    def _quantised(self, name: str, deg: float) -> float:
        j = self.config.joints[name]
        servo = min(POSITION_RANGE_DEG, max(0.0, j.to_servo_deg(deg)))
        return j.to_joint_deg(ticks_to_deg(deg_to_ticks(servo)))

    def _check_port(self) -> None:
        if self._port_lost:
            self._connected = False
            raise p.PortLost("simulated serial port lost")

    def _check_connected(self) -> None:
        self._check_port()
        if not self._connected:
            raise p.PortLost("simulated robot is not connected")

    def _check_alarm(self, names: Iterable[str]) -> None:
        for name in names:
            s = self._servos[name]
            if s.alarm:
                raise p.ServoAlarm(self.config.joints[name].id, s.alarm, name)

    # -- commands -------------------------------------------------------------------
    def torque(self, on: bool, joints: Iterable[str] | None = None, *,
               rearm: bool = True) -> None:
        token = self._torque_on_token(rearm) if on else 0
        with self._lock:
            self._check_connected()
            names = self._joints(joints)
            self._advance()
            if on:
                # a stop flagged meanwhile waits for this lock to switch torque off: do not
                # switch anything on, and leave its flag set
                self._check_token(token)
            for n in names:
                s = self._servos[n]
                if on and not s.torque:
                    s.goal = s.present  # switching on holds where the joint is, no jump
                s.torque = bool(on) and not (set(s.alarm) & p.ALARM_ERRORS)
            if on:
                try:
                    self._check_token(token, rearm=True)
                except EmergencyStopped:
                    for n in names:
                        self._servos[n].torque = False
                    raise

    def write_goals(self, goals_deg: Mapping[str, float],
                    speeds_dps: Mapping[str, float] | None = None) -> None:
        with self._lock:
            self._check_connected()
            self._check_armed()
            names = self._goal_joints(goals_deg)
            self._check_alarm(names)
            self._advance()
            for n in names:
                j = self.config.joints[n]
                s = self._servos[n]
                s.goal = j.clamp(float(goals_deg[n]))
                # as on the serial robot: no speed given means the joint's max speed, never
                # the servo's uncontrolled full speed
                dps = j.max_speed_dps if speeds_dps is None or n not in speeds_dps else min(
                    j.max_speed_dps, float(speeds_dps[n]))
                s.speed_dps = speed_units_to_dps(dps_to_speed_units(dps))
            self.writes += 1

    def read_present(self, joints: Iterable[str] | None = None, *,
                     deadline: float | None = None) -> dict[str, float]:
        with self._lock:
            self._check_connected()
            names = self._joints(joints)
            self._check_alarm(names)
            self._advance()
            out: dict[str, float] = {}
            for n in names:
                s = self._servos[n]
                self.reads += 1
                if s.failed_reads > 0:
                    s.failed_reads -= 1
                    continue
                out[n] = self._quantised(n, s.present)
            return out

    def emergency_stop(self) -> None:
        self._signal_estop()
        with self._lock:
            self._advance()
            for s in self._servos.values():
                s.torque = False

    def ping(self) -> dict[str, bool]:
        with self._lock:
            self._check_connected()
            return {n: s.failed_reads == 0 for n, s in self._servos.items()}

    def status(self, joints: Iterable[str] | None = None) -> dict[str, ServoState]:
        with self._lock:
            self._check_connected()
            self._advance()
            out = {}
            for n in self._joints(joints):
                s = self._servos[n]
                moving = s.torque and abs(s.goal - s.present) > 1e-9
                out[n] = ServoState(self._quantised(n, s.present),
                                    s.speed_dps if moving else 0.0, 0.0, 14.8, 35.0,
                                    moving, s.torque, s.alarm)
            return out

    # -- fault injection (tests, demos) ---------------------------------------------
    def inject_alarm(self, joint: str, errors: Iterable[str] = ("overload",)) -> None:
        """Make `joint`'s servo report `errors`; overload/overheating/voltage drop its torque."""
        with self._lock:
            s = self._servos[joint]
            s.alarm = tuple(errors)
            p.encode_errors(s.alarm)  # validates the names
            if set(s.alarm) & p.ALARM_ERRORS:
                self._advance()
                s.torque = False

    def inject_port_loss(self) -> None:
        """Every later call fails with `PortLost`, as after unplugging the adapter."""
        with self._lock:
            self._port_lost = True

    def fail_reads(self, joint: str, count: int) -> None:
        """The next `count` reads of `joint` get no answer (left out of `read_present`)."""
        with self._lock:
            self._servos[joint].failed_reads = int(count)

    def true_position(self, joint: str) -> float:
        """The model's exact (unquantised) joint angle now, for tests."""
        with self._lock:
            self._advance()
            return self._servos[joint].present
