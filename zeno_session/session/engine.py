"""Former home of the session engine, kept so older imports keep working.

The engine is now `session.session` (Session), `session.trial` (Trial), `session.steps`
(the six steps) and `session.summary` (scores.csv rows); the settings live next to the
functions they configure (`capture.CaptureSettings`, `dmp.FitParams`, `score.ScoreParams`).
New code imports from those modules.
"""

from __future__ import annotations

from zeno_session.capture import CaptureSettings
from zeno_session.dmp import FitParams
from zeno_session.score import ScoreParams
from zeno_session.session.codes import validate_gesture, validate_weight_lb
from zeno_session.session.session import DECISIONS, Session, SessionSummary
from zeno_session.session.trial import Trial

__all__ = ["DECISIONS", "CaptureSettings", "FitParams", "ScoreParams", "Session",
           "SessionSummary", "Trial", "validate_gesture", "validate_weight_lb"]
