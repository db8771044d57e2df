"""A robot take's outcome in a session (SPEC §7, issue 10): a faulted take is marked, never
scored nor adapted from, and retaken; an alarm of a servo the gesture does not move is a
warning kept with the take. Simulated robots with injected faults; the pty serial case is in
test_cli_run.py."""

from __future__ import annotations

import json
from typing import Any

import pytest
from helpers.skeletons import synthetic_recording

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


# -- the robot series scored is what the robot did (SPEC §5) -------------------------------
def _independent_aw(robot_t, robot_v, subject_t, subject_v, joints, rate=30.0) -> float:
    """A_w (normalize none) from plain arrays: resample each series to `rate` from its first
    sample, thesis DTW per joint, weights W_j = max - min of the robot series. (The scorer's
    resampling snaps a grid point within 1e-5 of a sample onto it; the CSV's rounded times
    make that a ~1e-7 relative difference, hence rel=1e-6 below.)"""
    import math

    import numpy as np

    from zeno_session.dtw import dtw_distance

    def grid(t):
        return t[0] + np.arange(math.floor((t[-1] - t[0]) * rate + 1e-9) + 1) / rate

    num = den = 0.0
    for j in joints:
        r = np.interp(grid(robot_t), robot_t, robot_v[:, j])
        s = np.interp(grid(subject_t), subject_t, subject_v[:, j])
        w = float(robot_v[:, j].max() - robot_v[:, j].min())
        num += w * dtw_distance(r, s)
        den += w
    return num / den


def test_the_feedback_over_the_motion_is_the_series_scored(tmp_path, recs):
    import numpy as np

    from zeno_session.score import ScoreParams
    from zeno_session.trajectory import read_angles_csv, write_angles_csv

    s, t = _trial(tmp_path, recs)
    take = t.replay(realtime=False)
    command = t.command()
    phase_end = command.meta["dmp_rollout"]["phase_end_s"]
    assert command.duration > phase_end + 0.2  # the rollout has a settling tail to leave out
    # a hand-made feedback log unlike the command: a weak, late arm (80 % of the range,
    # 0.15 s behind), so a score of the command would be a different number
    sent = read_angles_csv(take.file("sent.csv"))
    late = np.column_stack([np.interp(sent.time_s - 0.15, command.time_s, command.values[:, j])
                            for j in range(4)])
    fb = late.mean(axis=0) + 0.8 * (late - late.mean(axis=0))
    write_angles_csv(type(sent)(sent.time_s, sent.columns, fb), take.file("feedback.csv"))
    t.capture_subject(recs["subject"])
    params = ScoreParams(joints=("beta", "theta"), normalize="none")
    score = t.score(params)
    doc = json.loads(score.file("score.json").read_text())
    assert doc["robot_series"] == "feedback" and doc["score"]["params"]["robot_series"] == \
        "feedback" and score.manifest["robot_series"] == "feedback"
    assert doc["robot"]["window_s"] == [0.0, pytest.approx(phase_end, abs=0.02)]
    # independently: the feedback rows of the motion, sliced by hand, against the subject
    keep = sent.time_s <= phase_end + 1e-9
    subject = read_angles_csv(t.used_take("subject").file("angles.csv")).arm("right")
    cols = [1, 3]  # beta, theta
    want = _independent_aw(sent.time_s[keep], fb[keep], subject.time_s - subject.time_s[0],
                           subject.values, cols)
    assert doc["score"]["weighted"] == pytest.approx(want, rel=1e-6)
    on_command = _independent_aw(command.time_s, command.values,
                                 subject.time_s - subject.time_s[0], subject.values, cols)
    assert abs(on_command - want) > 0.05 * want  # the command would have scored otherwise
    rows = (s.folder / "scores.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert rows[1].split(",")[header.index("robot_series")] == "feedback"


def test_a_take_never_played_scores_the_command_over_the_motion_and_says_so(tmp_path, recs):
    from zeno_session.score import ScoreParams
    from zeno_session.trajectory import read_angles_csv

    _s, t = _trial(tmp_path, recs)  # rolled out, not replayed: a dry run
    t.capture_subject(recs["subject"])
    score = t.score(ScoreParams(joints=("beta", "theta"), normalize="none"))
    doc = json.loads(score.file("score.json").read_text())
    assert doc["robot_series"] == "command" and doc["score"]["params"]["robot_series"] == \
        "command"
    command = t.command()
    keep = command.time_s <= command.meta["dmp_rollout"]["phase_end_s"] + 1e-9
    subject = read_angles_csv(t.used_take("subject").file("angles.csv")).arm("right")
    want = _independent_aw(command.time_s[keep], command.values[keep],
                           subject.time_s - subject.time_s[0], subject.values, [1, 3])
    assert doc["score"]["weighted"] == pytest.approx(want, rel=1e-6)
    assert t.robot_series().kind == "command"


def test_a_serial_replay_on_the_pty_emulator_is_scored_on_its_feedback(tmp_path, recs):
    """Real time on emulated RX-28s: dropped status replies leave holes in feedback.csv; the
    series scored holds every read as logged and fills exactly the holes of the motion. A
    torso alarm during the replay is a warning of the take, not a fault."""
    import numpy as np
    from helpers.robot import emulator_at_pose

    from zeno_session.capture import angles_from_source
    from zeno_session.robot.serial_robot import SerialRobot
    from zeno_session.trajectory import read_angles_csv

    s, t = _trial(tmp_path, recs)
    _, angles = angles_from_source(recs["trainer"])
    first = {c: float(v) for c, v in zip(angles.columns, angles.values[0], strict=True)
             if c.startswith("right_")}
    beta = s.robot_config.joints["right_beta"].id
    with emulator_at_pose(s.robot_config, first) as emu:
        robot = SerialRobot(s.robot_config, emu.port, 1_000_000)  # adaptive timeouts
        robot.connect()
        try:
            torso = s.robot_config.joints["torso"].id

            def drop(k: int, *_: Any) -> None:
                if k == 20:
                    emu.drop_replies[beta] = 3  # three reads of right_beta go unanswered
                if k == 30:
                    emu.servo(torso).set_alarm(0x04)  # overheating, outside the gesture

            take = t.replay(robot, progress=drop)
        finally:
            robot.close()
    assert take.manifest["status"] == "played", take.manifest
    assert any(w.startswith(f"torso: servo id {torso} reports overheating (not part of")
               for w in take.manifest["warnings"])  # asked on the bus after the replay
    fb = read_angles_csv(take.file("feedback.csv"))
    sent = read_angles_csv(take.file("sent.csv"))
    series = t.robot_series()
    assert series.kind == "feedback"
    end = t.command().meta["dmp_rollout"]["phase_end_s"]
    inside = sent.time_s <= end + 1e-9
    np.testing.assert_array_equal(series.trajectory.time_s, sent.time_s[inside])
    window = fb.values[inside]
    read = np.isfinite(window)
    assert (~read[:, 1]).sum() >= 3  # the dropped replies are holes in the log
    np.testing.assert_array_equal(series.trajectory.values[read], window[read])
    assert np.isfinite(series.trajectory.values).all()
    assert series.filled == {c: int((~read[:, j]).sum()) for j, c in enumerate(fb.columns)}
    t.capture_subject(recs["subject"])
    doc = json.loads(t.score().file("score.json").read_text())
    assert doc["robot_series"] == "feedback" and doc["robot"]["filled"] == series.filled
