"""Skeleton clean-up: gap filling, long-gap reports, resampling, smoothing, all in the meta."""

from __future__ import annotations

import numpy as np
import pytest

from zeno_session.capture import load_skeleton, preprocess
from zeno_session.capture.preprocess import fill_gaps, one_euro_smooth, resample, savgol_smooth
from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton


def linear_skeleton(t: np.ndarray) -> Skeleton:
    """Every joint moves on a straight line at constant speed: interpolation is exact."""
    J = len(REQUIRED_JOINTS)
    base = np.arange(J * 3, dtype=float).reshape(J, 3)
    vel = np.linspace(-1, 1, J * 3).reshape(J, 3)
    pos = base[None] + t[:, None, None] * vel[None]
    return Skeleton(t, REQUIRED_JOINTS, pos, np.ones((t.size, J)))


def truth(t: np.ndarray) -> np.ndarray:
    return linear_skeleton(np.asarray(t, float)).positions


def test_short_gap_is_filled_exactly_long_gap_stays_nan_and_is_reported():
    t = np.arange(90) / 30.0
    sk = linear_skeleton(t)
    pos = sk.positions.copy()
    w = REQUIRED_JOINTS.index("right_wrist")
    e = REQUIRED_JOINTS.index("left_elbow")
    pos[10:16, w] = np.nan        # 6 missing frames: 7/30 s between tracked neighbours
    pos[40:60, e] = np.nan        # 20 missing: 0.7 s
    sk = Skeleton(t, sk.joints, pos, np.where(np.isnan(pos[..., 0]), 0.0, 1.0))
    out = preprocess(sk, rate_hz=None)
    np.testing.assert_allclose(out.positions[10:16, w], truth(t)[10:16, w], atol=1e-12)
    assert (out.confidence[10:16, w] == 0).all()        # interpolated, not measured
    assert np.isnan(out.positions[40:60, e]).all()
    assert out.meta["long_gaps"] == [{"start_s": round(39 / 30, 6), "end_s": 2.0,
                                      "duration_s": round(21 / 30, 6), "joints": ["left_elbow"]}]
    assert out.meta["preprocess"]["filled_samples"] == 6
    rec = out.meta["preprocess"]
    assert rec["max_gap_s"] == 0.3 and rec["rate_hz"] == "native"


def test_max_gap_threshold_is_the_time_between_tracked_neighbours():
    t = np.arange(60) / 30.0
    sk = linear_skeleton(t)
    pos = sk.positions.copy()
    pos[20:28, 0] = np.nan  # 8 missing -> 9/30 = 0.3 s span: filled at 0.3, not at 0.29
    sk = Skeleton(t, sk.joints, pos, np.ones((60, len(sk.joints))))
    assert not np.isnan(preprocess(sk, rate_hz=None, max_gap_s=0.3).positions).any()
    assert np.isnan(preprocess(sk, rate_hz=None, max_gap_s=0.29).positions[20:28, 0]).all()
    assert np.isnan(preprocess(sk, rate_hz=None, max_gap_s=0).positions[20:28, 0]).all()


def test_resampling_irregular_frames_is_exact_for_linear_motion():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.02, 0.07, 80))
    t -= t[0]
    out = resample(linear_skeleton(t), 30.0)
    n = int(np.floor(t[-1] * 30 + 1e-9)) + 1
    np.testing.assert_allclose(out.time_s, np.arange(n) / 30.0)
    np.testing.assert_allclose(out.positions, truth(out.time_s), atol=1e-12)


def test_resampling_never_bridges_a_stretch_without_frames():
    # UTKinect-like: frames stop for 1 s (person lost), then resume
    t = np.concatenate([np.arange(0, 1.0, 0.1), np.arange(2.0, 3.0, 0.1)])
    sk = preprocess(linear_skeleton(t), rate_hz=20.0)
    inside = (sk.time_s > 0.9 + 1e-9) & (sk.time_s < 2.0 - 1e-9)
    assert inside.sum() == 21 and np.isnan(sk.positions[inside]).all()
    assert (sk.confidence[inside] == 0).all()
    ok = ~inside
    np.testing.assert_allclose(sk.positions[ok], truth(sk.time_s[ok]), atol=1e-12)
    gap = sk.meta["long_gaps"][0]
    assert gap["joints"] == ["*no frames*"] and gap["duration_s"] == pytest.approx(1.1)


def test_resample_nan_neighbour_spoils_only_its_interval():
    t = np.arange(10) / 10.0
    sk = linear_skeleton(t)
    pos = sk.positions.copy()
    pos[5, 0] = np.nan
    sk = Skeleton(t, sk.joints, pos, np.ones((10, len(sk.joints))))
    out = resample(sk, 20.0)
    bad = np.isnan(out.positions[:, 0, 0])
    np.testing.assert_allclose(out.time_s[bad], [0.45, 0.5, 0.55])
    assert not np.isnan(out.positions[:, 1]).any()


