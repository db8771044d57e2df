"""The robot's control-loop process: owns the robot, streams replays, stops it on every end.

Started by `zeno_session.robot.loop.RobotProcess` as
`python -m zeno_session.robot._loop_child ESTOP_FD EVENTS_FD` with its commands on stdin
(`zeno_session.robot.messages`). Nothing else runs in this interpreter, so no rendering,
plotting or garbage of the app can delay a frame; the loop never waits for the parent:
feedback goes into a bounded buffer that a sender thread drains (oldest samples dropped if
the parent stops reading).

Every way out stops the robot: an e-stop byte, SIGINT/SIGTERM/SIGHUP, end-of-file on the
command or e-stop pipe, or a parent process id that changed (the parent died) switch torque
off at once from the thread that noticed it; a replay in progress then ends `stopped`, its
logs are written, and the process exits.
"""

from __future__ import annotations

import collections
import contextlib
import os
import queue
import signal
import sys
import threading
import time
import traceback
from typing import Any

from zeno_session import gc_pause
from zeno_session.robot import estop_trace
from zeno_session.robot import messages as m

#: how often the parent's process id is checked (a second way to notice its death)
PARENT_POLL_S = 0.1
#: after the parent died, the process exits by this time even if the replay has not ended
ORPHAN_EXIT_S = 3.0
#: at most this many frames of feedback wait for the parent (older ones are dropped)
FEEDBACK_BUFFER = 5000
#: feedback batches go out at most this often
FEEDBACK_INTERVAL_S = 0.02
#: after a replay, how long the parent may take to say it writes the logs; if it dies or
#: does not say so by then, the loop writes them itself
LOGS_WAIT_S = 20.0


