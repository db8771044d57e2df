"""The robot's control loop in its own process, and the one way the app and the CLI play.

`RobotProcess` starts `zeno_session.robot._loop_child` with `subprocess.Popen` (not
multiprocessing: its spawn fails inside a running Textual app, and a fork would copy the
app's threads) and talks to it with the typed messages of `zeno_session.robot.messages`:
connect, play (live feedback, then the final result), soft stop, e-stop, torque, close.
The loop in the child never waits for this process. An e-stop is one byte on a pipe of its
own, written without a lock, so a key handler, a signal handler or any thread can send it at
any moment. When this process dies, however it dies, the child sees end-of-file and
switches torque off; when the child dies, this side sends the torque-off itself.

`play()` is what the session engine and `zeno-session replay` call: a `RobotProcess` plays in
its child; a plain `Robot` (tests, injected fakes) plays in this process. Either way the
replay's logs are written by the side that has them as soon as it ends (`ReplayLogs`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from zeno_session.errors import InputError, RobotError
from zeno_session.robot import estop_trace
from zeno_session.robot import messages as m
from zeno_session.robot.config import RobotConfig
from zeno_session.robot.messages import ReplayLogs
from zeno_session.trajectory import AngleTrajectory

#: how long the child may take to start and connect (a serial bus pings every servo)
CONNECT_TIMEOUT_S = 30.0
#: how long a torque request may take
REQUEST_TIMEOUT_S = 10.0
#: after an interruption, how long to wait for the child's result (its logs)
STOP_WAIT_S = 3.0

Progress = Callable[[int, int, dict[str, float], dict[str, float] | None], None]

_live: weakref.WeakSet[RobotProcess] = weakref.WeakSet()


def write_replay_logs(result: Any, logs: ReplayLogs, *, summary: bool = False) -> None:
    """Write a replay's command and feedback logs (SPEC §3 CSVs, both or neither) and, with
    `summary` (the loop process, when its parent is gone), the playback summary too."""
    from zeno_session.atomic import atomic_write_json, output_set
    from zeno_session.trajectory import write_angles_csv

    extra = {"timing": result.timing.to_dict(), "warnings": list(result.warnings),
             "status": result.status, "message": result.message, **logs.meta}
    with output_set():  # both logs (and their sidecars) land, or neither does
        for traj, path, name in ((result.command, logs.command, "command"),
                                 (result.feedback, logs.feedback, "feedback")):
            if logs.skip_empty and len(traj) == 0:
                continue
            write_angles_csv(traj.with_meta(log=name, **extra), path)
    if summary and logs.playback is not None:
        atomic_write_json(logs.playback, {
            "status": result.status, "message": result.message, "rate_hz": result.rate_hz,
            "warnings": list(result.warnings), "stretch_factor": result.stretch_factor,
            "timing": result.timing.to_dict(), **logs.meta})


def play(robot: Any, traj: AngleTrajectory, config: RobotConfig, *,
         logs: ReplayLogs | None = None, progress: Progress | None = None, **options: Any,
         ) -> Any:
    """Play `traj` on `robot` (a `RobotProcess`: in its loop process; a `Robot`: here), then
    write its `logs` here; the loop process writes them itself only if this process dies
    (or hangs) before it could."""
    if isinstance(robot, RobotProcess):
        result = robot.play(traj, logs=logs, progress=progress, **options)
    else:
        from zeno_session.robot.player import play_trajectory

        result = play_trajectory(robot, traj, config, progress=progress, **options)
    if isinstance(robot, RobotProcess):
        robot.logs_kept()  # from here the logs are ours to write
    if logs is not None and result.status != "refused":
        write_replay_logs(result, logs)
    return result


def estop_all() -> int:
    """Emergency-stop every loop process this process started (signal-safe); how many."""
    n = 0
    for proc in list(_live):
        proc.emergency_stop()
        n += 1
    return n


@contextlib.contextmanager
def stop_on_signals(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP),
                    ) -> Iterator[list[int]]:
    """While the block runs, each of `signals` e-stops every loop process at once (no lock,
    no event loop involved) and is recorded in the yielded list; the block decides what to do
    next (a replay in progress ends `stopped` and its logs are kept). Main thread only; a
    no-op elsewhere."""
    seen: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def handler(signum: int, frame: Any) -> None:
        estop_all()
        seen.append(signum)

    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield seen
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def default_log_path() -> Path:
    """Where the loop process's own output goes: a private folder in the temp dir."""
    folder = Path(tempfile.gettempdir()) / f"zeno_session-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    return folder / "robot-loop.log"


