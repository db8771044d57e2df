"""Synthetic skeletons whose arm angles are known by construction: one hand-built frame in a
chosen FK pose (`pose_skeleton`), such frames played one after another at 30 Hz
(`frames`), and a generic skeleton CSV of a right-arm bump (`synthetic_recording`), so
tests need no recording to know the right answer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zeno_session.capture.readers import write_skeleton_csv
from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton

JOINTS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
          "right_wrist", "left_hip", "right_hip")
UPPER, FORE = 0.30, 0.27  # segment lengths (m); angles must not depend on them


def rot_y(phi_deg: float) -> np.ndarray:
    """Proper rotation about the vertical (+y) axis."""
    p = np.radians(phi_deg)
    return np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])


def pose_skeleton(right: tuple, left: tuple, phi: float = 0.0, shift=(0.0, 0.0, 2.5),
                  lean: float = 0.0) -> Skeleton:
    """One frame of a subject built by hand, in a Kinect-like right-handed camera frame.

    Facing the camera (phi = 0) the subject's right is +x, up is +y and forward (out of the
    chest, towards the camera) is −z; the body is then turned by `phi` about the vertical
    and shifted. `lean` moves the hips sideways (the trunk is then not perpendicular to the
    shoulder line, which the orthogonalisation must remove). `right`/`left` are (alpha, beta,
    gamma, theta) in degrees, placed with an FK written here from the SPEC formulas.
    """
    R = rot_y(phi)
    X, Y, F = R @ [1.0, 0, 0], R @ [0, 1.0, 0], R @ [0, 0, -1.0]
    origin = np.asarray(shift, float)
    rs, ls = origin + 0.18 * X + 1.4 * Y, origin - 0.18 * X + 1.4 * Y
    rh, lh = origin + (0.1 + lean) * X + 0.9 * Y, origin + (-0.1 + lean) * X + 0.9 * Y
    pts = {"left_shoulder": ls, "right_shoulder": rs, "left_hip": lh, "right_hip": rh}
    for side, ang, out in (("right", right, X), ("left", left, -X)):
        a, b, g, t = np.radians(ang)
        u = np.array([np.sin(b), -np.cos(b) * np.cos(a), np.cos(b) * np.sin(a)])
        r0 = np.array([0.0, np.sin(a), np.cos(a)])
        ur0 = np.array([u[1] * r0[2] - u[2] * r0[1], u[2] * r0[0] - u[0] * r0[2],
                        u[0] * r0[1] - u[1] * r0[0]])
        f = np.cos(t) * u + np.sin(t) * (np.cos(g) * r0 + np.sin(g) * ur0)
        to_world = np.column_stack([out, Y, F])
        s = pts[f"{side}_shoulder"]
        e = s + UPPER * (to_world @ u)
        pts[f"{side}_elbow"], pts[f"{side}_wrist"] = e, e + FORE * (to_world @ f)
    pos = np.stack([pts[j] for j in JOINTS])[None]
    return Skeleton(np.zeros(1), JOINTS, pos, np.ones((1, len(JOINTS))))


def frames(*skeletons: Skeleton) -> Skeleton:
    """The frames of `skeletons` (same joints) one after another at 30 Hz, all confident."""
    pos = np.concatenate([s.positions for s in skeletons])
    return Skeleton(np.arange(len(pos)) / 30.0, skeletons[0].joints, pos,
                    np.ones(pos.shape[:2]))


def synthetic_recording(path: Path, *, duration: float = 3.0, amplitude: float = 1.0,
                        rate: float = 30.0) -> Path:
    """A generic skeleton CSV: the right arm abducts (beta 10→70°) and bends (theta 20→60°)
    and back, scaled by `amplitude`; the left arm hangs still. Shoulders at x = ±0.2 m."""
    t = np.arange(round(duration * rate) + 1) / rate
    bump = np.sin(np.pi * t / t[-1]) ** 2
    beta = np.radians(10 + 60 * amplitude * bump)
    theta = np.radians(20 + 40 * amplitude * bump)
    pos = {"right_shoulder": (0.2, 0.0, 0.0), "left_shoulder": (-0.2, 0.0, 0.0),
           "right_hip": (0.1, -0.5, 0.0), "left_hip": (-0.1, -0.5, 0.0)}
    P = np.zeros((t.size, len(REQUIRED_JOINTS), 3))
    for k, name in enumerate(REQUIRED_JOINTS):
        if name in pos:
            P[:, k] = pos[name]
    rs = np.array(pos["right_shoulder"])
    # upper arm u in world (x = out for the right arm, y = up, -z = forward)
    u = np.column_stack([np.sin(beta), -np.cos(beta), np.zeros_like(beta)])
    r0 = np.array([0.0, 0.0, -1.0])  # forward, for alpha = 0
    f = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * r0[None, :]
    P[:, REQUIRED_JOINTS.index("right_elbow")] = rs + 0.3 * u
    P[:, REQUIRED_JOINTS.index("right_wrist")] = rs + 0.3 * u + 0.25 * f
    ls = np.array(pos["left_shoulder"])
    P[:, REQUIRED_JOINTS.index("left_elbow")] = ls + np.array([-0.05, -0.3, -0.02])
    P[:, REQUIRED_JOINTS.index("left_wrist")] = ls + np.array([-0.05, -0.55, -0.1])
    sk = Skeleton(t, REQUIRED_JOINTS, P, np.ones(P.shape[:2]))
    write_skeleton_csv(sk, path, write_meta=False)
    return path
