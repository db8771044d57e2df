"""The operator app driven headless with Textual's Pilot: keys in, session folder out.

Every test runs the real app over the real session engine on the simulated robot (virtual
clock unless the test needs real time), with its own sessions root. Where timing matters
(cancel of a video extraction) the slow service is a fake that sleeps until cancelled, since
Pilot waits for the CPU to go idle after each key (see notes/textual.md).
"""

from __future__ import annotations

import asyncio
import csv
import json
import shutil
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from helpers.paths import REPO
from helpers.tui import (
    BUNDLED,
    SIZE,
    has_bundled_recordings,
    make_app,
    press,
    reopen_first,
    settle,
    status_text,
)

from zeno_session.tui.app import ZenoApp
from zeno_session.tui.demo import DemoScreen
from zeno_session.tui.dialogs import ErrorScreen, HelpScreen
from zeno_session.tui.dmp_screen import DmpScreen
from zeno_session.tui.history import HistoryScreen
from zeno_session.tui.imitation import ImitationScreen
from zeno_session.tui.replay import ReplayScreen
from zeno_session.tui.score_screen import ScoreScreen
from zeno_session.tui.setup import SetupScreen


async def run_trial(pilot: Any, app: ZenoApp) -> None:
    """Setup → trainer → DMP → robot → subject → score, with the keys an operator presses."""
    await settle(pilot, app)
    assert isinstance(app.screen, SetupScreen)
    await press(pilot, app, "f5")
    assert isinstance(app.screen, DemoScreen), app.errors_shown
    assert app.trial.used_take("trainer") is not None
    await press(pilot, app, "a")
    assert isinstance(app.screen, DmpScreen), app.errors_shown
    await settle(pilot, app)
    # the screen opens on a runnable rollout: a planned pace too fast for the servos is
    # slowed just enough, and the status says so
    status = status_text(app)
    assert "within the robot limits" in status, status
    if float(app.screen.query_one("#tau").value) != pytest.approx(app.trial.planned_params.tau,
                                                                  rel=1e-5):
        assert status.startswith("tau raised from"), status
    await press(pilot, app, "f5")
    assert isinstance(app.screen, ReplayScreen), status_text(app)
    await press(pilot, app, "p")
    assert app.trial.robot_played(), status_text(app)
    await press(pilot, app, "n")
    assert isinstance(app.screen, ImitationScreen)
    await press(pilot, app, "f5")
    assert isinstance(app.screen, ScoreScreen), (status_text(app), app.errors_shown)


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One whole trial driven by keyboard (built once; tests that go on use a copy)."""
    tmp = tmp_path_factory.mktemp("finished")
    if has_bundled_recordings():
        assets_dir = BUNDLED
    else:
        shared = REPO.parent / "shared" / "data"
        if not (shared / "README.md").is_file():
            pytest.skip(f"no bundled recordings and no {shared}")
        assets_dir = tmp / "assets"
        (assets_dir / "recordings").mkdir(parents=True)
        shutil.copy(BUNDLED / "zeno.toml", assets_dir / "zeno.toml")
        for name, dst in (("a01_s01_e01", "wave_trainer_s01.txt"),
                          ("a01_s02_e01", "wave_subject_s02.txt")):
            shutil.copy(shared / "msr-action3d" / f"{name}_skeleton3D.txt",
                        assets_dir / "recordings" / dst)

    async def go() -> dict[str, Any]:
        app = make_app(tmp, assets_dir)
        async with app.run_test(size=SIZE) as pilot:
            await run_trial(pilot, app)
            summary = str(app.screen.query_one("#score-summary").render())
            rows = app.screen.query_one("#score-table").row_count
            await press(pilot, app, "a")  # accept the proposal
            proposal = str(app.screen.query_one("#proposal").render())
            await press(pilot, app, "o")  # export
            return {"folder": app.session.folder, "summary": summary, "rows": rows,
                    "proposal": proposal, "errors": list(app.errors_shown),
                    "assets": assets_dir}

    return asyncio.run(go())


def reopened(finished: dict[str, Any], tmp_path: Path) -> Path:
    """A copy of the finished session under this test's own sessions root."""
    dst = tmp_path / "sessions" / finished["folder"].name
    shutil.copytree(finished["folder"], dst)
    return dst


