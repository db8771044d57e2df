"""Benchmark: the control loop in its own process, at the bus of the pty emulator (issue 10).

Run: /work/venv/bin/python benchmarks/bench_loop.py  → writes benchmarks/results/loop.md

The emulator (tests/helpers/servo_emulator.py) runs in a process of its own with its wire model on
(1 Mbps, 500 us return delay, 9 RX-28s) and timestamps every goal frame as it comes off the
modelled wire and every broadcast torque-off; `time.monotonic()` is the same clock in every
process, so latencies across processes are differences of its readings. A CPU-bound process
(`while True: pass`) runs throughout, on top of whatever else the machine is doing. Measured:
1. `zeno-session replay` (a 10 s wave of both arms at 50 Hz): command rate, period error median /
   p99 / max at the bus, reads;
2. the app (Pilot, headless, the replay screen's live plots on) playing the bundled wave
   after the README's keys (F5 · a · F5 · p): the same figures;
3. e-stop latency: the x key in the app (key press → torque-off at the bus), SIGINT to
   `replay`, and `kill -9` of the `replay` process (kill → torque-off at the bus);
4. the real app in a tmux pane: x and F9 alternately (`--tries`, 10) from `tmux send-keys`
   to the torque-off at the bus, each hop of the stop timestamped (ZENO_ESTOP_TRACE,
   zeno_session/robot/estop_trace.py), then `kill -9` of the app. `--tmux-only` runs just
   this part and writes benchmarks/results/loop_estop.md.
Targets (issue 10): >= 45 Hz, p99 <= 5 ms, max <= 25 ms; e-stop <= 150 ms; parent death <= 1 s.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import multiprocessing as mp
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "loop.md"
sys.path.insert(0, str(ROOT / "tests"))

from helpers.servo_emulator import EmulatedServo, ServoEmulator  # noqa: E402

from zeno_session.robot.config import load_robot_config  # noqa: E402
from zeno_session.trajectory import COLUMNS, AngleTrajectory, write_angles_csv  # noqa: E402

CFG = load_robot_config()
PY = sys.executable


class StampedEmulator(ServoEmulator):
    """The emulator, also timestamping each broadcast torque-off (Torque Enable := 0)."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.torque_offs: list[float] = []

    def _handle(self, sid, inst, params, ok, *, arrived, on_wire) -> None:
        if sid == 0xFE and inst == 0x03 and params[:2] == b"\x18\x00":
            self.torque_offs.append(time.monotonic())
        super()._handle(sid, inst, params, ok, arrived=arrived, on_wire=on_wire)


def _emulator_main(conn) -> None:
    with contextlib.suppress(AttributeError, OSError):  # hardware is not slowed by host load
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
    servos = [EmulatedServo(j.id, position=512, return_delay=250) for j in CFG.joints.values()]
    with StampedEmulator(servos, baud=1_000_000, wire_model=True) as emu:
        conn.send(emu.port)
        while True:
            cmd = conn.recv()
            if cmd == "count":
                conn.send(len(emu.frames))
            elif cmd == "take":
                conn.send(([(f.arrived, f.on_wire) for f in emu.frames], list(emu.torque_offs),
                           [s.torque_on for s in emu.servos.values()]))
                emu.frames.clear()
                emu.torque_offs.clear()
            elif cmd == "stop":
                break


