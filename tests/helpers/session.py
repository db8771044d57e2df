"""A trial taken through every step with the engine, as the tests that need a scored trial
build it: trainer (a recording, or a gesture from the library), fit, rollout, replay on the
simulated robot's virtual clock, subject, score."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from zeno_session.session import Session


def scored_trial(session: Session, trainer: Path | None, subject: Path, *,
                 gesture: str = "raise", hand: str = "right", weight_lb: float = 5.0,
                 library_gesture: str | None = None, **trial_kw: Any) -> Any:
    """A new trial of `session`, scored. With `library_gesture` the trainer and DMP come
    from the gesture library (`trainer` is then None and nothing is fitted)."""
    t = session.new_trial(gesture, hand, weight_lb, **trial_kw)
    if library_gesture is not None:
        t.capture_trainer(gesture_name=library_gesture)
    else:
        t.capture_trainer(trainer)
        t.fit()
    t.rollout()
    t.replay(realtime=False)
    t.capture_subject(subject)
    t.score()
    return t