def test_native_none_returns_the_raw_frames(shared_data):
    raw = load_skeleton(shared_data / "labanotation-kinect-v2" / "Ges03_drawlines.csv")
    out = preprocess(raw, rate_hz=None, smooth="none")
    np.testing.assert_array_equal(out.time_s, raw.time_s)
    np.testing.assert_array_equal(out.positions, raw.positions)
    assert out.meta["preprocess"]["smooth"] == {"method": "none"}


def test_savgol_keeps_a_quadratic_and_removes_noise():
    t = np.arange(300) / 30.0
    sk = linear_skeleton(t)
    quad = sk.positions + 0.05 * (t ** 2)[:, None, None]
    clean = Skeleton(t, sk.joints, quad, sk.confidence)
    smoothed, params = savgol_smooth(clean)
    np.testing.assert_allclose(smoothed.positions, quad, atol=1e-9)  # order-2 fit is exact
    assert params == {"method": "savgol", "window_samples": 7,
                      "window_s": pytest.approx(7 / 30, abs=1e-6), "polyorder": 2}
    noise = np.random.default_rng(1).normal(0, 0.01, quad.shape)
    noisy = Skeleton(t, sk.joints, quad + noise, sk.confidence)
    err = savgol_smooth(noisy)[0].positions - quad
    assert err.std() < 0.7 * noise.std()


def test_savgol_leaves_nan_stretches_and_short_runs_alone():
    t = np.arange(40) / 30.0
    sk = linear_skeleton(t)
    pos = sk.positions.copy()
    pos[10:20, 0] = np.nan
    pos[22:25, 1] = np.nan
    sk = Skeleton(t, sk.joints, pos, np.ones((40, len(sk.joints))))
    out, _ = savgol_smooth(sk)
    assert np.isnan(out.positions[10:20, 0]).all()
    np.testing.assert_allclose(out.positions[~np.isnan(pos)], pos[~np.isnan(pos)], atol=1e-9)


def test_one_euro_constant_stays_constant_noise_shrinks_and_steps_converge():
    t = np.arange(600) / 30.0
    J = len(REQUIRED_JOINTS)
    const = np.ones((600, J, 3)) * 0.7
    out, params = one_euro_smooth(Skeleton(t, REQUIRED_JOINTS, const, np.ones((600, J))))
    np.testing.assert_allclose(out.positions, 0.7)
    assert params["method"] == "one-euro" and params["min_cutoff_hz"] == 1.0
    noise = np.random.default_rng(2).normal(0, 0.01, const.shape)
    out, _ = one_euro_smooth(Skeleton(t, REQUIRED_JOINTS, const + noise, np.ones((600, J))))
    assert (out.positions[30:] - 0.7).std() < 0.6 * noise.std()
    step = np.where(t[:, None, None] < 5, 0.0, 1.0) * np.ones((1, J, 3))
    out, _ = one_euro_smooth(Skeleton(t, REQUIRED_JOINTS, step, np.ones((600, J))))
    after = out.positions[t >= 5, 0, 0]
    assert 0 < after[0] < 1 and abs(after[30] - 1) < 1e-3   # converges within 1 s
    assert np.all(np.diff(after) >= -1e-12)                  # no overshoot-and-return


def test_one_euro_restarts_after_nan():
    t = np.arange(20) / 30.0
    J = len(REQUIRED_JOINTS)
    pos = np.zeros((20, J, 3))
    pos[10:] = 5.0
    pos[9] = np.nan
    out, _ = one_euro_smooth(Skeleton(t, REQUIRED_JOINTS, pos, np.ones((20, J))))
    assert np.isnan(out.positions[9]).all()
    np.testing.assert_allclose(out.positions[10:], 5.0)  # no lag carried over the gap


def test_msrc12_untracked_start_is_trimmed_and_two_second_gap_reported(shared_data):
    raw = load_skeleton(shared_data / "msrc-12" / "P1_1_1_p06.csv")
    out = preprocess(raw)
    rec = out.meta["preprocess"]
    assert rec["trimmed_untracked_frames"] == {"start": 20, "end": 0}
    assert rec["frames_in"] == 1027 and rec["rate_hz"] == 30.0
    assert out.time_s[0] == pytest.approx(raw.time_s[20])
    gaps = out.meta["long_gaps"]
    assert len(gaps) == 1 and gaps[0]["duration_s"] == pytest.approx(2.033564)
    inside = (out.time_s > gaps[0]["start_s"] + 1e-6) & (out.time_s < gaps[0]["end_s"] - 1e-6)
    assert inside.sum() >= 60 and np.isnan(out.positions[inside]).all()


