"""Independent references for the DMP rollout (issue 18): thesis eq. (5) solved by
`scipy.integrate.solve_ivp` (DOP853, tolerances 1e-12) and, with f = 0, in closed form.

Written from the equations, not from `zeno_session.dmp`: eq. (5)
``tau v' = K(g - x) - D v - K(g - x0) s + K f(s)``, ``tau x' = v``, eq. (3)
``s = max(0, 1 - alpha t / tau)`` (or ``exp(-alpha t / tau)``) and eq. (2)
``f(s) = s sum_i psi_i w_i / sum_i psi_i``, ``psi_i = exp(-h_i (s - c_i)^2)``. Only the
learnt numbers (weights, centres c_i, widths h_i, start, goal) come from the model.
Used by tests/unit/test_dmp_oracles.py and benchmarks/bench_dmp.py.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def _phase(t: float, tau: float, alpha: float, kind: str) -> float:
    if kind == "linear":
        return max(0.0, 1.0 - alpha * t / tau)
    return math.exp(-alpha * t / tau)


def solve_ivp_rollout(model, times: np.ndarray, tau: float = 1.0) -> np.ndarray:
    """x(t) of eq. (5) from rest at the model's start towards its goal, at `times`.

    For the linear phase the integration is split where s reaches 0 (there f and the
    phase term switch off, a kink the adaptive steps would otherwise straddle).
    """
    from scipy.integrate import solve_ivp

    p = model.params
    K, Dm, alpha, kind = p["K"], p["D"], p["alpha"], p["phase"]
    tau_s = tau * model.duration
    w, c, h = model.weights, model.centers, model.widths
    x0 = np.array(list(model.start.values()))
    g = np.array(list(model.goal.values()))
    n = x0.size

    def rhs(t, z):
        x, v = z[:n], z[n:]
        s = _phase(t, tau_s, alpha, kind)
        e = -h * (s - c) ** 2
        psi = np.exp(e - e.max())  # the ratio of eq. (2) is unchanged; no 0/0 far from every c_i
        f = s * (psi @ w) / psi.sum() if s > 0 else np.zeros(n)
        vdot = (K * (g - x) - Dm * v - K * (g - x0) * s + K * f) / tau_s
        return np.concatenate([v / tau_s, vdot])

    t_end = float(times[-1])
    cuts = [0.0, t_end]
    if kind == "linear" and tau_s / alpha < t_end:
        cuts = [0.0, tau_s / alpha, t_end]
    out = np.empty((len(times), n))
    z = np.concatenate([x0, np.zeros(n)])
    for a, b in itertools.pairwise(cuts):
        sol = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-12, atol=1e-12,
                        dense_output=True)
        assert sol.success, sol.message
        sel = (times >= a) & (times <= b)
        out[sel] = sol.sol(times[sel])[:n].T
        z = sol.y[:, -1]
    return out


def closed_form_f0(times: np.ndarray, x0: np.ndarray, g: np.ndarray, K: float,
                   tau_s: float) -> np.ndarray:
    """x(t) of eq. (5) with f = 0, critical damping D = 2 sqrt(K), linear phase, alpha = 1.

    With e = x - g, omega = sqrt(K) / tau_s and c = g - x0, eq. (5) is
    e'' + 2 omega e' + omega^2 e = -omega^2 c (1 - t / tau_s) for t < tau_s, e(0) = -c,
    e'(0) = 0: e = a + b t + (C1 + C2 t) exp(-omega t) with b = c / tau_s,
    a = -c - 2b / omega, C1 = -c - a, C2 = omega C1 - b. After tau_s (s = 0) the free
    critically damped decay from e(tau_s), e'(tau_s): (e_T + (e'_T + omega e_T) u) exp(-omega u).
    """
    omega = math.sqrt(K) / tau_s
    c = (g - x0)[None, :]
    t = np.asarray(times, dtype=float)[:, None]
    b = c / tau_s
    a = -c - 2 * b / omega
    C1 = -c - a
    C2 = omega * C1 - b

    def e(tt):
        return a + b * tt + (C1 + C2 * tt) * np.exp(-omega * tt)

    def de(tt):
        return b + (C2 - omega * (C1 + C2 * tt)) * np.exp(-omega * tt)

    eT, dT = e(tau_s), de(tau_s)
    u = np.maximum(t - tau_s, 0.0)
    late = (eT + (dT + omega * eT) * u) * np.exp(-omega * u)
    return g[None, :] + np.where(t < tau_s, e(np.minimum(t, tau_s)), late)


def rk4_error_bound(amplitude: float, omega_h: float) -> float:
    """Bound on classical RK4's global error for eq. (5)'s linear oscillator (f smooth).

    One step's local error on a mode exp(-omega t) is the Taylor remainder (omega h)^5 / 120
    of the state; the errors of ~4 / omega of time (4 / (omega h) steps) add up before the
    critically damped response has decayed, so the global error is about
    4 (omega h)^4 / 120 times the motion's amplitude.
    """
    return amplitude * 4.0 * omega_h ** 4 / 120.0
