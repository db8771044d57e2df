"""Responsiveness of the operator app: start to first screen, and key latency under load.

1. Start to first screen: a fresh interpreter is launched and the time until the setup
   screen is mounted (headless) is taken, five times; side by side with a bare Textual app
   (Header + Footer only) as the floor Textual itself sets, and, when tmux is there, the
   real `zeno-session` in a 140x45 tmux pane until its setup screen is drawn.
2. Key latency: a key press (F1, which opens the help modal, then escape) is posted and
   timed until the screen has changed, 20 times each (a) with the app idle, (b) while the
   bundled RGB video is processed by MediaPipe in its child process, (c) while the simulated
   robot streams a replay in real time. Target: every key handled within 100 ms.

    /work/venv/bin/python benchmarks/bench_tui.py     # writes benchmarks/results/tui.md
"""

from __future__ import annotations

import asyncio
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "benchmarks" / "results"
PY = sys.executable

CHILD_APP = """
import time, asyncio, sys
from pathlib import Path
from zeno_session.tui.app import ZenoApp, AppConfig
from zeno_session.tui.setup import SetupScreen
async def main():
    app = ZenoApp(AppConfig(sessions_root=Path(sys.argv[1])))
    async with app.run_test(size=(140, 45)) as pilot:
        while not isinstance(app.screen, SetupScreen) or not app.screen.is_mounted:
            await asyncio.sleep(0.002)
        print(time.time())
asyncio.run(main())
"""

CHILD_BARE = """
import time, asyncio
from textual.app import App
from textual.widgets import Footer, Header
class Bare(App):
    def compose(self):
        yield Header()
        yield Footer()
async def main():
    app = Bare()
    async with app.run_test(size=(140, 45)) as pilot:
        while not app.screen.is_mounted:
            await asyncio.sleep(0.002)
        print(time.time())
asyncio.run(main())
"""


def start_times(code: str, n: int = 5) -> list[float]:
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(n):
            t0 = time.time()
            proc = subprocess.run([PY, "-c", code, tmp], capture_output=True, text=True,
                                  check=True, cwd=REPO)
            out.append(float(proc.stdout.strip().splitlines()[-1]) - t0)
    return out


def tmux_start_times(n: int = 3) -> list[float]:
    if not shutil.which("tmux"):
        return []
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            name = f"zeno_bench_{os.getpid()}_{i}"
            t0 = time.monotonic()
            subprocess.run(["tmux", "new-session", "-d", "-s", name, "-x", "140", "-y", "45",
                            f"cd '{REPO}' && ZENO_SESSIONS='{tmp}' '{PY}' -m zeno_session"],
                           check=True)
            try:
                while True:
                    screen = subprocess.run(["tmux", "capture-pane", "-p", "-t", name],
                                            capture_output=True, text=True).stdout
                    if "Start session" in screen:
                        out.append(time.monotonic() - t0)
                        break
                    if time.monotonic() - t0 > 20:
                        out.append(float("inf"))  # counted, shown as a timeout
                        break
                    time.sleep(0.01)
            finally:
                subprocess.run(["tmux", "kill-session", "-t", name], capture_output=True)
    return out


def prepared_session(root: Path) -> Path:
    """A session whose trial 1 has trainer, DMP and a played robot take (engine calls)."""
    from zeno_session.adapt import stretch_for_speed
    from zeno_session.session import Session

    s = Session.create(root, "BENCH01")
    t = s.new_trial("wave")
    t.capture_trainer(gesture_name="wave")
    params = stretch_for_speed(t.model(), t.planned_params, s.robot_config, arm=t.hand)
    t.rollout(params)
    t.replay(realtime=False)
    return s.folder


def send_key(app, key: str) -> None:
    """Deliver a key the way the terminal driver does (Pilot's path, without its idle wait)."""
    from textual import events

    event = events.Key(key, None)
    event.set_sender(app)
    app._driver.send_message(event)


async def until(cond, limit: float = 5.0) -> None:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > limit:
            raise TimeoutError("the screen did not change within 5 s")
        await asyncio.sleep(0.0005)


def status(app) -> str:
    return str(app.screen.query_one("#status").render())


def _worker(app, job: str | None):
    entry = app._jobs.get(job) if job else None
    return entry[0] if entry else None


async def key_latency(app, key: str, expect: str, n: int, job: str | None = None) -> list[float]:
    """Clear the status line, send `key`, time until the screen's status says `expect`.

    While job `job` runs, it may end between the check and the key: the key then does what
    it does on an idle screen (starts the job again, or the screen has moved on), so that
    press is not counted and the series ends.
    """
    out = []
    for _ in range(n):
        if job is not None and not app.job_running(job):
            break
        app.screen.query_one("#status").update("")
        await asyncio.sleep(0.02)
        screen, worker, t0 = app.screen, _worker(app, job), time.perf_counter()
        send_key(app, key)

        def ended(screen=screen, worker=worker) -> bool:
            return job is not None and (app.screen is not screen or not app.job_running(job)
                                        or _worker(app, job) is not worker)

        await until(lambda: ended() or expect in status(app))
        if ended() and expect not in status(app):
            break  # the job ended around the key press (see above)
        out.append(time.perf_counter() - t0)
        await asyncio.sleep(0.05)
    return out


