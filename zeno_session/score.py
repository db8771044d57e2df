"""Per-trial scores of a subject's imitation against the robot trajectory (SPEC §5, thesis §4–5).

One thesis DTW (`zeno_session.dtw`) per joint of the active arm after an explicit
normalisation, the range-weighted combination of eq. (9)–(10) over a joint selection, and
timing metrics (onset lag, duration ratio from the warping path). The pipeline, in order:

1. **Common rate.** Both trajectories are re-timed to start at 0 s and resampled to one
   fixed rate (default 30 Hz) by linear interpolation. A DTW sum grows with the number of
   samples, so scores are only comparable at one rate; the rate is a recorded parameter.
2. **Missing samples** (tracking loss, NaN). Per joint: interior NaN runs of at most
   ``max_gap_s`` (default 0.3 s, SPEC §2) are filled linearly; samples still missing (long
   gaps, leading/trailing loss) are dropped from that joint's series (DTW needs no time
   axis). If more than ``max_missing`` (default 20 %) of a joint's resampled samples were
   missing, that joint cannot be scored: an `InputError` when it is selected, else its
   entry has ``dtw = None``. A score is never NaN.
3. **Normalisation** (``normalize``): ``"robot"`` (default) subtracts the robot's mean and
   divides by the robot's standard deviation, the same for both series, so a subject's
   amplitude deficit survives; ``"zscore"`` standardises each series by its own mean/std
   (shape only); ``"none"`` keeps degrees. Standard deviations are floored at
   ``min_std_deg`` (1°) so a joint the robot barely moves cannot blow up.
4. **Per-joint DTW** ``D_j`` and the path-length-normalised ``D_j / L_j``; ``window`` is the
   Sakoe–Chiba half-width in samples at the common rate (`zeno_session.dtw`).
5. **Weighted score** ``A_w = Σ W_j·D_j / Σ W_j`` over the selected joints, ``W_j`` = max − min
   of the robot's (original, un-normalised) trajectory of joint j. Selection: **beta and
   theta by default** (``DEFAULT_JOINTS``; thesis §4.2.2: "this weighted average is taken
   only for the beta and the theta angles"), ``"all"`` four joints, an explicit list
   (``["alpha", "theta"]``), or ``"auto"`` (thesis §6.1.2/§6.2: choose by the variance of
   the *robot's* joint angles, never by the DTW outcome): keep joint j when the robot's
   variance of j is at least ``auto_rel_std``² (0.2² = 0.04) × the largest joint's and at
   least ``auto_min_std_deg``² (1 deg²); the most-varying joint is always kept.
6. **Timing.** Movement onset of a trajectory (selected joints, degrees): the first time
   the largest joint deviation from the start pose (median of the first 0.2 s) reaches
   ``onset_frac`` (10 %) of its maximum and stays there for ``onset_hold_s`` (0.1 s);
   offset likewise from the end, against the end pose. No onset when the maximum deviation
   is below ``onset_min_deg`` (2°). ``lag_s`` = subject onset − robot onset (positive: the
   subject starts later), times measured from each recording's first sample.
   ``duration_ratio``: one multivariate DTW path over the selected (normalised) joints maps
   the robot's onset and offset samples to the subject's; ratio = matched subject span /
   robot span (> 1: the subject is slower). Without a robot onset it falls back to the
   ratio of the whole durations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from zeno_session import __version__
from zeno_session.dictfields import DictFields
from zeno_session.dtw import check_window, dtw_path
from zeno_session.errors import InputError
from zeno_session.trajectory import ARMS, JOINTS, AngleTrajectory, arm_columns, unwrap_degrees

NORMALIZATIONS: tuple[str, ...] = ("robot", "zscore", "none")
#: the joints of the weighted score unless told otherwise (thesis §4.2.2)
DEFAULT_JOINTS: tuple[str, ...] = ("beta", "theta")

#: every tunable of the scorer with its default (all are recorded in `Score.params`)
DEFAULTS: dict[str, float] = {
    "rate_hz": 30.0,
    "max_gap_s": 0.3,
    "max_missing": 0.2,
    "min_std_deg": 1.0,
    "auto_rel_std": 0.2,
    "auto_min_std_deg": 1.0,
    "onset_frac": 0.1,
    "onset_hold_s": 0.1,
    "onset_min_deg": 2.0,
    "onset_ref_s": 0.2,
}

DTW_DEFINITION = ("thesis eq. (7)-(8): D(i,j) = |a_i - b_j| + min(D(i-1,j-1), D(i-1,j), "
                  "D(i,j-1)); distance = D(n,m), sum along the optimal path (symmetric1)")


@dataclass(frozen=True)
class ScoreParams(DictFields):
    """The `score_trial` options a session records (SPEC §5); None means the scorer's
    documented default. `joints` defaults to beta and theta (thesis §4.2.2, `DEFAULT_JOINTS`).
    """

    joints: str | tuple[str, ...] = DEFAULT_JOINTS
    normalize: str | None = None
    window: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        if isinstance(self.joints, tuple):
            d["joints"] = list(self.joints)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ScoreParams:
        d = dict(d or {})
        if isinstance(d.get("joints"), list):
            d["joints"] = tuple(d["joints"])
        return super().from_dict(d)

    def kwargs(self) -> dict[str, Any]:
        """`score_trial` keyword arguments: `joints`, and the others unless None (default)."""
        kw: dict[str, Any] = {"joints": self.joints}
        if self.normalize is not None:
            kw["normalize"] = self.normalize
        if self.window is not None:
            kw["window"] = self.window
        return kw


@dataclass(frozen=True)
class JointScore:
    """One joint's result: thesis DTW, its per-step value, the robot range W_j, amplitudes."""

    dtw: float | None
    dtw_per_step: float | None
    range: float
    amplitude_ratio: float | None
    subject_range: float | None
    path_length: int | None
    missing: float
    filled: int
    selected: bool
    #: the robot series' standard deviation (degrees, floored at min_std_deg): the unit of
    #: the "robot" normalisation, so a per-step cost in degrees can be made unit-free
    robot_std: float | None = None
    #: population variance (deg²) of the robot's joint over the same samples as `range`
    #: (the robot series as scored, before resampling): what `study --select-by-variance`
    #: selects by (thesis §6.1.2/§6.2)
    robot_variance: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (None where a value is undefined)."""
        return {"dtw": self.dtw, "dtw_per_step": self.dtw_per_step, "range": self.range,
                "amplitude_ratio": self.amplitude_ratio, "subject_range": self.subject_range,
                "path_length": self.path_length, "missing": self.missing,
                "filled": self.filled, "selected": self.selected, "robot_std": self.robot_std,
                "robot_variance": self.robot_variance}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> JointScore:
        """Inverse of `to_dict` (missing optional keys become None/0/False)."""
        return cls(dtw=d.get("dtw"), dtw_per_step=d.get("dtw_per_step"), range=float(d["range"]),
                   amplitude_ratio=d.get("amplitude_ratio"), subject_range=d.get("subject_range"),
                   path_length=d.get("path_length"), missing=float(d.get("missing", 0.0)),
                   filled=int(d.get("filled", 0)), selected=bool(d.get("selected", False)),
                   robot_std=d.get("robot_std"), robot_variance=d.get("robot_variance"))


@dataclass(frozen=True)
class Score:
    """A trial's score: per-joint results, weighted A_w, selection, timing, parameters."""

    joints: dict[str, JointScore]
    weighted: float
    selected_joints: list[str]
    timing: dict[str, float | None]
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The SPEC §10 `score --json` document (plus extra keys)."""
        return {"joints": {k: v.to_dict() for k, v in self.joints.items()},
                "weighted": self.weighted, "selected_joints": list(self.selected_joints),
                "timing": dict(self.timing), "params": dict(self.params)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Score:
        """Rebuild a Score from `to_dict` output (e.g. a stored score.json)."""
        return cls(joints={k: JointScore.from_dict(v) for k, v in d["joints"].items()},
                   weighted=float(d["weighted"]), selected_joints=list(d["selected_joints"]),
                   timing=dict(d.get("timing", {})), params=dict(d.get("params", {})))


# -- pieces (pure functions, each testable alone) -----------------------------------------
def weighted_score(dtw: dict[str, float], weights: dict[str, float]) -> float:
    """Thesis eq. (10): A_w = Σ W_j D_j / Σ W_j over the keys of `dtw`."""
    total = sum(weights[j] for j in dtw)
    if not total > 0:
        raise ValueError("the weights (robot ranges) of the selected joints sum to 0")
    return float(sum(weights[j] * dtw[j] for j in dtw) / total)


def joint_range(x: np.ndarray) -> float:
    """Thesis eq. (9): W = max(A) − min(A), NaN ignored (0 for an all-NaN series)."""
    x = np.asarray(x, float)
    x = x[~np.isnan(x)]
    return float(x.max() - x.min()) if x.size else 0.0


def parse_joints(arm: str, joints: str | list[str] | tuple[str, ...]) -> str | list[str]:
    """Validate a joint selection: "all", "auto", or joint names (``beta`` or ``right_beta``).

    Returns "all", "auto" or the list of full column names; ValueError if invalid.
    """
    if arm not in ARMS:
        raise ValueError(f"arm must be one of {', '.join(ARMS)}, not {arm!r}")
    if isinstance(joints, str):
        if joints in ("all", "auto"):
            return joints
        names = [s.strip() for s in joints.split(",") if s.strip()]
    else:
        names = [str(s).strip() for s in joints]
    if not names:
        raise ValueError("no joints selected")
    out: list[str] = []
    for name in names:
        col = name if "_" in name else f"{arm}_{name}"
        if col not in arm_columns(arm):
            raise ValueError(f"unknown joint {name!r} for the {arm} arm; use "
                             f"{', '.join(JOINTS)} (or all, auto)")
        if col not in out:
            out.append(col)
    return out


def robot_variances(robot_values: dict[str, np.ndarray]) -> dict[str, float]:
    """Population variance (deg²) of each joint's robot angles, NaN ignored (0 if none)."""
    return {c: float(np.nanvar(v)) if np.isfinite(v).any() else 0.0
            for c, v in robot_values.items()}


