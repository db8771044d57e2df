"""Adaptation (SPEC §6): propose the next trial's DMP parameters from this trial's score.

Teaching strategy (thesis §1.3, §6.2): first *meet the subject where they are* — when the
subject's pace or range differs from the robot's by more than a tolerance, re-time (tau)
and re-scale (amplitude, goal) the robot towards what the subject did; then, while the
subject keeps up (timing and range matched and the per-step cost at most `good_cost`),
*step back towards the trainer's ideal* (the demonstrated range and goal at the
demonstration's pace, or at the fastest pace the robot's speed limits allow when that is
slower: `ideal_params`) by a fraction of the remaining distance per trial. Every proposal
is rolled out and checked against the robot's joint and speed limits: an unsafe change is
slowed down, clamped (the largest safe fraction of the step, found by bisection; or only its
pace part) or refused, with the reason in words.
All thresholds and step sizes are fields of `AdaptConfig` (documented in docs/session.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from zeno_session.trajectory import AngleTrajectory, arm_columns


# -- parameters ---------------------------------------------------------------------------
class DictFields:
    """Mixin for a flat settings dataclass: `to_dict` / `from_dict` (unknown keys ignored).

    Shared by `AdaptConfig` and the engine's capture/fit/score settings so a session file
    written by an older or newer version still loads.
    """

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> Any:
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        return cls(**{k: v for k, v in (d or {}).items() if k in names})


@dataclass(frozen=True)
class RolloutParams:
    """User-facing DMP rollout parameters (SPEC §4): tau factor, amplitude, goal overrides.

    `goal` holds absolute goal angles (degrees) for the joints whose goal is moved; a joint
    not named keeps the demonstrated goal. `RolloutParams()` is the demonstration as
    recorded; `ideal_params` gives the trainer's ideal on a given robot.
    """

    tau: float = 1.0
    amplitude: float = 1.0
    goal: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"tau": float(self.tau), "amplitude": float(self.amplitude),
                "goal": {k: float(v) for k, v in self.goal.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> RolloutParams:
        d = d or {}
        return cls(tau=float(d.get("tau", 1.0)), amplitude=float(d.get("amplitude", 1.0)),
                   goal={str(k): float(v) for k, v in (d.get("goal") or {}).items()})


@dataclass(frozen=True)
class AdaptConfig(DictFields):
    """Thresholds and step sizes of the strategy (all documented in docs/session.md)."""

    timing_tol: float = 0.15        # |duration_ratio - 1| above this: re-time (meet)
    amplitude_tol: float = 0.15     # |amplitude_ratio - 1| above this: re-scale (meet)
    goal_tol_deg: float = 10.0      # subject's end pose this far from the robot's: move goal
    adapt_goal: bool = True         # propose goal changes at all
    meet_fraction: float = 1.0      # how much of the mismatch to meet in one trial (0..1)
    step_back: float = 0.5          # fraction of the distance to the ideal per good trial
    good_cost: float | None = 0.75  # range-weighted per-step DTW at most this = good (None: any)
    max_tau_factor: float = 1.5     # one proposal changes tau by at most this factor
    max_amplitude_factor: float = 1.5
    max_goal_step_deg: float = 20.0
    tau_min: float = 0.5
    tau_max: float = 10.0
    amplitude_min: float = 0.3
    amplitude_max: float = 1.5
    snap_tau: float = 0.02          # this close to the ideal: snap to it
    snap_amplitude: float = 0.02
    snap_goal_deg: float = 1.0
    min_clamp_fraction: float = 0.05  # a safe fraction below this: refuse instead of clamp


@dataclass(frozen=True)
class Proposal:
    """A proposed next-trial parameter set, why, its safety check and a preview rollout.

    status: "ok" (safe as proposed), "clamped" (reduced to a safe step; see reasons) or
    "refused" (no safe step; cannot be accepted). phase: "meet", "step_back", "ideal" or
    "hold".
    """

    trial: int
    status: str
    phase: str
    params: RolloutParams
    previous: RolloutParams
    reasons: list[str]
    violations: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    preview: AngleTrajectory | None = None
    id: str = ""

    @property
    def reason(self) -> str:
        """The reasons as one paragraph."""
        return " ".join(self.reasons)

    def with_id(self, pid: str) -> Proposal:
        return replace(self, id=pid)

    def to_dict(self) -> dict[str, Any]:
        d = {"id": self.id, "trial": self.trial, "status": self.status, "phase": self.phase,
             "params": self.params.to_dict(), "previous": self.previous.to_dict(),
             "reasons": list(self.reasons), "reason": self.reason,
             "violations": list(self.violations), "metrics": dict(self.metrics),
             "config": dict(self.config)}
        if self.preview is not None:
            d["preview"] = {"duration_s": self.preview.duration, "samples": len(self.preview),
                            "columns": list(self.preview.columns)}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Proposal:
        return cls(trial=int(d["trial"]), status=str(d["status"]), phase=str(d["phase"]),
                   params=RolloutParams.from_dict(d["params"]),
                   previous=RolloutParams.from_dict(d.get("previous")),
                   reasons=list(d.get("reasons", [])), violations=list(d.get("violations", [])),
                   metrics=dict(d.get("metrics", {})), config=dict(d.get("config", {})),
                   id=str(d.get("id", "")))


# -- rollout + limit check -----------------------------------------------------------------
#: tau is enlarged to this factor times the exact speed-limit tau, so the stretched rollout
#: clears the limit despite rounding (the same factor everywhere: rollout, proposals, ideal)
SPEED_MARGIN = 1.01
#: at most this many tau corrections when stretching a rollout to the speed limits
STRETCH_ROUNDS = 4


def rollout_params(model: Any, params: RolloutParams, *,
                   rate_hz: float | None = None) -> AngleTrajectory:
    """The DMP rolled out with `params` (goal overrides for joints the model has).

    `rate_hz`: sample the rollout at this rate (the robot's control rate, so tau changes the
    duration, never the command rate); None = the demonstration's rate stretched by tau.
    """
    goal = {k: v for k, v in params.goal.items() if k in model.columns}
    r = model.rollout(tau=float(params.tau), amplitude=float(params.amplitude),
                      goal=goal or None, dt=None if rate_hz is None else 1.0 / rate_hz)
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
    from zeno_session.robot.player import trajectory_problems

    problems = _param_problems(params)
    if problems:
        return problems, None
    unknown = [k for k in params.goal if k not in model.columns]
    if unknown:
        return [f"goal for {', '.join(unknown)}: not a joint of this gesture"], None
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


def _peak_speed_ratio(traj: AngleTrajectory, robot_config: Any) -> float:
    """max over joints of (peak |dθ/dt| of the clamped trajectory) / (its max_speed_dps)."""
    worst = 0.0
    if len(traj) < 2:
        return worst
    dt = np.diff(traj.time_s)
    for j, col in enumerate(traj.columns):
        jc = robot_config.joints.get(col)
        if jc is None:
            continue
        x = np.clip(traj.values[:, j], jc.min_deg, jc.max_deg)
        v = np.abs(np.diff(x)) / dt
        v = v[np.isfinite(v)]
        if v.size:
            worst = max(worst, float(v.max()) / float(jc.max_speed_dps))
    return worst


def fastest_tau(model: Any, params: RolloutParams, robot_config: Any, *,
                margin: float = SPEED_MARGIN) -> float:
    """The smallest tau at which `params`' amplitude and goal keep every joint within its
    max speed (DMP time scaling is exact, SPEC §4: speeds scale by 1/tau)."""
    traj = rollout_params(model, replace(params, tau=1.0), rate_hz=_control_rate(robot_config))
    return _peak_speed_ratio(traj, robot_config) * margin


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
        ratio = _peak_speed_ratio(traj, robot_config)
        if ratio <= 1.0 and stretched is params:
            return None
        stretched = replace(stretched, tau=stretched.tau * max(ratio, 1.0) * margin)
        v2, traj = check_params(model, stretched, robot_config, arm=arm)
        if not v2:
            return stretched
        if traj is None:
            return None
    return None


# -- the strategy ---------------------------------------------------------------------------
def score_metrics(score: Any, arm: str) -> dict[str, Any]:
    """Range-weighted amplitude ratio and per-step cost, timing, from a `Score` (SPEC §5)."""
    cols = [c for c in score.selected_joints if c in score.joints] or \
        [c for c in arm_columns(arm) if c in score.joints]
    w = np.array([max(_num(score.joints[c].range), 0.0) for c in cols])
    if not np.isfinite(w).all() or w.sum() <= 0:
        w = np.ones(len(cols))
    ratios = np.array([_num(score.joints[c].amplitude_ratio) for c in cols])
    costs = np.array([_num(score.joints[c].dtw_per_step) for c in cols])
    ok = np.isfinite(ratios)
    amp = float(np.sum(w[ok] * ratios[ok]) / np.sum(w[ok])) if ok.any() and w[ok].sum() > 0 \
        else math.nan
    okc = np.isfinite(costs)
    cost = float(np.sum(w[okc] * costs[okc]) / np.sum(w[okc])) if okc.any() and w[okc].sum() > 0 \
        else math.nan
    timing = dict(score.timing or {})
    return {"amplitude_ratio": amp, "cost_per_step": cost,
            "duration_ratio": _num(timing.get("duration_ratio")),
            "lag_s": _num(timing.get("lag_s")), "weighted": _num(score.weighted),
            "joints": cols}


def _num(x: Any) -> float:
    """float(x), NaN for None or anything non-numeric."""
    try:
        return float(x) if x is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def _limit(value: float, current: float, factor: float, lo: float, hi: float) -> float:
    value = min(max(value, current / factor), current * factor)
    return min(max(value, lo), hi)


def propose(score: Any, current: RolloutParams, model: Any, robot_config: Any, *,
            config: AdaptConfig | None = None, arm: str = "right",
            history: list[Any] | None = None, trial: int = 0,
            subject_end: dict[str, float] | None = None,
            robot_end: dict[str, float] | None = None) -> Proposal:
    """SPEC §6: the next trial's (tau, amplitude, goal) from this trial's score, checked.

    `current` are the params the robot ran with; `subject_end`/`robot_end` (degrees per
    joint, optional) are the final poses used for goal adaptation. `history` (earlier scores
    of the same gesture) is only reported in the metrics. The ideal stepped back to is
    `ideal_params` (tau 1, or the fastest tau the speed limits allow if that is larger).
    """
    cfg = config or AdaptConfig()
    m = score_metrics(score, arm)
    m["history_weighted"] = [_num(s.weighted) for s in (history or [])]
    ideal = ideal_params(model, robot_config)
    m["ideal_tau"] = ideal.tau
    dr, ar, cost = m["duration_ratio"], m["amplitude_ratio"], m["cost_per_step"]
    timing_off = math.isfinite(dr) and abs(dr - 1.0) > cfg.timing_tol
    range_off = math.isfinite(ar) and abs(ar - 1.0) > cfg.amplitude_tol
    goal_moves: dict[str, float] = {}
    if cfg.adapt_goal and subject_end and robot_end:
        for c in m["joints"]:
            if c in subject_end and c in robot_end and math.isfinite(subject_end[c]):
                d = subject_end[c] - robot_end[c]
                if abs(d) > cfg.goal_tol_deg:
                    goal_moves[c] = d
    tau, amp, goal = current.tau, current.amplitude, dict(current.goal)
    pace_reasons: list[str] = []
    shape_reasons: list[str] = []
    if range_off:
        want = current.amplitude * (1.0 + cfg.meet_fraction * (ar - 1.0))
        amp = _limit(want, current.amplitude, cfg.max_amplitude_factor, cfg.amplitude_min,
                     cfg.amplitude_max)
        size = "smaller" if ar < 1 else "larger"
        shape_reasons.append(f"The subject's range was {size} than the robot's (amplitude "
                             f"ratio {ar:.2f}, tolerance ±{cfg.amplitude_tol:.2f}): amplitude "
                             f"{current.amplitude:.2f} → {amp:.2f} to match their range.")
    for c, d in goal_moves.items():
        base = goal.get(c, model.goal[c])
        step = max(-cfg.max_goal_step_deg, min(cfg.max_goal_step_deg, cfg.meet_fraction * d))
        goal[c] = base + step
        shape_reasons.append(f"The subject ended {c} {abs(d):.0f}° "
                             f"{'above' if d > 0 else 'below'} the robot: goal {base:.1f}° → "
                             f"{goal[c]:.1f}°.")
    pace_pinned = False  # the subject is faster than the robot can safely go
    if timing_off:
        want = current.tau * (1.0 + cfg.meet_fraction * (dr - 1.0))
        tau = _limit(want, current.tau, cfg.max_tau_factor, cfg.tau_min, cfg.tau_max)
        pace = "slower" if dr > 1 else "faster"
        said = (f"The subject moved {pace} than the robot (duration ratio {dr:.2f}, "
                f"tolerance ±{cfg.timing_tol:.2f})")
        # the fastest safe pace: for the proposed range and goal when they need less speed
        # than the current ones, else for the current ones (a larger range that needs a
        # slower pace is dealt with, and said, by the limit check below)
        floor = min(fastest_tau(model, RolloutParams(1.0, amp, goal), robot_config),
                    fastest_tau(model, replace(current, tau=1.0), robot_config))
        if dr < 1 and tau < floor:
            if floor >= current.tau - cfg.snap_tau:
                pace_pinned = True
                tau = max(current.tau, floor)
                pace_reasons.append(
                    f"{said}, but the robot already runs this gesture as fast as its speed "
                    f"limits allow (tau {floor:.2f}): pace kept at tau {tau:.2f}.")
            else:
                tau = floor
                pace_reasons.append(
                    f"{said}: tau {current.tau:.2f} → {tau:.2f}, the fastest the robot's speed "
                    f"limits allow (matching their pace would need tau {max(want, 1e-9):.2f}).")
        else:
            pace_reasons.append(f"{said}: tau {current.tau:.2f} → {tau:.2f} to match their "
                                "pace.")
    reasons = pace_reasons + shape_reasons
    if (timing_off and not pace_pinned) or range_off or goal_moves:
        phase = "meet"
    else:
        good = cfg.good_cost is None or (math.isfinite(cost) and cost <= cfg.good_cost)
        if pace_pinned:
            matched = ("The subject matched the robot's range"
                       + (f" (amplitude ratio {ar:.2f})" if math.isfinite(ar) else ""))
        else:
            matched = ("The subject matched the robot's pace and range"
                       + (f" (duration ratio {dr:.2f}, amplitude ratio {ar:.2f})"
                          if math.isfinite(dr) and math.isfinite(ar) else ""))
        ideal_words = (f"tau {ideal.tau:.2f}, amplitude 1.00, the demonstrated goal"
                       + (" — tau above 1 because the demonstration is faster than the robot's "
                          "speed limits allow" if ideal.tau > 1.0 else ""))
        if not good:
            phase = "hold"
            reasons.append(f"{matched}, but the per-step cost {cost:.2f} is above the good "
                           f"threshold {cfg.good_cost}: keep the same parameters.")
        elif _near_ideal(current, ideal, model, cfg):
            phase = "ideal"
            tau, amp, goal = ideal.tau, 1.0, {}
            reasons.append(f"{matched} at the trainer's ideal parameters ({ideal_words}): "
                           "keep them.")
        else:
            phase = "step_back"
            tau = current.tau + cfg.step_back * (ideal.tau - current.tau)
            amp = current.amplitude + cfg.step_back * (1.0 - current.amplitude)
            if abs(tau - ideal.tau) <= cfg.snap_tau:
                tau = ideal.tau
            if abs(amp - 1.0) <= cfg.snap_amplitude:
                amp = 1.0
            for c, v in list(goal.items()):
                target = model.goal.get(c, v)
                nv = v + cfg.step_back * (target - v)
                if abs(nv - target) <= cfg.snap_goal_deg:
                    goal.pop(c)
                else:
                    goal[c] = nv
            why = (f", and the per-step cost {cost:.2f} is good (at most {cfg.good_cost})"
                   if cfg.good_cost is not None and math.isfinite(cost) else "")
            reasons.append(f"{matched}{why}: step back {cfg.step_back:.0%} of the way towards "
                           f"the trainer's ideal ({ideal_words}): tau {current.tau:.2f} → "
                           f"{tau:.2f}, amplitude {current.amplitude:.2f} → {amp:.2f}.")
    candidate = RolloutParams(tau=tau, amplitude=amp, goal=goal)
    status, params, violations, preview = _checked(model, current, candidate, robot_config,
                                                   cfg, arm, reasons)
    return Proposal(trial=trial, status=status, phase=phase, params=params, previous=current,
                    reasons=reasons, violations=violations, metrics=m, config=cfg.to_dict(),
                    preview=preview)


def _near_ideal(p: RolloutParams, ideal: RolloutParams, model: Any, cfg: AdaptConfig) -> bool:
    """True when `p` is within the snap tolerances of `ideal` (goals: of the demonstrated)."""
    if abs(p.tau - ideal.tau) > cfg.snap_tau or abs(p.amplitude - 1.0) > cfg.snap_amplitude:
        return False
    return all(abs(v - model.goal.get(k, v)) <= cfg.snap_goal_deg for k, v in p.goal.items())


def _blend(a: RolloutParams, b: RolloutParams, f: float, model: Any) -> RolloutParams:
    keys = set(a.goal) | set(b.goal)
    goal = {}
    for k in keys:
        ga = a.goal.get(k, model.goal[k])
        gb = b.goal.get(k, model.goal[k])
        goal[k] = ga + f * (gb - ga)
    return RolloutParams(tau=a.tau + f * (b.tau - a.tau),
                         amplitude=a.amplitude + f * (b.amplitude - a.amplitude), goal=goal)


def _checked(model: Any, current: RolloutParams, candidate: RolloutParams, robot_config: Any,
             cfg: AdaptConfig, arm: str, reasons: list[str],
             ) -> tuple[str, RolloutParams, list[str], AngleTrajectory | None]:
    """Check the candidate; clamp to the largest safe fraction of the step or refuse."""
    violations, preview = check_params(model, candidate, robot_config, arm=arm)
    if not violations:
        return "ok", candidate, [], preview
    stretched = stretch_for_speed(model, candidate, robot_config, arm=arm)
    if stretched is not None and stretched.tau <= cfg.tau_max:
        _, prev2 = check_params(model, stretched, robot_config, arm=arm)
        reasons.append(f"Slowed down for the robot's speed limits: as proposed, "
                       f"{'; '.join(violations)}; tau {candidate.tau:.2f} → {stretched.tau:.2f}, "
                       "the fastest safe pace for this range and goal.")
        return "clamped", stretched, violations, prev2
    # a pace change never moves a position: keep all of it (slowed further if the speed
    # limits need it) and clamp only the range/goal part of the change
    base = stretch_for_speed(model, replace(current, tau=candidate.tau), robot_config, arm=arm)
    if base is not None and base.tau <= cfg.tau_max:
        shaped = replace(candidate, tau=base.tau)
        lo, hi = 0.0, 1.0
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            v, _ = check_params(model, _blend(base, shaped, mid, model), robot_config, arm=arm)
            if v:
                hi = mid
            else:
                lo = mid
        paced = abs(base.tau - current.tau) > cfg.snap_tau
        pace = f"the pace change is kept (tau {base.tau:.2f}), " if paced else ""
        if lo >= cfg.min_clamp_fraction:
            safe = _blend(base, shaped, lo, model)
            _, prev2 = check_params(model, safe, robot_config, arm=arm)
            reasons.append(f"Clamped: {pace}the range/goal change is cut to {lo:.0%} of what was "
                           f"proposed — in full it breaks the robot limits "
                           f"({'; '.join(violations)}).")
            return "clamped", safe, violations, prev2
        if paced:
            _, prev2 = check_params(model, base, robot_config, arm=arm)
            reasons.append(f"Only the pace change is kept (tau {base.tau:.2f}; amplitude and "
                           f"goal stay as they were): the range/goal change breaks the robot "
                           f"limits ({'; '.join(violations)}).")
            return "clamped", base, violations, prev2
    reasons.append(f"Refused: the adapted trajectory breaks the robot limits "
                   f"({'; '.join(violations)}) and no safe part of the change was found.")
    return "refused", candidate, violations, preview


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
    from zeno_session.robot.player import trajectory_problems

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
            ratio = _peak_speed_ratio(traj, robot_config)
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
