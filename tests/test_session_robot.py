"""A robot take's outcome in a session (SPEC §7, issue 10): a faulted take is marked, never
scored nor adapted from, and retaken; an alarm of a servo the gesture does not move is a
warning kept with the take. Simulated robots with injected faults; the pty serial case is in
test_cli_run.py."""

from __future__ import annotations

import json
from typing import Any

import pytest
from test_session import synthetic_recording

from zeno_session.errors import InputError
from zeno_session.robot import SimulatedRobot
from zeno_session.session import Session


@pytest.fixture(scope="module")
def recs(tmp_path_factory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("recs")
    return {"trainer": synthetic_recording(d / "trainer.csv", duration=1.5),
            "subject": synthetic_recording(d / "subject.csv", duration=1.8)}


def _trial(tmp_path, recs):
    s = Session.create(tmp_path, "S01")
    t = s.new_trial("raise", "right")
    t.capture_trainer(recs["trainer"])
    t.fit()
    t.rollout()
    return s, t


class _AlarmAt(SimulatedRobot):
    """A simulated robot whose `joint` servo raises `errors` at the `at`-th goal frame."""

    def __init__(self, config: Any, joint: str, at: int, errors=("overload",)) -> None:
        super().__init__(config)
        self._joint, self._at, self._errors, self.frames = joint, at, errors, 0

    def write_goals(self, goals_deg: Any, speeds_dps: Any = None) -> None:
        super().write_goals(goals_deg, speeds_dps)
        self.frames += 1
        if self.frames == self._at:
            self.inject_alarm(self._joint, self._errors)


def test_a_faulted_take_is_marked_refused_for_scoring_and_retaken(tmp_path, recs):
    s, t = _trial(tmp_path, recs)
    robot = _AlarmAt(s.robot_config, "right_theta", 12, ("overheating",))
    robot.connect()
    take = t.replay(robot, realtime=False)
    m = json.loads((take.folder / "take.json").read_text())
    assert m["status"] == "fault" and m["playback_status"] == "fault"
    assert m["fault"]["robot"] == "simulated robot"
    assert "right_theta" in m["fault"]["message"] and "overheating" in m["fault"]["message"]
    assert t.robot_fault() == m["fault"] and not t.robot_played()
    assert t.next_step() == "replay"
    t.capture_subject(recs["subject"])
    with pytest.raises(InputError, match=r"cannot score: robot take 1 ended with a fault "
                                         r"\(simulated robot: servo 4 \(right_theta\) reports "):
        t.score()
    assert t.used_take("score") is None
    # a retake of the robot step (same command, new take) makes the trial scorable again
    retake = t.replay(realtime=False)
    assert retake.number == 2 and retake.manifest["retake_of"] == 1
    assert retake.manifest["status"] == "played" and retake.manifest["fault"] is None
    assert t.robot_fault() is None and t.next_step() == "score"
    score = t.score()
    assert score.manifest["robot_take"] == 2
    t.propose()
    # pointing back at the faulted take: neither a score nor a proposal is made from it
    t.use_take("robot", 1)
    n_props = len(t.proposals())
    with pytest.raises(InputError, match="cannot propose from it: robot take 1"):
        t.propose()
    with pytest.raises(InputError, match="cannot score"):
        t.score()
    assert len(t.proposals()) == n_props and len(t.takes("score")) == 1
    finished = [e for e in s.events() if e["action"] == "replay_finished"]
    assert finished[0]["fault"]["message"] == m["fault"]["message"]
    assert finished[1]["fault"] is None
    Session.open(s.folder).export_xlsx()  # the folder stays usable


def test_a_lost_port_is_a_fault_too(tmp_path, recs):
    s, t = _trial(tmp_path, recs)

    class Unplugged(SimulatedRobot):
        frames = 0

        def write_goals(self, goals_deg: Any, speeds_dps: Any = None) -> None:
            super().write_goals(goals_deg, speeds_dps)
            Unplugged.frames += 1
            if Unplugged.frames == 5:
                self.inject_port_loss()

    robot = Unplugged(s.robot_config)
    robot.connect()
    take = t.replay(robot, realtime=False)
    assert take.manifest["status"] == "fault" and t.robot_fault() is not None
    # the servos outside the gesture could not be asked either: said so, not hidden
    assert any("could not be checked" in w for w in take.manifest["warnings"])


def test_an_alarm_outside_the_gesture_is_a_warning_kept_with_the_take(tmp_path, recs):
    s, t = _trial(tmp_path, recs)
    robot = _AlarmAt(s.robot_config, "torso", 8, ("overload",))
    robot.connect()
    take = t.replay(robot, realtime=False)
    assert take.manifest["status"] == "played" and take.manifest["fault"] is None
    want = "torso: servo id 9 reports overload (not part of this gesture"
    assert next(w for w in take.manifest["warnings"] if w.startswith("torso")).startswith(want)
    playback = json.loads((take.folder / "playback.json").read_text())
    assert any(w.startswith(want) for w in playback["warnings"])
    # the same servo in the gesture's arm is a fault, not a warning (contrast)
    s2, t2 = _trial(tmp_path / "b", recs)
    robot = _AlarmAt(s2.robot_config, "right_alpha", 8, ("overload",))
    robot.connect()
    assert t2.replay(robot, realtime=False).manifest["status"] == "fault"
