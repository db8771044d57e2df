"""User-facing DMP rollout parameters (SPEC §4) and their checks against the robot (SPEC §7).

`RolloutParams` (tau factor, weight amplitude, goals, per-joint range scales) is what a
trial runs with; `rollout_params` rolls a model out with them (at the robot's control rate
when asked); `check_params` / `stretch_for_speed` / `fastest_tau` / `ideal_params` check a
parameter set against the joint and speed limits, and `safe_command` is the player's limit
policy for a commanded rollout. Adaptation (`zeno_session.adapt`) builds on these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from zeno_session.robot.limits import SPEED_MARGIN, peak_speed_ratio, trajectory_problems
from zeno_session.trajectory import AngleTrajectory

__all__ = ["SPEED_MARGIN", "RolloutParams", "check_params", "fastest_tau", "ideal_params",
           "ideal_rollout", "rollout_params", "safe_command", "stretch_for_speed"]


@dataclass(frozen=True)
class RolloutParams:
    """User-facing DMP rollout parameters (SPEC §4): tau factor, amplitude, goal overrides.

    `amplitude` is the thesis' factor on the weights (Fig. 5.22–5.23, all joints); `goal`
    holds absolute goal angles (degrees) for the joints whose goal is moved (a joint not
    named keeps the demonstrated goal); `range_scale` is the per-joint amplitude as a range
    (`DMP.rollout`: the joint's motion scaled about its start, its end moving with it; a
    joint not named keeps 1). `RolloutParams()` is the demonstration as recorded;
    `ideal_params` gives the trainer's ideal on a given robot.
    """

    tau: float = 1.0
    amplitude: float = 1.0
    goal: dict[str, float] = field(default_factory=dict)
    range_scale: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"tau": float(self.tau), "amplitude": float(self.amplitude),
                "goal": {k: float(v) for k, v in self.goal.items()},
                "range_scale": {k: float(v) for k, v in self.range_scale.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> RolloutParams:
        d = d or {}
        return cls(tau=float(d.get("tau", 1.0)), amplitude=float(d.get("amplitude", 1.0)),
                   goal={str(k): float(v) for k, v in (d.get("goal") or {}).items()},
                   range_scale={str(k): float(v)
                                for k, v in (d.get("range_scale") or {}).items()})

    def scale(self, joint: str) -> float:
        """The range scale of `joint` (1 when not named)."""
        return float(self.range_scale.get(joint, 1.0))


# -- rollout + limit check -----------------------------------------------------------------
#: at most this many tau corrections when stretching a rollout to the speed limits
STRETCH_ROUNDS = 4


def rollout_params(model: Any, params: RolloutParams, *,
                   rate_hz: float | None = None) -> AngleTrajectory:
    """The DMP rolled out with `params` (goal and range overrides for joints the model has).

    `rate_hz`: sample the rollout at this rate (the robot's control rate, so tau changes the
    duration, never the command rate); None = the demonstration's rate stretched by tau.
    """
    goal = {k: v for k, v in params.goal.items() if k in model.columns}
    scale = {k: v for k, v in params.range_scale.items() if k in model.columns}
    r = model.rollout(tau=float(params.tau), amplitude=float(params.amplitude),
                      goal=goal or None, dt=None if rate_hz is None else 1.0 / rate_hz,
                      range_scale=scale or None)
    return r.trajectory.with_meta(settled_s=r.settled_s)


def _control_rate(robot_config: Any) -> float | None:
    """The robot's control rate (`[bus] rate_hz`): robot commands are rolled out at it."""
    bus = getattr(robot_config, "bus", None)
    return float(bus.rate_hz) if bus is not None else None


def _param_problems(params: RolloutParams) -> list[str]:
    out = []
    if not (math.isfinite(params.tau) and params.tau > 0):
        out.append(f"tau {params.tau} is not a positive number")
    if not math.isfinite(params.amplitude):
        out.append(f"amplitude {params.amplitude} is not a number")
    for k, v in params.goal.items():
        if not math.isfinite(v):
            out.append(f"goal {k} = {v} is not a number")
    for k, v in params.range_scale.items():
        if not (math.isfinite(v) and v >= 0):
            out.append(f"range scale {k} = {v} is not a number >= 0")
    return out


def _excess(traj: AngleTrajectory, robot_config: Any) -> dict[str, float]:
    """Degrees by which each joint goes past its position limits (0 when within)."""
    out = {}
    for j, col in enumerate(traj.columns):
        jc = robot_config.joints.get(col)
        vals = traj.values[:, j]
        vals = vals[np.isfinite(vals)]
        if jc is None or not vals.size:
            continue
        out[col] = max(0.0, float(vals.max()) - jc.max_deg, jc.min_deg - float(vals.min()))
    return out


def check_params(model: Any, params: RolloutParams, robot_config: Any, *,
                 arm: str | None = None, reference: AngleTrajectory | str | None = "ideal",
                 tol_deg: float = 0.5) -> tuple[list[str], AngleTrajectory | None]:
    """Roll out `params` and check it against the robot's joint and speed limits.

    Returns (violations in words, the trajectory); an empty list means it may run. Speed
    above a joint's max speed always counts. A position past a joint limit counts when it
    goes further past it than `reference` does (default: the gesture at its ideal params,
    whose own excursions the player clamps on every trial; None = any excursion counts), so
    adaptation may never push a joint further out than the trainer's gesture already does.
    """
    problems = _param_problems(params)
    if problems:
        return problems, None
    unknown = [k for k in (*params.goal, *params.range_scale) if k not in model.columns]
    if unknown:
        return [f"goal or range for {', '.join(unknown)}: not a joint of this gesture"], None
    traj = rollout_params(model, params, rate_hz=_control_rate(robot_config))
    if isinstance(reference, str):
        reference = ideal_rollout(model)
    ref_excess = _excess(reference, robot_config) if reference is not None else {}
    excess = _excess(traj, robot_config)
    out = []
    for p in trajectory_problems(traj, robot_config):
        if p.kind == "limit":
            ref = ref_excess.get(p.joint, 0.0)
            if excess.get(p.joint, 0.0) <= ref + tol_deg:
                continue
            if ref > 0:
                out.append(f"{p.text} (the demonstrated gesture goes {ref:.1f}° past it)")
                continue
        out.append(p.text)
    return out, traj


