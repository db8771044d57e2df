"""The pose view's geometry: stick figures in the body frame, projected and rasterised.

Pure functions a test can call without a terminal (no widget here; `tui/pose.py` draws):

- `skeleton_pose` puts a recorded skeleton's trunk, shoulders, elbows and wrists in the
  SPEC §3 body frame of each frame (X right, Y up, Z forward, origin at the hip centre), so
  the figure stays upright and facing while the person walks or turns;
- `angles_pose` builds the same figure from arm angles by SPEC §3 forward kinematics on a
  fixed body (the robot, or a take that has angles but no skeleton);
- `project` gives the front view (as seen facing the person: their right on the left of
  the picture) or the side view (seen from their left: forward points right);
- `pose_grid` rasterises one or more figures into braille cells with `tui.plot.braille_grid`
  (the same dots as the angle plots) within bounds `fit_bounds` makes equal in x and y.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from zeno_session.trajectory import ARMS, arm_columns
from zeno_session.tui.plot import Series, braille_grid

#: the figure's points (body frame) and the lines drawn between them
POINTS: tuple[str, ...] = ("hip_centre", "left_hip", "right_hip", "shoulder_centre",
                           "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                           "left_wrist", "right_wrist")
SEGMENTS: tuple[tuple[str, ...], ...] = (
    ("hip_centre", "shoulder_centre"),
    ("left_hip", "right_hip"),
    ("left_shoulder", "right_shoulder"),
    ("right_shoulder", "right_elbow", "right_wrist"),
    ("left_shoulder", "left_elbow", "left_wrist"),
)
VIEWS: tuple[str, ...] = ("front", "side")


@dataclass(frozen=True)
class Body:
    """Segment lengths of a figure drawn from angles (metres; only the proportions show)."""

    shoulder_half_width: float = 0.18
    hip_half_width: float = 0.09
    trunk: float = 0.45
    upper_arm: float = 0.26
    forearm: float = 0.24


#: Zeno's proportions, roughly (a child-sized humanoid: arms about as long as the trunk)
ROBOT_BODY = Body(shoulder_half_width=0.16, hip_half_width=0.08, trunk=0.36, upper_arm=0.17,
                  forearm=0.17)


@dataclass(frozen=True)
class Pose:
    """A stick figure over time: (T, 3) body-frame positions per point (NaN = not known)."""

    time_s: np.ndarray
    points: dict[str, np.ndarray]

    def __len__(self) -> int:
        return int(np.asarray(self.time_s).size)

    def frame(self, i: int) -> dict[str, np.ndarray]:
        """Each point's (3,) position at frame `i` (clipped to the take)."""
        i = min(max(int(i), 0), max(len(self) - 1, 0))
        return {k: v[i] for k, v in self.points.items()}

    def index_at(self, t: float) -> int:
        """The last frame at or before `t` seconds from the first frame."""
        ts = np.asarray(self.time_s, float)
        if not ts.size:
            return 0
        return int(np.clip(np.searchsorted(ts - ts[0], t, side="right") - 1, 0, ts.size - 1))


def skeleton_pose(sk: object) -> Pose:
    """A `Skeleton`'s figure in its own body frame per frame (SPEC §3 axes, hip-centre origin).

    Frames where the body frame cannot be built (a shoulder or hip not tracked) are NaN.
    """
    from zeno_session.kinematics import body_frame

    joint = sk.joint  # type: ignore[attr-defined]
    ls, rs, lh, rh = (joint(n) for n in ("left_shoulder", "right_shoulder", "left_hip",
                                          "right_hip"))
    x, y, z = body_frame(ls, rs, lh, rh)
    origin = 0.5 * (lh + rh)

    def body(p: np.ndarray) -> np.ndarray:
        d = p - origin
        return np.stack([np.sum(d * x, -1), np.sum(d * y, -1), np.sum(d * z, -1)], axis=-1)

    pts = {"hip_centre": body(origin), "shoulder_centre": body(0.5 * (ls + rs))}
    for name in POINTS:
        if name not in pts:
            pts[name] = body(joint(name))
    return Pose(np.asarray(sk.time_s, float), pts)  # type: ignore[attr-defined]


def arm_points(alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, theta: np.ndarray,
               side: str, body: Body = ROBOT_BODY) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shoulder, elbow and wrist (…, 3) in the body frame from one arm's angles (degrees)."""
    from zeno_session.kinematics import forward_kinematics

    u, f = forward_kinematics(alpha, beta, gamma, theta)
    sign = 1.0 if side == "right" else -1.0  # the arm's (out, up, fwd) -> body (X, Y, Z)
    flip = np.array([sign, 1.0, 1.0])
    shoulder = np.broadcast_to(np.array([sign * body.shoulder_half_width, body.trunk, 0.0]),
                               u.shape)
    elbow = shoulder + body.upper_arm * u * flip
    return shoulder, elbow, elbow + body.forearm * f * flip


