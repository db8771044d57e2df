"""Sessions (SPEC §8): the engine the app and the CLI drive, its folder layout, the gesture
library, pseudonym codes and the xlsx export."""

from zeno_session.session.codes import validate_subject_code
from zeno_session.session.engine import (
    CaptureSettings,
    FitParams,
    ScoreParams,
    Session,
    SessionSummary,
    Trial,
)

__all__ = ["CaptureSettings", "FitParams", "ScoreParams", "Session", "SessionSummary", "Trial",
           "validate_subject_code"]