def test_a_whole_trial_by_keyboard_fills_the_session_folder(finished: dict[str, Any]) -> None:
    folder, summary, proposal = finished["folder"], finished["summary"], finished["proposal"]
    assert finished["errors"] == []
    assert finished["rows"] == 4  # one table row per joint of the arm
    info = json.loads((folder / "session.json").read_text())
    assert info["subject_code"] == "DEMO01" and info["robot"]["kind"] == "sim"
    trial = folder / "trial_001"
    for rel in ("trainer/take_01/take.json", "dmp/take_01/model.json",
                "robot/take_01/command.csv", "robot/take_01/feedback.csv",
                "robot/take_01/playback.json", "subject/take_01/angles.csv",
                "score/take_01/score.json"):
        assert (trial / rel).is_file(), rel
    # the width field was left alone: no refit, the robot played the one DMP take
    assert not (trial / "dmp/take_02").exists()
    played = json.loads((trial / "robot/take_01/take.json").read_text())
    assert played["status"] == "played"
    # the rollout the DMP screen chose is what the robot was sent
    assert played["params"]["tau"] >= 1.0
    score = json.loads((trial / "score/take_01/score.json").read_text())["score"]
    assert f"{score['weighted']:.2f}" in summary  # the screen shows the stored score
    rows = list(csv.DictReader((folder / "scores.csv").open()))
    assert len(rows) == 1
    decisions = sorted((trial / "decisions").glob("decision_*.json"))
    assert [json.loads(p.read_text())["decision"] for p in decisions] == ["accept"]
    assert "decision: accept" in proposal
    actions = [json.loads(line)["action"] for line in (folder / "events.jsonl").open()]
    for a in ("session_created", "trial_created",
              "trainer_accepted", "replay_finished", "subject_captured", "scored", "proposal",
              "decision", "exported"):
        assert a in actions, a
    assert (folder / "session.xlsx").is_file()


def test_retake_of_the_subject_adds_a_take_and_keeps_the_first(tmp_path: Path,
                                                                finished: dict[str, Any]) -> None:
    reopened(finished, tmp_path)

    async def go() -> Path:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "s")
            assert isinstance(app.screen, ImitationScreen)
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ScoreScreen)
            assert app.trial.used_take("subject").number == 2
            assert app.trial.used_take("score").manifest["subject_take"] == 2
            # a next trial reuses the trainer + DMP and opens on the DMP screen
            await press(pilot, app, "n")
            assert isinstance(app.screen, DmpScreen)
            assert app.trial.number == 2 and app.trial.used_take("dmp") is not None
            return app.session.folder

    folder = asyncio.run(go())
    t1 = folder / "trial_001"
    assert (t1 / "subject/take_01/angles.csv").is_file()
    assert (t1 / "subject/take_02/angles.csv").is_file()
    assert json.loads((t1 / "trial.json").read_text())["used"]["subject"] == 2
    assert len(list(csv.DictReader((folder / "scores.csv").open()))) == 2
    assert (folder / "trial_002/trainer/take_01/take.json").is_file()
    reopened_events = [json.loads(line)["action"] for line in (folder / "events.jsonl").open()]
    assert "session_reopened" in reopened_events


def test_estop_during_replay_works_from_another_screen(tmp_path: Path, assets: Path) -> None:
    """Real-time replay; the operator opens the history and presses x: the robot stops."""
    async def go() -> tuple[Path, bool]:
        app = make_app(tmp_path, assets, realtime=True)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5", "a")
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ReplayScreen), status_text(app)
            await pilot.press("p")
            await pilot.pause(0.4)
            assert app.robot_moving and app.job_running("replay")
            await pilot.press("f2")
            await pilot.pause()
            assert isinstance(app.screen, HistoryScreen)
            await pilot.press("x")
            await settle(pilot, app)
            estopped = app.robot.estopped
            assert not app.robot_moving
            await press(pilot, app, "escape")
            assert isinstance(app.screen, ReplayScreen)
            # after an e-stop, p must be pressed twice before torque goes on again
            await press(pilot, app, "p")
            assert "E-stop is active" in status_text(app) and not app.robot_moving
            await pilot.press("p")
            await pilot.pause(0.4)
            assert app.robot_moving and not app.robot.estopped
            # x in a text field (the command palette's search) still stops a moving robot,
            # and the palette closes so the next keys reach the replay screen
            await pilot.press("ctrl+p")
            await pilot.pause()
            from textual.command import CommandPalette

            assert isinstance(app.screen, CommandPalette), app.errors_shown
            await pilot.press("x")
            await settle(pilot, app)
            assert app.robot.estopped and not app.robot_moving
            assert isinstance(app.screen, ReplayScreen)
            await press(pilot, app, "p")  # re-arm: twice
            await pilot.press("p")
            await pilot.pause(0.4)
            assert app.robot_moving and not app.robot.estopped
            await pilot.press("s")  # the soft stop: torque stays on
            await settle(pilot, app)
            assert not app.robot_moving and not app.robot.estopped
            return app.session.folder, estopped

    folder, estopped = asyncio.run(go())
    assert estopped
    take = json.loads((folder / "trial_001/robot/take_01/take.json").read_text())
    assert take["status"] == "stopped"
    assert "emergency stop" in take["playback_message"]
    # the replay ended at the stop, not after the gesture (the time a loaded host takes to
    # wind it up, write the take and redraw is no measure of that: the frames are)
    timing = json.loads((folder / "trial_001/robot/take_01/playback.json").read_text())["timing"]
    assert timing["frames_sent"] < timing["frames_planned"] / 2, timing
    take = json.loads((folder / "trial_001/robot/take_02/take.json").read_text())
    assert take["status"] == "stopped" and "emergency stop" in take["playback_message"]
    screens = [json.loads(line).get("screen") for line in (folder / "events.jsonl").open()
               if json.loads(line)["action"] == "emergency_stop"]
    assert screens == ["HistoryScreen", "CommandPalette"]
    again = json.loads((folder / "trial_001/robot/take_03/take.json").read_text())
    assert again["status"] == "stopped" and "on request" in again["playback_message"]