def select_by_variance(variances: dict[str, float], rel_std: float = 0.2,
                       min_std_deg: float = 1.0, keep: int | None = None) -> list[str]:
    """Thesis §6.1.2/§6.2: the joints the robot moves, chosen by the robot's variance.

    With `keep`, the `keep` joints of largest variance (ties: the earlier joint). Else every
    joint whose variance is at least rel_std² × the largest and at least min_std_deg²; the
    most-varying joint is always kept. Returned in the order of `variances`.
    """
    order = list(variances)
    ranked = sorted(order, key=lambda c: (-variances[c], order.index(c)))
    if keep is not None:
        chosen = set(ranked[:max(1, keep)])
    else:
        top = variances[ranked[0]]
        chosen = {c for c in order if variances[c] >= rel_std ** 2 * top
                  and variances[c] >= min_std_deg ** 2} or {ranked[0]}
    return [c for c in order if c in chosen]


def auto_select(robot_values: dict[str, np.ndarray], rel_std: float = 0.2,
                min_std_deg: float = 1.0) -> list[str]:
    """`joints="auto"`: `select_by_variance` on the robot's own joint angles."""
    return select_by_variance(robot_variances(robot_values), rel_std, min_std_deg)


def fill_gaps(x: np.ndarray, max_gap: int) -> tuple[np.ndarray, int]:
    """Linearly fill interior NaN runs of at most `max_gap` samples; returns (copy, filled)."""
    y = np.array(x, dtype=float)
    nan = np.isnan(y)
    if not nan.any() or nan.all():
        return y, 0
    idx = np.flatnonzero(nan)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    filled = 0
    for run in runs:
        a, b = run[0] - 1, run[-1] + 1
        if a < 0 or b >= y.size or run.size > max_gap:
            continue
        w = (run - a) / (b - a)
        y[run] = y[a] * (1.0 - w) + y[b] * w
        filled += run.size
    return y, filled


