"""zeno-session: robot-assisted imitation therapy and research.

Data flows one way (SPEC §1): source -> Skeleton -> AngleTrajectory -> DMP -> robot
trajectory -> robot, and subject Skeleton -> AngleTrajectory -> Score -> Suggestion.
Heavy modules (numba, mediapipe, textual) are imported lazily by the modules that need them.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