def test_the_robot_outcome_does_not_repeat_the_status_word() -> None:
    from zeno_session.session.records import RobotTake
    from zeno_session.tui.replay import outcome

    def take(**fields: Any) -> RobotTake:
        return RobotTake(number=1, folder=Path("take_01"), **fields)

    assert outcome(take(status="played", playback_message="played 246 frames at 11.5 Hz")
                   ) == "[b]played[/] 246 frames at 11.5 Hz"
    assert outcome(take(status="stopped", playback_message="emergency stop: torque off")
                   ) == "[b]stopped[/] emergency stop: torque off"
    assert outcome(take(status="planned")) == "[b]planned[/]"
    assert outcome(take()) == "[b]planned[/]"  # a manifest without a status


def test_a_camera_recording_ends_on_f8_and_is_kept(tmp_path: Path, finished: dict[str, Any],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A fake camera streams until the app's 'finish recording' (F8); the take is saved."""
    import zeno_session.capture.video as video
    from zeno_session.capture import load_skeleton

    recording = load_skeleton(next((finished["assets"] / "recordings" / "msr-action3d").glob(
        "*.txt")))
    seen: dict[str, Any] = {}

    def camera(source: Any, *, progress: Any = None, cancel: Any = None, stop: Any = None,
               **_: Any) -> Any:
        seen["source"] = source
        give_up = time.monotonic() + 20  # never outlive a failing test
        i = 0
        while not stop.is_set() and not cancel.is_set() and time.monotonic() < give_up:
            i += 1
            if progress:
                progress(i, None)
            time.sleep(0.02)
        seen["stopped"] = stop.is_set()
        return recording

    monkeypatch.setattr(video, "extract_skeleton", camera)
    folder = reopened(finished, tmp_path)

    async def go() -> None:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f4", "s")  # reopen at the score, retake the subject
            assert isinstance(app.screen, ImitationScreen)
            app.screen.query_one("#source").value = "camera:0"
            await pilot.press("f5")
            await pilot.pause(0.3)
            assert app.job_running("subject")
            assert "F8 finishes the recording" in status_text(app)
            assert "recording … frame" in status_text(app)
            await pilot.press("f8")
            await settle(pilot, app)
            assert not app.job_running("subject")
            assert app.errors_shown == []

    asyncio.run(go())
    assert seen == {"source": 0, "stopped": True}
    takes = sorted(p.name for p in (folder / "trial_001" / "subject").iterdir()
                   if (p / "take.json").is_file())
    assert takes == ["take_01", "take_02"]
    manifest = json.loads((folder / "trial_001" / "subject" / "take_02" / "take.json").read_text())
    assert manifest["kind"] == "camera" and manifest["source"] == "camera:0"


def test_quit_while_the_robot_moves_stops_it_first(tmp_path: Path,
                                                    finished: dict[str, Any]) -> None:
    folder = reopened(finished, tmp_path)

    async def go() -> Any:
        app = make_app(tmp_path, finished["assets"], realtime=True)
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "p")
            await pilot.press("p")
            await pilot.pause(0.3)
            assert app.robot_moving
            robot = app.robot
            await pilot.press("ctrl+q")
            await pilot.pause()
        return robot

    t0 = time.monotonic()
    robot = asyncio.run(go())
    assert time.monotonic() - t0 < 15
    assert robot.estopped
    take = json.loads((folder / "trial_001/robot/take_02/take.json").read_text())
    assert take["status"] == "stopped"


