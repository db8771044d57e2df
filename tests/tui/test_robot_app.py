"""`zeno-session app --robot serial --port P --baud B`: the app on a serial robot (the pty
emulator), its loop in its own process, and the e-stop key switching torque off there."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from pathlib import Path
from typing import Any

import pytest
from helpers.paths import REPO
from helpers.robot import EmulatorProcess
from textual.worker import WorkerFailed

from zeno_session.cli.main import main
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.loop import RobotProcess
from zeno_session.tui.app import AppConfig, ZenoApp
from zeno_session.tui.replay import ReplayScreen

CFG = load_robot_config()


@pytest.mark.parametrize(("args", "needle"), [
    (["--baud", "300000"], "error: --baud: 300000 is not a rate"),
    (["--robot", "sim", "--port", "/dev/ttyUSB9"], "error: --port: only with --robot serial"),
    (["--port", "/dev/no-such-adapter"], "error: /dev/no-such-adapter: no such serial port"),
    (["--config", "/nonexistent.toml"], "error: /nonexistent.toml: ")], ids=lambda v: (
        " ".join(v) if isinstance(v, list) else "message"))
def test_the_app_subcommand_checks_its_options_before_the_screen_opens(capsys, args, needle):
    assert main(["app", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(needle) and err.count("\n") == 1, err


async def _settle(pilot: Any, app: ZenoApp) -> None:
    for _ in range(12):
        with contextlib.suppress(WorkerFailed):
            await app.workers.wait_for_complete()
        await pilot.pause()
        if not any(w.is_running for w in app.workers if w.name != "replay"):
            return


def test_a_serial_app_on_the_emulator_plays_and_its_estop_key_limps_the_servos(tmp_path):
    """The setup screen starts with the robot, the typed pty path and the baud; one trial's
    keys (F5 · a · F5 · p) play on the emulated bus from the loop process; x stops it."""
    if not (REPO / "assets" / "gestures" / "wave").is_dir():
        import pytest

        pytest.skip("the bundled wave gesture is not in this checkout")

    with EmulatorProcess(CFG) as emu:
        async def go() -> tuple[Any, float | None, Path]:
            app = ZenoApp(AppConfig(sessions_root=tmp_path / "sessions", robot="serial",
                                    port=emu.port, baud=1_000_000))
            async with app.run_test(size=(140, 45)) as pilot:
                await _settle(pilot, app)
                form = app.screen
                assert form.query_one("#robot").value == "serial"
                assert form.query_one("#port").value == emu.port
                assert form.query_one("#baud").value == 1_000_000
                for key in ("f5", "a", "f5"):
                    await pilot.press(key)
                    await _settle(pilot, app)
                assert isinstance(app.screen, ReplayScreen)
                assert isinstance(app.robot, RobotProcess) and app.robot.kind == "serial"
                await pilot.press("p")
                t0 = time.monotonic()
                while emu.state()[0] < 25 and time.monotonic() - t0 < 60:
                    await pilot.pause(0.05)
                assert app.robot_moving, (app.errors_shown,
                                          str(app.screen.query_one("#status").render()))
                await pilot.press("x")
                t_key = time.monotonic()
                limp = None
                while time.monotonic() - t_key < 2.0:
                    if not any(emu.state()[1]):
                        limp = time.monotonic() - t_key
                        break
                    await asyncio.sleep(0.002)
                await _settle(pilot, app)
                for _ in range(40):
                    if not app.robot_moving:
                        break
                    await pilot.pause(0.05)
                folder = app.session.folder
                robot = app.robot
                await pilot.press("ctrl+q")
            return robot, limp, folder

        robot, limp, folder = asyncio.run(go())
    assert limp is not None and limp < 1.0, limp  # the benchmark times it properly
    assert robot.estopped
    info = json.loads((folder / "session.json").read_text())
    # (session.json names the port without /dev/: the session folder holds no paths)
    assert info["robot"]["kind"] == "serial"
    assert info["robot"]["port"] == emu.port.removeprefix("/dev/")
    take = json.loads((folder / "trial_001/robot/take_01/take.json").read_text())
    assert take["status"] == "stopped" and "emergency stop" in take["playback_message"]
    assert (folder / "trial_001/robot/take_01/feedback.csv").is_file()


def test_the_terminal_drivers_input_thread_sends_the_estop_before_the_event_loop():
    """F9 always, x and ctrl+c while the robot moves: the e-stop byte goes to every robot loop
    from the driver's input thread, before the key is handed to the app."""
    from textual import events

    from zeno_session.tui.app import estop_driver

    class Base:
        def __init__(self) -> None:
            self.passed: list[Any] = []

        def process_message(self, message: Any) -> None:
            self.passed.append(message)

    class AppState:
        robot_moving = False

    state = AppState()
    driver = estop_driver(Base, state)()  # type: ignore[arg-type]
    with RobotProcess(CFG, "sim") as robot:
        driver.process_message(events.Key("x", "x"))  # idle: x is just a key
        assert not robot.estopped
        driver.process_message(events.Key("f9", None))
        assert robot.estopped and robot.estop_sent_at is not None
        robot.torque(True)
        state.robot_moving = True
        driver.process_message(events.Key("x", "x"))
        assert robot.estopped
    assert [m.key for m in driver.passed] == ["x", "f9", "x"]  # the app still gets every key


