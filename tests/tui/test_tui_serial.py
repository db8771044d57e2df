"""The operator app on the serial path (issue 18): the real app, the real session engine
and a SerialRobot talking Protocol 1.0 to the pty servo emulator (tests/helpers/servo_emulator.py)
instead of the simulated robot. The e-stop while the robot streams in real time must reach
the wire as a torque-off that every servo obeys, and the take must say so."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import Any

from helpers.robot import centred_emulator
from helpers.tui import SIZE, make_app, press, settle

from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.tui.replay import ReplayScreen


def test_estop_while_a_serial_robot_streams_switches_every_servo_off(tmp_path: Path,
                                                                      assets: Path) -> None:
    emulators: list[Any] = []

    def serial_robot(session: Any) -> SerialRobot:
        emu = centred_emulator(session.robot_config).__enter__()
        emulators.append(emu)
        # the emulator answers from a thread of this test process, which late in a full run
        # holds a large heap (a garbage collection can delay a reply by tens of ms): a
        # generous read timeout, since what this test checks is the e-stop, not the timeouts
        return SerialRobot(session.robot_config, emu.port, 1_000_000, timeout_s=0.5)

    async def go() -> tuple[Path, bool, int]:
        app = make_app(tmp_path, assets, realtime=True, robot_factory=serial_robot)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5", "a")
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ReplayScreen), app.errors_shown
            assert isinstance(app.robot, SerialRobot)
            await pilot.press("p")
            deadline = time.monotonic() + 60.0  # the approach to the start pose, then frames
            while len(emulators[0].frames) <= 5 and time.monotonic() < deadline:
                await pilot.pause(0.2)
            assert app.robot_moving and app.job_running("replay")
            frames_before = len(emulators[0].frames)
            assert frames_before > 5  # goal frames are streaming on the wire
            await pilot.press("x")
            await settle(pilot, app)
            assert not app.robot_moving
            # the broadcast torque-off reaches every servo (the emulator, on a thread of this
            # loaded process, may take a while to handle it: waited for, generously)
            deadline = time.monotonic() + 10.0
            while (any(s.torque_on for s in emulators[0].servos.values())
                   and time.monotonic() < deadline):
                await pilot.pause(0.05)
            torque = [s.torque_on for s in emulators[0].servos.values()]
            assert not any(torque), torque
            return app.session.folder, app.robot.estopped, frames_before

    try:
        folder, estopped, _frames = asyncio.run(go())
    finally:
        for emu in emulators:
            emu.__exit__(None, None, None)
    assert estopped
    take = json.loads((folder / "trial_001/robot/take_01/take.json").read_text())
    assert take["status"] == "stopped" and "emergency stop" in take["playback_message"]
    # the stream ended at the stop, not after the gesture (frames, not a loaded host's seconds)
    timing = json.loads((folder / "trial_001/robot/take_01/playback.json").read_text())["timing"]
    assert timing["frames_sent"] < timing["frames_planned"] / 2, timing
    feedback = (folder / "trial_001/robot/take_01/feedback.csv").read_text().splitlines()
    assert len(feedback) > 5  # present positions read back over the wire, up to the stop