def test_a_damaged_file_shows_an_error_and_keeps_the_session(tmp_path: Path,
                                                              assets: Path) -> None:
    bad = tmp_path / "damaged.csv"
    bad.write_bytes(b"time_s,right_alpha\n0.0,\x00\x01garbage\n")

    async def go() -> None:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            good = app.trainer_source
            app.screen.query_one("#source-kind").value = "file"
            await pilot.pause()
            app.screen.query_one("#source").value = str(bad)
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ErrorScreen)
            assert "damaged.csv" in app.errors_shown[-1]
            await press(pilot, app, "enter")
            assert isinstance(app.screen, DemoScreen)
            assert "failed" in status_text(app) and "F3" in status_text(app)
            # the file picker: typing while the tree has focus goes to the path field
            from zeno_session.tui.dialogs import FilePicker

            await pilot.press("f3")
            await pilot.pause()
            assert isinstance(app.screen, FilePicker)
            await pilot.press("/", "t")
            assert app.screen.query_one("#picker-path").value == "/t"
            await pilot.press("escape")
            await pilot.pause()
            assert isinstance(app.screen, DemoScreen)
            assert app.trial.used_take("trainer") is None
            folder = app.session.folder
            assert (folder / "session.json").is_file()
            # the operator fixes the source and retakes: the session goes on
            app.trainer_source = good
            await press(pilot, app, "r")
            assert app.trial.used_take("trainer") is not None
            assert not list((folder / "trial_001/trainer").glob("take_*/angles.csv"))[1:]

    asyncio.run(go())


def test_cancel_of_a_running_video_extraction(tmp_path: Path, finished: dict[str, Any],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """A fake MediaPipe extraction reports frames and then waits for cancel, as a slow video."""
    import zeno_session.capture.video as video

    started = threading.Event()
    seen_cancel: list[float] = []

    def slow_extract(source: Any, *, progress: Any = None, cancel: Any = None,
                     **_: Any) -> Any:
        for i in range(5):
            if progress:
                progress(i + 1, 1000)
            time.sleep(0.06)  # the app forwards at most one progress message per 50 ms
        started.set()
        give_up = time.monotonic() + 20  # never outlive a failing test
        while not cancel.is_set() and time.monotonic() < give_up:
            time.sleep(0.01)
        seen_cancel.append(time.monotonic())
        raise video.Cancelled("cancelled")

    monkeypatch.setattr(video, "extract_skeleton", slow_extract)
    clip = tmp_path / "subject.mp4"
    clip.write_bytes(b"\x00\x00\x00\x18ftypmp42\x00\x00\x00\x00mp42isom" + b"\x00" * 2048)

    folder = reopened(finished, tmp_path)

    async def go() -> float:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "s")
            screen = app.screen
            assert isinstance(screen, ImitationScreen)
            screen.query_one("#source").value = str(clip)
            await pilot.press("f5")
            assert started.wait(5)
            await pilot.pause(0.2)
            assert app.job_running("subject")
            assert "frame 5 of 1000" in status_text(app)
            t0 = time.monotonic()
            await pilot.press("escape")
            await settle(pilot, app)
            assert not app.job_running("subject")
            assert "cancelled" in status_text(app)
            assert app.errors_shown == []
            assert isinstance(app.screen, ImitationScreen)
            # F6 goes back to the score of the take in use (take 1, kept)
            await press(pilot, app, "f6")
            assert isinstance(app.screen, ScoreScreen)
            assert app.trial.used_take("subject").number == 1
            return t0

    t0 = asyncio.run(go())
    assert seen_cancel and seen_cancel[0] - t0 < 1.0
    subject = folder / "trial_001/subject"
    assert [p.name for p in subject.iterdir() if (p / "take.json").is_file()] == ["take_01"]


def test_f1_help_and_the_palette_on_every_screen(tmp_path: Path,
                                                 finished: dict[str, Any]) -> None:
    reopened(finished, tmp_path)

    async def go() -> dict[str, str]:
        app = make_app(tmp_path, finished["assets"])
        seen: dict[str, str] = {}
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)

            async def check() -> None:
                screen = app.screen
                listed = [c.title for c in app.get_system_commands(screen)]
                assert len(listed) == len(set(listed)), (type(screen).__name__, listed)
                titles = set(listed)
                banner = str(screen.query_one("#banner").render())
                step = getattr(screen, "STEP", "")
                assert not step or f"{step}" in banner, banner
                assert "E-STOP" in str(screen.query_one("#estop-hint").render())
                own = {b.description for b in screen.BINDINGS if hasattr(b, "description")}
                assert own <= titles, (type(screen).__name__, own - titles)
                assert {"Help", "E-STOP"} <= titles
                await pilot.press("f1")
                await pilot.pause()
                assert isinstance(app.screen, HelpScreen)
                seen[type(screen).__name__] = app.screen._title
                assert "escape" in app.screen._keys or "f1" in app.screen._keys
                # the step's and the app's keys come first, a widget's cursor keys after
                rows = [r.split("|")[2].strip() for r in app.screen._keys.splitlines()
                        if r.startswith("| `")]
                app_keys = {"Help", "E-STOP", "History", "Quit"}
                assert rows[0] in own | app_keys, (type(screen).__name__, rows)
                await pilot.press("escape")
                await pilot.pause()
                assert app.screen is screen

            await check()  # setup
            await press(pilot, app, "f4")
            await check()  # score
            await press(pilot, app, "f2")
            await check()  # history
            await press(pilot, app, "escape", "p")
            await check()  # replay
            await press(pilot, app, "n")
            await check()  # subject
            await press(pilot, app, "f4", "b")
            await check()  # DMP
            await press(pilot, app, "f4")
            await check()  # trainer
            # a palette entry runs its action: "History" opens the history
            cmd = next(c for c in app.get_system_commands(app.screen) if c.title == "History")
            cmd.callback()
            await settle(pilot, app)
            assert isinstance(app.screen, HistoryScreen)
        return seen

    seen = asyncio.run(go())
    assert set(seen) == {"SetupScreen", "DemoScreen", "DmpScreen", "ReplayScreen",
                         "ImitationScreen", "ScoreScreen", "HistoryScreen"}
    assert all(seen.values())


