"""The typed messages between the app or CLI and the robot's control-loop process (SPEC §7).

Three pipes join the two processes; only the parent holds the write ends of the first two,
so end-of-file on either means the parent is gone:
- commands (the child's stdin): `Open`, then `Play` (answered by `Finished`, confirmed by
  `LogsKept`), `Stop`, `Torque`, `Status`, `Close`;
- e-stop: any byte is an emergency stop. A one-byte write is atomic and takes no lock, so a
  key handler, a signal handler or any thread can send it while another thread is in the
  middle of writing a command;
- events (child → parent): `Opened`, `Feedback` batches, `Finished`, `Done`, `EStopped`,
  `Failed`.
Each message is a 4-byte big-endian length and a pickle (`zeno_session.framing`, shared with
the pose worker).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zeno_session.framing import recv as recv
from zeno_session.framing import send as send
from zeno_session.robot.config import RobotConfig
from zeno_session.trajectory import AngleTrajectory

#: the byte written to the e-stop pipe
ESTOP_BYTE = b"E"


# -- parent -> child --------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayLogs:
    """Where a replay's logs go (the command sent, the feedback read back, a playback
    summary). The process that started the replay writes them when it gets the result,
    saying so first (`LogsKept`); if it is gone before that (killed during the replay, hung),
    the loop process writes them itself. `skip_empty`: write no CSV for a log without rows."""

    command: Path
    feedback: Path
    playback: Path | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    skip_empty: bool = False


@dataclass(frozen=True)
class Open:
    """Build the robot ("sim" or "serial", on `port` at `baud`) from `config` and connect."""

    config: RobotConfig
    kind: str = "sim"
    port: str | None = None
    baud: int | None = None


@dataclass(frozen=True)
class Play:
    """Play `traj` (the `play_trajectory` options), then write `logs`."""

    traj: AngleTrajectory
    rate_hz: float | None = None
    realtime: bool = True
    stretch: bool = False
    start_speed_dps: float = 30.0
    rt_priority: bool = False
    logs: ReplayLogs | None = None


@dataclass(frozen=True)
class Stop:
    """Soft stop of the replay in progress: the robot holds its last goal, torque on."""


@dataclass(frozen=True)
class Torque:
    """Switch torque on or off (`rearm`: torque on clears an emergency stop)."""

    on: bool
    rearm: bool = True


@dataclass(frozen=True)
class Status:
    """Read each joint's `ServoState` (None: every configured joint)."""

    joints: tuple[str, ...] | None = None


@dataclass(frozen=True)
class LogsKept:
    """The parent got the result of the replay that just ended and writes its logs itself
    (from here on a crash of the parent is the parent's own: its files are atomic)."""


@dataclass(frozen=True)
class Close:
    """Release the robot and end the process (torque is left as it is)."""


# -- child -> parent --------------------------------------------------------------------
@dataclass(frozen=True)
class Opened:
    """The robot answered: what the connect noticed, and the child's process id."""

    warnings: tuple[str, ...]
    robot: str
    pid: int


@dataclass(frozen=True)
class Feedback:
    """Frames streamed since the last batch: (frame, frames, commanded, present or None)."""

    samples: tuple[tuple[int, int, dict[str, float], dict[str, float] | None], ...]
    dropped: int = 0


@dataclass(frozen=True)
class Finished:
    """A replay ended; `result` is its `PlaybackResult`."""

    result: Any


@dataclass(frozen=True)
class Done:
    """A `Torque` or `Status` request was carried out (`error`: why not; `value`: its answer)."""

    error: str | None = None
    kind: str = ""
    value: Any = None


@dataclass(frozen=True)
class EStopped:
    """An emergency stop was sent (`stop_error`: why the torque-off could not be sent)."""

    stop_error: str | None
    reason: str


@dataclass(frozen=True)
class Failed:
    """The child could not do what was asked: kind "robot" | "input" | "internal"."""

    kind: str
    message: str


# -- framing: zeno_session.framing (shared with the pose worker) ------------------------
