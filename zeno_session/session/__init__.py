"""Sessions (SPEC §8): the engine the app and the CLI drive, its folder layout, the gesture
library, pseudonym codes and the xlsx export.

The settings dataclasses are re-exported lazily (on first use), so importing the session
package does not load the capture and scoring libraries.
"""

from __future__ import annotations

from typing import Any

from zeno_session.session.codes import validate_subject_code
from zeno_session.session.session import Session, SessionSummary
from zeno_session.session.trial import Trial

_LAZY = {"CaptureSettings": "zeno_session.capture", "FitParams": "zeno_session.dmp",
         "ScoreParams": "zeno_session.score"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'zeno_session.session' has no attribute {name!r}")


__all__ = ["CaptureSettings", "FitParams", "ScoreParams", "Session", "SessionSummary", "Trial",
           "validate_subject_code"]