def test_reopen_an_earlier_session_from_the_list(tmp_path: Path, assets: Path) -> None:
    async def first() -> Path:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5", "a")
            return app.session.folder

    folder = asyncio.run(first())

    async def second() -> None:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            table = app.screen.query_one("#sessions")
            assert table.row_count == 1
            await press(pilot, app, "f4")
            assert app.session.folder == folder
            # trial 1 stopped after the DMP: the app goes on at the robot replay
            assert isinstance(app.screen, ReplayScreen)

    asyncio.run(second())


def test_setup_refuses_a_real_name_as_subject_code(tmp_path: Path, assets: Path) -> None:
    async def go() -> None:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            field = app.screen.query_one("#subject")
            field.value = ""
            field.focus()
            await pilot.press(*"Anna")
            await press(pilot, app, "f5")
            assert isinstance(app.screen, SetupScreen)
            assert "no digit" in str(app.screen.query_one("#setup-status").render())
            assert app.session is None
            # typing x in the field types an x, it does not trigger the e-stop binding
            await pilot.press("x")
            assert field.value == "Annax"
    asyncio.run(go())
    assert not (tmp_path / "sessions").exists() or not any((tmp_path / "sessions").iterdir())


def test_setup_load_follows_the_engine_rule(tmp_path: Path, assets: Path) -> None:
    """The custom load is checked by the engine's validate_weight_lb (0 up to 10000 lb), not by
    a second rule of the app's (it used to refuse anything above 100 lb)."""
    from zeno_session.tui.demo import DemoScreen

    async def go() -> float:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            app.screen.query_one("#load").value = "custom"
            await pilot.pause()
            app.screen.query_one("#load-custom").value = "-1"
            await press(pilot, app, "f5")
            assert isinstance(app.screen, SetupScreen)
            assert "between 0 and 10000 lb" in str(app.screen.query_one("#setup-status").render())
            assert app.session is None
            app.screen.query_one("#load-custom").value = "150"
            await press(pilot, app, "f5")
            assert isinstance(app.screen, DemoScreen), app.errors_shown
            return app.trial.weight_lb
    assert asyncio.run(go()) == 150.0


