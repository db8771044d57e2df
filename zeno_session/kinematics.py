"""Arm joint angles from a skeleton, exactly SPEC §3 (thesis Fig. 3.15), and their inverse.

Body frame per frame: X = unit(right − left shoulder), Y = shoulder centre − hip centre
orthogonalised against X, Z = Y × X (out of the chest). Each arm is described in its mirrored
frame (out, up, fwd) = (±X, Y, Z), so the same formulas serve both arms and a mirrored pose
gives identical angles. All functions are vectorised over frames (numpy, no Python loop).

Singular cases: alpha is undefined when the upper arm points straight out (|beta| → 90°),
gamma when the elbow is straight (theta → 0) or, the same singularity (the forearm along
the upper arm), folded flat (theta → 180°). Samples within `SINGULAR_DEG` of those cases
hold the last valid value and are listed in the trajectory's meta. Gamma is measured against
alpha's reference `r0`, so where alpha is held, gamma (recomputed from the held alpha, not
from the sample's own) is flagged too.
"""

from __future__ import annotations

import numpy as np

from zeno_session.capture.skeleton import Skeleton
from zeno_session.trajectory import ARMS, AngleTrajectory, arm_columns

#: degrees from a singular configuration below which alpha (|beta| > 90 − this) or gamma
#: (theta < this) is held at its last valid value and flagged
SINGULAR_DEG = 5.0
_EPS = 1e-9


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > _EPS, v / n, np.nan)