def angles_pose(traj: object, body: Body = ROBOT_BODY) -> Pose:
    """An `AngleTrajectory`'s figure by SPEC §3 forward kinematics on `body`.

    An arm the trajectory has no columns for is left out (its points are NaN).
    """
    t = np.asarray(traj.time_s, float)  # type: ignore[attr-defined]
    n = t.size
    nan = np.full((n, 3), np.nan)
    pts: dict[str, np.ndarray] = {
        "hip_centre": np.zeros((n, 3)),
        "shoulder_centre": np.tile([0.0, body.trunk, 0.0], (n, 1)),
        "right_hip": np.tile([body.hip_half_width, 0.0, 0.0], (n, 1)),
        "left_hip": np.tile([-body.hip_half_width, 0.0, 0.0], (n, 1)),
    }
    for side in ARMS:
        sign = 1.0 if side == "right" else -1.0
        pts[f"{side}_shoulder"] = np.tile([sign * body.shoulder_half_width, body.trunk, 0.0],
                                          (n, 1))
        cols = arm_columns(side)
        if all(c in traj.columns for c in cols):  # type: ignore[attr-defined]
            _, e, w = arm_points(*(traj.column(c) for c in cols), side,  # type: ignore[attr-defined]
                                 body=body)
            pts[f"{side}_elbow"], pts[f"{side}_wrist"] = e, w
        else:
            pts[f"{side}_elbow"], pts[f"{side}_wrist"] = nan, nan
    return Pose(t, pts)


def project(points: np.ndarray, view: str) -> np.ndarray:
    """(…, 3) body-frame points -> (…, 2) picture coordinates (x right, y up) of `view`."""
    p = np.asarray(points, float)
    if view == "front":  # facing the person: their right (+X) on the picture's left
        return np.stack([-p[..., 0], p[..., 1]], axis=-1)
    if view == "side":  # from their left: forward (+Z) points right
        return np.stack([p[..., 2], p[..., 1]], axis=-1)
    raise ValueError(f"view must be one of {VIEWS}, not {view!r}")


def figure_lines(frame: dict[str, np.ndarray], view: str) -> tuple[np.ndarray, np.ndarray]:
    """The figure's segments in one polyline (x, y), NaN between segments (no bridging)."""
    xs: list[float] = []
    ys: list[float] = []
    for seg in SEGMENTS:
        for name in seg:
            x, y = project(frame.get(name, np.full(3, np.nan)), view)
            xs.append(float(x))
            ys.append(float(y))
        xs.append(np.nan)
        ys.append(np.nan)
    return np.asarray(xs), np.asarray(ys)


def extent(poses: Sequence[Pose], view: str, margin: float = 0.05
           ) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) holding every point of every frame of `poses` (None: nothing known).

    Fixed over a take, so the figure moves inside a still frame instead of being re-scaled.
    """
    pts = [project(v, view).reshape(-1, 2) for p in poses for v in p.points.values()]
    allp = np.concatenate(pts) if pts else np.empty((0, 2))
    allp = allp[np.isfinite(allp).all(axis=1)]
    if not allp.size:
        return None
    (x0, y0), (x1, y1) = allp.min(axis=0), allp.max(axis=0)
    pad = margin * max(x1 - x0, y1 - y0, 1e-6)
    return float(x0 - pad), float(x1 + pad), float(y0 - pad), float(y1 + pad)


def dot_size(bounds: tuple[float, float, float, float], width: int, height: int) -> float:
    """The distance one braille dot must span for `bounds` to fit `width` × `height` cells."""
    x0, x1, y0, y1 = bounds
    return max((x1 - x0) / max(2 * width - 1, 1), (y1 - y0) / max(4 * height - 1, 1), 1e-9)


def fit_bounds(bounds: tuple[float, float, float, float], width: int, height: int,
               per_dot: float = 0.0) -> tuple[float, float, float, float]:
    """`bounds` widened (about its centre) so one braille dot spans the same distance in x
    and y on a `width` × `height` cell grid (2 × 4 dots per cell): no squashed figure.
    `per_dot` (at least the fitting size) gives several views one common scale."""
    x0, x1, y0, y1 = bounds
    dots_w, dots_h = max(2 * width - 1, 1), max(4 * height - 1, 1)
    per_dot = max(dot_size(bounds, width, height), per_dot)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hw, hh = 0.5 * per_dot * dots_w, 0.5 * per_dot * dots_h
    return cx - hw, cx + hw, cy - hh, cy + hh


def pose_grid(frames: Sequence[dict[str, np.ndarray]], view: str, width: int, height: int,
              bounds: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(mask, owner) braille cells of one figure per entry of `frames` (as `braille_grid`:
    glyph = chr(0x2800 + mask), owner = index of the figure that drew the cell last)."""
    series = [Series(str(k), *figure_lines(f, view)) for k, f in enumerate(frames)]
    return braille_grid(series, width, height, bounds)


def grid_text(mask: np.ndarray) -> list[str]:
    """The braille glyphs of a mask, one string per row (blank cells as spaces)."""
    return ["".join(chr(0x2800 + int(v)) if v else " " for v in row) for row in mask]
