"""The DMP equations of SPEC §4 as pure functions (thesis eqs. 2, 3, 5, 6), and the fits.

Canonical phase (eq. 3), basis and forcing term (eq. 2), the fit target (eq. 6) and its
least-squares weights, the transformation system (eq. 5) and its exact affine step map;
`_fit` picks the thesis' forcing-term fit or the trajectory fit. Each function
can be called and tested alone; `dmp.DMP` holds a model's parameters and weights and calls
these (`dmp` re-exports every name here).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

FORMAT = "zeno-session.dmp"
FORMAT_VERSION = 1
PHASES: tuple[str, ...] = ("linear", "exponential")
#: fit methods: "forcing" = thesis eq. (6) targets + least squares on eq. (2) (default);
#: "trajectory" = least squares on the rollout itself (same model, smallest reproduction error)
METHODS: tuple[str, ...] = ("forcing", "trajectory")
#: thesis Table 3.1
DEFAULT_N_BASIS = 25
DEFAULT_ALPHA = 1.0
DEFAULT_K = 100.0
#: alpha for the exponential phase when none is given: s falls to 1 % at t = tau
DEFAULT_ALPHA_EXPONENTIAL = math.log(100.0)
#: default basis width as a multiple of 1/spacing^2: neighbouring Gaussians cross at psi = 0.5
#: (our choice: Table 3.1 gives no width; docs/dmp.md lists the thesis' alternatives)
DEFAULT_OVERLAP = 4.0 * math.log(2.0)
#: a demonstration needs at least this many samples, and each joint this many tracked ones
MIN_SAMPLES = 5
#: a joint whose samples are more than this fraction NaN is refused (too little to learn from)
MAX_NAN_FRACTION = 0.5
#: RK4 sub-steps are chosen so that omega * h stays below this (omega = sqrt(K) / tau)
MAX_OMEGA_H = 0.1
#: ... and D h / tau below this (the fast, real eigenvalue of a heavily damped system)
MAX_DAMP_H = 1.0
#: accepted stiffness K and damping D: outside, the fit overflows (K 1e12, D 1e308 gave null
#: weights) or leaves all the work to the forcing term (K < 1: errors of 100s of degrees)
K_RANGE: tuple[float, float] = (1.0, 1e6)
MAX_D = 1e4
#: a rollout has at least this many samples over tau x duration (`dt` at most that / 4)
MIN_ROLLOUT_SAMPLES = 5
#: more basis functions than this is a typing error, not a model (memory grows as N^2)
MAX_N_BASIS = 500
#: a rollout may take at most this many RK4 sub-steps (8 joints: about 0.4 GB peak);
#: an absurd dt or max_time_factor is refused instead of exhausting memory
MAX_STEPS = 1_000_000


# -- the equations (pure functions) ----------------------------------------------------------
def phase(t: np.ndarray | float, tau: float, alpha: float = DEFAULT_ALPHA,
          kind: str = "linear") -> np.ndarray:
    """Canonical phase s(t), thesis eq. (3): linear ``max(0, 1 - alpha t / tau)``, or the
    exponential option ``exp(-alpha t / tau)`` (solution of ``tau s' = -alpha s``, s(0) = 1)."""
    t = np.asarray(t, dtype=float)
    if kind == "linear":
        return np.maximum(0.0, 1.0 - alpha * t / tau)
    if kind == "exponential":
        return np.exp(-alpha * t / tau)
    raise ValueError(f"phase must be one of {PHASES}, not {kind!r}")


def phase_end(tau: float, alpha: float, kind: str) -> float:
    """Time at which the forcing term has stopped acting: s = 0 for the linear phase (t =
    tau / alpha, eq. 3); for the exponential phase s never reaches 0, so tau is used."""
    return tau / alpha if kind == "linear" else tau


def basis_centers(n_basis: int, alpha: float = DEFAULT_ALPHA, kind: str = "linear") -> np.ndarray:
    """Centres c_i of eq. (2): the phase values at n equally spaced times over [0, tau]
    (for the linear phase with alpha = 1: 1, (n-2)/(n-1), ..., 0)."""
    if n_basis < 1:
        raise ValueError(f"n_basis must be at least 1, not {n_basis}")
    return phase(np.linspace(0.0, 1.0, n_basis), 1.0, alpha, kind)


def default_width(n_basis: int) -> float:
    """Default h of eq. (2) for n basis functions on the linear phase: neighbouring Gaussians
    cross at half height, h = 4 ln 2 (n - 1)^2 (1597 for n = 25)."""
    return DEFAULT_OVERLAP * max(n_basis - 1, 1) ** 2


def basis_widths(centers: np.ndarray, width: float) -> np.ndarray:
    """Per-basis h_i of eq. (2) from the user's width h.

    ``width`` is the thesis' h for the linear phase with alpha = 1 (centre spacing
    1/(n-1)); for other spacings each h_i is rescaled by (spacing_lin / spacing_i)^2, so every
    Gaussian spans the same stretch of time as in the thesis' case.
    """
    c = np.asarray(centers, dtype=float)
    if not width > 0 or not math.isfinite(width):
        raise ValueError(f"basis width h must be a positive number, not {width}")
    n = c.size
    if n < 2:
        return np.full(n, float(width))
    gaps = np.abs(np.diff(c))
    spacing = np.append(gaps, gaps[-1])
    with np.errstate(divide="ignore", over="ignore"):
        h = width * (1.0 / (n - 1) / spacing) ** 2
    if not np.all(np.isfinite(h)):
        raise ValueError("the basis centres coincide (alpha too small or too large for this "
                         "phase): the basis widths are not finite")
    return h


def basis(s: np.ndarray, centers: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised Gaussians psi_i(s) / sum_j psi_j(s) of eq. (2), shape (T, N).

    Computed with the largest exponent subtracted per row, so very narrow Gaussians far
    from every centre still normalise instead of giving 0/0.
    """
    s = np.asarray(s, dtype=float).reshape(-1, 1)
    logpsi = -np.asarray(widths)[None, :] * (s - np.asarray(centers)[None, :]) ** 2
    logpsi -= logpsi.max(axis=1, keepdims=True)
    psi = np.exp(logpsi)
    return psi / psi.sum(axis=1, keepdims=True)


def forcing_term(s: np.ndarray, weights: np.ndarray, centers: np.ndarray,
                 widths: np.ndarray) -> np.ndarray:
    """Forcing term f(s) = sum psi_i w_i s / sum psi_i, thesis eq. (2); weights (N, C) ->
    f (T, C)."""
    s = np.asarray(s, dtype=float).reshape(-1)
    return (basis(s, centers, widths) * s[:, None]) @ np.asarray(weights, dtype=float)


def forcing_target(x: np.ndarray, xd: np.ndarray, xdd: np.ndarray, s: np.ndarray,
                   x0: np.ndarray, g: np.ndarray, K: float, D: float, tau: float) -> np.ndarray:
    """Target forcing term from a demonstration, thesis eq. (6) in the velocity-scaled form:
    ``f = (tau^2 x'' + D tau x') / K - (g - x) + (g - x0) s`` (x, x', x'' are (T, C))."""
    s = np.asarray(s, dtype=float).reshape(-1, 1)
    return (tau * tau * xdd + D * tau * xd) / K - (g - x) + (g - x0) * s


def fit_weights(s: np.ndarray, f_target: np.ndarray, centers: np.ndarray,
                widths: np.ndarray) -> np.ndarray:
    """Closed-form least-squares weights: minimise sum_t (f_target(t) - f(s_t))^2 with f from
    eq. (2); one solve for all joints (shared phase). Returns (N, C)."""
    s = np.asarray(s, dtype=float).reshape(-1)
    design = basis(s, centers, widths) * s[:, None]
    w, *_ = np.linalg.lstsq(design, np.asarray(f_target, dtype=float), rcond=1e-8)
    return w


def transformation_derivative(x: np.ndarray, v: np.ndarray, s: np.ndarray | float,
                              f: np.ndarray, x0: np.ndarray, g: np.ndarray, K: float, D: float,
                              tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Right-hand side of thesis eq. (5): returns (x', v') with ``tau v' = K(g - x) - D v -
    K(g - x0) s + K f`` and ``tau x' = v``."""
    vdot = (K * (g - x) - D * v - K * (g - x0) * s + K * f) / tau
    return v / tau, vdot


def transformation_step(x: np.ndarray, v: np.ndarray, h: float, s3: tuple, f3: tuple,
                        g3: tuple, x0: np.ndarray, K: float, D: float,
                        tau: float) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of eq. (5) over [t, t + h]; s3, f3, g3 hold phase, forcing and
    goal at t, t + h/2 and t + h (they depend on time only, never on the state)."""
    (s1, s2, s4), (f1, f2, f4), (g1, g2, g4) = s3, f3, g3
    k1x, k1v = transformation_derivative(x, v, s1, f1, x0, g1, K, D, tau)
    k2x, k2v = transformation_derivative(x + 0.5 * h * k1x, v + 0.5 * h * k1v, s2, f2, x0, g2,
                                         K, D, tau)
    k3x, k3v = transformation_derivative(x + 0.5 * h * k2x, v + 0.5 * h * k2v, s2, f2, x0, g2,
                                         K, D, tau)
    k4x, k4v = transformation_derivative(x + h * k3x, v + h * k3v, s4, f4, x0, g4, K, D, tau)
    return (x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x),
            v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))


def step_map(h: float, K: float, D: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The RK4 step of eq. (5) as an affine map, tabulated from `transformation_step` itself.

    Eq. (5) is linear in the state and in q = g - (g - x0) s + f (the moving attractor), so
    one RK4 step is exactly ``[x, v]' = A [x, v] + B [q(t), q(t+h/2), q(t+h)]``. Returns A (2, 2)
    and B (2, 3); the rollout applies them to all joints at once.
    """
    zero, one = np.zeros(1), np.ones(1)
    z3 = (0.0, 0.0, 0.0)
    A = np.empty((2, 2))
    for j, (x, v) in enumerate(((one, zero), (zero, one))):
        xs, vs = transformation_step(x, v, h, z3, (zero,) * 3, (zero,) * 3, zero, K, D, tau)
        A[:, j] = xs[0], vs[0]
    B = np.empty((2, 3))
    for j in range(3):
        q = tuple(one if i == j else zero for i in range(3))
        xs, vs = transformation_step(zero, zero, h, z3, (zero,) * 3, q, zero, K, D, tau)
        B[:, j] = xs[0], vs[0]
    return A, B


def integrate_affine(A: np.ndarray, B: np.ndarray, z0: np.ndarray,
                     q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Iterate ``z[k+1] = A z[k] + B (q[2k], q[2k+1], q[2k+2])`` from z0 (2, C) for all joints.

    q (2n+1, C) is the attractor on the half-step grid. Same result as looping
    `transformation_step` n times (to rounding), computed as a prefix scan in numpy
    (``z[k] = sum_j A^(k-j) e[j]`` built by doubling: log2(n) vectorised passes, each adding
    ``A^s z[k-s]``), so no scipy import is needed. Causal: z[k] depends only on the inputs up
    to k, whatever n is. Returns x, v of shape (n+1, C).
    """
    z = np.empty((2, q.shape[0] // 2 + 1, q.shape[1]))
    z[:, 0] = z0
    z[:, 1:] = B[:, 0, None, None] * q[0:-1:2] + B[:, 1, None, None] * q[1::2] \
        + B[:, 2, None, None] * q[2::2]                              # e[j] = u[j-1]
    P = np.array(A, dtype=float)
    shift = 1
    while shift < z.shape[1]:
        a, b = z[0, :-shift], z[1, :-shift]
        add_x, add_v = P[0, 0] * a + P[0, 1] * b, P[1, 0] * a + P[1, 1] * b
        z[0, shift:] += add_x
        z[1, shift:] += add_v
        P = P @ P
        shift *= 2
    return z[0], z[1]


# -- demonstration preparation -----------------------------------------------------------------


def attractor_targets(i0: int, i1: int, m: int, h: float, tau_s: float, alpha: float,
                      kind: str, weights: np.ndarray, centers: np.ndarray,
                      widths: np.ndarray, x0: np.ndarray, g0: np.ndarray, g1: np.ndarray,
                      t_change: float) -> np.ndarray:
    """Eq. (5)'s moving attractor q = g - (g - x0) s + f(s) (eq. 2 forcing, eq. 3 phase) on
    the half steps from output sample i0 to i1 (m sub-steps of h each); the goal is g1 from
    `t_change` on, else g0."""
    tt = (2 * i0 * m + np.arange(2 * (i1 - i0) * m + 1)) * (0.5 * h)
    s = phase(tt, tau_s, alpha, kind)
    f = np.zeros((tt.size, weights.shape[1]))
    live = s > 0.0  # f = 0 once the linear phase has reached 0
    if live.any():
        f[live] = forcing_term(s[live], weights, centers, widths)
    g = np.where((tt >= t_change)[:, None], g1[None, :], g0[None, :])
    return g - (g - x0[None, :]) * s[:, None] + f


def integrate_rollout(weights: np.ndarray, centers: np.ndarray, widths: np.ndarray,
                      x0: np.ndarray, g0: np.ndarray, g1: np.ndarray, t_change: float, *,
                      K: float, D: float, alpha: float, kind: str, n_basis: int,
                      tau_s: float, dt: float, cap: float,
                      settle_tol_deg: float) -> tuple[np.ndarray, int | None, int]:
    """Integrate eq. (5) from rest at x0 with the exact affine step (`step_map`), output
    every `dt`, until every joint has settled after the phase end (and any goal change):
    (x - g)^2 + v^2 / K <= tol^2, or until `cap` seconds. `weights` are already scaled
    (amplitude x range). Returns (positions from t = 0, index of the settled sample or
    None, sub-steps per sample); positions may run past the settled sample."""
    t_end = phase_end(tau_s, alpha, kind)
    if math.isfinite(t_change) and t_change >= cap:
        raise ValueError(f"goal change at {t_change:g} s is after the end of the run "
                         f"({cap:g} s = max_time_factor x tau x duration)")
    n_out = math.floor(cap / dt + 1e-9) + 1
    m = _substeps(dt, tau_s, K, n_basis, alpha, D)
    if (n_out - 1) * m > MAX_STEPS:
        raise ValueError(f"the rollout would take {(n_out - 1) * m:,} integration steps "
                         f"(limit {MAX_STEPS:,}): dt = {dt:g} s is too small or "
                         f"max_time_factor = {cap / tau_s:g} too large")
    h = dt / m
    A, B = step_map(h, K, D, tau_s)
    check_from = max(t_end, t_change if math.isfinite(t_change) else 0.0)
    # a check point after the cap (a linear phase with alpha < 1 whose s = 0 comes after
    # max_time_factor x tau) leaves every sample unchecked: the run ends there, not settled
    i_check = max(1, math.ceil(check_from / dt - 1e-9))
    chunk = max(1, math.ceil(0.25 * tau_s / dt))  # after the check point, grow by tau/4
    xs, z = [x0[None, :]], np.stack([x0, np.zeros_like(x0)])  # from rest
    i0, i1 = 0, min(n_out - 1, i_check + chunk)
    while i1 > i0:
        q = attractor_targets(i0, i1, m, h, tau_s, alpha, kind, weights, centers, widths,
                              x0, g0, g1, t_change)
        x, v = integrate_affine(A, B, z, q)
        x, v = x[m::m], v[m::m]  # output samples i0+1 .. i1
        xs.append(x)
        z = np.stack([x[-1], v[-1]])
        first = max(i_check, i0 + 1)
        ok = np.all((x[first - i0 - 1:] - g1) ** 2 + v[first - i0 - 1:] ** 2 / K
                    <= settle_tol_deg ** 2, axis=1)
        hits = np.flatnonzero(ok)
        if hits.size:
            return np.concatenate(xs), int(first + hits[0]), m
        i0, i1 = i1, min(n_out - 1, i1 + chunk)
    return np.concatenate(xs), None, m


def _fit(t: np.ndarray, x: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
    """Weights (N, C) for a uniform demonstration (t from 0) under `params`."""
    if params["method"] == "trajectory":
        return _fit_trajectory(t, x, params)
    return _fit_forcing(t, x, params)


def _fit_forcing(t: np.ndarray, x: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
    """The thesis' fit: eq. (6) targets from central-difference derivatives, least squares on
    eq. (2). With fewer than 4 samples per basis function the target is interpolated linearly
    onto 4 N points first, so the solve stays overdetermined (else weights blow up between
    the samples)."""
    tau, dt = float(t[-1]), float(t[1] - t[0])
    xd = np.gradient(x, dt, axis=0, edge_order=2)
    xdd = np.gradient(xd, dt, axis=0, edge_order=2)
    s = phase(t, tau, params["alpha"], params["phase"])
    f_t = forcing_target(x, xd, xdd, s, x[0], x[-1], params["K"], params["D"], tau)
    n_fit = 4 * params["n_basis"]
    if t.size < n_fit:
        tf = np.linspace(0.0, tau, n_fit)
        f_t = np.column_stack([np.interp(tf, t, f_t[:, j]) for j in range(f_t.shape[1])])
        s = phase(tf, tau, params["alpha"], params["phase"])
    centers = basis_centers(params["n_basis"], params["alpha"], params["phase"])
    return fit_weights(s, f_t, centers, basis_widths(centers, params["width"]))


def _fit_trajectory(t: np.ndarray, x: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
    """Least squares on the rollout itself: eq. (5) is linear in the weights, so the tau = 1
    rollout is x_base + R w (R: the response to each basis function of eq. 2, integrated
    exactly as `DMP.rollout` does) and w = argmin |R w - (x - x_base)|^2, one solve for all
    joints. Same model, same equations; it minimises the reproduction error directly."""
    K, D, alpha, kind = params["K"], params["D"], params["alpha"], params["phase"]
    tau, dt = float(t[-1]), float(t[1] - t[0])
    m = _substeps(dt, tau, K, params["n_basis"], alpha, D)
    h = dt / m
    A, B = step_map(h, K, D, tau)
    tt = np.arange(2 * (t.size - 1) * m + 1) * (0.5 * h)
    s = phase(tt, tau, alpha, kind)
    centers = basis_centers(params["n_basis"], alpha, kind)
    phi = basis(s, centers, basis_widths(centers, params["width"])) * s[:, None]
    x0, g = x[0], x[-1]
    q = g[None, :] - (g - x0)[None, :] * s[:, None]
    x_base, _ = integrate_affine(A, B, np.stack([x0, np.zeros_like(x0)]), q)
    resp, _ = integrate_affine(A, B, np.zeros((2, phi.shape[1])), phi)
    w, *_ = np.linalg.lstsq(resp[::m], x - x_base[::m], rcond=1e-8)
    return w


def _substeps(dt: float, tau_s: float, K: float, n_basis: int, alpha: float,
              D: float = 0.0) -> int:
    """RK4 sub-steps per output sample: omega h <= MAX_OMEGA_H (omega = sqrt K / tau), the
    fast decay rate of a heavily damped system D h / tau <= MAX_DAMP_H (RK4 is unstable
    beyond |lambda h| = 2.8; this bound only binds for D > 10 sqrt K) and at least 4 steps
    per basis spacing. Depends on dt / tau only, so time scaling stays exact."""
    omega_h = math.sqrt(K) * dt / tau_s
    damp_h = D * dt / tau_s
    basis_h = 4.0 * max(n_basis - 1, 1) * alpha * dt / tau_s
    return max(1, math.ceil(omega_h / MAX_OMEGA_H), math.ceil(damp_h / MAX_DAMP_H),
               math.ceil(basis_h))
