"""What scoring the robot's feedback over the motion changes (issue 10, SPEC §5).

Run: /work/venv/bin/python benchmarks/bench_robot_series.py → benchmarks/results/robot_series.md

For each bundled gesture at the trainer's ideal parameters (the fastest safe tau with the
shipped zeno.toml, rolled out at the control rate), played on the simulated robot (virtual
clock, its speed-model feedback), a *perfect imitation* is scored three ways with the
session's default scorer settings (beta + theta, robot normalisation):

- old rule: the whole command, settling tail past the DMP phase end included;
- the command over the motion (the new rule for a dry run);
- the feedback over the motion (the new rule: `robot/series.py`).

Two perfect imitations: (a) the trainer's demonstration, re-timed to the robot's pace
(times × tau): the gesture as shown, done exactly; (b) the command over the motion (a
subject who copies the commanded motion sample for sample: what the feedback rule costs
when the robot lags its command).
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "robot_series.md"

from zeno_session.adapt import ideal_params, safe_command  # noqa: E402
from zeno_session.dmp import DMP  # noqa: E402
from zeno_session.robot import SimulatedRobot, play_trajectory  # noqa: E402
from zeno_session.robot.config import load_robot_config  # noqa: E402
from zeno_session.robot.series import scored_series  # noqa: E402
from zeno_session.score import ScoreParams, score_trial  # noqa: E402
from zeno_session.session.library import find_gesture  # noqa: E402
from zeno_session.trajectory import AngleTrajectory, read_angles_csv  # noqa: E402

GESTURES = ("wave", "come_here", "draw_lines", "chicken_wing")


def _aw(robot: AngleTrajectory, subject: AngleTrajectory, arm: str) -> float:
    p = ScoreParams()
    return score_trial(robot, subject, arm=arm, joints=p.joints).weighted


def main() -> int:
    cfg = load_robot_config()
    rows = []
    for name in GESTURES:
        g = find_gesture(name)
        model = DMP.load(g.folder / "model.json")
        arm = g.hand or "right"
        command, params, _notes, refusals = safe_command(model, ideal_params(model, cfg), cfg)
        if refusals:
            raise SystemExit(f"{name}: {refusals}")
        phase_end = float(command.meta["dmp_rollout"]["phase_end_s"])
        robot = SimulatedRobot(cfg)
        robot.connect()
        res = play_trajectory(robot, command, cfg, realtime=False)
        robot.close()
        assert res.ok, res.message
        fb = scored_series(command, sent=res.command, feedback=res.feedback,
                           motion_end_s=phase_end * res.stretch_factor)
        cmd = scored_series(command, motion_end_s=phase_end)
        demo = read_angles_csv(g.folder / "angles.csv").arm(arm)
        shown = AngleTrajectory((demo.time_s - demo.time_s[0]) * params.tau, demo.columns,
                                demo.values)
        copy = cmd.trajectory
        rows.append((name, params.tau, command.duration, phase_end,
                     [(_aw(command, subj, arm), _aw(cmd.trajectory, subj, arm),
                       _aw(fb.trajectory, subj, arm)) for subj in (shown, copy)],
                     float(np.nanmax(np.abs(fb.trajectory.values - cmd.trajectory.values)))))
    lines = ["### A perfect imitation scored on the command (old) vs the feedback over the "
             "motion (new)", "",
             f"Python {platform.python_version()}, {platform.machine()}; simulated robot, "
             "virtual clock; default scorer settings (beta + theta, robot normalisation, "
             "30 Hz). A_w, lower is better.", "",
             "| gesture | tau | command s | motion s | imitation | old: command + tail | "
             "command over the motion | feedback over the motion (new) | new vs old | "
             "max feedback − command |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, tau, dur, end, res, lag in rows:
        for label, (old, mid, new) in zip(("demonstration × tau", "copy of the command"), res,
                                          strict=True):
            change = f"{(new / old - 1) * 100:+.1f} %" if old > 0 else "—"
            lines.append(f"| {name} | {tau:.2f} | {dur:.2f} | {end:.2f} | {label} | "
                         f"{old:.3f} | {mid:.3f} | {new:.3f} | {change} | {lag:.2f}° |")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
