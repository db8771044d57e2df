"""`Skeleton`: 3-D joint positions over time (SPEC §2), with per-joint confidence.

Positions are metres in any right-handed frame with +y up; NaN marks tracking loss (never a
fake zero). Joint names are lower-case snake case; every source provides at least
`REQUIRED_JOINTS` (the arms and hips the kinematics needs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

REQUIRED_JOINTS: tuple[str, ...] = (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
)


@dataclass(frozen=True)
class Skeleton:
    """T frames × J named joints × xyz (metres), times in seconds, confidence in [0, 1]."""

    time_s: np.ndarray          # (T,)
    joints: tuple[str, ...]     # (J,)
    positions: np.ndarray       # (T, J, 3), NaN = not tracked
    confidence: np.ndarray      # (T, J) in [0, 1]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float).reshape(-1)
        p = np.asarray(self.positions, dtype=float)
        c = np.asarray(self.confidence, dtype=float)
        joints = tuple(self.joints)
        if p.shape != (t.size, len(joints), 3):
            raise ValueError(f"positions shape {p.shape} != ({t.size}, {len(joints)}, 3)")
        if c.shape != (t.size, len(joints)):
            raise ValueError(f"confidence shape {c.shape} != ({t.size}, {len(joints)})")
        if len(set(joints)) != len(joints):
            raise ValueError("duplicate joint names")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("times must be strictly increasing")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "confidence", c)
        object.__setattr__(self, "joints", joints)

    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def duration(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if len(self) > 1 else 0.0

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) positions of one joint (a view)."""
        try:
            return self.positions[:, self.joints.index(name), :]
        except ValueError:
            raise KeyError(f"no joint {name!r}; joints are {self.joints}") from None

    def has(self, name: str) -> bool:
        return name in self.joints

    def with_meta(self, **extra: Any) -> Skeleton:
        return Skeleton(self.time_s, self.joints, self.positions, self.confidence,
                        {**self.meta, **extra})

    def frames(self, index: slice | np.ndarray) -> Skeleton:
        """A skeleton with only the frames selected by `index` (a slice or index/bool array)."""
        return Skeleton(self.time_s[index], self.joints, self.positions[index],
                        self.confidence[index], dict(self.meta))

    def tracked(self, name: str) -> np.ndarray:
        """(T,) bool: frames where joint `name` has a position (not NaN)."""
        return ~np.isnan(self.joint(name)).any(axis=1)

    def mirrored(self) -> Skeleton:
        """The mirror image (x → −x in sensor coordinates) with every left_/right_ joint name
        swapped: a right-arm recording becomes a left-arm one with the same SPEC §3 angles."""
        def swap(n: str) -> str:
            if n.startswith("left_"):
                return "right_" + n[5:]
            if n.startswith("right_"):
                return "left_" + n[6:]
            return n

        pos = self.positions.copy()
        pos[..., 0] *= -1.0
        return Skeleton(self.time_s, tuple(swap(n) for n in self.joints), pos, self.confidence,
                        {**self.meta, "mirrored": not self.meta.get("mirrored", False)})
