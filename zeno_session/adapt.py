"""Adaptation (SPEC §6): propose the next trial's DMP parameters from this trial's score.

The rules and thresholds here are this tool's, not the thesis': it only says the DMP is
adapted from the DTW error and that time, speed and amplitude can change (§6.1.1, §6.2).
Teaching strategy (thesis §1.3, §6.2): first *meet the subject where they are* — when the
subject's pace or a joint's range differs from the robot's by more than a tolerance, re-time
(tau) and re-scale that joint's range (`range_scale`, checked on the preview) or move a
goal towards what the subject did; then, while the
subject keeps up (timing and range matched and the per-step cost at most `good_cost`),
*step back towards the trainer's ideal* (the demonstrated range and goal at the
demonstration's pace, or at the fastest pace the robot's speed limits allow when that is
slower: `ideal_params`) by a fraction of the remaining distance per trial. Every proposal
is rolled out and checked against the robot's joint and speed limits: an unsafe change is
slowed down, clamped (the largest safe fraction of the step, found by bisection; or only its
pace part) or refused, with the reason in words.
All thresholds and step sizes are fields of `AdaptConfig` (documented in docs/session.md);
the parameters and the limit checks live in `zeno_session.rollout_params`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from zeno_session.dictfields import DictFields  # re-exported (older imports)
from zeno_session.rollout_params import (  # re-exported: the adaptation's rollout checks
    SPEED_MARGIN,
    RolloutParams,
    _control_rate,
    check_params,
    fastest_tau,
    ideal_params,
    ideal_rollout,
    rollout_params,
    safe_command,
    stretch_for_speed,
)
from zeno_session.trajectory import AngleTrajectory, arm_columns

__all__ = ["SPEED_MARGIN", "AdaptConfig", "DictFields", "Proposal", "RolloutParams",
           "check_params", "fastest_tau", "ideal_params", "ideal_rollout", "propose",
           "rollout_params", "safe_command", "score_metrics", "stretch_for_speed"]


# -- parameters ---------------------------------------------------------------------------
#: the rules and thresholds are this tool's; every proposal says so in its first reason
OWN_RULES = ("Rule of this tool, not of the thesis (which only says the DMP is adapted from the "
             "DTW error and that time, speed and amplitude can change); thresholds in "
             "docs/session.md.")


@dataclass(frozen=True)
class AdaptConfig(DictFields):
    """Thresholds and step sizes of the strategy (each justified in docs/session.md).

    Every threshold is unit-free (a ratio, or a per-step cost in robot standard deviations
    whatever the score's normalisation) or in joint degrees (goals, end poses), so a score
    made with ``normalize="none"`` gets the same proposals as one in robot units.
    """

    timing_tol: float = 0.15        # |duration_ratio - 1| above this: re-time (meet)
    amplitude_tol: float = 0.15     # |a joint's range ratio - 1| above this: re-scale (meet)
    amplitude_min_range_deg: float = 5.0  # a joint the robot moves less has no range to match
    goal_tol_deg: float = 10.0      # subject's end pose this far from the robot's: move goal
    adapt_goal: bool = True         # propose goal changes at all
    meet_fraction: float = 1.0      # how much of the mismatch to meet in one trial (0..1)
    step_back: float = 0.5          # fraction of the distance to the ideal per good trial
    good_cost: float | None = 0.75  # per-step DTW in robot stds at most this = good (None: any)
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

    def __post_init__(self) -> None:
        """Refuse a setting no rule can work with (a hand-edited session.json, a typo in a
        script): ValueError naming the field, before any proposal is made with it."""
        problems = _config_problems(self)
        if problems:
            raise ValueError("adapt settings: " + "; ".join(problems))


#: AdaptConfig fields by the range they must lie in (docs/session.md, "AdaptConfig field")
_AT_LEAST_0 = ("timing_tol", "amplitude_tol", "amplitude_min_range_deg", "goal_tol_deg",
               "max_goal_step_deg", "snap_tau", "snap_amplitude", "snap_goal_deg")
_SHARES = ("meet_fraction", "step_back", "min_clamp_fraction")  # 0 .. 1
_FACTORS = ("max_tau_factor", "max_amplitude_factor")          # at least 1
_POSITIVE = ("tau_min", "tau_max", "amplitude_min", "amplitude_max")


def _config_problems(c: AdaptConfig) -> list[str]:
    """What is wrong with each field of `c`, in words (empty when every field can be used)."""
    out: list[str] = []
    bad: set[str] = set()
    if not isinstance(c.adapt_goal, bool):
        out.append(f"adapt_goal must be true or false, not {c.adapt_goal!r}")
    for name in (*_AT_LEAST_0, *_SHARES, *_FACTORS, *_POSITIVE, "good_cost"):
        v = getattr(c, name)
        if v is None and name == "good_cost":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            problem = "must be a finite number"
        elif name in _SHARES and not 0 <= v <= 1:
            problem = "must be between 0 and 1"
        elif name in _FACTORS and v < 1:
            problem = "must be at least 1"
        elif name in _POSITIVE and v <= 0:
            problem = "must be above 0"
        elif v < 0:
            problem = "must be at least 0"
        else:
            continue
        out.append(f"{name} {problem}, not {v!r}")
        bad.add(name)
    for lo, hi in (("tau_min", "tau_max"), ("amplitude_min", "amplitude_max")):
        a, b = getattr(c, lo), getattr(c, hi)
        if not {lo, hi} & bad and a > b:  # each bound usable on its own, in the wrong order
            out.append(f"{lo} {a!r} is above {hi} {b!r}")
    return out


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


# -- the strategy ---------------------------------------------------------------------------
def score_metrics(score: Any, arm: str) -> dict[str, Any]:
    """Per-joint range ratios, the range-weighted amplitude ratio and per-step cost, timing.

    The per-step cost is put in standard deviations whatever the score's normalisation
    (``none`` scores are in degrees: divided by each joint's robot std), so `good_cost`
    means the same for every normalisation.
    """
    cols = [c for c in score.selected_joints if c in score.joints] or \
        [c for c in arm_columns(arm) if c in score.joints]
    normalize = str((getattr(score, "params", None) or {}).get("normalize", "robot"))
    w = np.array([max(_num(score.joints[c].range), 0.0) for c in cols])
    if not np.isfinite(w).all() or w.sum() <= 0:
        w = np.ones(len(cols))
    ratios = np.array([_num(score.joints[c].amplitude_ratio) for c in cols])
    costs = np.array([_num(score.joints[c].dtw_per_step) for c in cols])
    if normalize == "none":
        costs = costs / np.array([_num(getattr(score.joints[c], "robot_std", None))
                                  for c in cols])
    ok = np.isfinite(ratios)
    amp = float(np.sum(w[ok] * ratios[ok]) / np.sum(w[ok])) if ok.any() and w[ok].sum() > 0 \
        else math.nan
    okc = np.isfinite(costs)
    cost = float(np.sum(w[okc] * costs[okc]) / np.sum(w[okc])) if okc.any() and w[okc].sum() > 0 \
        else math.nan
    timing = dict(score.timing or {})
    return {"amplitude_ratio": amp, "cost_per_step": cost,
            "cost_unit": "standard deviations per step" + (
                " (degrees / robot std)" if normalize == "none" else ""),
            "normalize": normalize,
            "amplitude_ratios": {c: float(r) for c, r in zip(cols, ratios, strict=True)
                                 if math.isfinite(r)},
            "ranges_deg": {c: _num(score.joints[c].range) for c in cols},
            "subject_ranges_deg": {c: _num(score.joints[c].subject_range) for c in cols},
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


def _short(col: str) -> str:
    return col.split("_", 1)[-1]


def _range_moves(m: dict[str, Any], current: RolloutParams, model: Any, cfg: AdaptConfig,
                 ) -> tuple[dict[str, float], list[str]]:
    """Meet each scored joint's range (per joint, `range_scale`); (new scales, reasons)."""
    scales: dict[str, float] = {}
    reasons: list[str] = []
    for c, ar in m["amplitude_ratios"].items():
        if abs(ar - 1.0) <= cfg.amplitude_tol or c not in model.columns:
            continue
        w = m["ranges_deg"].get(c, math.nan)
        if not w >= cfg.amplitude_min_range_deg:
            continue
        cur = current.scale(c)
        new = _limit(cur * (1.0 + cfg.meet_fraction * (ar - 1.0)), cur,
                     cfg.max_amplitude_factor, cfg.amplitude_min, cfg.amplitude_max)
        scales[c] = new
        said = (f"{_short(c)}: the subject's range was {m['subject_ranges_deg'].get(c, 0):.0f}° "
                f"against the robot's {w:.0f}° (ratio {ar:.2f}, tolerance "
                f"±{cfg.amplitude_tol:.2f}): {_short(c)} range ×{new / cur:.2f} "
                f"(range scale {cur:.2f} → {new:.2f})")
        start = model.start[c]
        goal = current.goal.get(c, model.goal[c])
        if abs(goal - start) > cfg.snap_goal_deg:
            said += (f"; it does not end where it starts, so its end moves with the range "
                     f"({start + cur * (goal - start):.1f}° → {start + new * (goal - start):.1f}°)")
        reasons.append(said + ".")
    return scales, reasons


def propose(score: Any, current: RolloutParams, model: Any, robot_config: Any, *,
            config: AdaptConfig | None = None, arm: str = "right",
            history: list[Any] | None = None, trial: int = 0,
            subject_end: dict[str, float] | None = None,
            robot_end: dict[str, float] | None = None) -> Proposal:
    """SPEC §6: the next trial's (tau, range scales, goal) from this trial's score, checked.

    `current` are the params the robot ran with; `subject_end`/`robot_end` (degrees per
    joint, optional) are the final poses used for goal adaptation. `history` (earlier scores
    of the same gesture) is only reported in the metrics. The ideal stepped back to is
    `ideal_params` (tau 1, or the fastest tau the speed limits allow if that is larger).
    Each range-adapted joint's range on the preview is measured against the range it aimed
    for (`metrics["range_check"]`).
    """
    cfg = config or AdaptConfig()
    m = score_metrics(score, arm)
    m["history_weighted"] = [_num(s.weighted) for s in (history or [])]
    ideal = ideal_params(model, robot_config)
    m["ideal_tau"] = ideal.tau
    dr = m["duration_ratio"]
    timing_off = math.isfinite(dr) and abs(dr - 1.0) > cfg.timing_tol
    scales, shape_reasons = _range_moves(m, current, model, cfg)
    range_off = bool(scales)
    goal_moves: dict[str, float] = {}
    if cfg.adapt_goal and subject_end and robot_end:
        for c in m["joints"]:
            if c in subject_end and c in robot_end and math.isfinite(subject_end[c]):
                d = subject_end[c] - robot_end[c]
                if abs(d) > cfg.goal_tol_deg and c not in scales:  # a range change moves it
                    goal_moves[c] = d
    tau, amp, goal = current.tau, current.amplitude, dict(current.goal)
    range_scale = {**current.range_scale, **scales}
    pace_reasons: list[str] = []
    for c, d in goal_moves.items():
        base = goal.get(c, model.goal[c])
        step = max(-cfg.max_goal_step_deg, min(cfg.max_goal_step_deg, cfg.meet_fraction * d))
        goal[c] = base + step
        shape_reasons.append(f"The subject ended {c} {abs(d):.0f}° "
                             f"{'above' if d > 0 else 'below'} the robot (tolerance "
                             f"{cfg.goal_tol_deg:g}°): goal {base:.1f}° → {goal[c]:.1f}°.")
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
        floor = min(fastest_tau(model, RolloutParams(1.0, amp, goal, range_scale), robot_config),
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
    reasons = [OWN_RULES, *pace_reasons, *shape_reasons]
    if (timing_off and not pace_pinned) or range_off or goal_moves:
        phase = "meet"
    else:
        phase, tau, amp, goal, range_scale = _settled(
            m, current, ideal, model, cfg, pace_pinned, reasons)
    candidate = RolloutParams(tau=tau, amplitude=amp, goal=goal, range_scale=range_scale)
    status, params, violations, preview = _checked(model, current, candidate, robot_config,
                                                   cfg, arm, reasons)
    if scales and preview is not None:
        m["range_check"] = _range_check(model, current, params, preview, scales, cfg,
                                        robot_config, reasons)
    return Proposal(trial=trial, status=status, phase=phase, params=params, previous=current,
                    reasons=reasons, violations=violations, metrics=m, config=cfg.to_dict(),
                    preview=preview)


def _settled(m: dict[str, Any], current: RolloutParams, ideal: RolloutParams, model: Any,
             cfg: AdaptConfig, pace_pinned: bool, reasons: list[str],
             ) -> tuple[str, float, float, dict[str, float], dict[str, float]]:
    """Pace and range matched: hold, stay at the ideal, or step back towards it."""
    dr, ar, cost = m["duration_ratio"], m["amplitude_ratio"], m["cost_per_step"]
    good = cfg.good_cost is None or (math.isfinite(cost) and cost <= cfg.good_cost)
    if pace_pinned:
        matched = ("The subject matched the robot's range"
                   + (f" (amplitude ratio {ar:.2f})" if math.isfinite(ar) else ""))
    else:
        matched = ("The subject matched the robot's pace and range"
                   + (f" (duration ratio {dr:.2f}, amplitude ratio {ar:.2f})"
                      if math.isfinite(dr) and math.isfinite(ar) else ""))
    ideal_words = (f"tau {ideal.tau:.2f}, amplitude 1.00, the demonstrated range and goal"
                   + (" — tau above 1 because the demonstration is faster than the robot's "
                      "speed limits allow" if ideal.tau > 1.0 else ""))
    tau, amp = current.tau, current.amplitude
    goal, scale = dict(current.goal), dict(current.range_scale)
    if not good:
        reasons.append(f"{matched}, but the per-step cost {cost:.2f} ({m['cost_unit']}) is "
                       f"above the good threshold {cfg.good_cost}: keep the same parameters.")
        return "hold", tau, amp, goal, scale
    if _near_ideal(current, ideal, model, cfg):
        reasons.append(f"{matched} at the trainer's ideal parameters ({ideal_words}): "
                       "keep them.")
        return "ideal", ideal.tau, 1.0, {}, {}
    tau = current.tau + cfg.step_back * (ideal.tau - current.tau)
    amp = current.amplitude + cfg.step_back * (1.0 - current.amplitude)
    if abs(tau - ideal.tau) <= cfg.snap_tau:
        tau = ideal.tau
    if abs(amp - 1.0) <= cfg.snap_amplitude:
        amp = 1.0
    for c, v in list(scale.items()):
        nv = v + cfg.step_back * (1.0 - v)
        if abs(nv - 1.0) <= cfg.snap_amplitude:
            scale.pop(c)
        else:
            scale[c] = nv
    for c, v in list(goal.items()):
        target = model.goal.get(c, v)
        nv = v + cfg.step_back * (target - v)
        if abs(nv - target) <= cfg.snap_goal_deg:
            goal.pop(c)
        else:
            goal[c] = nv
    why = (f", and the per-step cost {cost:.2f} is good (at most {cfg.good_cost} "
           f"{m['cost_unit']})" if cfg.good_cost is not None and math.isfinite(cost) else "")
    ranges = "".join(f", {_short(c)} range scale {current.scale(c):.2f} → {scale.get(c, 1.0):.2f}"
                     for c in current.range_scale)
    reasons.append(f"{matched}{why}: step back {cfg.step_back:.0%} of the way towards "
                   f"the trainer's ideal ({ideal_words}): tau {current.tau:.2f} → "
                   f"{tau:.2f}, amplitude {current.amplitude:.2f} → {amp:.2f}{ranges}.")
    return "step_back", tau, amp, goal, scale


def _range_check(model: Any, current: RolloutParams, params: RolloutParams,
                 preview: AngleTrajectory, aimed: dict[str, float], cfg: AdaptConfig,
                 robot_config: Any, reasons: list[str]) -> dict[str, dict[str, float | bool]]:
    """Each range-adapted joint's range on the preview / on the current rollout, against the
    ratio it aimed for (after any clamping): within ±amplitude_tol of it, or said."""
    now = rollout_params(model, current, rate_hz=_control_rate(robot_config))
    out: dict[str, dict[str, float | bool]] = {}
    missed = []
    for c in aimed:
        target = params.scale(c) / current.scale(c)
        before = float(np.ptp(now.column(c)))
        got = float(np.ptp(preview.column(c))) / before if before > 0 else math.nan
        ok = math.isfinite(got) and abs(got / target - 1.0) <= cfg.amplitude_tol
        out[c] = {"target_ratio": target, "preview_ratio": got, "ok": ok}
        if not ok:
            missed.append(f"{_short(c)} ×{got:.2f} instead of ×{target:.2f}")
    if missed:
        reasons.append("Range check on the preview missed its aim (tolerance "
                       f"±{cfg.amplitude_tol:.2f}): {'; '.join(missed)}.")
    return out


def _near_ideal(p: RolloutParams, ideal: RolloutParams, model: Any, cfg: AdaptConfig) -> bool:
    """True when `p` is within the snap tolerances of `ideal` (goals: of the demonstrated)."""
    if abs(p.tau - ideal.tau) > cfg.snap_tau or abs(p.amplitude - 1.0) > cfg.snap_amplitude:
        return False
    if any(abs(v - 1.0) > cfg.snap_amplitude for v in p.range_scale.values()):
        return False
    return all(abs(v - model.goal.get(k, v)) <= cfg.snap_goal_deg for k, v in p.goal.items())


def _blend(a: RolloutParams, b: RolloutParams, f: float, model: Any) -> RolloutParams:
    goal = {}
    for k in set(a.goal) | set(b.goal):
        ga = a.goal.get(k, model.goal[k])
        gb = b.goal.get(k, model.goal[k])
        goal[k] = ga + f * (gb - ga)
    scale = {k: a.scale(k) + f * (b.scale(k) - a.scale(k))
             for k in set(a.range_scale) | set(b.range_scale)}
    return RolloutParams(tau=a.tau + f * (b.tau - a.tau),
                         amplitude=a.amplitude + f * (b.amplitude - a.amplitude), goal=goal,
                         range_scale=scale)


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
