"""What a robot take's replay means for the rest of the trial (SPEC §7 "a fault ends the trial").

A replay that ends in a fault (servo alarm, lost port, watchdog, failed reads: whatever the
player reports as neither completed nor stopped) is marked in the take's manifest with a
`fault` record naming the robot (its port) and the message. Such a take is never scored nor
adapted from: `refuse_faulted` is the one check `Trial.score` and `Trial.propose` make, and
the trial's next step is a robot retake (`Trial.next_step()` is "replay"). Alarms of servos
the gesture does not move (the torso, the other arm) do not stop the replay; they are
recorded with the take as warnings (`outside_alarms`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from zeno_session.errors import InputError

if TYPE_CHECKING:
    from zeno_session.session.records import RobotTake

#: the take statuses a replay can leave (the player's "completed" is recorded as "played")
PLAYED, STOPPED, FAULT = "played", "stopped", "fault"


def robot_label(robot: Any) -> str:
    """How an error names the robot: its serial port, or "simulated robot"."""
    # a robot in this process has a bus; the loop process (`RobotProcess`) its kind and port
    port = getattr(getattr(robot, "bus", None), "port", None) or getattr(robot, "port", None)
    if port:
        return str(port)
    from zeno_session.robot.sim import SimulatedRobot

    if isinstance(robot, SimulatedRobot) or getattr(robot, "kind", None) == "sim":
        return "simulated robot"
    return type(robot).__name__


def take_status(playback_status: str) -> str:
    """The robot take's status for the player's result status (anything else is a fault)."""
    return {"completed": PLAYED, "stopped": STOPPED}.get(playback_status, FAULT)


def fault_record(playback_status: str, message: str, robot: Any) -> dict[str, Any] | None:
    """The manifest's `fault` entry for a replay that faulted, else None."""
    from zeno_session.session.records import RobotTake

    if take_status(playback_status) != FAULT:
        return None
    return RobotTake.fault_entry(robot_label(robot), str(message), playback_status)


def fault_of(take: RobotTake | None) -> dict[str, Any] | None:
    """The fault record of a robot take, or None if it did not fault (`RobotTake.fault_record`:
    a take written before faults were recorded as such counts as faulted all the same)."""
    return None if take is None else take.fault_record()


def refuse_faulted(trial_number: int, take: RobotTake, what: str) -> None:
    """`InputError` when the robot take in use faulted: it is not scored nor adapted from."""
    text = take.fault_text()
    if text is None:
        return
    raise InputError(f"trial {trial_number}",
                     f"cannot {what}: robot take {take.number} ended with a fault "
                     f"({text}); retake the robot step (replay) first")


def outside_alarms(robot: Any, joints: Iterable[str]) -> list[str]:
    """Warnings for servos outside the played `joints` (torso, other arm) that report an alarm.

    One status read per servo (bounded by the bus timeouts); a robot that cannot be asked
    (port lost after a fault) gives one warning saying the check could not be made.
    """
    from zeno_session.robot.protocol import ALARM_ERRORS

    played = set(joints)
    others = [n for n in robot.config.joints if n not in played]
    if not others:
        return []
    try:
        states = robot.status(others)
    except Exception as exc:  # any failure here must not hide the replay's own result
        return [f"the servos outside the gesture ({', '.join(others)}) could not be checked "
                f"for alarms: {exc}"]
    out = []
    for name in others:
        st = states.get(name)
        bad = [e for e in (st.errors if st is not None else ()) if e in ALARM_ERRORS]
        if bad:
            out.append(f"{name}: servo id {robot.config.joints[name].id} reports "
                       f"{', '.join(bad)} (not part of this gesture; check it before the next "
                       "replay)")
    return out


def scored_series_of(take: RobotTake) -> Any:
    """The `robot.series.RobotSeries` a score of this robot take compares with the subject:
    its feedback over the motion, or the command when it has no feedback (never played)."""
    from zeno_session.robot.series import scored_series
    from zeno_session.trajectory import read_angles_csv

    command = read_angles_csv(take.command_file)
    sent = feedback = None
    if take.sent_file.is_file() and take.feedback_file.is_file():
        sent = read_angles_csv(take.sent_file)
        feedback = read_angles_csv(take.feedback_file)
    phase_end = (command.meta.get("dmp_rollout") or {}).get("phase_end_s")
    playback = take.playback()  # the player's own time stretch (none in a session replay)
    stretch = playback.stretch() if playback is not None else 1.0
    end = None if phase_end is None else float(phase_end) * stretch
    return scored_series(command, sent=sent, feedback=feedback, motion_end_s=end)