class Outbox:
    """Events to the parent on a sender thread; feedback never blocks the loop."""

    def __init__(self, fd: int, on_broken: Any) -> None:
        self._fd = fd
        self._on_broken = on_broken
        self._samples: collections.deque[Any] = collections.deque(maxlen=FEEDBACK_BUFFER)
        self._appended = 0
        self._sent = 0
        self._events: queue.Queue[Any] = queue.Queue()
        self._wake = threading.Event()
        self.broken = False
        self._thread = threading.Thread(target=self._run, name="loop-outbox", daemon=True)
        self._thread.start()

    def sample(self, k: int, n: int, goals: dict[str, float],
               present: dict[str, float] | None) -> None:
        """Called by the loop for every frame: O(1), never blocks."""
        self._samples.append((k, n, goals, present))
        self._appended += 1
        self._wake.set()

    def put(self, msg: Any) -> None:
        """An event that must reach the parent (after the feedback queued before it)."""
        self._events.put(msg)
        self._wake.set()

    def flush(self, timeout: float) -> bool:
        """Wait until everything queued has been written (False: the parent is not reading)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not self.broken:
            if self._events.empty() and not self._samples:
                return True
            time.sleep(0.005)
        return False

    def _write(self, msg: Any) -> None:
        if self.broken:
            return
        try:
            m.send(self._fd, msg)
        except OSError:
            self.broken = True
            self._on_broken("the events pipe to the parent broke")

    def _drain_samples(self) -> None:
        batch = []
        while self._samples:
            try:
                batch.append(self._samples.popleft())
            except IndexError:
                break
        if batch:
            dropped = self._appended - self._sent - len(batch)
            self._sent = self._appended
            self._write(m.Feedback(tuple(batch), max(0, dropped)))

    def _run(self) -> None:
        while True:
            self._wake.wait(0.1)
            self._wake.clear()
            self._drain_samples()
            while True:
                try:
                    msg = self._events.get_nowait()
                except queue.Empty:
                    break
                self._drain_samples()
                self._write(msg)
            time.sleep(FEEDBACK_INTERVAL_S)


class Child:
    """The loop process's state: the robot, the request queue, the ways it stops."""

    def __init__(self, estop_fd: int, events_fd: int) -> None:
        self.robot: Any = None
        self.kind = ""
        self.requests: queue.Queue[Any] = queue.Queue()
        self.stop_event = threading.Event()
        self.parent_gone = threading.Event()
        self.closing = threading.Event()  # a Close arrived: the pipes' end is no death
        self.logs_kept = threading.Event()  # the parent writes the last logs (or it died)
        self.logs_orphaned = False  # ... it died before saying so
        self.gone_reason = ""
        self._estop_lock = threading.Lock()
        self._estop_fd = estop_fd
        self._parent = os.getppid()
        self.out = Outbox(events_fd, self.orphaned)

    # -- stops ---------------------------------------------------------------------------
    def estop(self, reason: str) -> None:
        """Torque off now (from whichever thread noticed), then tell the parent."""
        robot = self.robot
        if robot is None:
            return
        with self._estop_lock:
            estop_trace.mark("child_locked")
            error: str | None
            try:
                robot.emergency_stop()
                error = robot.stop_error
            except Exception as exc:  # report it: the parent says the servos may hold
                error = str(exc)
        self.out.put(m.EStopped(error, reason))

    def orphaned(self, reason: str) -> None:
        """The parent is gone: stop the robot, end the replay, exit soon whatever happens."""
        if self.parent_gone.is_set() or self.closing.is_set():
            return
        self.gone_reason = reason
        self.parent_gone.set()
        if not self.logs_kept.is_set():  # a replay's result the parent never took up
            self.logs_orphaned = True
            self.logs_kept.set()  # wake the wait: the logs are written here, now
        self.estop(f"the process that started the robot loop is gone ({reason})")
        self.requests.put(None)
        timer = threading.Timer(ORPHAN_EXIT_S, os._exit, args=(3,))
        timer.daemon = True
        timer.start()

    def on_signal(self, signum: int, frame: Any) -> None:
        # the handler may interrupt a bus transaction or hold a lock on the main thread: the
        # stop runs on a thread of its own
        name = signal.Signals(signum).name
        threading.Thread(target=self._signalled, args=(name,), daemon=True).start()

    def _signalled(self, name: str) -> None:
        self.estop(f"{name} received")
        self.stop_event.set()
        self.requests.put(None)  # then end the process

    # -- readers -------------------------------------------------------------------------
    def read_estops(self) -> None:
        while True:
            try:
                b = os.read(self._estop_fd, 64)
                estop_trace.mark("child_read")
            except OSError:
                b = b""
            if not b:
                self.orphaned("its e-stop pipe closed")
                return
            self.estop("e-stop requested")

    def read_commands(self) -> None:
        while True:
            try:
                msg = m.recv(0)
            except (OSError, EOFError, ValueError):
                msg = None
            if msg is None:
                self.orphaned("its command pipe closed")
                return
            if isinstance(msg, m.Stop):
                self.stop_event.set()
            else:
                if isinstance(msg, m.Close):
                    self.closing.set()
                elif isinstance(msg, m.Play):  # a Stop sent after this Play must count
                    self.stop_event.clear()
                    self.logs_kept.clear()
                elif isinstance(msg, m.LogsKept):
                    self.logs_kept.set()  # (before any end-of-file: the parent writes them)
                    continue
                self.requests.put(msg)

    def watch_parent(self) -> None:
        while not self.parent_gone.wait(PARENT_POLL_S):
            if os.getppid() != self._parent:
                self.orphaned("its process id changed")
                return

    # -- requests ------------------------------------------------------------------------
    def open(self, req: m.Open) -> bool:
        from zeno_session.errors import InputError, RobotError
        from zeno_session.robot.factory import RobotSpec, open_robot

        try:
            robot = open_robot(RobotSpec(req.kind, req.port, req.baud), req.config,
                               in_process=True)
            robot.connect()
        except (RobotError, InputError) as exc:
            kind = "input" if isinstance(exc, InputError) else "robot"
            self.out.put(m.Failed(kind, str(exc)))
            return False
        self.robot, self.kind = robot, req.kind
        self.out.put(m.Opened(tuple(robot.warnings), type(robot).__name__, os.getpid()))
        return True

    def play(self, req: m.Play) -> None:
        from zeno_session.robot.loop import write_replay_logs
        from zeno_session.robot.player import play_trajectory

        gc_pause.pause(self, True)  # no collection may hold the GIL while an e-stop comes
        try:
            result = play_trajectory(self.robot, req.traj, self.robot.config,
                                     rate_hz=req.rate_hz, realtime=req.realtime,
                                     stretch=req.stretch, start_speed_dps=req.start_speed_dps,
                                     rt_priority=req.rt_priority, progress=self.out.sample,
                                     stop_event=self.stop_event)
        finally:
            gc_pause.pause(self, False)
        if self.parent_gone.is_set() and result.status == "stopped":
            result.message = (f"{result.message}; the process that started the replay ended "
                              f"({self.gone_reason}): emergency stop, torque off")
        self.out.put(m.Finished(result))
        if req.logs is None or result.status == "refused":
            return
        # the parent says it writes the logs; if it dies (or hangs) first, write them here
        self.logs_kept.wait(LOGS_WAIT_S)
        if self.logs_kept.is_set() and not self.logs_orphaned:
            return
        try:
            write_replay_logs(result, req.logs, summary=True)
        except OSError as exc:
            print(f"the replay's logs could not be written: {exc}", file=sys.stderr)

    def torque(self, req: m.Torque) -> None:
        try:
            self.robot.torque(req.on, rearm=req.rearm)
        except Exception as exc:
            self.out.put(m.Done(str(exc), type(exc).__name__))
            return
        self.out.put(m.Done())

    def status(self, req: m.Status) -> None:
        try:
            states = self.robot.status(req.joints)
        except Exception as exc:
            self.out.put(m.Done(str(exc), type(exc).__name__))
            return
        self.out.put(m.Done(value=states))

    def serve(self) -> int:
        first = m.recv(0)
        if not isinstance(first, m.Open) or not self.open(first):
            self.out.flush(2.0)
            return 2
        gc_pause.freeze_startup_heap()  # the imports and the connected robot stay
        estop_trace.trace_gc()
        for target in (self.read_estops, self.read_commands, self.watch_parent):
            threading.Thread(target=target, name=target.__name__, daemon=True).start()
        try:
            while True:
                req = self.requests.get()
                if req is None or isinstance(req, m.Close):
                    break
                if isinstance(req, m.Play):
                    self.play(req)
                elif isinstance(req, m.Torque):
                    self.torque(req)
                elif isinstance(req, m.Status):
                    self.status(req)
        except BaseException as exc:
            self.estop(f"internal error: {exc}")
            self.out.put(m.Failed("internal", f"{type(exc).__name__}: {exc}"))
            traceback.print_exc()
            raise
        finally:
            self.out.flush(1.0)
            with contextlib.suppress(Exception):
                self.robot.close()
        return 0


def main(argv: list[str]) -> int:
    estop_fd, events_fd = int(argv[1]), int(argv[2])
    child = Child(estop_fd, events_fd)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, child.on_signal)
    with contextlib.suppress(AttributeError, OSError):  # inherited from a parent that blocked them
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})
    return child.serve()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