@pytest.mark.parametrize(("data", "moving", "stop"), [
    (b"x", True, True),
    (b"x", False, False),  # idle: x is just a key (it may be typed into a field)
    (b"\x1b[20~", False, True),  # F9 at any time
    (b"\x1b[20;2~", False, True),  # shift+F9
    (b"\x1bx", True, True),  # Esc then x in one read: the parser would say alt+x, 0.1 s later
    (b"ab\x03", True, True),  # ctrl+c (raw mode) while moving
    (b"\x1b[<0;12;5M", True, False),  # a mouse report
    (b"\x1b[21~", True, False),  # F10
])
def test_estop_keys_are_found_in_the_terminals_raw_bytes(data, moving, stop):
    from zeno_session.tui.estop_keys import estop_in_bytes

    assert estop_in_bytes(data, moving) is stop


def test_the_linux_drivers_input_thread_stops_on_the_raw_bytes_before_its_parser():
    """Textual's own Linux driver, its input thread reading a pipe: Esc + x in one chunk
    (which its parser holds back and then calls alt+x) e-stops the loop while the robot
    moves; every byte still reaches the parser."""
    import os
    import sys
    import threading
    import time

    from textual.drivers.linux_driver import LinuxDriver

    from zeno_session.tui.app import estop_driver

    class AppState:
        robot_moving = True

    module = sys.modules[LinuxDriver.run_input_thread.__module__]
    r, w = os.pipe()
    async def make() -> Any:  # a driver is made inside a running event loop
        return estop_driver(LinuxDriver, AppState())(app=object())  # type: ignore[arg-type]

    driver = asyncio.run(make())
    driver.fileno = r
    parsed: list[str] = []
    driver.process_message = lambda m: parsed.append(getattr(m, "key", ""))  # type: ignore
    with RobotProcess(CFG, "sim") as robot:
        thread = threading.Thread(target=driver.run_input_thread, daemon=True)
        try:
            thread.start()
            time.sleep(0.2)
            assert not robot.estopped
            os.write(w, b"\x1bx")
            deadline = time.monotonic() + 10.0
            while not robot.estopped and time.monotonic() < deadline:
                time.sleep(0.005)
            assert robot.estopped and not parsed  # stopped before the parser said anything
            deadline = time.monotonic() + 10.0
            while not parsed and time.monotonic() < deadline:
                time.sleep(0.01)
            assert parsed == ["alt+x"]  # the key still goes on to the app
        finally:
            driver.exit_event.set()
            thread.join(5)
            module.os = os
            os.close(r)
            os.close(w)
