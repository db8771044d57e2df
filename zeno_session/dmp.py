"""Dynamic Movement Primitives in the thesis' modified (Pastor 2009) form — SPEC §4.

The equations are pure functions a test can call one by one, each citing its thesis
equation (`dmp_equations`, re-exported here); the `DMP` class only holds parameters,
weights and the (resampled) demonstration, and its JSON form.

Transformation system, thesis eq. (5) in its velocity-scaled form (the thesis' MATLAB code)::

    tau * v' = K (g - x) - D v - K (g - x0) s + K f(s),      tau * x' = v

Forcing term, eq. (2): ``f(s) = sum_i psi_i(s) w_i s / sum_i psi_i(s)`` with
``psi_i(s) = exp(-h_i (s - c_i)^2)``. Canonical phase, eq. (3): linear ``s = max(0, 1 - alpha
t / tau)`` (thesis default) or exponential ``tau s' = -alpha s`` (option). Fit target, eq. (6):
``f = (tau^2 x'' + D tau x') / K - (g - x) + (g - x0) s``, solved for w by least squares.

Units: x in degrees, t in seconds, v = tau * x' in degrees. The demonstration defines
tau_demo = its duration; a rollout's ``tau`` is a factor on that (2 = twice as slow).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zeno_session.atomic import atomic_write_json
from zeno_session.dictfields import DictFields
from zeno_session.dmp_equations import (  # re-exported: the equations and constants
    DEFAULT_ALPHA,
    DEFAULT_ALPHA_EXPONENTIAL,
    DEFAULT_K,
    DEFAULT_N_BASIS,
    DEFAULT_OVERLAP,
    FORMAT,
    FORMAT_VERSION,
    K_RANGE,
    MAX_D,
    MAX_DAMP_H,
    MAX_N_BASIS,
    MAX_NAN_FRACTION,
    MAX_OMEGA_H,
    MAX_STEPS,
    METHODS,
    MIN_ROLLOUT_SAMPLES,
    MIN_SAMPLES,
    PHASES,
    _fit,
    basis,
    basis_centers,
    basis_widths,
    default_width,
    fit_weights,
    forcing_target,
    forcing_term,
    integrate_affine,
    integrate_rollout,
    phase,
    phase_end,
    step_map,
    transformation_derivative,
    transformation_step,
)
from zeno_session.errors import InputError
from zeno_session.inputfile import decode_input_text, parse_json, read_input_bytes
from zeno_session.trajectory import MAX_ABS_DEG, AngleTrajectory, unwrap_degrees


def _prepare_demo(traj: AngleTrajectory, source: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """Fill NaN (interior: linear in time; edges: hold the nearest tracked value), unwrap
    angles that jump by more than 180 deg between samples (a wrap at +-180), and resample to a
    uniform grid starting at 0. Returns (times, values, report)."""
    if not isinstance(traj, AngleTrajectory):
        raise TypeError(f"expected an AngleTrajectory, not {type(traj).__name__}")
    if len(traj) < MIN_SAMPLES:
        raise InputError(source, f"demonstration has {len(traj)} samples; a DMP fit needs at "
                                 f"least {MIN_SAMPLES}")
    if not traj.columns:
        raise InputError(source, "demonstration has no joint columns")
    t = traj.time_s - traj.time_s[0]
    vals = traj.values.copy()
    filled: dict[str, int] = {}
    for j, name in enumerate(traj.columns):
        col = vals[:, j]
        ok = np.isfinite(col)
        n_ok = int(ok.sum())
        if n_ok == 0:
            raise InputError(source, f"joint {name} has no tracked samples (all NaN)")
        if n_ok < MIN_SAMPLES or (1.0 - n_ok / col.size) > MAX_NAN_FRACTION:
            raise InputError(source, f"joint {name} is tracked in only {n_ok} of {col.size} "
                                     f"samples; a DMP fit needs at least {MIN_SAMPLES} and "
                                     f"at most {MAX_NAN_FRACTION:.0%} missing")
        if n_ok < col.size:
            filled[name] = col.size - n_ok
            vals[:, j] = np.interp(t, t[ok], col[ok])  # holds the edge values outside
    unwrapped: dict[str, int] = {}
    for j, name in enumerate(traj.columns):
        # an angle wrapping at +-180 deg is one continuous motion, not a 360 deg swing
        vals[:, j], jumps = unwrap_degrees(vals[:, j])
        if jumps:
            unwrapped[name] = jumps
    dts = np.diff(t)
    rate = 1.0 / float(np.median(dts))
    uniform = bool(np.allclose(dts, 1.0 / rate, rtol=1e-6, atol=1e-12))
    if not uniform:  # gaps are filled, so the trajectory's resampling is plain linear here
        res = AngleTrajectory(t, traj.columns, vals).resample(rate)
        t, vals = res.time_s, res.values
        n = len(t)
        if n < MIN_SAMPLES:
            raise InputError(source, f"demonstration resamples to {n} samples; a DMP fit needs "
                                     f"at least {MIN_SAMPLES}")
    else:
        t = np.arange(t.size) * (1.0 / rate)
    report = {"filled_samples": filled, "unwrapped": unwrapped, "resampled": not uniform,
              "rate_hz": rate,
              "fill": "interior gaps linear in time, edges held at the nearest tracked value"}
    return t, vals, report


class ParameterError(ValueError):
    """A refused DMP parameter; `param` names it (n_basis, alpha, K, D, width, phase, method),
    so a caller can point at the option that set it without reading the message."""

    def __init__(self, param: str, message: str) -> None:
        super().__init__(message)
        self.param = param


def _check_params(n_basis: int, alpha: float, K: float, D: float, phase_kind: str,
                  width: float) -> None:
    if not isinstance(n_basis, (int, np.integer)) or isinstance(n_basis, bool) or n_basis < 1:
        raise ParameterError("n_basis", f"n_basis must be a positive integer, not {n_basis}")
    if n_basis > MAX_N_BASIS:
        raise ParameterError("n_basis", f"n_basis must be at most {MAX_N_BASIS}, not {n_basis}")
    for name, val in (("alpha", alpha), ("K", K), ("D", D), ("width", width)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ParameterError(name, f"{name} must be a positive finite number, not {val!r}")
    if not K_RANGE[0] <= K <= K_RANGE[1]:
        raise ParameterError("K", f"K (stiffness) must be from {K_RANGE[0]:g} to "
                                  f"{K_RANGE[1]:g}, not {K:g}")
    if D > MAX_D:
        raise ParameterError("D", f"D (damping) must be above 0 and at most {MAX_D:g}, not "
                                  f"{D:g}")
    if phase_kind not in PHASES:
        raise ParameterError("phase", f"phase must be one of {', '.join(PHASES)}, not "
                                      f"{phase_kind!r}")
    if phase_kind == "linear" and alpha > 1.0:
        raise ParameterError("alpha", f"alpha must be at most 1 for the linear phase, not "
                                      f"{alpha:g}: the phase would reach 0 (no forcing) before "
                                      "the demonstration ends")
    try:
        basis_widths(basis_centers(int(n_basis), alpha, phase_kind), width)  # centres differ
    except ValueError as exc:  # width is valid here: the centres (set by alpha) coincide
        raise ParameterError("alpha", str(exc)) from None


# -- the model -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class FitParams(DictFields):
    """The `DMP.fit` keyword arguments a session records (SPEC §4, thesis Table 3.1 defaults).

    `alpha=None` lets `DMP.fit` pick the phase's default (1 for the thesis' linear phase,
    ln 100 for the exponential one); `method` is the closed-form fit (`forcing` = thesis eq. 6).
    """

    n_basis: int = 25
    alpha: float | None = None
    K: float = 100.0
    D: float | None = None
    phase: str = "linear"
    width: float | None = None
    method: str = "forcing"


@dataclass(frozen=True)
class Rollout:
    """A rollout: the angle trajectory (same columns, t = 0 at the start), when it settled
    (None if it hit the cap first) and every parameter used."""

    trajectory: AngleTrajectory
    settled_s: float | None
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class DMP:
    """A learnt multi-joint DMP: parameters, weights (N, C) and the resampled demonstration.

    Build with `DMP.fit` or `DMP.load`; the fields are read-only.
    """

    columns: tuple[str, ...]
    params: dict[str, Any]
    weights: np.ndarray
    demo_time_s: np.ndarray
    demo_values: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        # one memory layout, so a loaded model sums in the same order (bit-identical rollouts)
        for name in ("weights", "demo_time_s", "demo_values"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "columns", tuple(self.columns))

    # -- derived -------------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Demonstration duration in seconds (tau of the fit)."""
        return float(self.demo_time_s[-1])

    @property
    def dt(self) -> float:
        """Sampling step of the stored demonstration (seconds)."""
        return float(self.demo_time_s[1] - self.demo_time_s[0])

    @property
    def start(self) -> dict[str, float]:
        """x0 per joint: the demonstration's first sample."""
        return {c: float(v) for c, v in zip(self.columns, self.demo_values[0], strict=True)}

    @property
    def goal(self) -> dict[str, float]:
        """g per joint: the demonstration's last sample."""
        return {c: float(v) for c, v in zip(self.columns, self.demo_values[-1], strict=True)}

    @property
    def centers(self) -> np.ndarray:
        return basis_centers(self.params["n_basis"], self.params["alpha"], self.params["phase"])

    @property
    def widths(self) -> np.ndarray:
        return basis_widths(self.centers, self.params["width"])

    @property
    def demonstration(self) -> AngleTrajectory:
        """The stored (gap-filled, resampled) demonstration."""
        return AngleTrajectory(self.demo_time_s.copy(), self.columns, self.demo_values.copy(),
                               {"source": "DMP demonstration"})

    @property
    def fit_rmse_deg(self) -> dict[str, float]:
        """RMSE (degrees) per joint of the tau = 1 rollout against the stored demonstration."""
        cached = self._cache.get("fit_rmse_deg")
        if cached is None:
            n = len(self.demo_time_s)
            x = self.rollout(max_time_factor=1.0 + 1e-9, settle_tol_deg=0.0).trajectory.values[:n]
            err = np.sqrt(np.mean((x - self.demo_values) ** 2, axis=0))
            cached = {c: float(e) for c, e in zip(self.columns, err, strict=True)}
            self._cache["fit_rmse_deg"] = cached
        return dict(cached)

    # -- fitting -------------------------------------------------------------------------------
    @classmethod
    def fit(cls, traj: AngleTrajectory, *, n_basis: int = DEFAULT_N_BASIS,
            alpha: float | None = None, K: float = DEFAULT_K, D: float | None = None,
            phase: str = "linear", width: float | None = None,
            method: str = "forcing") -> DMP:
        """Learn a DMP from a demonstration (closed-form least squares, shared phase).

        NaN: interior gaps are interpolated linearly in time, leading/trailing gaps hold the
        nearest tracked value (recorded in ``meta["demo"]``); a joint with no tracked samples,
        fewer than 5, or more than half missing is refused (InputError). Defaults: thesis
        Table 3.1 (N = 25, alpha = 1, K = 100, D = 2 sqrt K); alpha defaults to ln 100 for the
        exponential phase; width to `default_width` (n_basis).
        """
        source = str(traj.meta.get("source") or "demonstration") if isinstance(
            traj, AngleTrajectory) else "demonstration"
        if alpha is None:
            alpha = DEFAULT_ALPHA if phase == "linear" else DEFAULT_ALPHA_EXPONENTIAL
        _check_params(n_basis, alpha, K, 1.0 if D is None else D, phase,
                      1.0 if width is None else width)
        if D is None:
            D = 2.0 * math.sqrt(K)
        if width is None:
            width = default_width(int(n_basis))
        _check_params(n_basis, alpha, K, D, phase, width)
        if method not in METHODS:
            raise ParameterError("method", f"method must be one of {', '.join(METHODS)}, not "
                                           f"{method!r}")
        t, x, report = _prepare_demo(traj, source)
        params = {"n_basis": int(n_basis), "alpha": float(alpha), "K": float(K), "D": float(D),
                  "phase": phase, "width": float(width), "method": method}
        weights = _fit(t, x, params)
        meta = {"demo": report, "source": source}
        return cls(tuple(traj.columns), params, weights, t, x, meta)

    def with_width(self, width: float) -> DMP:
        """Refit from the stored demonstration with another basis width h (thesis Fig. 5.17–21)."""
        params = {**self.params, "width": float(width)}
        _check_params(params["n_basis"], params["alpha"], params["K"], params["D"],
                      params["phase"], params["width"])
        weights = _fit(self.demo_time_s, self.demo_values, params)
        meta = dict(self.meta)
        return DMP(self.columns, params, weights, self.demo_time_s.copy(),
                   self.demo_values.copy(), meta)

    # -- rollout -------------------------------------------------------------------------------
    @np.errstate(over="ignore", invalid="ignore")  # a diverging run is refused below, in words
    def rollout(self, *, tau: float = 1.0, start: Mapping[str, float] | None = None,
                goal: Mapping[str, float] | None = None,
                amplitude: float | Mapping[str, float] = 1.0,
                goal_change: tuple[float, Mapping[str, float]] | None = None,
                dt: float | None = None, settle_tol_deg: float = 0.1,
                max_time_factor: float = 3.0,
                range_scale: Mapping[str, float] | None = None) -> Rollout:
        """Integrate eq. (5) (RK4) from rest at `start` towards `goal`.

        tau: time-scale factor on the demonstration (2 = twice as slow); dt defaults to the
        demonstration's step times tau, which makes tau = k exactly the tau = 1 rollout
        stretched k times. amplitude: factor on the weights (all joints, or a dict per joint;
        unnamed joints keep 1). goal_change: (t_s, {joint: new goal}) switches the goal of
        those joints at rollout time t_s. range_scale: {joint: r}, the per-joint amplitude as
        a range: the joint's motion is scaled about its start by r (weights × r, every goal's
        offset from the start × r), so the rollout is exactly start + r·(unscaled − start) and
        its range is r × the unscaled range — also for a joint that does not end where it
        starts (whose end moves with it); r >= 0. The run continues past the phase end until every
        joint has settled — (x - g)^2 + v^2 / K <= tol^2, a bound that can only shrink once
        the forcing has stopped — or until max_time_factor * tau * duration.
        """
        p = self.params
        K, D, alpha, kind = p["K"], p["D"], p["alpha"], p["phase"]
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"tau must be a positive number, not {tau}")
        if not (math.isfinite(max_time_factor) and max_time_factor >= 1.0):
            raise ValueError(f"max_time_factor must be at least 1, not {max_time_factor}")
        if not (math.isfinite(settle_tol_deg) and settle_tol_deg >= 0):
            raise ValueError(f"settle_tol_deg must be >= 0, not {settle_tol_deg}")
        tau_s = tau * self.duration
        if dt is None:
            dt = self.dt * tau
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError("dt", f"dt must be a positive number of seconds, not {dt}")
        longest = tau_s / (MIN_ROLLOUT_SAMPLES - 1)
        if dt > longest:
            raise ParameterError("dt", f"dt must be at most {longest:.4g} s (tau x duration / "
                                       f"{MIN_ROLLOUT_SAMPLES - 1}: at least "
                                       f"{MIN_ROLLOUT_SAMPLES} samples over the movement), not "
                                       f"{dt:g}")
        x0, g0, amp, scale, t_change, g1 = self._rollout_inputs(start, goal, amplitude,
                                                                range_scale, goal_change)
        # eq. (5) is linear in (x - x0, v, g - x0, w): scaling the goals' offsets and the
        # weights (below) by r scales the whole motion about the start by r, exactly
        g0, g1 = x0 + scale * (g0 - x0), x0 + scale * (g1 - x0)

        t_end = phase_end(tau_s, alpha, kind)
        cap = max_time_factor * tau_s
        out, settled_i, m = integrate_rollout(
            self.weights * (amp * scale)[None, :], self.centers, self.widths, x0, g0, g1,
            t_change, K=K, D=D, alpha=alpha, kind=kind, n_basis=p["n_basis"], tau_s=tau_s,
            dt=dt, cap=cap, settle_tol_deg=settle_tol_deg)
        last = settled_i if settled_i is not None else out.shape[0] - 1
        _check_bounded(out[: last + 1], dt, self.columns, self.weights, amp * scale)
        times = np.arange(last + 1) * dt
        settled_s = None if settled_i is None else float(times[settled_i])
        meta = {"dmp_rollout": {
            "tau": float(tau), "tau_s": tau_s, "dt": float(dt), "substeps": m,
            "start": dict(zip(self.columns, x0.tolist(), strict=True)),
            "goal": dict(zip(self.columns, g0.tolist(), strict=True)),
            "amplitude": dict(zip(self.columns, amp.tolist(), strict=True)),
            "range_scale": dict(zip(self.columns, scale.tolist(), strict=True)),
            "goal_change": None if goal_change is None else {
                "t_s": t_change, "goal": dict(zip(self.columns, g1.tolist(), strict=True))},
            "phase_end_s": t_end, "cap_s": cap, "settle_tol_deg": float(settle_tol_deg),
            "settled_s": settled_s, "params": dict(p)}}
        traj = AngleTrajectory(times, self.columns, out[: last + 1].copy(), meta)
        return Rollout(traj, settled_s, meta["dmp_rollout"])

    def _rollout_inputs(self, start: Mapping[str, float] | None,
                        goal: Mapping[str, float] | None,
                        amplitude: float | Mapping[str, float],
                        range_scale: Mapping[str, float] | None,
                        goal_change: tuple[float, Mapping[str, float]] | None,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float,
                                   np.ndarray]:
        """`rollout`'s per-joint inputs checked: (start, goal, amplitude, range scale, goal
        change time (inf: none), goal after the change)."""
        x0 = _angles(self._per_joint(start, self.demo_values[0], "start"), self.columns, "start")
        g0 = _angles(self._per_joint(goal, self.demo_values[-1], "goal"), self.columns, "goal")
        if isinstance(amplitude, Mapping):
            amp = self._per_joint(amplitude, np.ones(len(self.columns)), "amplitude")
        else:
            if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude)):
                raise ValueError(f"amplitude must be a finite number or a dict, not {amplitude!r}")
            amp = np.full(len(self.columns), float(amplitude))
        scale = self._per_joint(range_scale, np.ones(len(self.columns)), "range_scale")
        if (scale < 0).any():
            raise ParameterError("range_scale", f"range_scale must be >= 0, not {scale.min():g}")
        t_change, g1 = math.inf, g0
        if goal_change is not None:
            try:
                t_change, new_goals = goal_change
                t_change = float(t_change)
            except (TypeError, ValueError):
                raise ValueError("goal_change must be (t_s, {joint: goal})") from None
            if not (math.isfinite(t_change) and t_change >= 0):
                raise ValueError(f"goal change time must be >= 0 s, not {t_change}")
            g1 = _angles(self._per_joint(new_goals, g0, "goal_change"), self.columns,
                         "goal_change")
        return x0, g0, amp, scale, t_change, g1

    def _per_joint(self, given: Mapping[str, float] | None, default: np.ndarray,
                   what: str) -> np.ndarray:
        out = np.array(default, dtype=float)
        if given is None:
            return out
        if not isinstance(given, Mapping):
            raise ValueError(f"{what} must be a dict of joint -> value")
        for name, val in given.items():
            if name not in self.columns:
                raise ValueError(f"{what}: the model has no joint {name!r} "
                                 f"(joints: {', '.join(self.columns)})")
            val = float(val)
            if not math.isfinite(val):
                raise ValueError(f"{what}: {name} must be a finite number, not {val}")
            out[self.columns.index(name)] = val
        return out

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form: format + version, parameters, weights, the demonstration."""
        return {
            "format": FORMAT, "version": FORMAT_VERSION, "columns": list(self.columns),
            "params": dict(self.params),
            "start": self.start, "goal": self.goal, "duration_s": self.duration,
            "weights": {c: self.weights[:, j].tolist() for j, c in enumerate(self.columns)},
            "demonstration": {"rate_hz": 1.0 / self.dt, "dt_s": self.dt,
                              "n_samples": len(self.demo_time_s),
                              "values": {c: self.demo_values[:, j].tolist()
                                         for j, c in enumerate(self.columns)}},
            "meta": dict(self.meta),
        }

    @classmethod
    def from_dict(cls, d: Any, source: str = "model") -> DMP:
        """Inverse of `to_dict`; InputError(source, ...) on anything malformed."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise InputError(source, f"not a DMP model (format {got!r}, expected {FORMAT!r})")
        if d.get("version") != FORMAT_VERSION:
            raise InputError(source, f"DMP model format version {d.get('version')!r} is not "
                                     f"supported (this build reads version {FORMAT_VERSION})")
        try:
            cols = tuple(d["columns"])
            if not cols or not all(isinstance(c, str) for c in cols) or len(set(cols)) != len(cols):
                raise ValueError("columns must be distinct joint names")
            pr = d["params"]
            params = {"n_basis": pr["n_basis"], "alpha": float(pr["alpha"]),
                      "K": float(pr["K"]), "D": float(pr["D"]), "phase": str(pr["phase"]),
                      "width": float(pr["width"]), "method": str(pr.get("method", "forcing"))}
            if params["method"] not in METHODS:
                raise ValueError(f"params.method must be one of {', '.join(METHODS)}")
            _check_params(params["n_basis"], params["alpha"], params["K"], params["D"],
                          params["phase"], params["width"])
            params["n_basis"] = int(params["n_basis"])
            w = np.array([[float(v) for v in d["weights"][c]] for c in cols]).T
            if w.shape != (params["n_basis"], len(cols)):
                raise ValueError(f"weights must have {params['n_basis']} values per joint")
            demo = d["demonstration"]
            dt = float(demo["dt_s"])
            vals = np.array([[float(v) for v in demo["values"][c]] for c in cols]).T
            if not (dt > 0 and math.isfinite(dt)):
                raise ValueError("demonstration.dt_s must be positive")
            if vals.shape[0] < MIN_SAMPLES:
                raise ValueError(f"demonstration must have at least {MIN_SAMPLES} samples")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(vals))):
                raise ValueError("weights and demonstration must be finite numbers")
            meta = d.get("meta") or {}
            if not isinstance(meta, dict):
                raise ValueError("meta must be an object")
        except KeyError as exc:
            raise InputError(source, f"DMP model is missing {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(source, f"malformed DMP model: {exc}") from None
        times = np.arange(vals.shape[0]) * dt
        return cls(cols, params, w, times, vals, dict(meta))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as JSON atomically (a crash never leaves half a file)."""
        atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> DMP:
        """Read a model written by `save`; InputError naming the file on any problem."""
        p = Path(path)
        what = "a DMP model file (JSON)"
        text = decode_input_text(p, read_input_bytes(p, what), what)
        return cls.from_dict(parse_json(p, text, "a DMP model"), str(p))


def _angles(values: np.ndarray, columns: tuple[str, ...], what: str) -> np.ndarray:
    """`values` (degrees per joint) if each is an angle the CSV format holds, else a
    ParameterError naming `what` (start, goal, goal_change)."""
    big = np.flatnonzero(np.abs(values) > MAX_ABS_DEG)
    if big.size:
        j = int(big[0])
        raise ParameterError(what, f"{what} of {columns[j]} must be an angle from "
                                   f"-{MAX_ABS_DEG:g} to {MAX_ABS_DEG:g} degrees, not "
                                   f"{values[j]:g}")
    return values


def _check_bounded(x: np.ndarray, dt: float, columns: tuple[str, ...], weights: np.ndarray,
                   factor: np.ndarray) -> None:
    """ValueError when a rollout left the angles a SPEC §3 CSV holds (|angle| <= MAX_ABS_DEG,
    finite): the file would be refused by our own reader, so it is refused here, in words."""
    bad = ~np.isfinite(x) | (np.abs(np.nan_to_num(x, nan=np.inf)) > MAX_ABS_DEG)
    if not bad.any():
        return
    i, j = (int(v) for v in np.argwhere(bad)[0])
    w = float(np.max(np.abs(weights[:, j] * factor[j])))
    raise ValueError(f"the rollout diverges: {columns[j]} leaves ±{MAX_ABS_DEG:g} degrees at "
                     f"t = {i * dt:.3g} s (its largest weight x amplitude is {w:.3g}); the "
                     "model's weights, or the amplitude, are too large for an angle")


__all__ = [
    "DEFAULT_ALPHA", "DEFAULT_ALPHA_EXPONENTIAL", "DEFAULT_K", "DEFAULT_N_BASIS",
    "DEFAULT_OVERLAP", "DMP", "FORMAT", "FORMAT_VERSION", "K_RANGE", "MAX_D", "MAX_DAMP_H",
    "MAX_NAN_FRACTION", "MAX_N_BASIS", "MAX_OMEGA_H", "MAX_STEPS", "METHODS",
    "MIN_ROLLOUT_SAMPLES", "MIN_SAMPLES", "PHASES", "FitParams", "ParameterError", "Rollout",
    "basis", "basis_centers", "basis_widths", "default_width", "fit_weights", "forcing_target",
    "forcing_term", "integrate_affine", "phase", "phase_end", "step_map",
    "transformation_derivative", "transformation_step",
]