async def help_cycle(app, n: int, busy) -> list[float]:
    """F1 (help modal up) then escape (back): both keys and both screen switches."""
    from zeno_session.tui.dialogs import HelpScreen

    out = []
    for _ in range(n):
        if busy is not None and not busy():
            break
        t0 = time.perf_counter()
        send_key(app, "f1")
        await until(lambda: isinstance(app.screen, HelpScreen))
        send_key(app, "escape")
        await until(lambda: not isinstance(app.screen, HelpScreen))
        out.append(time.perf_counter() - t0)
        await asyncio.sleep(0.05)
    return out


async def latencies() -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    from zeno_session.tui.app import AppConfig, ZenoApp
    from zeno_session.tui.imitation import ImitationScreen
    from zeno_session.tui.replay import ReplayScreen

    video = sorted((REPO / "assets" / "recordings").rglob("*.mp4"))
    keys: dict[str, list[float]] = {}
    helps: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sessions"
        folder = prepared_session(root)
        app = ZenoApp(AppConfig(sessions_root=root, realtime=True))
        async with app.run_test(size=(140, 45)) as pilot:
            await pilot.pause()
            app.reopen_session(folder)
            await pilot.pause(0.5)
            assert isinstance(app.screen, ImitationScreen), type(app.screen)
            app.goto("robot")
            await pilot.pause(0.5)
            label = "idle (robot replay screen, s: 'not playing')"
            keys[label] = await key_latency(app, "s", "not playing", 20)
            helps["idle"] = await help_cycle(app, 10, None)
            app.goto("subject")
            await pilot.pause(0.5)
            if video:
                app.screen.query_one("#source").value = str(video[0])
                await pilot.press("f5")
                await until(lambda: "frame" in status(app), 30)  # MediaPipe is running
                busy = lambda: app.job_running("subject")  # noqa: E731
                label = "while a video is processed (MediaPipe child; f5: 'already running')"
                keys[label] = await key_latency(app, "f5", "already running", 20, "subject")
                helps["video processed"] = await help_cycle(app, 10, busy)
                # the capture's end starts the score job (DTW, its first use compiles): the
                # robot phase below is measured with no other job running
                await pilot.pause(0.5)
                while app.job_running("subject") or app.job_running("score"):
                    await asyncio.sleep(0.05)
                await pilot.pause(0.5)
            app.goto("robot")
            await pilot.pause(0.5)
            assert isinstance(app.screen, ReplayScreen)
            await pilot.press("p")
            await until(lambda: app.robot_moving)
            await asyncio.sleep(0.3)
            busy = lambda: app.robot_moving  # noqa: E731
            label = "while the robot streams (sim, real time; p: 'already playing')"
            keys[label] = await key_latency(app, "p", "already playing", 20, "replay")
            helps["robot streams"] = await help_cycle(app, 10, busy)
            app.action_estop()
            while app.job_running("replay"):
                await asyncio.sleep(0.05)
    return keys, helps


def stats(xs: list[float]) -> tuple[float, float, float]:
    xs = sorted(xs)
    p95 = xs[min(len(xs) - 1, round(0.95 * (len(xs) - 1)))]
    return statistics.median(xs), p95, xs[-1]


def ms_rows(table: dict[str, list[float]]) -> list[str]:
    """One markdown row per non-empty timing list: count, median, p95 and max in ms."""
    rows = []
    for label, xs in table.items():
        if xs:
            med, p95, mx = stats(xs)
            rows.append(f"| {label} | {len(xs)} | {med * 1e3:.1f} | {p95 * 1e3:.1f} | "
                        f"{mx * 1e3:.1f} |")
    return rows


def main() -> int:
    app = start_times(CHILD_APP)
    bare = start_times(CHILD_BARE)
    tm = tmux_start_times()
    lines = ["# Operator app responsiveness (`benchmarks/bench_tui.py`)", "",
             f"Machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "## Start to first screen (target ≤ 1.5 s)", "",
             "| what | runs | median s | max s |", "|---|---|---|---|"]
    for label, xs in (("zeno-session app, headless, fresh interpreter → setup screen", app),
                      ("bare Textual app (Header + Footer), same method (floor)", bare),
                      ("`zeno-session` in a tmux pane → setup screen drawn", tm)):
        if xs:
            if max(xs) == float("inf"):
                label += " (inf = no screen within 20 s)"
            lines.append(f"| {label} | {len(xs)} | {statistics.median(xs):.2f} | "
                         f"{max(xs):.2f} |")
    keys, helps = asyncio.run(latencies())
    lines += ["", "## Key press handled: key sent → its action has updated the status line "
              "(target ≤ 100 ms)", "",
              "| while | presses | median ms | p95 ms | max ms |", "|---|---|---|---|---|"]
    lines += ms_rows(keys)
    lines += ["", "## F1 help round trip: F1 → help modal up → escape → back (two keys, two "
              "screen switches)", "",
              "| while | cycles | median ms | p95 ms | max ms |", "|---|---|---|---|---|"]
    lines += ms_rows(helps)
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "tui.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
