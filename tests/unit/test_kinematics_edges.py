"""SPEC §3 kinematics at its edges (found by mutation testing, docs/testing.md): degenerate
input gives NaN without numpy warnings, single-frame and vector shapes, the straight and
folded elbow (where rounding puts u·f outside [-1, 1]), the held-value rule `_hold` on
hand-made series, the singular thresholds, gamma's independence from the forearm's
component along the upper arm, and the trajectory's meta."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers.skeletons import frames, pose_skeleton

from zeno_session.kinematics import (
    _hold,
    _unit,
    arm_angles,
    arm_vectors,
    body_frame,
    forward_kinematics,
    inverse_kinematics,
)


def test_degenerate_frames_are_nan_without_numpy_warnings():
    """Coincident shoulders (no X axis) must not print 'invalid value encountered' on the
    operator's terminal: the rows are NaN, quietly."""
    same = np.zeros((2, 3))
    hips = np.array([[0.0, -0.5, 0.0], [0.0, -0.5, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x, y, z = body_frame(same, same, hips, hips)
        assert np.isnan(x).all() and np.isnan(y).all() and np.isnan(z).all()
        assert np.isnan(_unit(np.zeros(3))).all()


def test_unit_threshold_is_strictly_above_1e_9():
    assert np.isnan(_unit(np.array([1e-9, 0.0, 0.0]))).all()
    np.testing.assert_array_equal(_unit(np.array([2e-9, 0.0, 0.0])), [1.0, 0.0, 0.0])


def test_body_frame_of_one_frame_given_as_vectors():
    x, y, z = body_frame(np.array([-0.2, 1.4, 0.0]), np.array([0.2, 1.4, 0.0]),
                         np.array([-0.1, 0.9, 0.3]), np.array([0.1, 0.9, 0.3]))
    # the hips lean back (z = 0.3): Y is the trunk orthogonalised against X, Z = Y x X
    np.testing.assert_allclose(x, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(y, np.array([0.0, 0.5, -0.3]) / np.hypot(0.5, 0.3))
    np.testing.assert_allclose(z, np.cross(y, x))


def test_forward_kinematics_of_arrays_is_frames_by_xyz():
    u, f = forward_kinematics(np.array([0.0, 90.0]), np.array([0.0, 0.0]),
                              np.array([0.0, 0.0]), np.array([0.0, 90.0]))
    assert u.shape == f.shape == (2, 3)
    np.testing.assert_allclose(u, [[0, -1, 0], [0, 0, 1]], atol=1e-15)  # down; forward
    # alpha 90, theta 90, gamma 0: the forearm along r0 = (0, sin 90°, cos 90°) = up
    np.testing.assert_allclose(f[1], [0, 1, 0], atol=1e-15)


def test_straight_and_folded_elbows_give_0_and_180_not_nan():
    """u·f of two equal unit vectors rounds to 1.0000000000000002 here: the clip keeps
    theta at 0° (and at 180° for the opposite forearm) instead of NaN."""
    v = np.array([0.90347018, 0.0940123, -0.74349925])
    u = _unit(v)
    assert np.sum(u * u) > 1.0  # the rounding this test is about
    assert inverse_kinematics(v, v)[3] == 0.0
    assert inverse_kinematics(v, -v)[3] == 180.0


def test_alpha_override_sets_gammas_reference():
    """Upper arm straight out (u = out), forearm forward: gamma is 0 against alpha 0's
    reference r0 = fwd and 90 against alpha 90's r0 = up (hand geometry)."""
    u, f = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    assert inverse_kinematics(u, f, alpha_override=0.0)[2] == pytest.approx(0.0, abs=1e-12)
    assert inverse_kinematics(u, f, alpha_override=90.0)[2] == pytest.approx(90.0)


@pytest.mark.parametrize("override", [None, 50.0])
@pytest.mark.parametrize("k", [0.0, 0.5, -0.3])
def test_gamma_ignores_the_forearms_component_along_the_upper_arm(k, override):
    """Gamma is the swing of the forearm about the upper arm: moving the wrist along the
    upper arm's direction does not change it — also against a held (other) alpha."""
    u, f = forward_kinematics(20.0, 70.0, 35.0, 60.0)
    g = inverse_kinematics(u, f + k * u, alpha_override=override)[2]
    assert g == pytest.approx(inverse_kinematics(u, f, alpha_override=override)[2], abs=1e-9)


def test_hold_on_hand_made_series():
    nan = np.nan
    v = np.array([1.0, 2.0, nan, 4.0, 5.0])
    s = np.array([False, True, False, False, True])
    np.testing.assert_array_equal(_hold(v, s), [1.0, 1.0, nan, 4.0, 4.0])
    # leading singular samples take the first valid value (here the 4th)
    v = np.array([9.0, 8.0, 7.0, 3.0, 2.0])
    s = np.array([True, True, True, False, True])
    np.testing.assert_array_equal(_hold(v, s), [3.0, 3.0, 3.0, 3.0, 3.0])
    # no valid value at all: the zero pose
    np.testing.assert_array_equal(_hold(np.array([5.0, nan]), np.array([True, False])),
                                  [0.0, nan])
    # nothing singular: the values as they are
    np.testing.assert_array_equal(_hold(np.array([1.0, nan]), np.array([False, False])),
                                  [1.0, nan])


def test_an_untracked_frame_does_not_hide_a_singular_one():
    lost = pose_skeleton((10, 20, 30, 40), (0, 0, 0, 0))
    lost.positions[0, lost.joints.index("right_elbow")] = np.nan  # both u and f lost
    sideways = pose_skeleton((10, 89.0, 30, 40), (0, 0, 0, 0))  # |beta| > 85: alpha held
    tr = arm_angles(frames(lost, sideways), "right")
    assert tr.meta["singular"]["right_alpha"] == [1]
    assert tr.meta["untracked"] == {"right": 1}


def test_singular_thresholds_are_strict():
    sk = pose_skeleton((10, 20, 30, 40), (0, 0, 0, 0))
    theta = float(arm_angles(sk, "right").column("right_theta")[0])
    assert arm_angles(sk, "right", singular_deg=theta).meta["singular"]["right_gamma"] == []
    assert arm_angles(sk, "right", singular_deg=theta + 1e-6).meta["singular"][
        "right_gamma"] == [0]
    # the folded side: theta 175.5 is within 5° of 180
    folded = pose_skeleton((10, 20, 30, 175.5), (0, 0, 0, 0))
    assert arm_angles(folded, "right").meta["singular"]["right_gamma"] == [0]


def test_the_trajectory_meta_says_what_was_done():
    sk = pose_skeleton((0, 0, 0, 0), (10, 20, 30, 40))
    sk.meta["source"] = "rec.csv"
    tr = arm_angles(sk, "left", singular_deg=4.0)
    assert tr.meta == {
        "source": "rec.csv", "angles": "SPEC §3", "side": "left", "singular_deg": 4.0,
        "singular": {"left_alpha": [], "left_gamma": []}, "untracked": {"left": 0},
        "singular_policy": "held at the last valid value; gamma also flagged where alpha "
                           "is held (recomputed from the held alpha)"}


def test_bad_side_names_the_choices():
    sk = pose_skeleton((10, 20, 30, 40), (0, 0, 0, 0))
    with pytest.raises(ValueError) as err:
        arm_angles(sk, "middle")
    assert str(err.value) == "side must be right, left or both, not 'middle'"
    with pytest.raises(ValueError) as err:
        arm_vectors(sk, "middle")
    assert str(err.value) == "side must be one of ('right', 'left'), not 'middle'"


def test_angles_are_double_precision_whatever_the_input():
    """float32 input (a camera pipeline's) still gives float64 angles, equal to the float64
    computation: the precision is the package's, not the caller's."""
    u, f = forward_kinematics(20.0, 30.0, 40.0, 50.0)
    x, y, z = body_frame(*(np.array(v, np.float32) for v in (
        [-0.2, 1.4, 0.0], [0.2, 1.4, 0.0], [-0.1, 0.9, 0.3], [0.1, 0.9, 0.3])))
    assert x.dtype == y.dtype == z.dtype == np.float64
    for got, want in zip(inverse_kinematics(u.astype(np.float32), f.astype(np.float32)),
                         inverse_kinematics(u.astype(np.float32).astype(float),
                                            f.astype(np.float32).astype(float)), strict=True):
        assert got.dtype == np.float64 and got == want
    fk = forward_kinematics(np.float32(20.0), np.float32(30.0), np.float32(40.0),
                            np.float32(50.0))
    assert fk[0].dtype == np.float64
    np.testing.assert_array_equal(fk[0], u)


def test_gamma_of_a_held_alpha_frame_is_measured_against_the_held_alpha():
    """Frame 1 points straight out (alpha unobservable, held at frame 0's): its gamma is
    computed against the held alpha's reference r0, not the frame's own (undefined) alpha."""
    sk = frames(pose_skeleton((40, 20, 30, 60), (0, 0, 0, 0)),
                 pose_skeleton((10, 88.0, 30, 60), (0, 0, 0, 0)))
    tr = arm_angles(sk, "right")
    assert tr.meta["singular"]["right_alpha"] == [1]
    u, f = arm_vectors(sk, "right")
    held = tr.column("right_alpha")[0]
    assert tr.column("right_alpha")[1] == held
    want = inverse_kinematics(u[1], f[1], alpha_override=held)[2]
    own = inverse_kinematics(u[1], f[1])[2]
    assert abs(want - own) > 1.0  # the two references differ here
    assert tr.column("right_gamma")[1] == pytest.approx(float(want), abs=1e-9)


def test_the_folded_and_sideways_thresholds_are_strict_too():
    """Exactly at 180 - singular_deg (theta) and at sin(singular_deg) (the upper arm's
    up/fwd projection) a sample is not singular; just inside, it is."""
    import math

    for t in np.linspace(170.0, 178.0, 400):
        sk = pose_skeleton((10, 20, 30, float(t)), (0, 0, 0, 0))
        theta = float(arm_angles(sk, "right").column("right_theta")[0])
        lim = 180.0 - theta
        if 180.0 - lim == theta:
            break
    else:
        pytest.fail("no exactly representable fold angle found")
    assert arm_angles(sk, "right", singular_deg=lim).meta["singular"]["right_gamma"] == []
    for b in np.linspace(80.0, 88.0, 800):
        sk = pose_skeleton((10, float(b), 30, 60), (0, 0, 0, 0))
        u, _f = arm_vectors(sk, "right")
        h = float(np.hypot(u[0, 1], u[0, 2]))
        lim = math.degrees(math.asin(h))
        if np.sin(np.radians(lim)) == h:
            break
    else:
        pytest.fail("no exactly representable sideways angle found")
    assert arm_angles(sk, "right", singular_deg=lim).meta["singular"]["right_alpha"] == []
    assert arm_angles(sk, "right", singular_deg=lim * (1 + 1e-9)).meta["singular"][
        "right_alpha"] == [0]