class Emulator:
    def __init__(self) -> None:
        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_emulator_main, args=(child,), daemon=True)
        self.proc.start()
        self.port = self.conn.recv()

    def streaming(self, frames: int = 50, timeout: float = 30.0) -> bool:
        """Wait until `frames` goal frames have come since the last `take` (connect and the
        approach take longer on a loaded machine than any fixed sleep)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.conn.send("count")
            if self.conn.recv() >= frames:
                return True
            time.sleep(0.05)
        return False

    def take(self) -> tuple[np.ndarray, list[float], list[bool]]:
        self.conn.send("take")
        frames, offs, torque = self.conn.recv()
        return np.array(frames, float).reshape(-1, 2), offs, torque

    def close(self) -> None:
        self.conn.send("stop")
        self.proc.join(5)


def burner() -> subprocess.Popen:
    return subprocess.Popen([PY, "-c", "while True: pass"])


def stream_stats(on_wire: np.ndarray, period: float = 0.02) -> dict:
    gaps = np.diff(on_wire)
    err = np.abs(gaps - period) * 1e3
    return {"frames": len(on_wire), "rate": (len(on_wire) - 1) / (on_wire[-1] - on_wire[0]),
            "median": float(np.median(err)), "p99": float(np.percentile(err, 99)),
            "max": float(err.max())}


def wave_file(folder: Path, seconds: float = 10.0) -> Path:
    mid = {"alpha": 60.0, "beta": 30.0, "gamma": 0.0, "theta": 45.0}
    centre = np.array([mid[c.split("_")[1]] for c in COLUMNS])  # both arms (a CSV has no torso)
    t = np.arange(round(seconds * 50) + 1) / 50.0
    path = folder / "wave8.csv"
    write_angles_csv(AngleTrajectory(t, COLUMNS, centre + 20.0 * np.sin(np.pi * t)[:, None]),
                     path)
    return path


def replay_cli(traj: Path, port: str, out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(ROOT),
                                                                    os.environ.get("PYTHONPATH")))))
    return subprocess.Popen([PY, "-m", "zeno_session", "replay", str(traj), "--robot", "serial",
                             "--port", port, "--start-speed", "150", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def wait_frames(emu_frames_fn, n: int, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if emu_frames_fn() >= n:
            return
        time.sleep(0.02)


def cli_runs(emu: Emulator, tmp: Path) -> dict:
    traj = wave_file(tmp)
    res: dict = {}
    # 1. a whole replay
    proc = replay_cli(traj, emu.port, tmp / "full")
    proc.communicate(timeout=120)
    frames, _, _ = emu.take()
    meta = json.loads((tmp / "full" / "command.meta.json").read_text())
    n = meta["timing"]["frames_sent"]
    res["stream"] = stream_stats(frames[-n:, 1])
    res["reads"] = (meta["timing"]["reads_ok"], meta["timing"]["reads_failed"])
    res["status"] = meta.get("status")
    # 2. SIGINT (Ctrl-C) and 3. kill -9 mid-stream: signal -> torque-off at the bus
    for name, sig in (("sigint", signal.SIGINT), ("kill9", signal.SIGKILL)):
        lat = []
        for i in range(3):
            proc = replay_cli(traj, emu.port, tmp / f"{name}{i}")
            emu.streaming()  # connect, approach, then a second of frames
            t_sig = time.monotonic()
            proc.send_signal(sig)
            proc.communicate(timeout=30)
            time.sleep(1.2)  # (the latency is the emulator's stamp; this only waits for it)
            _, offs, torque = emu.take()
            after = [t for t in offs if t >= t_sig]
            lat.append((after[0] - t_sig) * 1e3 if after else float("nan"))
            res.setdefault(f"{name}_limp", []).append(not any(torque))
        res[name] = lat
    return res


def app_runs(emu: Emulator, tmp: Path) -> dict:
    from zeno_session.tui.app import AppConfig, ZenoApp
    from zeno_session.tui.replay import ReplayScreen

    res: dict = {}

    async def go() -> None:
        app = ZenoApp(AppConfig(sessions_root=tmp / "sessions", robot="serial", port=emu.port,
                                baud=1_000_000))
        async with app.run_test(size=(140, 45)) as pilot:
            async def settle(rounds: int = 40) -> None:
                for _ in range(rounds):
                    await pilot.pause(0.05)
                    if not any(w.is_running for w in app.workers):
                        return

            await settle()
            for key in ("f5", "a", "f5"):
                await pilot.press(key)
                await settle(200)
            assert isinstance(app.screen, ReplayScreen), type(app.screen)
            emu.take()
            await pilot.press("p")  # the whole gesture, live plots drawing
            await pilot.pause(1.0)
            while app.robot_moving:
                await pilot.pause(0.1)
            await settle()
            take = app.trial.used_take("robot")
            timing = json.loads((take.folder / "playback.json").read_text())["timing"]
            frames, _, _ = emu.take()
            n = timing["frames_sent"]
            res["stream"] = stream_stats(frames[-n:, 1])
            res["reads"] = (timing["reads_ok"], timing["reads_failed"])
            res["status"] = take.manifest.get("status")
            lat = []
            for _ in range(3):
                await pilot.press("p")
                if "E-stop is active" in str(app.screen.query_one("#status").render()):
                    await pilot.press("p")  # re-arm
                await pilot.pause(3.0)
                t_key = time.monotonic()
                await pilot.press("x")
                await pilot.pause(0.5)
                _, offs, torque = emu.take()
                after = [t for t in offs if t >= t_key]
                lat.append((after[0] - t_key) * 1e3 if after else float("nan"))
                res.setdefault("limp", []).append(not any(torque))
                while app.robot_moving:
                    await pilot.pause(0.1)
                await settle()
            res["estop"] = lat
            await pilot.press("ctrl+q")

    asyncio.run(go())
    return res


#: the e-stop path's hops in order (zeno_session.robot.estop_trace), then the emulator's
HOPS = ("send", "sent", "key_read", "key_scanned", "key_parsed", "estop_written", "child_read",
        "child_locked", "bus_locked", "torque_written", "bus")


def read_trace(path: Path, since: float) -> dict[str, float]:
    """The first time of each hop at or after `since` in the trace file."""
    first: dict[str, float] = {}
    with contextlib.suppress(OSError):
        for line in path.read_text().splitlines():
            parts = line.split()
            if len(parts) != 3:
                continue
            hop, t = parts[0].split(":")[0], float(parts[1])
            if t >= since - 1e-6 and hop not in first:  # (the file rounds to 1 us)
                first[hop] = t
    return first


def tmux_runs(emu: Emulator, tmp: Path, tries: int = 10) -> dict | None:
    """The real `zeno-session app` in a 140x45 tmux pane (a private tmux server): the
    README's keys, then x while the robot moves `tries` times (key sent → torque-off at the
    bus, each hop timestamped with ZENO_ESTOP_TRACE), then `kill -9` of the app mid-replay."""
    import shutil

    if shutil.which("tmux") is None:
        return None
    name = f"zeno-bench-{os.getpid()}"
    sock = ["-L", name]  # a private server: other tmux users cannot end it, nor it them
    trace = tmp / "estop-trace.txt"
    env = (f"PYTHONPATH={ROOT} ZENO_SESSIONS={tmp / 'tmux-sessions'} "
           f"ZENO_ESTOP_TRACE={trace}")
    cmd = (f"cd {ROOT} && {env} {PY} -m zeno_session app --robot serial --port {emu.port} "
           "--baud 1000000")

    def keys(*k: str) -> None:
        subprocess.run(["tmux", *sock, "send-keys", "-t", name, *k], check=True)

    res: dict = {"estop": [], "limp": [], "hops": [], "load": []}
    subprocess.run(["tmux", *sock, "new-session", "-d", "-s", name, "-x", "140", "-y", "45",
                    cmd], check=True)
    try:
        time.sleep(6)
        for k, wait in (("F5", 6), ("a", 4), ("F5", 6)):
            keys(k)
            time.sleep(wait)
        emu.take()
        for i in range(tries):
            keys("p")
            time.sleep(0.5)
            if i:
                keys("p")  # re-arm after the e-stop: pressed twice
            # the approach, then frames: six seconds of them before the first key, so the
            # tmux row's p99 rests on 300 periods (one second's 50 made p99 the maximum)
            emu.streaming(300 if i == 0 else 50)
            key = "F9" if i % 2 else "x"
            t_key = time.monotonic()
            with trace.open("a") as f:
                f.write(f"send {t_key:.6f} {os.getpid()}\n")
            keys(key)
            with trace.open("a") as f:
                f.write(f"sent {time.monotonic():.6f} {os.getpid()}\n")
            time.sleep(0.6)
            frames, offs, torque = emu.take()
            after = [t for t in offs if t >= t_key]
            hops = read_trace(trace, t_key)
            if after:
                hops["bus"] = after[0]
            hops["key"] = key
            res["hops"].append(hops)
            res["estop"].append((after[0] - t_key) * 1e3 if after else float("nan"))
            res["limp"].append(not any(torque))
            res["load"].append(os.getloadavg()[0])
            if i == 0 and len(frames) > 50:
                res["stream"] = stream_stats(frames[1:, 1])  # the frames before the stop
            time.sleep(1.0)
        # kill -9 of the app while the robot moves
        keys("p")
        time.sleep(0.5)
        keys("p")
        time.sleep(4.0)
        app_pid = None
        found = subprocess.run(["pgrep", "-f", "--", f"--port {emu.port}"], capture_output=True,
                               text=True).stdout.split()
        for cand in found:  # the app's interpreter, not the shell tmux started it from
            with contextlib.suppress(OSError):
                argv = Path(f"/proc/{cand}/cmdline").read_bytes().split(b"\0")
                if argv[0].decode() == PY and b"app" in argv:
                    app_pid = int(cand)
        if app_pid is None:
            raise RuntimeError(f"the app's process was not found among {found}")
        t_kill = time.monotonic()
        os.kill(app_pid, signal.SIGKILL)
        time.sleep(1.5)
        _, offs, torque = emu.take()
        after = [t for t in offs if t >= t_kill]
        res["kill9"] = (after[0] - t_kill) * 1e3 if after else float("nan")
        res["kill9_limp"] = not any(torque)
    finally:
        subprocess.run(["tmux", *sock, "kill-server"], capture_output=True)
    return res


def hop_table(hops: list[dict]) -> list[str]:
    """One row per e-stop key: ms from the key's `send` to each hop."""
    head = "| key | " + " | ".join(HOPS[1:]) + " |"
    rows = [head, "|" + "---|" * len(HOPS)]
    for h in hops:
        t0 = h.get("send")
        cells = [f"{(h[x] - t0) * 1e3:.1f}" if t0 is not None and x in h else "-"
                 for x in HOPS[1:]]
        rows.append(f"| {h.get('key', '?')} | " + " | ".join(cells) + " |")
    return rows


