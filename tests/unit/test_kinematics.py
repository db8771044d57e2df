"""SPEC §3 arm angles: FK/IK round trips (hypothesis), symmetry, named poses, singular
handling, and the expected shape of real waving recordings."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.skeletons import JOINTS, UPPER, frames, pose_skeleton
from helpers.trajectories import elevation
from hypothesis import given, settings
from hypothesis import strategies as st

from zeno_session.capture import angles_from_source, load_skeleton
from zeno_session.capture.skeleton import Skeleton
from zeno_session.kinematics import (
    SINGULAR_DEG,
    arm_angles,
    arm_vectors,
    body_frame,
    forward_kinematics,
    inverse_kinematics,
)


def angles_of(sk: Skeleton) -> dict[str, float]:
    tr = arm_angles(sk)
    return {c: float(tr.column(c)[0]) for c in tr.columns}


def ang_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


regular = st.tuples(
    st.floats(-175, 175),                                      # alpha
    st.floats(-(90 - SINGULAR_DEG - 1), 90 - SINGULAR_DEG - 1),  # beta
    st.floats(-175, 175),                                      # gamma
    st.floats(SINGULAR_DEG + 1, 180 - SINGULAR_DEG - 1),       # theta
)


@settings(max_examples=300, deadline=None)
@given(right=regular, left=regular, phi=st.floats(-180, 180),
       shift=st.tuples(st.floats(-3, 3), st.floats(-1, 1), st.floats(0.5, 5)),
       lean=st.floats(-0.15, 0.15))
def test_fk_ik_round_trip_both_arms_any_body_pose(right, left, phi, shift, lean):
    got = angles_of(pose_skeleton(right, left, phi, shift, lean))
    for side, want in (("right", right), ("left", left)):
        for j, w in zip(("alpha", "beta", "gamma", "theta"), want, strict=True):
            assert ang_diff(got[f"{side}_{j}"], w) < 1e-6, (side, j, got, want)


@settings(max_examples=200, deadline=None)
@given(ang=regular)
def test_vector_fk_ik_round_trip(ang):
    u, f = forward_kinematics(*ang)
    assert np.linalg.norm(u) == pytest.approx(1.0) and np.linalg.norm(f) == pytest.approx(1.0)
    back = inverse_kinematics(u, f)
    for got, want in zip(back, ang, strict=True):
        assert ang_diff(float(got), want) < 1e-6


@settings(max_examples=100, deadline=None)
@given(right=regular, left=regular, phi=st.floats(-180, 180))
def test_mirrored_skeleton_swaps_the_arms(right, left, phi):
    sk = pose_skeleton(right, left, phi)
    a, m = angles_of(sk), angles_of(sk.mirrored())
    for j in ("alpha", "beta", "gamma", "theta"):
        assert ang_diff(m[f"right_{j}"], a[f"left_{j}"]) < 1e-6
        assert ang_diff(m[f"left_{j}"], a[f"right_{j}"]) < 1e-6


@settings(max_examples=50, deadline=None)
@given(ang=regular)
def test_same_pose_on_both_arms_gives_same_angles(ang):
    got = angles_of(pose_skeleton(ang, ang))
    for j in ("alpha", "beta", "gamma", "theta"):
        assert ang_diff(got[f"right_{j}"], got[f"left_{j}"]) < 1e-6


def kinect_frame(**joints) -> Skeleton:
    """A subject facing a Kinect (right shoulder at larger x, forward = −z), joints overridable."""
    base = {"left_shoulder": (-0.2, 1.4, 2.5), "right_shoulder": (0.2, 1.4, 2.5),
            "left_hip": (-0.12, 0.9, 2.5), "right_hip": (0.12, 0.9, 2.5),
            "left_elbow": (-0.2, 1.1, 2.5), "right_elbow": (0.2, 1.1, 2.5),
            "left_wrist": (-0.2, 0.8, 2.5), "right_wrist": (0.2, 0.8, 2.5)}
    base.update(joints)
    pos = np.array([[base[j] for j in JOINTS]], float)
    return Skeleton(np.zeros(1), JOINTS, pos, np.ones((1, len(JOINTS))))


def test_body_frame_of_a_subject_facing_the_camera():
    sk = kinect_frame()
    x, y, z = body_frame(sk.joint("left_shoulder"), sk.joint("right_shoulder"),
                         sk.joint("left_hip"), sk.joint("right_hip"))
    np.testing.assert_allclose(x[0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(y[0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(z[0], [0, 0, -1], atol=1e-12)  # out of the chest, to the camera


@pytest.mark.parametrize("side", ["right", "left"])
def test_zero_pose_arm_hanging_straight(side):
    tr = arm_angles(kinect_frame())
    assert tr.column(f"{side}_alpha")[0] == pytest.approx(0, abs=1e-9)
    assert tr.column(f"{side}_beta")[0] == pytest.approx(0, abs=1e-9)
    assert tr.column(f"{side}_theta")[0] == pytest.approx(0, abs=1e-9)
    # a straight elbow leaves the rotation unobservable: held (0, no earlier value) and flagged
    assert tr.column(f"{side}_gamma")[0] == 0.0
    assert tr.meta["singular"][f"{side}_gamma"] == [0]


@pytest.mark.parametrize("side", ["right", "left"])
def test_arm_forward_is_alpha_90(side):
    a = angles_of(kinect_frame(right_elbow=(0.2, 1.4, 2.2), right_wrist=(0.2, 1.4, 1.9),
                               left_elbow=(-0.2, 1.4, 2.2), left_wrist=(-0.2, 1.4, 1.9)))
    assert a[f"{side}_alpha"] == pytest.approx(90)
    assert a[f"{side}_beta"] == pytest.approx(0, abs=1e-9)
    assert a[f"{side}_theta"] == pytest.approx(0, abs=1e-9)


def test_arm_raised_overhead_is_alpha_180():
    a = angles_of(kinect_frame(right_elbow=(0.2, 1.7, 2.5), right_wrist=(0.2, 2.0, 2.5)))
    assert ang_diff(a["right_alpha"], 180) < 1e-9
    assert a["right_beta"] == pytest.approx(0, abs=1e-9)


@pytest.mark.parametrize("side", ["right", "left"])
def test_arm_sideways_is_beta_90_with_alpha_held_and_flagged(side):
    sk = kinect_frame(right_elbow=(0.5, 1.4, 2.5), right_wrist=(0.8, 1.4, 2.5),
                      left_elbow=(-0.5, 1.4, 2.5), left_wrist=(-0.8, 1.4, 2.5))
    tr = arm_angles(sk)
    assert tr.column(f"{side}_beta")[0] == pytest.approx(90)
    assert tr.meta["singular"][f"{side}_alpha"] == [0]
    assert tr.meta["singular"][f"{side}_gamma"] == [0]  # from the held alpha


def test_elbow_bent_90_and_forearm_swung_medially():
    # right upper arm hanging; forearm points forward (−z): theta 90, gamma 0
    a = angles_of(kinect_frame(right_wrist=(0.2, 1.1, 2.2)))
    assert a["right_theta"] == pytest.approx(90)
    assert a["right_gamma"] == pytest.approx(0, abs=1e-9)
    # forearm across the belly (towards −x for the right arm): internal rotation, gamma +90
    a = angles_of(kinect_frame(right_wrist=(-0.1, 1.1, 2.5), left_wrist=(0.1, 1.1, 2.5)))
    assert a["right_theta"] == pytest.approx(90) and a["left_theta"] == pytest.approx(90)
    assert a["right_gamma"] == pytest.approx(90) and a["left_gamma"] == pytest.approx(90)
    # forearm swung laterally (away from the body): external rotation, gamma −90
    a = angles_of(kinect_frame(right_wrist=(0.5, 1.1, 2.5)))
    assert a["right_gamma"] == pytest.approx(-90)


def test_singular_samples_hold_the_last_valid_value():
    # right arm swings from forward-down to straight out sideways and back; alpha is
    # undefined while |beta| is within SINGULAR_DEG of 90
    betas = np.array([30, 60, 80, 87, 89.5, 88, 70, 40.0])
    sk = frames(*(pose_skeleton((40, b, 20, 60), (10, 10, 10, 30)) for b in betas))
    tr = arm_angles(sk)
    assert tr.meta["singular"]["right_alpha"] == [3, 4, 5]
    # gamma there is computed against the held alpha, not measured: flagged too
    assert tr.meta["singular"]["right_gamma"] == [3, 4, 5]
    alpha = tr.column("right_alpha")
    np.testing.assert_allclose(alpha, 40.0, atol=1e-6)  # held: exact 40 before, during, after
    np.testing.assert_allclose(tr.column("right_beta"), betas, atol=1e-6)
    assert tr.meta["singular"]["left_alpha"] == [] and tr.meta["singular"]["left_gamma"] == []


def test_gamma_held_while_elbow_straight_and_nan_is_not_held():
    thetas = [50, 30, 2, 0.5, 40, 40, 40]
    poses = [pose_skeleton((20, 10, 35, th), (0, 10, 0, 20)) for th in thetas]
    pos = np.concatenate([f.positions for f in poses])
    pos[5, JOINTS.index("right_wrist")] = np.nan  # tracking loss
    sk = Skeleton(np.arange(7) / 30.0, JOINTS, pos, np.ones((7, len(JOINTS))))
    tr = arm_angles(sk)
    assert tr.meta["singular"]["right_gamma"] == [2, 3]
    gamma = tr.column("right_gamma")
    np.testing.assert_allclose(gamma[[0, 1, 2, 3, 4, 6]], 35.0, atol=1e-6)
    assert np.isnan(gamma[5]) and np.isnan(tr.column("right_theta")[5])
    assert tr.meta["untracked"]["right"] == 1
    assert not np.isnan(tr.column("left_gamma")).any()


def test_gamma_held_when_the_forearm_folds_back_onto_the_upper_arm():
    # theta -> 180 is the same singularity as theta -> 0 (|p| = sin theta): held and flagged
    thetas = [150, 170, 178, 179.5, 160]
    sk = frames(*(pose_skeleton((30, 10, 25, th), (0, 10, 0, 20)) for th in thetas))
    tr = arm_angles(sk)
    assert tr.meta["singular"]["right_gamma"] == [2, 3]
    np.testing.assert_allclose(tr.column("right_gamma"), 25.0, atol=1e-6)
    np.testing.assert_allclose(tr.column("right_theta"), thetas, atol=1e-6)


def test_one_side_only():
    tr = arm_angles(kinect_frame(), "left")
    assert tr.columns == ("left_alpha", "left_beta", "left_gamma", "left_theta")
    with pytest.raises(ValueError):
        arm_angles(kinect_frame(), "middle")


def test_segment_lengths_do_not_matter():
    sk = pose_skeleton((30, 20, 40, 70), (60, 10, -20, 45))
    u, f = arm_vectors(sk, "right")
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0)
    # a child's arms: upper arm ×0.6 and forearm ×0.45 along the same directions
    pos = sk.positions.copy()
    for side in ("right", "left"):
        s, e, w = (JOINTS.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
        new_e = pos[:, s] + 0.6 * (pos[:, e] - pos[:, s])
        pos[:, w] = new_e + 0.45 * (pos[:, w] - pos[:, e])
        pos[:, e] = new_e
    small = Skeleton(sk.time_s, sk.joints, pos, sk.confidence)
    np.testing.assert_allclose(arm_angles(small).values, arm_angles(sk).values, atol=1e-9)
    assert np.linalg.norm(pos[0, 3] - pos[0, 1]) == pytest.approx(0.6 * UPPER)


def test_arm_angles_is_vectorised_per_frame():
    rng = np.random.default_rng(1)
    poses = [pose_skeleton(tuple(rng.uniform([-150, -60, -150, 10], [150, 60, 150, 170])),
                           tuple(rng.uniform([-150, -60, -150, 10], [150, 60, 150, 170])),
                           rng.uniform(-180, 180)) for _ in range(20)]
    together = arm_angles(frames(*poses)).values
    one_by_one = np.concatenate([arm_angles(f).values for f in poses])
    np.testing.assert_allclose(together, one_by_one, atol=1e-9)


# -- real recordings ------------------------------------------------------------------------
def test_labanotation_wave_right_arm_goes_overhead_left_arm_rests(shared_data):
    # README: the right arm goes up above the head (hand up to 0.35 m above it), waves side
    # to side and comes down; the left arm is still. So the right upper arm must pass the
    # horizontal (elevation > 90°) for a good part of the take and reach close to vertical
    # (> 140°), start and end low (< 40°); the left upper arm never leaves rest (< 40°).
    _, tr = angles_from_source(shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv")
    right, left = elevation(tr, "right"), elevation(tr, "left")
    assert np.nanmax(right) > 140
    assert 0.3 < np.mean(right > 90) < 0.9
    assert right[0] < 40 and right[-1] < 40
    assert np.nanmax(left) < 40
    # waving "side to side" is a swing of the forearm: the right elbow angle varies widely
    theta = tr.column("right_theta")[right > 90]
    assert np.ptp(theta) > 30
    assert np.ptp(tr.column("left_theta")) < 20


def test_labanotation_come_here_left_forearm_beckons(shared_data):
    # README: right arm stretched out sideways and held; left forearm raised and beckons.
    _, tr = angles_from_source(shared_data / "labanotation-kinect-v2" / "Ges04_comehere.csv")
    assert np.ptp(tr.column("left_theta")) > 60      # beckoning = big elbow flexion changes
    assert np.ptp(tr.column("right_theta")) < 25     # right arm held still
    assert np.median(tr.column("right_beta")) > 45   # held away from the body


@pytest.mark.parametrize("rep", ["s01_e01", "s01_e02", "s03_e01", "s05_e01", "s06_e03"])
def test_msr_high_arm_wave_right_arm_rises(shared_data, rep):
    # MSR a01 "high arm wave" with the right arm: the right upper arm is raised above the
    # horizontal at its peak while the left stays low (< 45°).
    _, tr = angles_from_source(shared_data / "msr-action3d" / f"a01_{rep}_skeleton3D.txt")
    assert np.nanmax(elevation(tr, "right")) > 90
    assert np.nanmax(elevation(tr, "left")) < 45
    assert tr.meta["skeleton"]["assumed_rate_hz"] == 15.0


def test_msr_label_swap_quirk_is_visible_not_hidden(shared_data):
    # README: in a01_s02_e02 the raised arm carries the *left* labels (a tracker swap). The
    # reader keeps the file's labels, so the raised arm shows up as the left arm.
    _, tr = angles_from_source(shared_data / "msr-action3d" / "a01_s02_e02_skeleton3D.txt")
    assert np.nanmax(elevation(tr, "left")) > 90
    assert np.nanmax(elevation(tr, "left")) > np.nanmax(elevation(tr, "right"))


@pytest.mark.parametrize("side", ["right", "left"])
def test_msrc12_lift_outstretched_arms_both_arms_rise_sideways(shared_data, side):
    sk = load_skeleton(shared_data / "msrc-12" / "P1_1_1_p19.csv")
    tr = arm_angles(sk)
    el = elevation(tr, side)
    assert np.nanmax(el) > 120
    # lifted sideways: at the half-way height the elevation comes mostly from beta
    mid = (el > 60) & (el < 100)
    assert np.nanmedian(np.abs(tr.column(f"{side}_beta"))[mid]) > 45
