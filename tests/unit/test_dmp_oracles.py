"""The DMP rollout against references that do not use its code (issue 18): the closed-form
solution of eq. (5) with f = 0, and scipy's solve_ivp (DOP853, tolerances 1e-12) on eq. (5)
written out from the thesis (tests/helpers/dmp_oracle.py). Tolerances come from classical RK4's
known error — the bound `rk4_error_bound` and its fourth order: halving the step divides
the error by 2^4 = 16 — not from an earlier run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.dmp_oracle import closed_form_f0, rk4_error_bound, solve_ivp_rollout
from helpers.trajectories import smooth_demo, wave_demo

from zeno_session.dmp import DMP


def _without_forcing(model: DMP) -> DMP:
    return DMP(model.columns, model.params, np.zeros_like(model.weights), model.demo_time_s,
               model.demo_values, model.meta)


def _omega_h(model: DMP, ro, tau: float = 1.0) -> float:
    return math.sqrt(model.params["K"]) / (tau * model.duration) * ro.meta["dt"] \
        / ro.meta["substeps"]


def _ends(model: DMP) -> tuple[np.ndarray, np.ndarray]:
    return np.array(list(model.start.values())), np.array(list(model.goal.values()))


@pytest.mark.parametrize("n", [31, 301])  # 10 Hz (4 RK4 sub-steps per sample) and 100 Hz
def test_f0_rollout_is_the_closed_form(n):
    model = _without_forcing(DMP.fit(smooth_demo(n, 3.0)))
    ro = model.rollout(settle_tol_deg=0.0)  # the whole 3 x tau run
    t, x = ro.trajectory.time_s, ro.trajectory.values
    x0, g = _ends(model)
    ref = closed_form_f0(t, x0, g, model.params["K"], model.duration)
    assert model.params["D"] == 2 * math.sqrt(model.params["K"])  # the closed form's case
    bound = rk4_error_bound(np.max(np.abs(g - x0)), _omega_h(model, ro))
    assert np.max(np.abs(x - ref)) <= bound
    # the two references agree with each other far below that bound
    assert np.max(np.abs(solve_ivp_rollout(model, t) - ref)) <= 1e-8


def test_f0_error_falls_with_the_fourth_power_of_the_step():
    """RK4 is fourth order: with one sub-step per sample, the 0.02 s rollout's error is
    16 times the 0.01 s one's (12–20 allowing for the next term)."""
    model = _without_forcing(DMP.fit(smooth_demo(301, 3.0)))
    x0, g = _ends(model)
    errs = []
    for dt in (0.01, 0.02):
        ro = model.rollout(settle_tol_deg=0.0, dt=dt)
        assert ro.meta["substeps"] == 1
        ref = closed_form_f0(ro.trajectory.time_s, x0, g, model.params["K"], model.duration)
        errs.append(np.max(np.abs(ro.trajectory.values - ref)))
    assert 12.0 <= errs[1] / errs[0] <= 20.0, errs


def _forcing_omega(model: DMP, tau: float = 1.0) -> float:
    """The forcing term's fastest rate: a Gaussian of eq. (2) has standard deviation
    1/sqrt(2 h) in s, i.e. tau_s/sqrt(2 h) in time (linear phase, alpha = 1)."""
    tau_s = tau * model.duration
    return max(math.sqrt(model.params["K"]) / tau_s,
               math.sqrt(2 * float(np.max(model.widths))) / tau_s)


@pytest.mark.parametrize(("demo", "kw", "tau"), [
    (smooth_demo, {}, 1.0),
    (smooth_demo, {}, 2.0),
    (wave_demo, {}, 1.0),
    (smooth_demo, {"phase": "exponential"}, 1.0),
])
def test_rollout_with_forcing_matches_solve_ivp(demo, kw, tau):
    """Within the RK4 bound, and equal to RK4's own error estimate: for a fourth-order
    method with steps h and r h, x_h - x_exact ~ (x_rh - x_h) / (r^4 - 1) (Richardson),
    here within a factor 1.5."""
    model = DMP.fit(demo(), **kw)
    ro = model.rollout(tau=tau, settle_tol_deg=0.0)
    t, x = ro.trajectory.time_s, ro.trajectory.values
    ref = solve_ivp_rollout(model, t, tau=tau)
    h = ro.meta["dt"] / ro.meta["substeps"]
    amplitude = float(np.max(np.ptp(ref, axis=0)))
    err = np.abs(x - ref)
    assert np.max(err) <= rk4_error_bound(amplitude, _forcing_omega(model, tau) * h)
    coarse = model.rollout(tau=tau, settle_tol_deg=0.0, dt=2 * ro.meta["dt"])
    r = 2 * ro.meta["substeps"] / coarse.meta["substeps"]  # its step is r h
    assert r > 1.2
    n = len(coarse.trajectory)
    estimate = np.abs(coarse.trajectory.values - x[: 2 * n - 1: 2]) / (r**4 - 1)
    assert np.max(estimate) / 1.5 <= np.max(err[: 2 * n - 1: 2]) <= 1.5 * np.max(estimate)


def test_rollout_with_forcing_is_fourth_order():
    model = DMP.fit(smooth_demo(301, 3.0))
    errs = []
    for dt in (0.01, 0.02):
        ro = model.rollout(settle_tol_deg=0.0, dt=dt)
        assert ro.meta["substeps"] == 1
        errs.append(np.max(np.abs(ro.trajectory.values
                                  - solve_ivp_rollout(model, ro.trajectory.time_s))))
    assert 12.0 <= errs[1] / errs[0] <= 20.0, errs


def test_the_substep_guard_holds_the_error_of_omega_h_0_1():
    """A stiff, coarse case where only the omega h <= 0.1 sub-step rule (not the basis
    rule, n_basis = 2) decides the step: the error stays within RK4's bound at omega h =
    0.1; one step per 0.1 s sample (omega h = 0.67) would be ~(6.7)^4 = 2000 times larger."""
    model = _without_forcing(DMP.fit(smooth_demo(31, 3.0), n_basis=2, K=400.0, D=40.0))
    ro = model.rollout(settle_tol_deg=0.0)
    x0, g = _ends(model)
    ref = closed_form_f0(ro.trajectory.time_s, x0, g, 400.0, model.duration)
    assert _omega_h(model, ro) <= 0.1
    assert np.max(np.abs(ro.trajectory.values - ref)) <= rk4_error_bound(
        np.max(np.abs(g - x0)), 0.1)
