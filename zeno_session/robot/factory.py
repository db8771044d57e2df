"""The one place a robot is built (as pypot's `from_config`): `RobotSpec` → a robot.

A `RobotSpec` says which robot (simulated, or serial on a port at a baud) and which config
file; `open_robot` builds it: by default a `RobotProcess` (the control loop in its own
process, what every CLI command, the session engine and the app play on), or with
`in_process=True` the plain `SimulatedRobot` / `SerialRobot` (what that loop process runs).
Nothing is connected yet: the caller calls `connect()`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from zeno_session.errors import InputError

if TYPE_CHECKING:
    from zeno_session.robot.base import Robot
    from zeno_session.robot.config import RobotConfig
    from zeno_session.robot.loop import RobotProcess

ROBOT_KINDS = ("sim", "serial")


@dataclass(frozen=True)
class RobotSpec:
    """Which robot to open: `kind` sim or serial, its `port` and `baud` (None: the config's
    [bus] values) and its `config` file (None: $ZENO_ASSETS/zeno.toml or assets/zeno.toml)."""

    kind: str = "sim"
    port: str | None = None
    baud: int | None = None
    config: Path | None = None

    def __post_init__(self) -> None:
        if self.kind not in ROBOT_KINDS:
            raise InputError("robot", f"unknown robot kind {self.kind!r} (sim or serial)")

    def load_config(self) -> RobotConfig:
        """The robot config this spec names, loaded and validated (InputError if bad)."""
        from zeno_session.robot.config import load_robot_config

        return load_robot_config(self.config)


def open_robot(spec: RobotSpec, config: RobotConfig | None = None, *,
               in_process: bool = False) -> RobotProcess | Robot:
    """The robot `spec` names, not yet connected; `config` overrides the spec's file (a
    session's own copy). A serial robot's port and baud default to the config's [bus]."""
    config = config if config is not None else spec.load_config()
    port = spec.port or config.bus.port
    baud = int(spec.baud or config.bus.baud)
    if not in_process:
        from zeno_session.robot.loop import RobotProcess

        return RobotProcess(config, spec.kind, port if spec.kind == "serial" else None, baud)
    if spec.kind == "serial":
        from zeno_session.robot.serial_robot import SerialRobot

        return SerialRobot(config, port, baud)
    from zeno_session.robot.sim import SimulatedRobot

    return SimulatedRobot(config)