def test_a_servo_alarm_mid_replay_is_a_clear_message_and_the_logs_are_kept(
        tmp_path: Path, finished: dict[str, Any]) -> None:
    """The injected robot factory gives a simulated robot whose servo alarms mid-stream."""
    from zeno_session.robot import SimulatedRobot

    class AlarmingRobot(SimulatedRobot):
        frames = 0

        def write_goals(self, goals_deg: Any, speeds_dps: Any = None) -> None:
            super().write_goals(goals_deg, speeds_dps)
            AlarmingRobot.frames += 1
            if AlarmingRobot.frames == 40:
                self.inject_alarm("right_alpha", ("overheating",))

    reopened(finished, tmp_path)

    async def go() -> tuple[Path, list[str]]:
        app = make_app(tmp_path, finished["assets"],
                       robot_factory=lambda session: AlarmingRobot(session.robot_config))
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "p")
            assert isinstance(app.screen, ReplayScreen)
            await press(pilot, app, "p")
            assert isinstance(app.screen, ErrorScreen), app.errors_shown
            await press(pilot, app, "enter")
            assert isinstance(app.screen, ReplayScreen)
            assert "fault" in status_text(app)
            assert "retakes the robot step" in status_text(app)
            assert not app.robot_moving
            # a faulted take is not a way on to the subject, and is never scored
            await press(pilot, app, "n")
            assert isinstance(app.screen, ReplayScreen)
            assert "cannot be scored" in status_text(app)
            app.goto("score")
            await settle(pilot, app)
            assert isinstance(app.screen, ScoreScreen)
            assert "ended with a fault" in status_text(app) and "overheating" in \
                status_text(app)
            assert len(app.trial.takes("score")) == 1  # nothing scored from the fault
            # the offered retake: p (to the robot), the servo cleared, p, p (re-arm) plays
            await press(pilot, app, "p")
            assert isinstance(app.screen, ReplayScreen)
            app.robot._servos["right_alpha"].alarm = ()  # the operator fixed the servo
            app.robot.inject_alarm("torso", ("overload",))  # not in the gesture: a warning
            await press(pilot, app, "p", "p")
            assert app.trial.used_take("robot").number == 3, status_text(app)
            for _ in range(2):
                # on a loaded machine the in-process stream can starve past its 250 ms
                # watchdog (the app and the loop share one interpreter until issue 10's loop
                # process): that is a fault too, so the operator's answer is another retake
                fault = app.trial.robot_fault()
                if fault is None or not fault["message"].startswith("watchdog"):
                    break
                await press(pilot, app, "enter", "p", "p")
            assert app.trial.robot_fault() is None and app.trial.robot_played()
            assert "warning: torso: servo id 9 reports overload" in status_text(app)
            return app.session.folder, list(app.errors_shown)

    folder, errors = asyncio.run(go())
    assert len(errors) == 1 and "overheating" in errors[0]
    take = json.loads((folder / "trial_001/robot/take_02/take.json").read_text())
    assert take["status"] == "fault" and "overheating" in take["fault"]["message"]
    lines = (folder / "trial_001/robot/take_02/feedback.csv").read_text().splitlines()
    assert 2 < len(lines) < 60  # the frames up to the alarm, not the whole gesture


def test_a_damaged_score_file_on_reopen_is_shown_and_the_app_goes_on(
        tmp_path: Path, finished: dict[str, Any]) -> None:
    folder = reopened(finished, tmp_path)
    (folder / "trial_001/score/take_01/score.json").write_text("{ not json", encoding="utf-8")

    async def go() -> list[str]:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f4")
            assert isinstance(app.screen, ErrorScreen)
            await press(pilot, app, "enter")
            assert isinstance(app.screen, ScoreScreen)
            assert "cannot be read" in status_text(app) and "s" in status_text(app)
            # the rest of the session is intact: the operator can retake the subject
            await press(pilot, app, "s")
            assert isinstance(app.screen, ImitationScreen)
            return list(app.errors_shown)

    errors = asyncio.run(go())
    assert len(errors) == 1 and "score.json" in errors[0] and "unreadable JSON" in errors[0]


def test_dmp_edits_replot_live_and_save_nothing_until_f5(tmp_path: Path,
                                                         finished: dict[str, Any]) -> None:
    """tau stretches the learned curve exactly (SPEC §4), a goal edit moves its end, a limit
    break cannot be sent, and only F5 with a new width makes a new DMP take."""
    from zeno_session.tui.plot import LinePlot

    folder = reopened(finished, tmp_path)
    trial_dir = folder / "trial_001"

    def files() -> set[Path]:
        return {p for p in trial_dir.rglob("*") if p.is_file()}

    async def set_field(pilot: Any, app: ZenoApp, field: str, value: str) -> None:
        app.screen.query_one(f"#{field}").value = value
        await pilot.pause(0.3)  # past the 150 ms typing debounce
        await settle(pilot, app)

    def learned(app: ZenoApp, joint: str) -> Any:
        plot = app.screen.query_one(f"#plot-{joint}", LinePlot)
        return next(s for s in plot.series if s.label == "learned")

    async def go() -> tuple[float, float, float, float, str, bool]:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "p", "b")
            assert isinstance(app.screen, DmpScreen)
            await settle(pilot, app)
            before = files()
            await set_field(pilot, app, "tau", "2")
            d2 = float(learned(app, "alpha").x[-1])
            await set_field(pilot, app, "tau", "3")
            d3 = float(learned(app, "alpha").x[-1])
            await set_field(pilot, app, "goal-theta", "30")
            end_theta = float(learned(app, "theta").y[-1])
            await set_field(pilot, app, "tau", "0.5")
            refused = status_text(app)
            await press(pilot, app, "f5")
            still_dmp = isinstance(app.screen, DmpScreen)
            # F7 raises tau just enough for the speed limits
            await press(pilot, app, "f7")
            await pilot.pause(0.3)
            await settle(pilot, app)
            assert float(app.screen.query_one("#tau").value) > 0.5
            assert "within the robot limits" in status_text(app)
            assert files() == before  # nothing saved by editing
            await set_field(pilot, app, "tau", "3")
            width = float(app.screen.query_one("#width").value) / 2
            await set_field(pilot, app, "width", f"{width:g}")
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ReplayScreen), status_text(app)
            return d2, d3, end_theta, width, refused, still_dmp

    d2, d3, end_theta, width, refused, still_dmp = asyncio.run(go())
    assert d3 / d2 == pytest.approx(1.5, rel=0.02)
    assert end_theta == pytest.approx(30.0, abs=0.5)
    assert "cannot run" in refused and still_dmp
    assert "F7 slows it down to fit" in refused  # offered, and F7 then did fix it (above)
    refit = json.loads((trial_dir / "dmp/take_02/take.json").read_text())
    assert refit["params"]["width"] == pytest.approx(width, rel=1e-6)


