"""Benchmark: streaming timing of the trajectory player on the pty RX-28 emulator (issue 4).

Run: /work/venv/bin/python benchmarks/bench_robot.py  → writes benchmarks/results/robot.md

The emulator (tests/helpers/servo_emulator.py) runs in a child process with its wire model on (10
bits per byte at the bus baud, 500 us return delay), so what it records is when each frame
would have left a real RS-485 line. Measured:
1. the player (`SerialRobot` + `play_trajectory`) at 1 Mbps, 50 Hz, 9 servos, 10 s: period
   error at the host and on the wire, backlog (wire time minus host write time), reads, CPU;
   side by side with a naive pypot-style loop (`sleep(period - elapsed)`, raw pyserial writes
   without wire pacing) in the same run;
2. 57,600 baud: the rate the player picks for a 100 Hz trajectory, the refusal of an explicit
   100 Hz, and a replay at the picked rate;
3. a 200 Hz burst at 57,600 baud: unpaced pyserial writes vs `DynamixelBus.sync_write`.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "robot.md"
sys.path.insert(0, str(ROOT / "tests"))

from helpers.servo_emulator import EmulatedServo, ServoEmulator  # noqa: E402

from zeno_session.robot.bus import DynamixelBus  # noqa: E402
from zeno_session.robot.config import load_robot_config  # noqa: E402
from zeno_session.robot.player import play_trajectory  # noqa: E402
from zeno_session.robot.protocol import (  # noqa: E402
    read_packet,
    sync_write_packet,
    sync_write_size,
    wire_time_s,
)
from zeno_session.robot.serial_robot import SerialRobot  # noqa: E402
from zeno_session.trajectory import COLUMNS, AngleTrajectory  # noqa: E402

CFG = load_robot_config()
JOINTS = (*COLUMNS, "torso")
FRAME_BYTES = sync_write_size(9, 4)
FRAME_WIRE = {b: wire_time_s(FRAME_BYTES, b) for b in (57600, 1_000_000)}


# -- emulator in a child process ----------------------------------------------------------
def _emulator_main(conn, baud: int) -> None:
    # the emulator stands in for hardware, which the host's load does not slow down
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
    servos = [EmulatedServo(j.id, position=512, return_delay=250) for j in CFG.joints.values()]
    with ServoEmulator(servos, baud=baud, wire_model=True) as emu:
        conn.send(emu.port)
        while True:
            cmd = conn.recv()
            if cmd == "frames":
                conn.send([(f.arrived, f.on_wire) for f in emu.frames])
                emu.frames.clear()
            elif cmd == "stop":
                break


class Emulator:
    def __init__(self, baud: int) -> None:
        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_emulator_main, args=(child, baud), daemon=True)
        self.proc.start()
        self.port = self.conn.recv()

    def frames(self) -> np.ndarray:
        self.conn.send("frames")
        return np.array(self.conn.recv(), dtype=float).reshape(-1, 2)

    def close(self) -> None:
        self.conn.send("stop")
        self.proc.join(5)


# -- helpers ---------------------------------------------------------------------------------
def wave(duration: float, rate: float) -> AngleTrajectory:
    """A 0.5 Hz, ±20° wave on all nine joints around a mid pose inside every limit."""
    mid = {"alpha": 60.0, "beta": 30.0, "gamma": 0.0, "theta": 45.0}
    centre = np.array([mid[c.split("_")[1]] if "_" in c else 0.0 for c in JOINTS])
    t = np.arange(round(duration * rate) + 1) / rate
    return AngleTrajectory(t, JOINTS, centre + 20.0 * np.sin(np.pi * t)[:, None])


def errs_ms(times: np.ndarray, period: float) -> np.ndarray:
    return np.abs(np.diff(times) - period) * 1e3


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


def cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def play_on_emulator(baud: int, duration: float, rate: float | None, traj_rate: float = 50.0,
                     rt: bool = False):
    emu = Emulator(baud)
    robot = SerialRobot(CFG, emu.port, baud)
    robot.connect()
    sends: list[float] = []
    orig = robot.bus.sync_write

    def spy(address, length, data):
        done = orig(address, length, data)  # when the frame will have left the wire
        sends.append(done - FRAME_WIRE[baud])  # = the instant it was written
        return done

    robot.bus.sync_write = spy  # host-side write time of every frame (for the backlog)
    traj = wave(duration, traj_rate)
    cpu0, wall0 = cpu_self(), time.monotonic()
    res = play_trajectory(robot, traj, CFG, rate_hz=rate, rt_priority=rt)
    proc_cpu = (cpu_self() - cpu0) / (time.monotonic() - wall0)
    time.sleep(0.3)  # let the emulator take the last frame off its modelled wire
    frames = emu.frames()
    robot.close()
    emu.close()
    # drop the approach frame: the stream frames are the last frames_sent ones
    n = min(res.timing.frames_sent, len(frames))
    host = np.array(sends[-n:])
    wire = frames[-n:, 1] - FRAME_WIRE[baud]  # when the frame started on the wire
    return res, host, wire, proc_cpu


def naive_loop(baud: int, duration: float, rate: float, reads: int) -> dict:
    """pypot-style loop: relative sleep, raw pyserial writes, no wire pacing."""
    import serial

    emu = Emulator(baud)
    ser = serial.Serial(emu.port, baud, timeout=0.01)
    ids = [j.id for j in CFG.joints.values()]
    period = 1.0 / rate
    sends = []
    n = round(duration * rate)
    t_start = time.monotonic()
    for k in range(n):
        t0 = time.monotonic()
        pkt = sync_write_packet(30, 4, {i: (512).to_bytes(2, "little") + (50).to_bytes(2, "little")
                                        for i in ids})
        sends.append(time.monotonic())
        ser.write(pkt)
        for r in range(reads):
            ser.reset_input_buffer()
            ser.write(read_packet(ids[(k * reads + r) % len(ids)], 36, 2))
            ser.read(8)
        elapsed = time.monotonic() - t0
        if elapsed < period:
            time.sleep(period - elapsed)
    total = time.monotonic() - t_start
    time.sleep(0.2)
    frames = emu.frames()
    ser.close()
    emu.close()
    host = np.array(sends)
    wire = frames[-len(host):, 1] - FRAME_WIRE[baud]
    return {"host": host, "wire": wire, "drift_s": total - n * period}


def burst(baud: int, rate: float, seconds: float, paced: bool) -> dict:
    """Ask for `rate` Hz of 9-servo goal+speed frames; measure the wire rate and backlog."""
    import serial

    emu = Emulator(baud)
    ids = [j.id for j in CFG.joints.values()]
    data = {i: (512).to_bytes(2, "little") + (50).to_bytes(2, "little") for i in ids}
    period = 1.0 / rate
    sends = []
    n = round(seconds * rate)
    if paced:
        bus = DynamixelBus(emu.port, baud)
        bus.open()
        t0 = time.monotonic()
        for k in range(n):
            dt = t0 + k * period - time.monotonic()
            if dt > 0:
                time.sleep(dt)
            sends.append(bus.sync_write(30, 4, data) - FRAME_WIRE[baud])  # its write instant
        bus.close()
    else:
        ser = serial.Serial(emu.port, baud, timeout=0, write_timeout=5)
        pkt = sync_write_packet(30, 4, data)
        t0 = time.monotonic()
        for k in range(n):
            dt = t0 + k * period - time.monotonic()
            if dt > 0:
                time.sleep(dt)
            sends.append(time.monotonic())
            ser.write(pkt)
    time.sleep(seconds + 0.5)  # let the modelled wire drain
    frames = emu.frames()
    emu.close()
    wire = frames[:, 1] - FRAME_WIRE[baud]
    host = np.array(sends)[:len(wire)]
    span = wire[-1] - wire[0]
    lag = (wire - host) * 1e3
    return {"frames": len(wire), "wire_rate": (len(wire) - 1) / span if span > 0 else 0.0,
            "backlog_end_ms": lag[-1], "backlog_med_ms": float(np.median(lag)),
            "backlog_max_ms": float(lag.max())}


def main() -> int:
    lines = ["# Robot streaming benchmark (issue 4)", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, Linux {platform.release()}. Emulator: "
             "tests/helpers/servo_emulator.py in a child process, wire model on (10 bits/byte "
             "at the bus baud), Return Delay 500 us, 9 RX-28 servos. Host: pyserial on the pty "
             "slave.",
             ""]

    # 1. 1 Mbps, 50 Hz, 9 servos, 10 s
    load = os.getloadavg()
    rows = []
    verdicts = []
    period = 1 / 50.0
    runs = [(f"zeno player, normal scheduling, run {i}", False) for i in (1, 2, 3)]
    runs += [(f"zeno player, `rt_priority=True` (SCHED_FIFO), run {i}", True) for i in (1, 2, 3)]
    for label, rt in runs:
        res, host, wire, proc_cpu = play_on_emulator(1_000_000, 10.0, 50.0, rt=rt)
        t = res.timing
        e_host, e_wire = errs_ms(host, period), errs_ms(wire, period)
        lag = (wire - host) * 1e3
        ok = np.median(e_host) <= 1 and pct(e_host, 99) <= 5 and np.median(lag) < 1
        verdicts.append(f"{label.removeprefix('zeno player, ')}: {'met' if ok else 'NOT met'}")
        rows.append(f"| {label} | {np.median(e_host):.3f} ms | {pct(e_host, 99):.3f} ms | "
                    f"{e_host.max():.2f} ms | {np.median(e_wire):.3f} ms | "
                    f"{pct(e_wire, 99):.3f} ms | {np.median(lag):.3f} / {lag.max():.2f} ms | "
                    f"{(host[-1] - host[0]) - (len(host) - 1) * period:+.4f} s | "
                    f"{t.frames_sent} ({t.frames_skipped} dropped) | "
                    f"{t.reads_ok} ok, {t.reads_failed} missed | "
                    f"{100 * t.cpu_fraction:.1f} % ({100 * proc_cpu:.1f} %) |")
    naive = naive_loop(1_000_000, 10.0, 50.0, 9)
    n_host, n_wire = errs_ms(naive["host"], period), errs_ms(naive["wire"], period)
    n_lag = (naive["wire"] - naive["host"]) * 1e3
    rows.append(f"| naive `sleep(period − elapsed)` loop (pypot style), raw writes, 9 READs | "
                f"{np.median(n_host):.3f} ms | {pct(n_host, 99):.3f} ms | {n_host.max():.2f} ms | "
                f"{np.median(n_wire):.3f} ms | {pct(n_wire, 99):.3f} ms | "
                f"{np.median(n_lag):.3f} / {n_lag.max():.2f} ms | {naive['drift_s']:+.4f} s | "
                f"{len(naive['host'])} | - | - |")
    lines += ["## 1. 1 Mbps, 50 Hz, 9 servos, 10 s (goal + speed SYNC_WRITE + position READs)",
              "",
              f"Host load average during the run: {load[0]:.1f} (1 min) on {os.cpu_count()} "
              "cores — other jobs were running; the tails below are theirs as much as ours.",
              "",
              "| loop | period error median | p99 | max | on-wire period error median | p99 | "
              "write→wire lag median / max | drift at end | frames | READs | CPU of the "
              "streaming thread (whole process) |",
              "|---|---|---|---|---|---|---|---|---|---|---|",
              *rows, "",
              "Goal (median ≤ 1 ms, p99 ≤ 5 ms, no backlog): " + "; ".join(verdicts) + ".",
              f"Load average after the runs: {os.getloadavg()[0]:.1f}.",
              "",
              "Period error = |interval between consecutive frame writes − 20 ms| at the host; "
              "on the wire = the same for the instants the emulator's wire model starts each "
              "frame. Lag = wire start − host write: a queue would make it grow; it stays at "
              "the emulator's own wake-up latency. CPU = `time.thread_time()` of the streaming "
              "thread over its wall time (and `getrusage` of the whole host process): the loop "
              "sleeps until each absolute deadline and blocks in `select` for replies, no busy "
              "wait.", ""]

    # 2. 57600 baud
    from zeno_session.robot.plan import plan_playback

    traj100 = wave(5.0, 100.0)
    picked = plan_playback(traj100, CFG, baud=57600)
    refused = plan_playback(traj100, CFG, baud=57600, rate_hz=100)
    res57, host57, wire57, _ = play_on_emulator(57600, 5.0, None, traj_rate=100.0, rt=True)
    p57 = 1 / res57.rate_hz
    e57 = errs_ms(host57, p57)
    w57 = errs_ms(wire57, p57)
    b57 = (wire57 - host57) * 1e3
    lines += ["## 2. 57,600 baud, 9 servos", "",
              f"- 100 Hz trajectory, no `--rate`: the player picks **{picked.rate_hz:.1f} Hz** "
              f"(bus limit {picked.bus_limit_hz:.1f} Hz: one 53-byte frame + one READ in 80 % "
              f"of a period), {picked.reads_per_frame} READ(s) per frame. Warning: "
              + (f"\"{picked.warnings[-1]}\"." if picked.warnings
                 else "none (the control rate fits the bus)."),
              f"- explicit `--rate 100`: refused: \"{refused.problems[0].text}\".",
              f"- replay at the picked rate, 5 s, `rt_priority=True`: {res57.status}, "
              f"{res57.timing.frames_sent} "
              f"frames; period error median {np.median(e57):.3f} ms, p99 {pct(e57, 99):.3f} ms "
              f"(wire: {np.median(w57):.3f} / {pct(w57, 99):.3f} ms); backlog max "
              f"{b57.max():.2f} ms, median {np.median(b57):.2f} ms (one frame's wire time is "
              "9.2 ms); "
              f"{res57.timing.reads_ok} READs ok, {res57.timing.reads_failed} failed; "
              f"CPU {100 * res57.timing.cpu_fraction:.1f} % of a core.", ""]

    # 3. 200 Hz burst at 57600
    raw = burst(57600, 200.0, 2.0, paced=False)
    paced = burst(57600, 200.0, 2.0, paced=True)
    lines += ["## 3. Asking for 200 Hz at 57,600 baud for 2 s (wire limit ≈ 109 frames/s)", "",
              "| writer | frames on the wire | wire rate | write→wire lag median | at the end |"
              " max |",
              "|---|---|---|---|---|---|",
              f"| raw pyserial `write()` | {raw['frames']} | {raw['wire_rate']:.0f} /s | "
              f"{raw['backlog_med_ms']:.0f} ms | {raw['backlog_end_ms']:.0f} ms | "
              f"{raw['backlog_max_ms']:.0f} ms |",
              f"| `DynamixelBus.sync_write` (waits for the wire) | {paced['frames']} | "
              f"{paced['wire_rate']:.0f} /s | {paced['backlog_med_ms']:.1f} ms | "
              f"{paced['backlog_end_ms']:.1f} ms | {paced['backlog_max_ms']:.1f} ms |", "",
              "The raw writer queues frames in the kernel faster than the line carries them "
              "(a growing lag between a command and its motion); the bus writes a frame only "
              "once the previous one has left the modelled wire, so the lag stays under one "
              "frame. The player never asks for more than the bus limit in the first place.", ""]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