def spread(xs: list[float]) -> str:
    a = np.array([x for x in xs if x == x])
    if not a.size:
        return "no samples"
    return (f"min {a.min():.1f} / median {np.median(a):.1f} / max {a.max():.1f} ms over "
            f"{a.size} keys ({len(xs) - a.size} without a torque-off)")


def fmt_stream(label: str, r: dict) -> str:
    s = r["stream"]
    ok = s["rate"] >= 45 and s["p99"] <= 5 and s["max"] <= 25
    return (f"| {label} | {r['status']} | {s['frames']} | {s['rate']:.2f} Hz | "
            f"{s['median']:.3f} ms | {s['p99']:.3f} ms | {s['max']:.2f} ms | "
            f"{r['reads'][0]} ok, {r['reads'][1]} failed | {'met' if ok else 'NOT met'} |")


def tmux_lines(tm: dict | None) -> list[str]:
    """The real-terminal e-stop figures: the spread, then each key's hops."""
    if not tm:
        return ["- tmux not available: no real-terminal run."]
    loads = tm["load"]
    return [
        f"- x / F9 sent to the app in a tmux pane by `tmux send-keys`, alternately "
        f"({len(tm['estop'])} times; acted on in the terminal driver's input thread): "
        f"{spread(tm['estop'])}; limp after each: {all(tm['limp'])}; 1-min load average "
        f"during the keys {min(loads):.1f}-{max(loads):.1f}.",
        f"- `kill -9` of the app in the tmux pane mid-replay: {tm['kill9']:.1f} ms; limp: "
        f"{tm['kill9_limp']}.", "",
        "Each key's hops, ms after `tmux send-keys` was started (`sent`: the tmux client "
        "returned; `key_read`: the app's input thread read the bytes; `key_scanned`: it found "
        "the e-stop key in them; `key_parsed`: the parser gave the key to the e-stop hook (a "
        "second e-stop); `estop_written`: the first byte is on the loop's "
        "e-stop pipe; `child_read`: the loop process read it; `child_locked` / `bus_locked`: "
        "its e-stop and bus locks taken; `torque_written`: the broadcast torque-off written "
        "to the port; `bus`: the emulator parsed it):", "",
        *hop_table(tm["hops"]), ""]


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tmux-only", action="store_true",
                    help="only the real-terminal e-stop part (results/loop_estop.md)")
    ap.add_argument("--tries", type=int, default=10, help="e-stop keys sent in tmux (10)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    emu = Emulator()
    burn = burner()
    cli = app = None
    try:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            if not args.tmux_only:
                cli = cli_runs(emu, tmp)
                app = app_runs(emu, tmp)
            tm = tmux_runs(emu, tmp, args.tries)
    finally:
        burn.kill()
        burn.wait()
        emu.close()
    load1 = os.getloadavg()

    def lat(xs: list[float]) -> str:
        return ", ".join(f"{x:.1f}" for x in xs) + f" ms (max {max(xs):.1f} ms)"

    lines = [
        "# Control loop in its own process (issue 10)", "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, Linux {platform.release()}. Only the pty emulator was "
        "available (no RX-28 hardware): tests/helpers/servo_emulator.py in its own process, "
        "wire model on (1 Mbps, Return Delay 500 us), 9 servos; timings are taken at its modelled "
        "wire. "
        f"A CPU-bound process ran throughout. Load average (1/5/15 min) before: "
        f"{load0[0]:.1f}/{load0[1]:.1f}/{load0[2]:.1f}, after: {load1[0]:.1f}/{load1[1]:.1f}/"
        f"{load1[2]:.1f} — other engineers' test suites were running on the same 2 cores.", ""]
    if cli is not None and app is not None:
        lines += [
            "## Command stream at the bus", "",
            "| run | status | frames | command rate | period error median | p99 | max | reads | "
            "target (>= 45 Hz, p99 <= 5 ms, max <= 25 ms) |",
            "|---|---|---|---|---|---|---|---|---|",
            fmt_stream("`zeno-session replay`, 10 s wave, both arms (8 joints)", cli),
            fmt_stream("the app (Pilot), bundled wave, live plots on", app),
            *([fmt_stream("the app in a tmux pane (real terminal), live plots on, until the "
                          "first x", {"status": "stopped by x", "reads": ("-", "-"), **tm})]
              if tm and "stream" in tm else []), "",
            "## Stop latency (request → broadcast torque-off at the bus)", "",
            f"- x key in the app while the robot moves (3 times): {lat(app['estop'])}; servos "
            f"limp after each: {app['limp']} (target <= 150 ms).",
            f"- SIGINT (Ctrl-C) to `replay` (3 times): {lat(cli['sigint'])}; limp: "
            f"{cli['sigint_limp']}.",
            f"- `kill -9` of `replay` (3 times): {lat(cli['kill9'])}; limp: {cli['kill9_limp']} "
            "(target <= 1 s).",
            "",
            "Pilot posts keys straight to the app's event loop, so its x latency includes the "
            "time the loaded UI takes to get to the key; in a real terminal the driver's input "
            "thread sends the e-stop byte before the key reaches the event loop.", ""]
    lines += ["## E-stop key in a real terminal (tmux)", "", *tmux_lines(tm)]
    out = OUT.with_name("loop_estop.md") if args.tmux_only else OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