def test_a_robot_that_does_not_answer_is_reported_at_start(tmp_path: Path,
                                                           assets: Path) -> None:
    from zeno_session.errors import RobotError
    from zeno_session.robot import SimulatedRobot

    class Unplugged(SimulatedRobot):
        def connect(self) -> None:
            raise RobotError("/dev/ttyUSB0: no answer from servo id 1 (is the robot on?)")

    async def go() -> None:
        app = make_app(tmp_path, assets,
                       robot_factory=lambda session: Unplugged(session.robot_config))
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ErrorScreen)
            assert "no answer from servo id 1" in app.errors_shown[-1]
            await press(pilot, app, "enter")
            assert isinstance(app.screen, DemoScreen)  # the session goes on
            assert app.trial.used_take("trainer") is not None and app.robot is None

    asyncio.run(go())


def test_another_gesture_and_load_opens_a_new_trial_with_its_trainer(
        tmp_path: Path, finished: dict[str, Any]) -> None:
    from zeno_session.tui.score_screen import NextTrialScreen

    folder = reopened(finished, tmp_path)

    async def go() -> None:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "g")
            modal = app.screen
            assert isinstance(modal, NextTrialScreen)
            # the free-text fields show only while their list says "custom"
            assert not modal.query_one("#gesture-custom").display
            assert not modal.query_one("#load-custom").display
            modal.query_one("#load").value = "custom"
            await pilot.pause()
            assert modal.query_one("#load-custom").display
            other = next((v for _, v in modal._options if v not in ("wave", "custom")
                          and v in app.driver.bundled_gestures()), None)
            modal.query_one("#gesture").value = other or "custom"
            if other is None:
                modal.query_one("#gesture-custom").value = "draw lines"
            modal.query_one("#load").value = "10"
            await pilot.pause()
            await press(pilot, app, "f5")
            assert isinstance(app.screen, DemoScreen), app.errors_shown
            trial = app.trial
            assert trial.number == 2 and trial.weight_lb == 10.0
            assert trial.gesture == (other or "draw lines")
            if other is not None:  # the bundled gesture is the new trainer demonstration
                assert trial.used_take("trainer").manifest["library"]["name"] == other

    asyncio.run(go())
    data = json.loads((folder / "trial_002/trial.json").read_text())
    assert data["weight_lb"] == 10.0


def test_editing_the_proposal_records_an_edit_decision_with_the_values_run(
        tmp_path: Path, finished: dict[str, Any]) -> None:
    folder = reopened(finished, tmp_path)

    async def go() -> tuple[str, float]:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            proposal = app.screen.proposal
            await press(pilot, app, "e")
            assert isinstance(app.screen, DmpScreen)
            await settle(pilot, app)
            assert app.pending_edit is not None and app.pending_edit.id == proposal.id
            assert float(app.screen.query_one("#tau").value) == pytest.approx(
                proposal.params.tau, rel=1e-3)
            # the proposal's per-joint range scales are in the range fields
            hand = app.trial.hand
            for j in ("alpha", "beta", "gamma", "theta"):
                r = proposal.params.range_scale.get(f"{hand}_{j}")
                shown = app.screen.query_one(f"#range-{j}").value
                assert (shown == "") if r is None else float(shown) == pytest.approx(r, 1e-3)
            # the operator keeps the movement's size and goal, and lets F7 pick a safe pace
            app.screen.query_one("#amplitude").value = "1"
            for j in ("alpha", "beta", "gamma", "theta"):
                app.screen.query_one(f"#goal-{j}").value = ""
                app.screen.query_one(f"#range-{j}").value = ""
            await pilot.pause(0.3)
            await settle(pilot, app)
            await press(pilot, app, "f7")
            await pilot.pause(0.3)
            await settle(pilot, app)
            tau = float(app.screen.query_one("#tau").value)
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ReplayScreen), (status_text(app), app.errors_shown)
            await press(pilot, app, "p")
            assert app.trial.robot_played()
            return proposal.id, tau

    pid, tau = asyncio.run(go())
    decisions = [json.loads(p.read_text())
                 for p in sorted((folder / "trial_001/decisions").glob("decision_*.json"))]
    edit = decisions[-1]
    assert edit["decision"] == "edit" and edit["proposal_id"] == pid
    assert edit["params"]["tau"] == pytest.approx(tau, rel=1e-3)
    assert edit["params"]["range_scale"] == {}  # cleared fields: every joint at 1
    played = json.loads((folder / "trial_002/robot/take_01/take.json").read_text())
    assert played["params"]["tau"] == pytest.approx(tau, rel=1e-3)


