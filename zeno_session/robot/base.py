"""The `Robot` interface both the simulated and the serial robot implement (SPEC §7).

Angles are SPEC §3 joint angles in degrees; each implementation maps them to servos through
the `RobotConfig`. A robot also tells the player its bus budget (how long one command frame
and one position read take) so the player can pace itself within what the baud rate carries.
"""

from __future__ import annotations

import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from zeno_session.errors import RobotError
from zeno_session.robot.config import RobotConfig


class Clock:
    """Wall-clock time for pacing (monotonic, immune to NTP steps)."""

    virtual = False

    def now(self) -> float:
        """Monotonic seconds."""
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        """Block (not spin) until monotonic time `t`."""
        dt = t - time.monotonic()
        if dt > 0:
            time.sleep(dt)


class VirtualClock(Clock):
    """Simulated time: `sleep_until` just jumps ahead, so a replay runs as fast as possible."""

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self._t = start
        self._lock = threading.Lock()

    def now(self) -> float:
        """The simulated time."""
        with self._lock:
            return self._t

    def sleep_until(self, t: float) -> None:
        """Jump to `t` at once (never backwards)."""
        with self._lock:
            self._t = max(self._t, t)

    def advance(self, dt: float) -> None:
        """Move simulated time on by `dt` seconds."""
        with self._lock:
            self._t += max(0.0, dt)


@dataclass(frozen=True)
class ServoState:
    """A snapshot of one joint's servo (joint degrees, deg/s, %, V, °C, error names)."""

    position_deg: float
    speed_dps: float
    load_pct: float
    voltage_v: float
    temperature_c: float
    moving: bool
    torque_on: bool | None
    errors: tuple[str, ...]


class EmergencyStopped(RobotError):
    """Commands are refused until torque is switched on again after an emergency stop."""


class Robot(ABC):
    """A Zeno robot: connect, command joint goals, read present positions, stop."""

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self._estop = threading.Event()
        # bumped by every emergency stop, so a torque-on in progress can tell one arrived
        self._estop_gen = 0
        self._gen_lock = threading.Lock()
        #: why the last emergency stop's torque-off could not be sent (None: it was sent)
        self.stop_error: str | None = None
        #: what `connect()` noticed that the operator should know (empty: nothing)
        self.warnings: list[str] = []

    # -- lifecycle ------------------------------------------------------------------
    @abstractmethod
    def connect(self) -> None:
        """Open the link and check every configured servo answers."""

    @abstractmethod
    def close(self) -> None:
        """Release the link (torque is left as it is)."""

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- commands -------------------------------------------------------------------
    @abstractmethod
    def torque(self, on: bool, joints: Iterable[str] | None = None, *,
               rearm: bool = True) -> None:
        """Switch torque on or off (all joints by default).

        Torque on with `rearm=True` (an operator's explicit choice) clears an emergency stop;
        with `rearm=False` (the player) an active stop raises `EmergencyStopped`. Either way a
        stop that arrives while torque is being switched on wins: `EmergencyStopped`.
        """

    @abstractmethod
    def write_goals(self, goals_deg: Mapping[str, float],
                    speeds_dps: Mapping[str, float] | None = None) -> None:
        """Send goal angles (clamped to the joint limits) and moving speeds in one frame.

        A joint without a speed in `speeds_dps` moves at its `max_speed_dps` (never at the
        servo's uncontrolled full speed); speeds are capped to it too.
        """

    @abstractmethod
    def read_present(self, joints: Iterable[str] | None = None, *,
                     deadline: float | None = None) -> dict[str, float]:
        """Present joint angles; a joint whose read failed is left out (never a fake value).

        `deadline` (monotonic seconds): a streaming read that must not overrun the frame;
        the robot then makes a single attempt per joint and gives up by that time.
        """

    @abstractmethod
    def emergency_stop(self) -> None:
        """Torque off on every servo, at once, callable from any thread at any moment."""

    @abstractmethod
    def ping(self) -> dict[str, bool]:
        """Which configured joints' servos answer."""

    @abstractmethod
    def status(self, joints: Iterable[str] | None = None) -> dict[str, ServoState]:
        """Full state snapshot per joint (position, speed, load, voltage, temperature, errors)."""

    # -- shared behaviour -----------------------------------------------------------
    @property
    def estopped(self) -> bool:
        """True after `emergency_stop()` until torque is switched on again."""
        return self._estop.is_set()

    def use_clock(self, clock: Clock) -> bool:
        """Adopt a (virtual) clock for fast replays; False if this robot runs in real time only."""
        return False

    @property
    def baud(self) -> int:
        """Bus baud rate the timing budget is computed for."""
        return self.config.bus.baud

    def bus_free_at(self) -> float:
        """Monotonic time at which the last frame will have left the wire (0 if unknown)."""
        return 0.0

    def read_time_s(self) -> float:
        """Expected time of one present-position READ round trip."""
        return self.config.bus.read_time_s()

    def read_timeout_s(self) -> float:
        """The longest one present-position READ may take before it counts as failed (the
        player starts a read only when this fits before the next frame: half duplex)."""
        return 2 * self.read_time_s()

    def _joints(self, joints: Iterable[str] | None) -> list[str]:
        names = list(self.config.joints) if joints is None else list(joints)
        unknown = [n for n in names if n not in self.config.joints]
        if unknown:
            raise KeyError(f"unknown joint(s) {', '.join(unknown)}")
        return names

    def _goal_joints(self, goals_deg: Mapping[str, float]) -> list[str]:
        """The joints of a goal frame, after refusing a goal that is not a finite number:
        clamping NaN to the limits gives the lower limit, so it would drive that joint
        there. ValueError before anything is sent."""
        names = self._joints(goals_deg)
        bad = [n for n in names if not math.isfinite(float(goals_deg[n]))]
        if bad:
            raise ValueError(f"goal angle of {', '.join(bad)} is not a finite number "
                             f"({', '.join(repr(float(goals_deg[n])) for n in bad)}); "
                             "no frame sent")
        return names

    def _signal_estop(self) -> None:
        """First step of every emergency stop: flag it before any bus traffic."""
        with self._gen_lock:
            self._estop_gen += 1
            self._estop.set()

    def _torque_on_token(self, rearm: bool) -> int:
        """Start switching torque on: the stop generation to hold, or EmergencyStopped."""
        if not rearm:
            self._check_armed()
        with self._gen_lock:
            return self._estop_gen

    def _check_token(self, token: int, *, rearm: bool = False) -> None:
        """EmergencyStopped if a stop arrived since `_torque_on_token` returned `token`;
        otherwise, with `rearm`, clear the stop flag in the same step."""
        with self._gen_lock:
            if self._estop_gen != token:
                raise EmergencyStopped("emergency stop arrived while switching torque on: "
                                       "torque is off")
            if rearm:
                self._estop.clear()

    def _check_armed(self) -> None:
        if self._estop.is_set():
            raise EmergencyStopped("emergency stop is active: torque is off; switch torque on "
                                   "to command the robot again")