def test_msr3d_resampled_from_assumed_15_to_30_hz(shared_data):
    raw = load_skeleton(shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt")
    out = preprocess(raw, rate_hz=30.0, smooth="savgol")
    assert len(out) == 2 * len(raw) - 1
    np.testing.assert_allclose(out.positions[::2], raw.positions, atol=0.03)  # savgol moves a bit
    assert out.meta["assumed_rate_hz"] == 15.0
    assert out.meta["preprocess"]["smooth"]["method"] == "savgol"


def test_bad_options_are_rejected():
    sk = linear_skeleton(np.arange(5) / 30.0)
    with pytest.raises(ValueError):
        preprocess(sk, smooth="kalman")
    with pytest.raises(ValueError):
        preprocess(sk, rate_hz=-3)
    with pytest.raises(ValueError):
        preprocess(sk, max_gap_s=float("nan"))


def test_fill_gaps_does_not_extrapolate_at_the_ends():
    t = np.arange(20) / 30.0
    sk = linear_skeleton(t)
    pos = sk.positions.copy()
    pos[:3, 2] = np.nan
    pos[-2:, 3] = np.nan
    out, gaps, filled = fill_gaps(Skeleton(t, sk.joints, pos, np.ones((20, len(sk.joints)))))
    assert filled == 0
    assert np.isnan(out.positions[:3, 2]).all() and np.isnan(out.positions[-2:, 3]).all()
    assert {tuple(g["joints"]) for g in gaps} == {(sk.joints[2],), (sk.joints[3],)}


def test_max_gap_zero_keeps_ordinary_frame_steps_and_only_blanks_dropped_frames():
    # ~30 frames/s with jitter; max_gap_s=0 turns off gap filling, but a normal step between
    # neighbouring frames is not a gap: resampling must still bridge it (regression: every
    # resampled sample was NaN and every step was reported as a long gap)
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.030, 0.036, 60))
    t -= t[0]
    t = np.delete(t, 30)                       # one dropped frame: a ~67 ms step
    out = preprocess(linear_skeleton(t), rate_hz=30.0, max_gap_s=0.0)
    bad = np.isnan(out.positions).any(axis=(1, 2))
    inside = (out.time_s > t[29] + 1e-9) & (out.time_s < t[30] - 1e-9)
    assert inside.any() and (bad == inside).all()
    np.testing.assert_allclose(out.positions[~bad], truth(out.time_s[~bad]), atol=1e-12)
    assert [g["joints"] for g in out.meta["long_gaps"]] == [["*no frames*"]]
    assert out.meta["long_gaps"][0]["start_s"] == pytest.approx(t[29], abs=1e-6)
    # native frames: nothing blanked, only the dropped frame reported
    native = preprocess(linear_skeleton(t), rate_hz=None, max_gap_s=0.0)
    assert not np.isnan(native.positions).any() and len(native.meta["long_gaps"]) == 1
    # the default 0.3 s bridges the dropped frame too
    assert not np.isnan(preprocess(linear_skeleton(t), rate_hz=30.0).positions).any()


def test_max_gap_zero_on_a_real_recording(shared_data):
    sk = load_skeleton(shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv")
    out = preprocess(sk, rate_hz=30.0, max_gap_s=0.0)
    steps = np.diff(sk.time_s)
    dropped = int(np.sum(steps > 0.05))        # the README's 67 ms steps
    assert len(out.meta["long_gaps"]) == dropped
    # only resampled samples inside a dropped-frame step are NaN (at most 2 per step)
    assert np.isnan(out.positions).any(axis=(1, 2)).sum() <= 2 * dropped


def test_resampling_a_resampled_skeleton_read_back_keeps_every_sample(tmp_path):
    # times written with 6 decimals (2.333333 for 70/30 s) must not lose the last sample
    from zeno_session.capture.readers import write_skeleton_csv

    once = preprocess(linear_skeleton(np.arange(71) / 30.0 + 0.0004), rate_hz=30.0)
    p = tmp_path / "skel.csv"
    write_skeleton_csv(once, p)
    back = load_skeleton(p)
    assert back.time_s[-1] < once.time_s[-1]            # rounded down by the CSV
    twice = preprocess(back, rate_hz=30.0)
    assert len(twice) == len(once) == 71
    np.testing.assert_allclose(twice.positions, once.positions, atol=2e-6)
    # a sample on a tracked frame next to a lost one stays tracked after the round trip
    pos = once.positions.copy()
    pos[40:50] = np.nan
    lost = Skeleton(once.time_s, once.joints, pos, np.where(np.isnan(pos[..., 0]), 0.0, 1.0))
    write_skeleton_csv(lost, p)
    again = preprocess(load_skeleton(p), rate_hz=30.0)
    np.testing.assert_array_equal(np.isnan(again.positions), np.isnan(pos))
