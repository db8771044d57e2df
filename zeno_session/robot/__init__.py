"""The robot side (SPEC §7): config, Dynamixel Protocol 1.0 bus, simulated and serial robots,
the safe trajectory player, and `open_robot` (the one robot factory).

Importing this package is cheap: pyserial is only imported when a serial port is opened.
"""

from __future__ import annotations

from zeno_session.robot.base import Clock, EmergencyStopped, Robot, ServoState, VirtualClock
from zeno_session.robot.config import (
    BusConfig,
    JointConfig,
    RobotConfig,
    load_robot_config,
    parse_robot_config,
)
from zeno_session.robot.factory import RobotSpec, open_robot
from zeno_session.robot.limits import check_trajectory, peak_speed_ratio, trajectory_problems
from zeno_session.robot.plan import PlaybackPlan, plan_playback
from zeno_session.robot.player import PlaybackResult, play_trajectory
from zeno_session.robot.protocol import BusError, BusTimeout, CorruptPacket, PortLost, ServoAlarm
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.robot.sim import SimulatedRobot
from zeno_session.robot.stream import TimingStats

__all__ = [
    "BusConfig", "BusError", "BusTimeout", "Clock", "CorruptPacket", "EmergencyStopped",
    "JointConfig", "PlaybackPlan", "PlaybackResult", "PortLost", "Robot", "RobotConfig",
    "RobotSpec", "SerialRobot", "ServoAlarm", "ServoState", "SimulatedRobot", "TimingStats",
    "VirtualClock", "check_trajectory", "load_robot_config", "open_robot", "parse_robot_config",
    "peak_speed_ratio", "plan_playback", "play_trajectory", "trajectory_problems",
]