# -- a job that fails: its screen says so, the modal names the problem (typed JobFailed) -----
@pytest.mark.parametrize(("key", "blocked", "done"), [
    ("o", "session.xlsx", "exported"),  # Exported
    ("d", "report.pdf", "wrote the PDF report"),  # ReportWritten
])
def test_an_export_that_fails_shows_why_and_a_later_one_succeeds(
        tmp_path: Path, finished: dict[str, Any], key: str, blocked: str, done: str) -> None:
    """A folder where the export writes its file: the job raises, the operator sees the file
    and the reason in the modal and on the score screen's status line; removed, it works."""
    folder = reopened(finished, tmp_path)
    for name in ("session.xlsx", "report.pdf"):
        (folder / name).unlink(missing_ok=True)
    (folder / blocked).mkdir()

    async def go() -> tuple[str, str, str, list[str]]:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, key)
            assert isinstance(app.screen, ErrorScreen), status_text(app)
            title = str(app.screen.query_one("#error-title").render())
            await press(pilot, app, "enter")
            assert isinstance(app.screen, ScoreScreen)
            failed = status_text(app)
            (folder / blocked).rmdir()
            await press(pilot, app, key)
            assert isinstance(app.screen, ScoreScreen), app.errors_shown
            return title, failed, status_text(app), list(app.errors_shown)

    title, failed, after, errors = asyncio.run(go())
    assert len(errors) == 1 and blocked in errors[0] and "folder" in errors[0], errors
    assert failed.startswith("failed: ") and blocked in failed and "folder" in failed, failed
    assert title == "Bad input"
    assert done in after and (folder / blocked).is_file(), after


def test_a_replay_the_robot_refuses_is_shown_and_the_robot_is_not_moving(
        tmp_path: Path, finished: dict[str, Any]) -> None:
    """A command beyond a joint limit (edited on disk): the replay job raises, the replay
    screen says it failed and how to go on, the e-stop keys are back to idle."""
    folder = reopened(finished, tmp_path)
    command = folder / "trial_001/robot/take_01/command.csv"
    rows = list(csv.reader(command.open(newline="")))
    col = rows[0].index("right_alpha")
    rows[len(rows) // 2][col] = "400"
    with command.open("w", newline="") as f:
        csv.writer(f).writerows(rows)

    async def go() -> tuple[str, list[str], bool, int]:
        app = make_app(tmp_path, finished["assets"])
        async with app.run_test(size=SIZE) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "p")
            assert isinstance(app.screen, ReplayScreen)
            await press(pilot, app, "p")
            assert isinstance(app.screen, ErrorScreen), status_text(app)
            title = str(app.screen.query_one("#error-title").render())
            await press(pilot, app, "enter")
            assert isinstance(app.screen, ReplayScreen)
            return (title, status_text(app), list(app.errors_shown), app.robot_moving,
                    len(app.trial.takes("score")))

    title, status, errors, moving, scores = asyncio.run(go())
    assert title == "Bad input"
    assert len(errors) == 1 and "refused" in errors[0] and "right_alpha" in errors[0], errors
    assert status.startswith("failed: ") and "refused" in status, status
    assert "p plays again" in status and "b back to the DMP" in status, status
    assert not moving and scores == 1


def test_a_worker_ending_while_the_app_closes_raises_nothing() -> None:
    """At teardown the app is still mounted but its screen stack is empty: a replay worker
    that ends then (state change or error) must not ask a missing screen to refresh or
    push an error modal (Textual raises ScreenStackError); the error is still logged."""
    from types import SimpleNamespace

    from textual.worker import WorkerState

    app = ZenoApp()
    app._is_mounted = True                   # as during shutdown: mounted, no screen left
    assert app.screen_stack == []
    replay = SimpleNamespace(name="replay", error=None)
    app.robot_moving = True
    app.on_worker_state_changed(SimpleNamespace(worker=replay, state=WorkerState.SUCCESS))
    assert app.robot_moving is False
    failed = SimpleNamespace(name="replay", error=RuntimeError("the port went away"))
    app.on_worker_state_changed(SimpleNamespace(worker=failed, state=WorkerState.ERROR))
    assert app.errors_shown == ["RuntimeError: the port went away"]
