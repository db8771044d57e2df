"""A live camera take ends on `stop` and keeps its frames (engine → capture → video)."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from zeno_session.capture.skeleton import Skeleton
from zeno_session.session import Session


def _standing_skeleton(n: int = 30) -> Skeleton:
    joints = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
              "left_wrist", "right_wrist", "left_hip", "right_hip")
    base = np.array([[-0.2, 1.4, 2.0], [0.2, 1.4, 2.0], [-0.2, 1.1, 2.0], [0.2, 1.1, 2.0],
                     [-0.2, 0.85, 2.0], [0.2, 0.85, 2.0], [-0.15, 0.9, 2.0], [0.15, 0.9, 2.0]])
    pos = np.repeat(base[None], n, axis=0)
    pos[:, 5, 2] -= np.linspace(0.0, 0.2, n)  # right forearm swings forward (towards the camera)
    return Skeleton(np.arange(n) / 30.0, joints, pos, np.ones((n, len(joints))),
                    {"format": "camera"})


def test_camera_subject_take_ends_on_stop_and_is_saved(tmp_path, monkeypatch):
    import zeno_session.capture.video as video

    seen: dict[str, object] = {}

    def fake_extract(source, *, progress=None, cancel=None, stop=None, **_):
        seen["source"], seen["stop"] = source, stop
        assert stop is not None and stop.wait(5.0), "the engine must pass a stop event through"
        return _standing_skeleton()

    monkeypatch.setattr(video, "extract_skeleton", fake_extract)
    session = Session.create(tmp_path, "CAM01")
    trial = session.new_trial("wave", "right", 0)
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    take = trial.capture_subject("camera:0", stop=stop)
    assert seen["source"] == 0 and seen["stop"] is stop
    assert take.manifest["kind"] == "camera" and take.manifest["source"] == "camera:0"
    assert take.manifest["frames"] == 30
    assert (take.folder / "angles.csv").is_file() and (take.folder / "skeleton.csv").is_file()
    # the saved angles are the frames' own: the right elbow ends flexed by atan(0.2 / 0.25)
    # (forearm 0.25 m down, 0.2 m forward of a vertical upper arm); the left arm stays at 0
    angles = trial.subject_angles()
    assert angles.column("right_theta")[0] == pytest.approx(0.0, abs=1e-6)
    assert angles.column("right_theta")[-1] == pytest.approx(
        math.degrees(math.atan2(0.2, 0.25)), abs=0.01)
    assert np.allclose(angles.arm("left").values, 0.0, atol=1e-6)


def test_next_trial_carries_the_params_the_robot_ran_not_the_planned_ones(tmp_path):
    """The bundled wave is too fast for the servos at tau 1: the rollout slows it down, and the
    next trial of the same gesture starts from what the robot actually ran."""
    session = Session.create(tmp_path, "CARRY01")
    first = session.new_trial("wave", "right", 0)
    first.capture_trainer(gesture_name="wave")
    take = first.rollout()
    ran = take.manifest["params"]["tau"]
    assert first.planned_params.tau == 1.0 and ran > 1.5  # slowed for the speed limits
    second = session.new_trial("wave", "right", 5)
    assert second.planned_params.tau == ran
    assert second.data["params_origin"]["kind"] == "carried"