class RobotProcess:
    """A robot (simulated or serial) driven by a control loop in its own process."""

    def __init__(self, config: RobotConfig, kind: str = "sim", port: str | None = None,
                 baud: int | None = None, *, log: Path | None = None) -> None:
        if kind not in ("sim", "serial"):
            raise InputError("robot", f"unknown robot kind {kind!r} (sim or serial)")
        self.config = config
        self.kind = kind
        self.port = port or config.bus.port if kind == "serial" else None
        self.baud = int(baud or config.bus.baud)
        self.log = log or default_log_path()
        self.warnings: list[str] = []
        self.robot_name = "SimulatedRobot" if kind == "sim" else "SerialRobot"
        self.stop_error: str | None = None
        self.pid: int | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._estop_w = -1
        self._events_r = -1
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self._inbox: list[Any] = []
        self._progress: Progress | None = None
        self._estopped = False
        self._dead = False
        self._fallback = "the robot was not stopped from here"
        self.estop_sent_at: float | None = None  # monotonic time of the last e-stop byte

    # -- lifecycle -----------------------------------------------------------------------
    def connect(self) -> None:
        """Start the loop process and connect the robot in it (RobotError if it fails)."""
        if self._proc is not None:
            return
        estop_r, estop_w = os.pipe()
        events_r, events_w = os.pipe()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the folder holding zeno_session/
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        try:
            with open(self.log, "ab") as logf:
                logf.write(f"\n=== {time.strftime('%Y-%m-%dT%H:%M:%S')} robot loop "
                           f"({self.kind})\n".encode())
                logf.flush()
                self._proc = subprocess.Popen(
                    [sys.executable, "-m", "zeno_session.robot._loop_child", str(estop_r),
                     str(events_w)], stdin=subprocess.PIPE, stdout=logf, stderr=logf,
                    pass_fds=(estop_r, events_w), env=env, close_fds=True,
                    start_new_session=True)
        except BaseException:
            for fd in (estop_r, estop_w, events_r, events_w):
                os.close(fd)
            raise
        os.close(estop_r)
        os.close(events_w)
        self._estop_w, self._events_r = estop_w, events_r
        threading.Thread(target=self._read_events, name="robot-loop-events",
                         daemon=True).start()
        _live.add(self)
        self._send(m.Open(self.config, self.kind, self.port, self.baud))
        reply = self._wait(lambda x: isinstance(x, (m.Opened, m.Failed)), CONNECT_TIMEOUT_S,
                           "connect to the robot")
        if isinstance(reply, m.Failed):
            self._reap()
            if reply.kind == "input":
                raise InputError("robot", reply.message)
            raise RobotError(reply.message)
        self.warnings = list(reply.warnings)
        self.robot_name = reply.robot
        self.pid = reply.pid

    def close(self) -> None:
        """End the loop process (torque is left as it is); idempotent."""
        if self._proc is None:
            return
        with contextlib.suppress(OSError, ValueError, RobotError):  # it may be gone already
            self._send(m.Close())
        self._reap()

    def _reap(self) -> None:
        proc, self._proc = self._proc, None
        _live.discard(self)
        if proc is None:
            return
        with contextlib.suppress(OSError, ValueError):
            if proc.stdin is not None:
                proc.stdin.close()
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if self._estop_w >= 0:
            with contextlib.suppress(OSError):
                os.close(self._estop_w)
            self._estop_w = -1

    def __enter__(self) -> RobotProcess:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the Robot surface the app uses -------------------------------------------------
    @property
    def estopped(self) -> bool:
        """True after an emergency stop until torque is switched on again."""
        return self._estopped

    def emergency_stop(self) -> None:
        """Torque off now: one byte to the loop, no lock (safe in a signal handler)."""
        self._estopped = True
        fd = self._estop_w
        if fd < 0:
            return
        try:
            os.write(fd, m.ESTOP_BYTE)
            self.estop_sent_at = time.monotonic()
            estop_trace.mark("estop_written")
        except OSError:  # the child is gone: _read_events sends the torque-off itself
            pass

    def torque(self, on: bool, joints: Any = None, *, rearm: bool = True) -> None:
        """Switch torque on (`rearm`: clears an e-stop) or off, in the loop process."""
        if joints is not None:
            raise RobotError("the robot loop switches torque for every joint at once")
        self._send(m.Torque(bool(on), rearm))
        done = self._wait(lambda x: isinstance(x, m.Done), REQUEST_TIMEOUT_S, "switch torque")
        if done.error:
            if done.kind == "EmergencyStopped":
                from zeno_session.robot.base import EmergencyStopped

                raise EmergencyStopped(done.error)
            raise RobotError(done.error)
        if on and rearm:
            self._estopped = False

    def status(self, joints: Any = None) -> dict[str, Any]:
        """Each joint's `ServoState`, read by the loop process (between replays)."""
        self._send(m.Status(None if joints is None else tuple(joints)))
        done = self._wait(lambda x: isinstance(x, m.Done), REQUEST_TIMEOUT_S, "read the servos")
        if done.error:
            raise RobotError(done.error)
        return dict(done.value or {})

    # -- playing ---------------------------------------------------------------------------
    def play(self, traj: AngleTrajectory, *, rate_hz: float | None = None,
             realtime: bool = True, stretch: bool = False, start_speed_dps: float | None = None,
             rt_priority: bool = False, progress: Progress | None = None,
             stop_event: threading.Event | None = None, logs: ReplayLogs | None = None,
             watchdog_s: float | None = None) -> Any:
        """Play `traj` in the loop process; returns its `PlaybackResult`. The caller calls
        `logs_kept()` and writes the `logs` (`play()` does both); until then the loop holds
        the result and writes the logs itself if the caller dies.

        `progress(frame, frames, commanded, present)` is called on a reader thread with the
        live feedback; `stop_event` is a soft stop. An interruption here (Ctrl-C) e-stops
        the robot and waits briefly for the result, so the logs are written, then goes on.
        """
        from zeno_session.robot.player import DEFAULT_START_SPEED_DPS

        if self._proc is None:
            raise RobotError("the robot is not connected")
        if watchdog_s is not None:
            raise RobotError("watchdog_s is fixed inside the robot loop")
        req = m.Play(traj, rate_hz, realtime, stretch,
                     start_speed_dps or DEFAULT_START_SPEED_DPS, rt_priority, logs)
        self._progress = progress
        try:
            self._send(req)
            stopped = False
            while True:
                with self._cond:
                    got = self._take(lambda x: isinstance(x, (m.Finished, m.Failed)))
                    if got is None and not self._dead:
                        self._cond.wait(0.05)
                        got = self._take(lambda x: isinstance(x, (m.Finished, m.Failed)))
                if got is not None:
                    return self._outcome(got, traj)
                if self._dead:
                    return self._died_result(traj)
                if stop_event is not None and stop_event.is_set() and not stopped:
                    stopped = True
                    self._send(m.Stop())
        except BaseException:
            self.emergency_stop()
            self._wait(lambda x: isinstance(x, (m.Finished, m.Failed)), STOP_WAIT_S,
                       "end the replay", check=False)
            raise
        finally:
            self._progress = None

    def logs_kept(self) -> None:
        """Tell the loop the last replay's logs are written here (it need not write them)."""
        with contextlib.suppress(RobotError):
            self._send(m.LogsKept())

    def _outcome(self, got: Any, traj: AngleTrajectory) -> Any:
        if isinstance(got, m.Failed):
            raise RobotError(f"robot loop: {got.message} (details in {self.log})")
        result = got.result
        if result.status == "stopped" and "emergency stop" in result.message:
            self._estopped = True
        return result

    def _died_result(self, traj: AngleTrajectory) -> Any:
        from zeno_session.robot.player import PlaybackResult, TimingStats

        code = self._proc.poll() if self._proc is not None else None
        empty = AngleTrajectory(traj.time_s[:0], traj.columns, traj.values[:0])
        return PlaybackResult("fault", f"the robot loop process ended unexpectedly (exit code "
                                       f"{code}; details in {self.log}); {self._fallback}",
                              empty, empty, 0.0, TimingStats())

    def _fallback_stop(self) -> str:
        """The child died: send the torque-off from here (serial), and say what happened."""
        self._estopped = True
        if self.kind != "serial":
            return "simulated robot stopped"
        from zeno_session.robot import protocol as p
        from zeno_session.robot.bus import DynamixelBus
        from zeno_session.robot.control_table import REG

        bus = DynamixelBus(str(self.port), self.baud)
        try:
            bus.open()
            for _ in range(2):
                bus.emergency_write(REG["torque_enable"].address, b"\x00")
        except p.BusError as exc:
            return (f"the torque-off could not be sent ({exc}): the servos may still hold "
                    "their last goal; switch the robot's power off if it does not go limp")
        finally:
            bus.close()
        return "robot stopped (torque off, sent by the app)"

    # -- plumbing --------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        proc = self._proc
        if proc is None or proc.stdin is None:
            raise RobotError("the robot loop process is not running")
        with self._send_lock:
            try:
                m.send(proc.stdin.fileno(), msg)
            except OSError as exc:
                raise RobotError(f"the robot loop process is not running ({exc}; details in "
                                 f"{self.log})") from None

    def _read_events(self) -> None:
        fd = self._events_r
        try:
            while True:
                try:
                    msg = m.recv(fd)
                except (OSError, EOFError, ValueError):
                    msg = None
                if msg is None:
                    break
                if isinstance(msg, m.Feedback):
                    cb = self._progress
                    if cb is not None:
                        for k, n, goals, present in msg.samples:
                            cb(k, n, goals, present)
                    continue
                if isinstance(msg, m.EStopped):
                    self._estopped = True
                    self.stop_error = msg.stop_error
                    continue
                with self._cond:
                    self._inbox.append(msg)
                    self._cond.notify_all()
        finally:
            os.close(fd)
            if self._proc is not None and self in _live:
                # the child ended without being closed: make sure the robot is limp
                try:
                    self._fallback = self._fallback_stop()
                except Exception as exc:
                    self._fallback = f"the torque-off could not be sent ({exc})"
            with self._cond:
                self._dead = True
                self._cond.notify_all()

    def _take(self, match: Callable[[Any], bool]) -> Any:
        for i, msg in enumerate(self._inbox):
            if match(msg):
                return self._inbox.pop(i)
        return None

    def _wait(self, match: Callable[[Any], bool], timeout: float, what: str, *,
              check: bool = True) -> Any:
        end = time.monotonic() + timeout
        with self._cond:
            while True:
                got = self._take(match)
                if got is not None:
                    return got
                left = end - time.monotonic()
                if self._dead or left <= 0:
                    break
                self._cond.wait(min(left, 0.1))
        if not check:
            return None
        if self._dead:
            code = self._proc.poll() if self._proc is not None else None
            raise RobotError(f"the robot loop process ended before it could {what} (exit "
                             f"code {code}; details in {self.log})")
        raise RobotError(f"the robot loop did not {what} within {timeout:.0f} s")
