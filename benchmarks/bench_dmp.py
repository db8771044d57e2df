"""Benchmark: DMP fit and rollout speed (issue 2: fit 8 joints x 1000 samples <= 5 ms,
rollout >= 1000x faster than real time).

Run: /work/venv/bin/python benchmarks/bench_dmp.py  -> writes benchmarks/results/dmp.md

Side by side in the same run: our rollout (the RK4 step of eq. 5 tabulated as an affine map and
run as a numpy prefix scan) against a literal Python loop of `transformation_step` (speed
only), its accuracy against scipy's solve_ivp on eq. (5) written out independently
(tests/helpers/dmp_oracle.py; the run fails when the error exceeds RK4's bound), and
`movement_primitives` (DMP.imitate / open_loop) when it is installed (it is not a project
dependency; the row says so when absent). Real-time factor = seconds of trajectory produced
per second of wall time.
"""

from __future__ import annotations

import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "dmp.md"
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parent / "tests"))  # the independent solve_ivp reference

from helpers.dmp_oracle import rk4_error_bound, solve_ivp_rollout  # noqa: E402

from zeno_session import dmp as D  # noqa: E402
from zeno_session.atomic import atomic_write_text  # noqa: E402
from zeno_session.dmp import DMP  # noqa: E402
from zeno_session.trajectory import COLUMNS, AngleTrajectory  # noqa: E402


