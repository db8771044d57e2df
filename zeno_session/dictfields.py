"""`DictFields`: a flat settings dataclass read from / written to a plain dict.

Shared by every settings dataclass that a session file records (`adapt.AdaptConfig`,
`capture.CaptureSettings`, `dmp.FitParams`, `score.ScoreParams`), so a file written by an
older or newer version still loads (unknown keys are ignored). No other imports: each
library module can take it without pulling in another.
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any


class DictFields:
    """Mixin for a flat settings dataclass: `to_dict` / `from_dict` (unknown keys ignored)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> Any:
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        return cls(**{k: v for k, v in (d or {}).items() if k in names})