def normalise(robot: np.ndarray, subject: np.ndarray, mode: str,
              min_std: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The SPEC §5 normalisation `mode` (robot / zscore / none) of one joint's two series."""
    if mode == "none":
        return robot.copy(), subject.copy()
    if mode == "robot":
        mu, sd = float(np.mean(robot)), max(float(np.std(robot)), min_std)
        return (robot - mu) / sd, (subject - mu) / sd
    if mode == "zscore":
        mr, sr = float(np.mean(robot)), max(float(np.std(robot)), min_std)
        ms, ss = float(np.mean(subject)), max(float(np.std(subject)), min_std)
        return (robot - mr) / sr, (subject - ms) / ss
    raise ValueError(f"normalize must be one of {', '.join(NORMALIZATIONS)}, not {mode!r}")


def movement_onset(t: np.ndarray, x: np.ndarray, *, frac: float = 0.1, hold_s: float = 0.1,
                   min_deg: float = 2.0, ref_s: float = 0.2) -> tuple[float | None, float | None]:
    """(onset_s, offset_s) of a movement in `x` (T, k) degrees, or (None, None) if it is still.

    Onset: first sample where max_j |x_j − start_j| ≥ frac × its maximum, held for hold_s;
    the start pose is the median of the first ref_s. Offset: the same from the end, against
    the end pose.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float).reshape(len(t), -1)
    if len(t) < 2:
        return None, None
    dt = float(np.median(np.diff(t)))
    hold = max(1, round(hold_s / dt))
    ref = max(1, round(ref_s / dt))

    def first_held(dev: np.ndarray) -> int | None:
        peak = float(dev.max())
        if peak < min_deg:
            return None
        above = dev >= frac * peak
        run = 0
        for i, flag in enumerate(above):
            run = run + 1 if flag else 0
            if run >= min(hold, len(above)):
                return i - run + 1
        return None

    start = np.median(x[:ref], axis=0)
    end = np.median(x[-ref:], axis=0)
    on = first_held(np.max(np.abs(x - start), axis=1))
    off_rev = first_held(np.max(np.abs(x - end), axis=1)[::-1])
    if on is None or off_rev is None:
        return None, None
    return float(t[on]), float(t[len(t) - 1 - off_rev])


def duration_ratio(path: np.ndarray, t_robot: np.ndarray, t_subject: np.ndarray,
                   robot_on: float | None, robot_off: float | None) -> float | None:
    """Subject span matched (by the DTW path) to the robot's onset→offset span, over that span."""
    if robot_on is None or robot_off is None or robot_off <= robot_on:
        i_on, i_off = 0, len(t_robot) - 1
    else:
        i_on = int(np.searchsorted(t_robot, robot_on))
        i_off = int(np.searchsorted(t_robot, robot_off))
    span_r = float(t_robot[i_off] - t_robot[i_on])
    if span_r <= 0:
        return None
    j_on = int(path[path[:, 0] == i_on, 1].min())
    j_off = int(path[path[:, 0] == i_off, 1].max())
    return float(t_subject[j_off] - t_subject[j_on]) / span_r


# -- the trial scorer ---------------------------------------------------------------------
def unwrapped_arm(traj: AngleTrajectory, cols: tuple[str, ...], name: str,
               reference: AngleTrajectory | None = None) -> tuple[AngleTrajectory, int]:
    """The arm's columns unwrapped; with `reference`, each column shifted by whole turns so
    its median lies within 180° of the reference's (the same pose, not one turn away)."""
    missing = [c for c in cols if c not in traj.columns]
    if missing:
        raise InputError(name, f"has no {cols[0].split('_')[0]} arm columns "
                               f"(missing {', '.join(missing)})")
    out = traj.select(cols)
    total = 0
    for j, c in enumerate(cols):
        col, jumps = unwrap_degrees(out.values[:, j])
        total += jumps
        if reference is not None and np.isfinite(col).any():
            ref = reference.column(c)
            if np.isfinite(ref).any():
                col -= 360.0 * round((np.nanmedian(col) - np.nanmedian(ref)) / 360.0)
        out.values[:, j] = col
    return out, total


def _prepared(traj: AngleTrajectory, name: str, rate: float) -> AngleTrajectory:
    """`traj` (the arm's columns, from `unwrapped_arm`) re-timed from 0 s and resampled."""
    if len(traj) < 2:
        raise InputError(name, f"needs at least 2 samples to score, has {len(traj)}")
    out = traj.shifted(0.0).resample(rate)
    if len(out) < 2:
        raise InputError(name, f"too short to score at {rate:g} Hz ({traj.duration:.3f} s)")
    return out


def _opt_float(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def score_trial(robot: AngleTrajectory, subject: AngleTrajectory, *, arm: str = "right",
                joints: str | list[str] | tuple[str, ...] = DEFAULT_JOINTS,
                normalize: str = "robot",
                window: int | None = None, robot_name: str = "robot",
                subject_name: str = "subject", **options: float) -> Score:
    """Score a subject's trial against the robot trajectory (module docstring has each step).

    `options` override entries of `DEFAULTS` (rate_hz, max_gap_s, max_missing, ...).
    `robot_name` / `subject_name` label the inputs in `InputError` messages (file paths).
    """
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"unknown scorer option(s): {', '.join(sorted(unknown))}")
    opt = {**DEFAULTS, **{k: float(v) for k, v in options.items()}}
    selection = parse_joints(arm, joints)
    if normalize not in NORMALIZATIONS:
        raise ValueError(f"normalize must be one of {', '.join(NORMALIZATIONS)}, not {normalize!r}")
    window = check_window(window)
    rate = opt["rate_hz"]
    cols = arm_columns(arm)
    robot, robot_jumps = unwrapped_arm(robot, cols, robot_name)
    subject, subject_jumps = unwrapped_arm(subject, cols, subject_name, reference=robot)
    rob = _prepared(robot, robot_name, rate)
    sub = _prepared(subject, subject_name, rate)
    max_gap = math.floor(opt["max_gap_s"] * rate + 1e-9)

    # per joint: fill short gaps, note what is missing
    series: dict[str, dict[str, Any]] = {}
    for c in cols:
        entry: dict[str, Any] = {}
        for who, tr in (("robot", rob), ("subject", sub)):
            raw = tr.column(c)
            miss = float(np.isnan(raw).mean())
            filled, n_filled = fill_gaps(raw, max_gap)
            entry[who] = filled
            entry[f"{who}_missing"] = miss
            entry[f"{who}_filled"] = n_filled
        series[c] = entry

    variances: dict[str, float] | None = None
    if selection == "all":
        selected = list(cols)
    elif selection == "auto":
        variances = robot_variances({c: series[c]["robot"] for c in cols})
        selected = select_by_variance(variances, opt["auto_rel_std"], opt["auto_min_std_deg"])
    else:
        selected = list(selection)

    results: dict[str, JointScore] = {}
    for c in cols:
        e = series[c]
        w_j = joint_range(robot.column(c))
        var_j = robot_variances({c: robot.column(c)})[c]
        s_range = joint_range(subject.column(c)) if np.isfinite(subject.column(c)).any() else None
        ratio = (s_range / w_j) if (s_range is not None and w_j > 0) else None
        too_much = [(who, name) for who, name in (("robot", robot_name), ("subject", subject_name))
                    if e[f"{who}_missing"] > opt["max_missing"]]
        r, s = e["robot"], e["subject"]
        r, s = r[~np.isnan(r)], s[~np.isnan(s)]
        if too_much or r.size < 2 or s.size < 2:
            if c in selected and too_much:
                who, name = too_much[0]
                raise InputError(name, f"{c}: {e[f'{who}_missing']:.0%} of the samples are "
                                       f"missing (NaN), more than max_missing "
                                       f"{opt['max_missing']:.0%}; cannot score this joint")
            if c in selected:
                name = robot_name if r.size < 2 else subject_name
                raise InputError(name, f"{c}: fewer than 2 valid samples; cannot score this joint")
            results[c] = JointScore(None, None, w_j, _opt_float(ratio), _opt_float(s_range), None,
                                    e["subject_missing"], e["subject_filled"], False,
                                    robot_variance=var_j)
            continue
        rn, sn = normalise(r, s, normalize, opt["min_std_deg"])
        d, path = dtw_path(rn, sn, window)
        results[c] = JointScore(float(d), float(d) / len(path), w_j, _opt_float(ratio),
                                _opt_float(s_range), len(path), e["subject_missing"],
                                e["subject_filled"], c in selected,
                                max(float(np.std(r)), opt["min_std_deg"]), var_j)

    try:
        weighted = weighted_score({c: results[c].dtw for c in selected},  # type: ignore[misc]
                                  {c: results[c].range for c in selected})
    except ValueError:
        raise InputError(robot_name, f"the robot does not move in the selected joints "
                                     f"({', '.join(selected)}): all ranges W_j are 0") from None

    timing = _timing(rob, sub, series, selected, normalize, window, opt)
    params = {"arm": arm, "joints": joints if isinstance(joints, str) else list(joints),
              "joints_used": list(selected), "normalize": normalize, "window": window, **opt,
              "dtw": DTW_DEFINITION,
              "weights": "W_j = max - min of the robot trajectory (thesis eq. 9-10)",
              "unwrap": "±360° jumps removed per joint; subject shifted by whole turns to the "
                        "robot's median",
              "unwrapped_jumps": {"robot": robot_jumps, "subject": subject_jumps},
              "version": __version__}
    if variances is not None:
        params["robot_variance_deg2"] = variances
    return Score(joints=results, weighted=weighted, selected_joints=selected, timing=timing,
                 params=params)


def _timing(rob: AngleTrajectory, sub: AngleTrajectory, series: dict[str, dict[str, Any]],
            selected: list[str], normalize: str, window: int | None,
            opt: dict[str, float]) -> dict[str, float | None]:
    """Onset lag and path-based duration ratio over the selected joints (rows valid in all)."""
    r = np.column_stack([series[c]["robot"] for c in selected])
    s = np.column_stack([series[c]["subject"] for c in selected])
    rk, sk = ~np.isnan(r).any(axis=1), ~np.isnan(s).any(axis=1)
    r, s, tr, ts = r[rk], s[sk], rob.time_s[rk], sub.time_s[sk]
    if len(tr) < 2 or len(ts) < 2:  # no common valid rows left: timing is undefined
        return {"lag_s": None, "duration_ratio": None, "robot_onset_s": None,
                "robot_offset_s": None, "subject_onset_s": None, "subject_offset_s": None}
    kw = {"frac": opt["onset_frac"], "hold_s": opt["onset_hold_s"],
          "min_deg": opt["onset_min_deg"], "ref_s": opt["onset_ref_s"]}
    r_on, r_off = movement_onset(tr, r, **kw)
    s_on, s_off = movement_onset(ts, s, **kw)
    rn = np.empty_like(r)
    sn = np.empty_like(s)
    for k in range(r.shape[1]):
        rn[:, k], sn[:, k] = normalise(r[:, k], s[:, k], normalize, opt["min_std_deg"])
    _, path = dtw_path(rn, sn, window)
    ratio = duration_ratio(path, tr, ts, r_on, r_off)
    lag = None if r_on is None or s_on is None else s_on - r_on
    return {"lag_s": _opt_float(lag), "duration_ratio": _opt_float(ratio),
            "robot_onset_s": r_on, "robot_offset_s": r_off,
            "subject_onset_s": s_on, "subject_offset_s": s_off}