def demo(n: int, rate: float, seed: int = 0) -> AngleTrajectory:
    """8 joints, rest to rest, a few smooth random strokes each."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    u = t / t[-1]
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    env = np.sin(np.pi * u) ** 2
    vals = np.column_stack([
        rng.uniform(-30, 30) + rng.uniform(-40, 40) * mj
        + env * sum(rng.uniform(-15, 15) * np.sin(k * np.pi * u + rng.uniform(0, 6))
                    for k in range(1, 5))
        for _ in range(8)])
    return AngleTrajectory(t, COLUMNS, vals)


def timed(fn, repeats: int) -> tuple[float, float, object]:
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.min(ts)), float(np.median(ts)), out


def reference_loop(model: DMP, tau: float = 1.0) -> tuple[np.ndarray, float]:
    """A literal RK4 loop of eq. (5) with the same grid as `DMP.rollout` (to the same length):
    a speed comparison, not an accuracy reference (it runs the same step function)."""
    ro = model.rollout(tau=tau)
    p, m = model.params, ro.meta["substeps"]
    tau_s = ro.meta["tau_s"]
    h = ro.meta["dt"] / m
    c, w = model.centers, model.widths
    x = np.array(list(model.start.values()))
    x0, g = x.copy(), np.array(list(model.goal.values()))
    v = np.zeros_like(x)
    out = [x.copy()]
    t0 = time.perf_counter()

    def sf(t):
        s = D.phase(np.array([t]), tau_s, p["alpha"], p["phase"])
        return s[0], D.forcing_term(s, model.weights, c, w)[0]

    for k in range(len(ro.trajectory) - 1):
        for j in range(m):
            t = (k * m + j) * h
            (s1, f1), (s2, f2), (s3, f3) = sf(t), sf(t + h / 2), sf(t + h)
            x, v = D.transformation_step(x, v, h, (s1, s2, s3), (f1, f2, f3), (g, g, g), x0,
                                         p["K"], p["D"], tau_s)
        out.append(x.copy())
    wall = time.perf_counter() - t0
    return np.max(np.abs(np.array(out) - ro.trajectory.values)), wall


def peer_movement_primitives(traj: AngleTrajectory):
    try:
        from movement_primitives.dmp import DMP as MPDMP
    except ImportError:
        return None
    T, Y = traj.time_s, traj.values
    dt = float(T[1] - T[0])

    def fit():
        d = MPDMP(n_dims=Y.shape[1], execution_time=float(T[-1]), dt=dt, n_weights_per_dim=25,
                  smooth_scaling=True, alpha_y=20.0, beta_y=5.0)
        d.imitate(T, Y)
        return d

    fb, fm, d = timed(fit, 20)
    d.configure(start_y=Y[0], goal_y=Y[-1])
    rb, rm, (tt, _y) = timed(lambda: d.open_loop(), 5)
    return fb, fm, rb, rm, float(tt[-1])


def _pct(model: DMP) -> float:
    """Max over joints of the tau = 1 rollout's RMSE as % of the joint's range."""
    err = np.array(list(model.fit_rmse_deg.values()))
    return float(np.max(100 * err / np.ptp(model.demo_values, axis=0)))


def _forcing_fit_sg_derivatives(model: DMP, window: int = 11) -> DMP:
    """The thesis' eq. (6) fit with Savitzky-Golay (cubic) derivatives instead of central
    differences: the 'better derivative estimate' experiment (same model otherwise)."""
    from scipy.signal import savgol_filter

    t, x, p = model.demo_time_s, model.demo_values, model.params
    dt, tau = model.dt, model.duration
    xd = savgol_filter(x, window, 3, deriv=1, delta=dt, axis=0)
    xdd = savgol_filter(x, window, 3, deriv=2, delta=dt, axis=0)
    s = D.phase(t, tau, p["alpha"], p["phase"])
    f_t = D.forcing_target(x, xd, xdd, s, x[0], x[-1], p["K"], p["D"], tau)
    w = D.fit_weights(s, f_t, model.centers, model.widths)
    return DMP(model.columns, p, w, t, x, model.meta)


def reproduction_table() -> list[str]:
    """Reproduction of real recordings (max over the right arm's joints, % of each joint's
    range), through the project's own angle pipeline; empty when ../shared/data is absent.

    Besides the fit configurations: the thesis fit with Savitzky-Golay derivatives, the
    trajectory fit's best over basis widths h x 1/8 ... x 8 at N = 25 (the least-squares
    optimum of the reproduction error for each h, so a lower bound for any fit of the
    weights), the sensor-noise floor (RMSE of raw minus smoothed angles, % of range, max
    over joints) and the smallest N at which the trajectory fit reaches 3 %.
    """
    data = HERE.parent.parent / "shared" / "data"
    if not (data / "README.md").is_file():
        return ["(real recordings not available: ../shared/data is absent)"]
    from zeno_session.capture import angles_from_source

    files = sorted((data / "labanotation-kinect-v2").glob("*.csv")) + [
        data / "msr-action3d" / f"{n}_skeleton3D.txt" for n in
        ("a01_s01_e01", "a01_s03_e01", "a09_s01_e01", "a09_s02_e01", "a09_s03_e01")]
    configs = (("forcing", 25, "none"), ("trajectory", 25, "none"), ("forcing", 25, "savgol"),
               ("trajectory", 25, "savgol"), ("forcing", 50, "savgol"),
               ("trajectory", 50, "savgol"))
    head = " | ".join(f"{m} N={n} {s}" for m, n, s in configs)
    extra = ("forcing N=25 savgol, SG derivatives | trajectory N=25 savgol, best h | "
             "noise floor | N for 3 % (trajectory savgol)")
    out = [f"| recording | s | {head} | {extra} |", "|---|---:|" + "---:|" * (len(configs) + 4)]
    for f in files:
        cells = []
        trajs = {sm: angles_from_source(f, side="right", rate_hz=30.0, smooth=sm)[1]
                 for sm in ("none", "savgol")}
        for method, n, smooth in configs:
            cells.append(f"{_pct(DMP.fit(trajs[smooth], n_basis=n, method=method)):.1f}")
        sg = trajs["savgol"]
        cells.append(f"{_pct(_forcing_fit_sg_derivatives(DMP.fit(sg))):.1f}")
        best = min(_pct(DMP.fit(sg, method="trajectory", width=D.default_width(25) * k))
                   for k in (0.125, 0.25, 0.5, 1, 2, 4, 8))
        cells.append(f"{best:.1f}")
        raw, smv = trajs["none"].values, sg.values
        ok = np.isfinite(raw).all(axis=1) & np.isfinite(smv).all(axis=1)
        noise = np.sqrt(np.mean((raw[ok] - smv[ok]) ** 2, axis=0)) / np.ptp(smv[ok], axis=0)
        cells.append(f"{100 * np.max(noise):.1f}")
        n_ok = next((n for n in range(25, 105, 5)
                     if _pct(DMP.fit(sg, n_basis=n, method="trajectory")) <= 3.0), None)
        cells.append("> 100" if n_ok is None else str(n_ok))
        out.append(f"| {f.name} | {sg.duration:.1f} | " + " | ".join(cells) + " |")
    return out


def cold_start() -> float:
    code = ("import time; t=time.perf_counter(); import numpy as np; "
            "from zeno_session.dmp import DMP; from zeno_session.trajectory import "
            "AngleTrajectory as A; t1=np.arange(300)/30; "
            "m=DMP.fit(A(t1,('a',),np.sin(t1)[:,None])); m.rollout(); "
            "print(time.perf_counter()-t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=HERE.parent)
    return float(out.stdout.strip())


def main() -> int:
    rows = []
    checks = []
    for n, rate in ((1000, 30.0), (1000, 100.0), (300, 30.0)):
        traj = demo(n, rate)
        DMP.fit(traj).rollout()  # warm up (first-call allocations)
        for method in ("forcing", "trajectory"):
            fb, fm, model = timed(lambda m=method, tr=traj: DMP.fit(tr, method=m), 30)
            rows.append((f"fit 8 joints x {n} samples @ {rate:g} Hz ({method})", fb, fm, None))
        model = DMP.fit(traj)
        for label, kw in (("rollout tau=1", {}), ("rollout tau=2", {"tau": 2.0}),
                          ("rollout goal change at 1/5", {"goal_change": (
                              0.2 * model.duration, {"right_alpha": 50.0})})):
            rb, rm, ro = timed(lambda kw=kw, md=model: md.rollout(**kw), 20)
            produced = ro.trajectory.duration
            rows.append((f"{label}, 8 joints, demo {n} @ {rate:g} Hz -> {produced:.1f} s",
                         rb, rm, produced / rm))
        if n == 300:
            _diff, wall = reference_loop(model)
            ro = model.rollout()
            rows.append(("speed comparison: literal Python RK4 loop of eq. (5)",
                         wall, wall, ro.trajectory.duration / wall))
            t0 = time.perf_counter()
            ref = solve_ivp_rollout(model, ro.trajectory.time_s)
            wall = time.perf_counter() - t0
            err = float(np.max(np.abs(ro.trajectory.values - ref)))
            omega = max(math.sqrt(model.params["K"]), math.sqrt(2 * np.max(model.widths))) \
                / model.duration  # the oscillator's or the narrowest basis' rate
            bound = rk4_error_bound(float(np.max(np.ptp(ref, axis=0))),
                                    omega * ro.meta["dt"] / ro.meta["substeps"])
            rows.append((f"accuracy reference: scipy solve_ivp DOP853 rtol 1e-12 (max diff "
                         f"{err:.1e} deg, RK4 bound {bound:.1e})", wall, wall,
                         ro.trajectory.duration / wall))
            checks.append(err <= bound)
            peer = peer_movement_primitives(traj)
            if peer is None:
                rows.append(("peer movement_primitives: not installed (not a dependency)",
                             float("nan"), float("nan"), None))
            else:
                fb, fm, rb, rm, dur = peer
                rows.append(("peer movement_primitives fit (imitate, 25 weights)", fb, fm, None))
                rows.append(("peer movement_primitives open_loop", rb, rm, dur / rm))
    cold = cold_start()
    lines = [
        "# DMP benchmark",
        "",
        f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
        f"`{platform.processor() or platform.platform()}`; best and median of repeated runs.",
        "Targets (issue 2): fit 8 joints x 1000 samples <= 5 ms; rollout >= 1000x real time.",
        "",
        "| what | best (ms) | median (ms) | x real time (median) |",
        "|---|---:|---:|---:|",
    ]
    for label, b, m, rt in rows:
        rt_s = "" if rt is None else f"{rt:,.0f}"
        lines.append(f"| {label} | {b * 1e3:.2f} | {m * 1e3:.2f} | {rt_s} |")
    lines += ["", f"Cold start (fresh interpreter: import + first fit + rollout of a 10 s demo): "
                  f"{cold * 1e3:.0f} ms (mostly the numpy import).", "",
              "## Reproduction of real recordings", "",
              "Right arm, SPEC §3 angles through `capture.angles_from_source` (30 Hz; smoothing "
              "none or Savitzky-Golay on the skeleton); cell = max over the 4 joints of the "
              "tau = 1 rollout's RMSE as % of that joint's range.", "",
              *reproduction_table(), ""]
    atomic_write_text(OUT, "\n".join(lines))  # creates benchmarks/results/ when missing
    print("\n".join(lines))
    return 0 if all(checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
