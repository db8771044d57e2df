"""SPEC §4 DMP: each equation on hand-computed cases, the rollout properties of issue 2
(reproduction, exact time scaling, start = goal, goal changes, amplitude, save/load), the
thesis Fig. 3.12–3.13 scenario, and reproduction of real recordings from ../shared/data."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.trajectories import smooth_demo, wave_demo
from hypothesis import given, settings
from hypothesis import strategies as st

from zeno_session import dmp as D
from zeno_session.dmp import DMP
from zeno_session.errors import InputError
from zeno_session.trajectory import AngleTrajectory, arm_columns

RIGHT = arm_columns("right")



def rmse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


# -- the equations one by one ----------------------------------------------------------------
def test_linear_phase_eq3_hand_values():
    s = D.phase([0.0, 0.5, 1.0, 2.0, 3.0], tau=2.0, alpha=1.0)
    assert s.tolist() == [1.0, 0.75, 0.5, 0.0, 0.0]  # s = max(0, 1 - t/tau)
    assert D.phase(1.0, tau=2.0, alpha=2.0) == 0.0
    assert D.phase_end(2.0, 1.0, "linear") == 2.0


def test_exponential_phase_option():
    s = D.phase([0.0, 1.0], tau=2.0, alpha=math.log(100), kind="exponential")
    assert s[0] == 1.0 and s[1] == pytest.approx(0.1)  # exp(-ln100 / 2)
    with pytest.raises(ValueError, match="phase"):
        D.phase(0.0, 1.0, 1.0, "cubic")


def test_basis_is_normalised_and_centres_follow_the_phase():
    c = D.basis_centers(25)
    assert c[0] == 1.0 and c[-1] == 0.0 and np.allclose(np.diff(c), -1 / 24)
    w = D.basis_widths(c, 100.0)
    assert np.allclose(w, 100.0)  # width is the thesis' h on the alpha = 1 linear phase
    psi = D.basis(np.linspace(0, 1, 50), c, w)
    assert np.allclose(psi.sum(axis=1), 1.0)
    # very narrow Gaussians far from every centre still normalise (no 0/0)
    narrow = D.basis(np.array([0.5 / 24]), c, np.full(25, 1e7))
    assert np.all(np.isfinite(narrow)) and narrow.sum() == pytest.approx(1.0)


def test_forcing_term_eq2_hand_computed():
    c = np.array([1.0, 0.0])
    h = np.array([1.0, 1.0])
    w = np.array([[2.0], [4.0]])
    s = 0.5  # psi_1 = psi_2 = exp(-0.25) -> f = s * (2 + 4) / 2 = 1.5
    assert D.forcing_term(np.array([s]), w, c, h)[0, 0] == pytest.approx(1.5)
    s = 1.0  # psi = (1, e^-1): f = (2 + 4/e) / (1 + 1/e)
    want = (2 + 4 / math.e) / (1 + 1 / math.e)
    assert D.forcing_term(np.array([s]), w, c, h)[0, 0] == pytest.approx(want)


def test_forcing_target_eq6_and_transformation_eq5_are_consistent():
    rng = np.random.default_rng(1)
    x, xd, xdd = rng.normal(size=(3, 7, 2))
    s = rng.uniform(size=7)
    x0, g = np.array([1.0, -2.0]), np.array([3.0, 0.5])
    K, Dm, tau = 100.0, 20.0, 1.7
    f = D.forcing_target(x, xd, xdd, s, x0, g, K, Dm, tau)
    # with v = tau x', eq. (5) driven by that f must give back the demonstrated acceleration
    xdot, vdot = D.transformation_derivative(x, tau * xd, s[:, None], f, x0, g, K, Dm, tau)
    assert np.allclose(xdot, xd)
    assert np.allclose(vdot / tau, xdd)  # v' = tau x''
    # hand case: x = g, v = 0, s = 0, f = 0 -> at rest
    a, b = D.transformation_derivative(np.array(1.0), np.array(0.0), 0.0, 0.0, 0.0, 1.0,
                                       K, Dm, 1.0)
    assert a == 0 and b == 0


# The rollout's accuracy is checked against references that share none of its code (the
# closed form with f = 0 and scipy's solve_ivp) in tests/unit/test_dmp_oracles.py.


def test_integrate_affine_is_the_recurrence_and_causal():
    """The prefix scan equals the literal recurrence z[k+1] = A z[k] + u[k] on a long run
    (10,000 steps, slow decay), and z[k] does not depend on inputs after k (bit for bit)."""
    rng = np.random.default_rng(3)
    A, B = D.step_map(0.001, 100.0, 20.0, 30.0)  # omega h = 3e-4: the slowest decay we meet
    n, C = 10_000, 3
    z0, q = rng.normal(size=(2, C)), 50 * rng.normal(size=(2 * n + 1, C))
    x, v = D.integrate_affine(A, B, z0, q)
    assert x.shape == v.shape == (n + 1, C)
    u = B[:, 0, None, None] * q[0:-1:2] + B[:, 1, None, None] * q[1::2] \
        + B[:, 2, None, None] * q[2::2]
    z, ref = z0.copy(), [z0.copy()]
    for k in range(n):
        z = A @ z + u[:, k]
        ref.append(z)
    ref = np.array(ref)  # (n+1, 2, C)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(x - ref[:, 0])) < 1e-12 * scale
    assert np.max(np.abs(v - ref[:, 1])) < 1e-12 * scale
    q2 = q.copy()
    q2[2 * 700 + 1:] += 1e3  # change every input from step 700 on
    x2, v2 = D.integrate_affine(A, B, z0, q2)
    assert np.array_equal(x2[:701], x[:701]) and np.array_equal(v2[:701], v[:701])
    assert not np.allclose(x2[702:], x[702:])


def test_fit_and_rollout_do_not_import_scipy():
    """`zeno-session run` start-up: scipy.signal alone costs about 1 s to import."""
    code = ("import sys, numpy as np\n"
            "from zeno_session.dmp import DMP\n"
            "from zeno_session.trajectory import AngleTrajectory\n"
            "t = np.arange(90) / 30\n"
            "for m in ('forcing', 'trajectory'):\n"
            "    DMP.fit(AngleTrajectory(t, ('a',), np.sin(t)[:, None]), method=m).rollout()\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] == 'scipy'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


# -- reproduction -------------------------------------------------------------------------------
def test_smooth_rest_to_rest_demo_reproduces_within_half_a_degree():
    demo = smooth_demo()
    model = DMP.fit(demo)
    assert model.params == {"n_basis": 25, "alpha": 1.0, "K": 100.0, "D": 20.0,
                            "phase": "linear", "width": pytest.approx(4 * math.log(2) * 576),
                            "method": "forcing"}
    ro = model.rollout()
    x = ro.trajectory.values[: len(demo)]
    err = rmse(x, demo.values)
    assert np.all(err <= 0.5), err
    assert np.all(err <= 0.01), err  # in fact far better on a smooth demo
    assert ro.settled_s is not None and ro.settled_s >= model.duration
    assert model.fit_rmse_deg == pytest.approx(dict(zip(RIGHT, err, strict=True)))


@pytest.mark.parametrize("kw", [{"phase": "exponential"}, {"method": "trajectory"}],
                         ids=["exponential-phase", "trajectory-method"])
def test_exponential_phase_and_trajectory_method_reproduce_too(kw):
    demo = smooth_demo()
    model = DMP.fit(demo, **kw)
    err = rmse(model.rollout().trajectory.values[: len(demo)], demo.values)
    assert np.all(err <= 0.5), (kw, err)


def test_exponential_phase_alpha_defaults_to_log_100():
    assert DMP.fit(smooth_demo(), phase="exponential").params["alpha"] == pytest.approx(
        math.log(100))


def test_shared_phase_multi_dof_equals_per_joint_fits():
    demo = smooth_demo()
    joint = DMP.fit(demo)
    for j, name in enumerate(RIGHT):
        single = DMP.fit(demo.select([name]))
        assert np.allclose(single.weights[:, 0], joint.weights[:, j], rtol=1e-9, atol=1e-9)


def test_start_equal_goal_wave_reproduces():
    demo = wave_demo()
    assert np.allclose(demo.values[0], demo.values[-1])
    model = DMP.fit(demo)
    ro = model.rollout()
    err = rmse(ro.trajectory.values[: len(demo)], demo.values)
    assert np.all(err <= 0.5), err
    assert np.max(np.abs(ro.trajectory.values[-1] - demo.values[0])) <= 0.1


# -- rollout parameters ---------------------------------------------------------------------------
def test_tau_2_is_the_tau_1_rollout_stretched_exactly():
    model = DMP.fit(smooth_demo())
    r1 = model.rollout(tau=1.0)
    r2 = model.rollout(tau=2.0)
    assert len(r1.trajectory) == len(r2.trajectory)
    assert np.allclose(r2.trajectory.time_s, 2 * r1.trajectory.time_s, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(r2.trajectory.values - r1.trajectory.values)) < 1e-9
    assert r2.settled_s == pytest.approx(2 * r1.settled_s, rel=1e-12)
    # with an explicit output step, the same holds for dt scaled with tau ...
    a = model.rollout(tau=1.0, dt=0.004)
    b = model.rollout(tau=2.0, dt=0.008)
    assert np.max(np.abs(a.trajectory.values - b.trajectory.values)) < 1e-9
    # ... and at a common fixed step it agrees with the stretched curve to interpolation error
    c = model.rollout(tau=2.0, dt=0.01)
    ref = np.column_stack([np.interp(c.trajectory.time_s, 2 * r1.trajectory.time_s,
                                     r1.trajectory.values[:, j]) for j in range(4)])
    n = min(len(ref), int(2 * r1.trajectory.duration / 0.01))
    assert np.max(np.abs(c.trajectory.values[:n] - ref[:n])) < 0.05


def test_new_goal_and_start_are_reached():
    model = DMP.fit(smooth_demo())
    ro = model.rollout(goal={"right_beta": -10.0, "right_theta": 60.0}, start={"right_alpha": 0})
    x = ro.trajectory.values
    assert x[0, 0] == 0.0
    assert ro.settled_s is not None
    want = [model.goal["right_alpha"], -10.0, model.goal["right_gamma"], 60.0]
    assert np.max(np.abs(x[-1] - want)) <= 0.1  # settle tolerance
    assert ro.meta["goal"]["right_beta"] == -10.0


def test_online_goal_change_mid_run_reaches_it_and_leaves_the_past_alone():
    model = DMP.fit(smooth_demo())
    base = model.rollout()
    t_c = 1.2
    ro = model.rollout(goal_change=(t_c, {"right_alpha": 90.0}))
    tb, xb = base.trajectory.time_s, base.trajectory.values
    before = ro.trajectory.time_s < t_c
    assert np.array_equal(ro.trajectory.values[before], xb[: before.sum()])
    assert abs(ro.trajectory.values[-1, 0] - 90.0) <= 0.1
    assert ro.settled_s is not None and ro.settled_s > tb[before.sum()]
    # the other joints keep their goals
    assert np.allclose(ro.trajectory.values[-1, 1:], xb[-1, 1:], atol=0.2)


def test_amplitude_scales_the_excursion_about_the_start_goal_line():
    model = DMP.fit(smooth_demo())
    x0 = model.rollout(amplitude=0.0).trajectory.values  # the spring following the straight line
    x1 = model.rollout().trajectory.values
    x15 = model.rollout(amplitude=1.5).trajectory.values
    n = min(len(x0), len(x1), len(x15))
    # eq. (5) is linear in f: the excursion about the amplitude-0 rollout scales exactly
    assert np.allclose(x15[:n] - x0[:n], 1.5 * (x1[:n] - x0[:n]), atol=1e-9)
    exc = np.max(np.abs(x1[:n] - x0[:n]), axis=0)
    assert np.all(exc > 5.0)  # a real excursion, not a flat line
    # per-joint amplitude touches only that joint
    xg = model.rollout(amplitude={"right_gamma": 1.5}).trajectory.values
    m = min(n, len(xg))
    assert np.allclose(xg[:m, [0, 1, 3]], x1[:m, [0, 1, 3]], atol=1e-12)
    assert np.allclose(xg[:m, 2] - x0[:m, 2], 1.5 * (x1[:m, 2] - x0[:m, 2]), atol=1e-9)


def test_amplitude_on_a_start_equal_goal_wave_scales_the_wave_about_its_start():
    model = DMP.fit(wave_demo())
    x1 = model.rollout().trajectory.values
    x15 = model.rollout(amplitude=1.5).trajectory.values
    n = min(len(x1), len(x15))
    start = x1[0]
    # the amplitude-0 rollout of a start = goal gesture stays at the start exactly
    assert np.allclose(model.rollout(amplitude=0.0).trajectory.values, start, atol=1e-9)
    assert np.allclose(x15[:n] - start, 1.5 * (x1[:n] - start), atol=1e-9)
    peak1 = np.max(np.abs(x1 - start), axis=0)[:3]
    peak15 = np.max(np.abs(x15 - start), axis=0)[:3]
    assert np.allclose(peak15 / peak1, 1.5, rtol=1e-6)


def _ranges(traj: AngleTrajectory) -> np.ndarray:
    return traj.values.max(axis=0) - traj.values.min(axis=0)


@pytest.mark.parametrize(("demo", "scale"), [
    (smooth_demo, {"right_alpha": 0.3, "right_beta": 1.4, "right_gamma": 0.5,
                   "right_theta": 0.6}),                   # start != goal, except gamma
    (wave_demo, {"right_alpha": 0.3, "right_beta": 0.5, "right_gamma": 1.5}),  # start = goal
])
def test_range_scale_reaches_the_range_it_aims_at_measured_on_the_rollout(demo, scale):
    model = DMP.fit(demo())
    base = model.rollout().trajectory
    ro = model.rollout(range_scale=scale).trajectory
    want = np.array([scale.get(c, 1.0) for c in RIGHT])
    r0, r1 = _ranges(base), _ranges(ro)
    # the ranges, measured: r x the unscaled range, up to where each run is cut once settled
    # (settle_tol_deg = 0.1 deg of the goal, absolute)
    np.testing.assert_allclose(r1, want * r0, atol=2 * 0.1)
    assert np.all(np.abs(r1 - want * r0) <= 0.01 * want * r0 + 1e-9)
    # exactly start + r (unscaled - start) sample for sample
    n = min(len(base), len(ro))
    x0 = base.values[0]
    np.testing.assert_allclose(ro.values[:n] - x0, want * (base.values[:n] - x0), atol=1e-9)
    # the end of a start != goal joint moves with its range: start + r (goal - start)
    start, goal = np.array(list(model.start.values())), np.array(list(model.goal.values()))
    np.testing.assert_allclose(ro.values[-1], start + want * (goal - start), atol=0.2)
    assert ro.meta["dmp_rollout"]["range_scale"] == {c: scale.get(c, 1.0) for c in RIGHT}


def test_a_weight_amplitude_cannot_shrink_a_start_to_goal_joint_but_range_scale_can():
    # theta of smooth_demo is a pure 5 -> 35 deg rise: scaling the weights (thesis Fig.
    # 5.22) only scales the excursion about the start -> goal line, the range stays ~30 deg
    model = DMP.fit(smooth_demo())
    r1 = _ranges(model.rollout().trajectory)[3]
    weights = _ranges(model.rollout(amplitude=0.3).trajectory)[3]
    ranged = _ranges(model.rollout(range_scale={"right_theta": 0.3}).trajectory)[3]
    assert weights / r1 > 0.9
    assert ranged / r1 == pytest.approx(0.3, rel=1e-3)
    with pytest.raises(ValueError, match="range_scale"):
        model.rollout(range_scale={"right_theta": -1.0})
    with pytest.raises(ValueError, match="range_scale"):
        model.rollout(range_scale={"left_theta": 0.5})


def test_runs_past_tau_until_settled_or_the_cap():
    model = DMP.fit(smooth_demo())
    ro = model.rollout(goal={"right_alpha": 100.0})
    T = model.duration
    assert ro.settled_s is not None and T < ro.settled_s < 3 * T
    # settled means it stays within tolerance afterwards: check on a longer run
    long = model.rollout(goal={"right_alpha": 100.0}, settle_tol_deg=0.0, max_time_factor=4)
    after = long.trajectory.time_s >= ro.settled_s - 1e-12
    assert np.max(np.abs(long.trajectory.values[after, 0] - 100.0)) <= 0.1
    capped = model.rollout(goal={"right_alpha": 100.0}, max_time_factor=1.05)
    assert capped.settled_s is None
    assert capped.trajectory.duration == pytest.approx(1.05 * T, abs=model.dt)


@pytest.mark.parametrize("z", [0.5, -0.5])
def test_thesis_fig_3_12_and_3_13_goal_scenario(z):
    """A 3-DOF demo from [0,0,0] to [1,1,0]; goals [1,1,0.5] and [1,1,-0.5] set before the run
    (Fig. 3.12) and switched to after 1/5 of the run (Fig. 3.13) are reached."""
    t = np.linspace(0, 1.0, 1001)
    u = t
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    vals = np.column_stack([mj + 0.2 * np.sin(2 * np.pi * u) * np.sin(np.pi * u),
                            mj - 0.2 * np.sin(np.pi * u) ** 2,
                            0.3 * np.sin(2 * np.pi * u) * np.sin(np.pi * u) ** 2])
    model = DMP.fit(AngleTrajectory(t, ("x", "y", "z"), vals))
    assert max(model.fit_rmse_deg.values()) <= 1e-3
    pre = model.rollout(goal={"z": z}, settle_tol_deg=1e-3)
    assert pre.settled_s is not None
    assert np.allclose(pre.trajectory.values[-1], [1, 1, z], atol=1e-3)
    online = model.rollout(goal_change=(0.2, {"z": z}), settle_tol_deg=1e-3)
    assert online.settled_s is not None
    assert np.allclose(online.trajectory.values[-1], [1, 1, z], atol=1e-3)
    # until 1/5 of the run it is the original trajectory
    k = int(np.sum(online.trajectory.time_s < 0.2))
    assert np.allclose(online.trajectory.values[:k], vals[:k], atol=1e-3)


def test_width_refit_reproduces_the_thesis_smoothing_effect():
    demo = wave_demo()
    model = DMP.fit(demo)
    same = model.with_width(model.params["width"])
    assert np.array_equal(same.weights, model.weights)
    errs = {h: max(model.with_width(h).fit_rmse_deg.values()) for h in (1, 5, 10, 50)}
    # thesis Fig. 5.17-5.21: a small h keeps only the low frequencies (measured: 9.8, 2.4,
    # 0.24, 0.02 deg for h = 1, 5, 10, 50 on this 3-cycle wave)
    assert errs[1] > 5.0 and errs[1] > errs[5] > errs[10] > errs[50]
    assert errs[50] < 0.1
    assert model.with_width(10).params["width"] == 10.0


# -- NaN and bad input -------------------------------------------------------------------------
def test_nan_interior_interpolated_edges_held_and_recorded():
    demo = smooth_demo()
    vals = demo.values.copy()
    vals[100:110, 0] = np.nan
    vals[:3, 1] = np.nan
    vals[-2:, 2] = np.nan
    model = DMP.fit(AngleTrajectory(demo.time_s, RIGHT, vals))
    stored = model.demonstration.values
    assert np.allclose(stored[100:110, 0], np.interp(demo.time_s[100:110],
                       demo.time_s[[99, 110]], vals[[99, 110], 0]))
    assert np.all(stored[:3, 1] == vals[3, 1])
    assert np.all(stored[-2:, 2] == vals[-3, 2])
    assert model.meta["demo"]["filled_samples"] == {"right_alpha": 10, "right_beta": 3,
                                                    "right_gamma": 2}


def test_uneven_timestamps_are_resampled_at_the_median_rate():
    """Camera frames arrive unevenly: the demonstration is resampled (linearly) to a uniform
    grid at the median rate, starting at 0 s, and the report says so."""
    demo = smooth_demo(n=181, T=3.0)
    rng = np.random.default_rng(5)
    t = 10.0 + demo.time_s + np.concatenate([[0.0], rng.uniform(-4e-3, 4e-3, 179), [0.0]])
    model = DMP.fit(AngleTrajectory(t, RIGHT, demo.values))
    rep = model.meta["demo"]
    assert rep["resampled"] is True
    step = float(np.median(np.diff(t)))
    assert rep["rate_hz"] == pytest.approx(1.0 / step)
    assert model.dt == pytest.approx(step, rel=1e-9)
    n = int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1
    assert len(model.demo_time_s) == n and model.demo_time_s[0] == 0.0
    for j in range(4):  # independent truth: np.interp on the original samples
        want = np.interp(model.demo_time_s, t - t[0], demo.values[:, j])
        np.testing.assert_allclose(model.demo_values[:, j], want, rtol=0, atol=1e-9)
    assert max(model.fit_rmse_deg.values()) < 1.0
    assert DMP.fit(demo).meta["demo"]["resampled"] is False


@pytest.mark.parametrize(("change", "match"), [
    (lambda v: v[:, 1].fill(np.nan), "right_beta has no tracked samples"),
    (lambda v: v[:200, 1].fill(np.nan), "right_beta is tracked in only"),
])
def test_untrackable_joint_is_refused(change, match):
    demo = smooth_demo()
    vals = demo.values.copy()
    change(vals)
    with pytest.raises(InputError, match=match):
        DMP.fit(AngleTrajectory(demo.time_s, RIGHT, vals, {"source": "demo.csv"}))


def test_angle_wrapping_at_180_is_unwrapped_and_recorded():
    t = np.linspace(0, 2, 121)
    cont = 150 + 60 * np.sin(np.pi * t / 2) ** 2  # 150 -> 210 -> 150 degrees
    wrapped = (cont + 180) % 360 - 180  # as IK reports it: (-180, 180]
    model = DMP.fit(AngleTrajectory(t, ("right_gamma",), wrapped[:, None]))
    assert model.meta["demo"]["unwrapped"] == {"right_gamma": 2}
    assert np.allclose(model.demo_values[:, 0], cont)
    assert max(model.fit_rmse_deg.values()) < 0.5


def test_too_few_samples():
    demo = smooth_demo()
    with pytest.raises(InputError, match="needs at least 5"):
        DMP.fit(AngleTrajectory(demo.time_s[:4], RIGHT, demo.values[:4]))


@pytest.mark.parametrize("kw", [{"n_basis": 0}, {"n_basis": 2.5}, {"K": -1.0}, {"width": 0.0},
                                {"phase": "cubic"}, {"method": "magic"}, {"D": float("nan")}],
                         ids=str)
def test_bad_fit_parameters_are_value_errors(kw):
    with pytest.raises(ValueError):
        DMP.fit(smooth_demo(), **kw)


@pytest.mark.parametrize(("kw", "param"), [
    ({"n_basis": 501}, "n_basis"), ({"n_basis": 2.5}, "n_basis"), ({"K": -1.0}, "K"),
    ({"D": float("nan")}, "D"), ({"width": 0.0}, "width"), ({"alpha": 1.5}, "alpha"),
    ({"phase": "cubic"}, "phase"), ({"method": "magic"}, "method"),
    ({"alpha": 1e6, "phase": "exponential"}, "alpha")], ids=str)
def test_each_refusal_names_its_parameter(kw, param):
    # the CLI turns the parameter into the option
    with pytest.raises(D.ParameterError) as ei:
        DMP.fit(smooth_demo(), **kw)
    assert ei.value.param == param, kw


@pytest.fixture(scope="module")
def smooth_model() -> DMP:
    return DMP.fit(smooth_demo())


@pytest.mark.parametrize("kw", [
    {"tau": 0}, {"goal": {"left_alpha": 1}}, {"amplitude": {"nope": 2}},
    {"max_time_factor": 0.5}, {"goal_change": (1.0,)}, {"dt": -1},
    {"goal_change": (100.0, {"right_beta": 1.0})}, {"amplitude": "big"}], ids=str)
def test_bad_rollout_parameters_are_value_errors(smooth_model, kw):
    with pytest.raises(ValueError):
        smooth_model.rollout(**kw)


def test_short_coarse_demo_does_not_blow_up():
    """26 samples for 25 basis functions (MSR-like 15 fps): the fit stays bounded."""
    t = np.arange(26) / 15.0
    vals = np.column_stack([40 * np.sin(np.pi * t / t[-1]) ** 2, 30 * t / t[-1]])
    model = DMP.fit(AngleTrajectory(t, ("a", "b"), vals))
    err = max(model.fit_rmse_deg.values())
    assert err < 0.05 * 40


# -- JSON --------------------------------------------------------------------------------------
def test_save_load_gives_an_identical_rollout(tmp_path: Path):
    demo = smooth_demo()
    vals = demo.values.copy()
    vals[5:8, 3] = np.nan
    model = DMP.fit(AngleTrajectory(demo.time_s, RIGHT, vals), n_basis=30, width=900.0)
    path = tmp_path / "m.json"
    model.save(path)
    d = json.loads(path.read_text())
    assert d["format"] == "zeno-session.dmp" and d["version"] == 1
    back = DMP.load(path)
    assert back.columns == model.columns and back.params == model.params
    assert np.array_equal(back.weights, model.weights)
    kw = {"tau": 1.3, "goal": {"right_beta": 5.0}, "amplitude": 1.2,
          "goal_change": (1.0, {"right_theta": 20.0})}
    a, b = model.rollout(**kw), back.rollout(**kw)
    assert np.array_equal(a.trajectory.values, b.trajectory.values)
    assert a.settled_s == b.settled_s
    # refits work after load (the demonstration is stored)
    assert np.array_equal(back.with_width(300).weights, model.with_width(300).weights)
    assert back.meta["demo"]["filled_samples"] == {"right_theta": 3}


def _write_bad_model(path: Path, good: dict) -> None:
    """The file a case of `test_load_refuses_bad_files` names (by its file name)."""
    contents = {
        "text.json": "hello",
        "list.json": "[1, 2]",
        "other.json": json.dumps({"format": "something-else"}),
        "version.json": json.dumps({**good, "version": 2}),
        "weights.json": json.dumps({**good, "weights": {c: [1.0] for c in RIGHT}}),
        "keys.json": json.dumps({k: v for k, v in good.items() if k != "params"}),
        "empty.json": "  \n",
    }
    if path.name == "folder.json":
        path.mkdir()
    elif path.name == "binary.json":
        path.write_bytes(b"\x00\x01{}")
    elif path.name in contents:
        path.write_text(contents[path.name])


# the last three are the shared input-file checks (zeno_session.inputfile), on models too
@pytest.mark.parametrize(("name", "msg"), [
    ("missing.json", "no such file"), ("text.json", "not JSON"),
    ("list.json", "not a DMP model"), ("other.json", "not a DMP model"),
    ("version.json", "version 2 is not supported"), ("weights.json", "malformed"),
    ("keys.json", "missing 'params'"),
    ("folder.json", "is a directory"), ("empty.json", "empty file"),
    ("binary.json", "binary data")])
def test_load_refuses_bad_files(tmp_path: Path, smooth_model: DMP, name: str, msg: str):
    p = tmp_path / name
    _write_bad_model(p, smooth_model.to_dict())
    with pytest.raises(InputError, match=msg) as ei:
        DMP.load(p)
    assert ei.value.source == str(p)


def test_load_reads_a_model_after_a_bom(tmp_path: Path, smooth_model: DMP):
    bom = tmp_path / "bom.json"  # a BOM (Windows editors) does not stop a good model loading
    bom.write_bytes(b"\xef\xbb\xbf" + json.dumps(smooth_model.to_dict()).encode())
    assert np.array_equal(DMP.load(bom).weights, smooth_model.weights)


# -- real recordings ------------------------------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def spec3_right_arm(P: dict[str, np.ndarray]) -> np.ndarray:
    """SPEC §3 right-arm angles (deg), self-contained (the kinematics module is elsewhere)."""
    X = _unit(P["rs"] - P["ls"])
    up = (P["ls"] + P["rs"]) / 2 - (P["lh"] + P["rh"]) / 2
    Y = _unit(up - np.sum(up * X, -1, keepdims=True) * X)
    Z = np.cross(Y, X)

    def comp(v):
        return np.stack([np.sum(v * X, -1), np.sum(v * Y, -1), np.sum(v * Z, -1)], -1)

    u, f = comp(_unit(P["re"] - P["rs"])), comp(_unit(P["rw"] - P["re"]))
    alpha = np.arctan2(u[:, 2], -u[:, 1])
    beta = np.arcsin(np.clip(u[:, 0], -1, 1))
    theta = np.arccos(np.clip(np.sum(u * f, -1), -1, 1))
    p = f - np.sum(f * u, -1, keepdims=True) * u
    r0 = np.stack([np.zeros_like(alpha), np.sin(alpha), np.cos(alpha)], -1)
    gamma = np.arctan2(np.sum(np.cross(r0, p) * u, -1), np.sum(r0 * p, -1))
    return np.degrees(np.stack([alpha, beta, gamma, theta], -1))


def labanotation(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rows = [line.split(",")[:101] for line in path.read_text().splitlines() if line.strip()]
    a = np.array(rows, dtype=float)
    J = a[:, 1:].reshape(len(a), 25, 4)[:, :, :3]
    names = {"ls": 4, "rs": 8, "re": 9, "rw": 10, "lh": 12, "rh": 16}
    return (a[:, 0] - a[0, 0]) / 1e7, {k: J[:, i] for k, i in names.items()}


def msr(path: Path, fps: float = 15.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    a = np.loadtxt(path).reshape(-1, 20, 4)[:, :, :3]
    names = {"ls": 1, "rs": 2, "re": 9, "rw": 11, "lh": 5, "rh": 6}
    return np.arange(len(a)) / fps, {k: a[:, i - 1] for k, i in names.items()}


def _pct_of_range(model: DMP) -> np.ndarray:
    demo = model.demo_values
    err = np.array(list(model.fit_rmse_deg.values()))
    return 100 * err / np.ptp(demo, axis=0)


LABAN = ("Ges01_wavehand.csv", "Ges03_drawlines.csv", "Ges04_comehere.csv",
         "Ges06_chickenwing.csv")


@pytest.mark.parametrize("name", LABAN)
def test_real_kinect_v2_gestures_reproduce(shared_data: Path, name: str):
    """Measured (max over the four right-arm joints, % of the joint's range): thesis fit N = 25
    on the raw angles 6.4-8.6 %; the same recording smoothed (Savitzky-Golay 11/3) and fitted
    by trajectory least squares with N = 50 (these are 5-7 s multi-stroke gestures): <= 1.2 %."""
    from scipy.signal import savgol_filter

    t, P = labanotation(shared_data / "labanotation-kinect-v2" / name)
    A = spec3_right_arm(P)
    raw = DMP.fit(AngleTrajectory(t, RIGHT, A))
    assert np.all(_pct_of_range(raw) <= 10.0), _pct_of_range(raw)
    smooth = AngleTrajectory(t, RIGHT, savgol_filter(A, 11, 3, axis=0))
    best = DMP.fit(smooth, n_basis=50, method="trajectory")
    assert np.all(_pct_of_range(best) <= 3.0), _pct_of_range(best)
    # trajectory least squares is the optimum of the same error, so never worse
    thesis = DMP.fit(smooth, n_basis=50)
    assert np.all(_pct_of_range(best) <= _pct_of_range(thesis) + 1e-9)


@pytest.mark.parametrize("name", LABAN)
def test_real_gestures_through_the_project_angle_pipeline(shared_data: Path, name: str):
    """The same recordings through `capture.angles_from_source` (30 Hz, Savitzky-Golay on the
    skeleton). Measured max % of range: thesis fit N = 25 5.8-8.3; trajectory N = 50 1.2-2.5."""
    capture = pytest.importorskip("zeno_session.capture")
    _, traj = capture.angles_from_source(shared_data / "labanotation-kinect-v2" / name,
                                         side="right", rate_hz=30.0, smooth="savgol")
    assert np.all(_pct_of_range(DMP.fit(traj)) <= 10.0)
    best = DMP.fit(traj, n_basis=50, method="trajectory")
    assert np.all(_pct_of_range(best) <= 3.0), _pct_of_range(best)


@pytest.mark.parametrize("name", ["a01_s01_e01", "a01_s03_e01", "a09_s01_e01",
                                  "a09_s02_e01", "a09_s03_e01"])
def test_real_msr_single_strokes_reproduce_with_n25(shared_data: Path, name: str):
    """One arm wave / circle (~3 s, 15 fps) with the thesis' N = 25: smoothed (SG 5/3) and
    fitted by trajectory least squares <= 3 % of every joint's range (measured 0.3-2.6 %);
    the thesis fit on the raw angles stays within 12 % (measured 2.3-11.9 %)."""
    from scipy.signal import savgol_filter

    t, P = msr(shared_data / "msr-action3d" / f"{name}_skeleton3D.txt")
    A = spec3_right_arm(P)
    raw = DMP.fit(AngleTrajectory(t, RIGHT, A))
    assert np.all(_pct_of_range(raw) <= 12.0), _pct_of_range(raw)
    best = DMP.fit(AngleTrajectory(t, RIGHT, savgol_filter(A, 5, 3, axis=0)),
                   method="trajectory")
    assert np.all(_pct_of_range(best) <= 3.0), _pct_of_range(best)


# -- properties over random models -----------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(st.integers(3, 40), st.floats(10.0, 400.0), st.floats(0.5, 2.0),
       st.sampled_from(["linear", "exponential"]), st.floats(0.3, 3.0), st.floats(-2.0, 2.0),
       st.integers(0, 2**31 - 1))
def test_time_scaling_and_amplitude_hold_for_any_model(n_basis, K, zeta, kind, tau, amp, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(80) / 40.0
    vals = np.cumsum(rng.normal(size=(80, 2)), axis=0)
    model = DMP.fit(AngleTrajectory(t, ("a", "b"), vals), n_basis=n_basis, K=K,
                    D=2 * zeta * math.sqrt(K), phase=kind)
    r1, rk = model.rollout(), model.rollout(tau=tau)
    assert len(r1.trajectory) == len(rk.trajectory)
    assert np.allclose(rk.trajectory.time_s, tau * r1.trajectory.time_s, rtol=1e-12, atol=1e-12)
    scale = 1 + np.max(np.abs(r1.trajectory.values))
    assert np.max(np.abs(rk.trajectory.values - r1.trajectory.values)) < 1e-9 * scale
    kw = {"settle_tol_deg": 0.0, "max_time_factor": 1.5}
    x0 = model.rollout(amplitude=0.0, **kw).trajectory.values
    x1 = model.rollout(**kw).trajectory.values
    xa = model.rollout(amplitude=amp, **kw).trajectory.values
    assert np.allclose(xa - x0, amp * (x1 - x0), atol=1e-9 * scale * (1 + abs(amp)))