def body_frame(left_shoulder: np.ndarray, right_shoulder: np.ndarray, left_hip: np.ndarray,
               right_hip: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SPEC §3 body axes (X right, Y up, Z forward) per frame, each (T, 3) in sensor coordinates.

    Rows where a joint is missing or the frame is degenerate (coincident shoulders, torso
    parallel to the shoulder line) are NaN.
    """
    ls, rs = np.asarray(left_shoulder, float), np.asarray(right_shoulder, float)
    lh, rh = np.asarray(left_hip, float), np.asarray(right_hip, float)
    x = _unit(rs - ls)
    trunk = 0.5 * (ls + rs) - 0.5 * (lh + rh)
    y = _unit(trunk - np.sum(trunk * x, axis=-1, keepdims=True) * x)
    z = np.cross(y, x)
    return x, y, z


def arm_vectors(sk: Skeleton, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit upper-arm `u` and forearm `f` of one arm, (T, 3) each, as (out, up, fwd) components."""
    if side not in ARMS:
        raise ValueError(f"side must be one of {ARMS}, not {side!r}")
    x, y, z = body_frame(sk.joint("left_shoulder"), sk.joint("right_shoulder"),
                         sk.joint("left_hip"), sk.joint("right_hip"))
    out = x if side == "right" else -x
    s, e, w = (sk.joint(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
    u_world, f_world = _unit(e - s), _unit(w - e)

    def comps(v: np.ndarray) -> np.ndarray:
        return np.stack([np.sum(v * out, -1), np.sum(v * y, -1), np.sum(v * z, -1)], axis=-1)

    return comps(u_world), comps(f_world)


def forward_kinematics(alpha: np.ndarray | float, beta: np.ndarray | float,
                       gamma: np.ndarray | float, theta: np.ndarray | float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """SPEC §3 FK: unit upper arm `u` and forearm `f` (..., 3) in (out, up, fwd) from degrees."""
    a, b, g, th = (np.radians(np.asarray(v, float)) for v in (alpha, beta, gamma, theta))
    a, b, g, th = np.broadcast_arrays(a, b, g, th)
    u = np.stack([np.sin(b), -np.cos(b) * np.cos(a), np.cos(b) * np.sin(a)], axis=-1)
    r0 = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=-1)
    f = (np.cos(th)[..., None] * u
         + np.sin(th)[..., None] * (np.cos(g)[..., None] * r0
                                    + np.sin(g)[..., None] * np.cross(u, r0)))
    return u, f


def inverse_kinematics(u: np.ndarray, f: np.ndarray, alpha_override: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """SPEC §3 IK, sample by sample: (alpha, beta, gamma, theta) in degrees from `u`, `f`.

    No singular handling here (see `arm_angles`); `alpha_override` (degrees) replaces alpha
    in `r0` so gamma can be computed against a held alpha.
    """
    u = _unit(np.asarray(u, float))
    f = _unit(np.asarray(f, float))
    alpha = np.arctan2(u[..., 2], -u[..., 1])
    beta = np.arcsin(np.clip(u[..., 0], -1.0, 1.0))
    theta = np.arccos(np.clip(np.sum(u * f, -1), -1.0, 1.0))
    a = alpha if alpha_override is None else np.radians(alpha_override)
    r0 = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=-1)
    p = f - np.sum(f * u, -1, keepdims=True) * u
    gamma = np.arctan2(np.sum(np.cross(r0, p) * u, -1), np.sum(r0 * p, -1))
    return np.degrees(alpha), np.degrees(beta), np.degrees(gamma), np.degrees(theta)


def _hold(values: np.ndarray, singular: np.ndarray) -> np.ndarray:
    """Replace singular samples by the last valid (finite, non-singular) value before them.

    Leading singular samples take the first valid value; with no valid value at all, 0 (the
    zero pose). NaN samples (tracking loss) stay NaN and are never used as a held value.
    """
    valid = ~singular & np.isfinite(values)
    if valid.all() or not singular.any():
        return values
    out = values.copy()
    if not valid.any():
        out[singular] = 0.0
        return out
    idx = np.where(valid, np.arange(values.size), -1)
    last = np.maximum.accumulate(idx)
    last[last < 0] = int(np.argmax(valid))
    out[singular] = values[last[singular]]
    return out


def arm_angles(sk: Skeleton, side: str = "both", *, singular_deg: float = SINGULAR_DEG
               ) -> AngleTrajectory:
    """SPEC §3 angles of one arm ("right", "left") or "both", degrees, with singular samples held.

    `meta["singular"]` lists, per column (e.g. "right_alpha"), the sample indices that were
    held — for gamma also the samples where alpha was held (gamma is then computed against
    the held alpha, not measured against the sample's own); `meta["untracked"]` counts
    samples that are NaN because a joint was not tracked.
    """
    sides = ARMS if side == "both" else (side,)
    for s in sides:
        if s not in ARMS:
            raise ValueError(f"side must be right, left or both, not {side!r}")
    cols: list[str] = []
    blocks: list[np.ndarray] = []
    singular: dict[str, list[int]] = {}
    untracked: dict[str, int] = {}
    sin_lim = np.sin(np.radians(singular_deg))
    for s in sides:
        u, f = arm_vectors(sk, s)
        finite = np.isfinite(u).all(-1) & np.isfinite(f).all(-1)
        alpha, beta, _, theta = inverse_kinematics(u, f)
        # |beta| > 90 - lim  <=>  the upper arm's (up, fwd) projection is shorter than sin(lim)
        sing_a = finite & (np.hypot(u[:, 1], u[:, 2]) < sin_lim)
        # |p| = sin(theta): the forearm's rotation is unobservable at theta = 0 and 180
        sing_g = finite & ((theta < singular_deg) | (theta > 180.0 - singular_deg))
        alpha = _hold(alpha, sing_a)
        _, _, gamma, _ = inverse_kinematics(u, f, alpha_override=alpha)
        gamma = _hold(gamma, sing_g)
        names = arm_columns(s)
        cols.extend(names)
        blocks.append(np.stack([alpha, beta, gamma, theta], axis=1))
        singular[names[0]] = np.flatnonzero(sing_a).tolist()
        singular[names[2]] = np.flatnonzero(sing_g | sing_a).tolist()
        untracked[s] = int((~finite).sum())
    values = np.concatenate(blocks, axis=1)
    meta = {"source": sk.meta.get("source"), "angles": "SPEC §3", "side": side,
            "singular_deg": singular_deg, "singular": singular, "untracked": untracked,
            "singular_policy": "held at the last valid value; gamma also flagged where "
                               "alpha is held (recomputed from the held alpha)"}
    return AngleTrajectory(sk.time_s.copy(), tuple(cols), values, meta)