def ideal_rollout(model: Any) -> AngleTrajectory:
    """The gesture at its ideal params (cached on the model)."""
    cache = getattr(model, "_cache", None)
    if isinstance(cache, dict) and "adapt_ideal" in cache:
        return cache["adapt_ideal"]
    traj = rollout_params(model, RolloutParams())
    if isinstance(cache, dict):
        cache["adapt_ideal"] = traj
    return traj


def fastest_tau(model: Any, params: RolloutParams, robot_config: Any, *,
                margin: float = SPEED_MARGIN) -> float:
    """The smallest tau at which `params`' amplitude and goal keep every joint within its
    max speed (DMP time scaling is exact, SPEC §4: speeds scale by 1/tau)."""
    traj = rollout_params(model, replace(params, tau=1.0), rate_hz=_control_rate(robot_config))
    return peak_speed_ratio(traj, robot_config) * margin


def ideal_params(model: Any, robot_config: Any) -> RolloutParams:
    """The trainer's ideal on this robot: the demonstrated range and goal (amplitude 1, no
    goal override) at the demonstration's pace (tau 1), or at the fastest pace the robot's
    speed limits allow when the demonstration is too fast for it (the tau every rollout of
    the ideal is stretched to anyway, `safe_command`)."""
    return RolloutParams(tau=max(1.0, fastest_tau(model, RolloutParams(), robot_config)))


def stretch_for_speed(model: Any, params: RolloutParams, robot_config: Any, *,
                      arm: str | None = None, margin: float = SPEED_MARGIN,
                      ) -> RolloutParams | None:
    """The same params with tau enlarged just enough for the speed limits, else None.

    DMP time scaling is exact (SPEC §4): speeds scale by 1/tau, positions do not change, so
    this fixes speed violations only; None when a position limit is broken too.
    """
    violations, traj = check_params(model, params, robot_config, arm=arm)
    if not violations:
        return params
    if traj is None:
        return None
    stretched = params
    for _ in range(STRETCH_ROUNDS):  # nearly exact at a fixed control rate: see safe_command
        ratio = peak_speed_ratio(traj, robot_config)
        if ratio <= 1.0 and stretched is params:
            return None
        stretched = replace(stretched, tau=stretched.tau * max(ratio, 1.0) * margin)
        v2, traj = check_params(model, stretched, robot_config, arm=arm)
        if not v2:
            return stretched
        if traj is None:
            return None
    return None


# -- the limit policy of a commanded rollout ------------------------------------------------
def safe_command(model: Any, params: RolloutParams, robot_config: Any, *,
                 time_stretch: bool = True,
                 ) -> tuple[AngleTrajectory, RolloutParams, list[str], list[str]]:
    """The robot command for `params` under the player's policy (SPEC §7).

    Positions past a joint limit are clamped to it (as the player would; listed in the
    notes). A joint faster than its max speed is refused, or — with `time_stretch` — tau
    is enlarged just enough (DMP time scaling is exact, so only the pace changes). Returns
    (command, the params actually used, notes, refusals); refusals non-empty = do not run.
    """
    bad = _param_problems(params)
    if bad:
        return AngleTrajectory(np.zeros(0), (), np.zeros((0, 0))), params, [], bad
    rate = _control_rate(robot_config)
    traj = rollout_params(model, params, rate_hz=rate)
    problems = trajectory_problems(traj, robot_config)
    refusals = [p.text for p in problems if p.kind not in ("limit", "speed")]
    notes: list[str] = []
    if refusals:
        return traj, params, notes, refusals
    if any(p.kind == "speed" for p in problems):
        if not time_stretch:
            return traj, params, notes, [p.text for p in problems if p.kind == "speed"]
        first = params.tau
        why = "; ".join(p.text for p in problems if p.kind == "speed")
        left: list[str] = []
        # at a fixed control rate the samples fall at other phases of the motion once tau
        # changes, so the sampled peak speed scales by 1/tau only nearly: repeat the (tiny)
        # correction until the rollout fits
        for _ in range(STRETCH_ROUNDS):
            ratio = peak_speed_ratio(traj, robot_config)
            params = replace(params, tau=params.tau * max(ratio, 1.0) * SPEED_MARGIN)
            traj = rollout_params(model, params, rate_hz=rate)
            problems = trajectory_problems(traj, robot_config)
            left = [p.text for p in problems if p.kind == "speed"]
            if not left:
                break
        notes.append(f"tau {first:.3f} → {params.tau:.3f} (×{params.tau / first:.2f}) so every "
                     f"joint stays within its max speed: {why}")
        if left:
            return traj, params, notes, left
    lo = np.array([robot_config.joints[c].min_deg for c in traj.columns])
    hi = np.array([robot_config.joints[c].max_deg for c in traj.columns])
    for p in problems:
        if p.kind == "limit":
            notes.append(f"clamped to the joint limit: {p.text}")
    command = AngleTrajectory(traj.time_s, traj.columns, np.clip(traj.values, lo, hi),
                              {**traj.meta, "limit_notes": notes})
    return command, params, notes, []
