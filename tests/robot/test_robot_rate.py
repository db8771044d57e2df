"""One control rate (SPEC §7): tau changes a replay's duration, never its command rate.

The robot command is the DMP rolled out at the robot's `[bus] rate_hz` (50 Hz), whatever tau
or the demonstration's own rate (30 Hz here); the player streams it at that rate. Checked on
the command files' time steps and at the bus of the pty emulator, where frames are timed as
they arrive.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers.robot import emulated_serial_robot

from zeno_session.adapt import RolloutParams, safe_command
from zeno_session.dmp import DMP
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.plan import plan_playback
from zeno_session.robot.player import play_trajectory
from zeno_session.trajectory import AngleTrajectory, arm_columns

CFG = load_robot_config()
RIGHT = arm_columns("right")


def _slow_dmp(duration: float = 0.6, rate: float = 30.0) -> DMP:
    """A DMP of a small, slow right-arm motion demonstrated at `rate` Hz."""
    t = np.arange(round(duration * rate) + 1) / rate
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)  # 0 -> 1, smooth at both ends
    v = np.stack([10 + 8 * s, 5 + 4 * s, 0 * s, 20 + 6 * s], axis=1)
    return DMP.fit(AngleTrajectory(t, RIGHT, v))


@pytest.mark.parametrize("tau", [1.0, 2.61])
def test_the_rollout_for_the_robot_is_at_the_control_rate_whatever_tau(tau):
    model = _slow_dmp()
    command, params, _notes, refusals = safe_command(model, RolloutParams(tau=tau), CFG)
    assert refusals == [] and params.tau == tau
    assert np.allclose(np.diff(command.time_s), 1.0 / CFG.bus.rate_hz)  # 20 ms steps
    plan = plan_playback(command, CFG)
    assert plan.rate_hz == CFG.bus.rate_hz == 50.0 and not plan.warnings
    # tau scales the duration: about tau x the demonstration's 0.6 s (plus the DMP's settling)
    assert command.duration >= 0.6 * tau


def test_a_slower_configured_rate_is_the_rollout_rate_too():
    cfg = replace(CFG, bus=replace(CFG.bus, rate_hz=25.0))
    command, *_ = safe_command(_slow_dmp(), RolloutParams(tau=2.0), cfg)
    assert np.allclose(np.diff(command.time_s), 0.04)


def test_frames_reach_the_bus_at_50_hz_after_a_tau_change():
    """Measured at the emulator: the bus sees one goal frame every 20 ms at tau 1 and 2.61."""
    model = _slow_dmp(duration=0.4)
    rates: dict[float, float] = {}
    with emulated_serial_robot(CFG) as (robot, emu):
        for tau in (1.0, 2.61):
            command, *_ = safe_command(model, RolloutParams(tau=tau), CFG)
            emu.frames.clear()
            res = play_trajectory(robot, command, CFG, start_speed_dps=150.0)
            assert res.status == "completed", res.message
            arrived = np.array([f.arrived for f in emu.frames])[-res.timing.frames_sent:]
            assert res.timing.frames_sent == len(command)
            gaps = np.diff(arrived)
            rates[tau] = 1.0 / np.median(gaps)
            assert np.median(gaps) == pytest.approx(0.02, abs=0.002)
            assert np.percentile(gaps, 90) < 0.03  # (a loaded test machine may stall one)
    assert rates[1.0] == pytest.approx(50.0, rel=0.1)
    assert rates[2.61] == pytest.approx(50.0, rel=0.1)
