"""`zeno-session fit` and `zeno-session rollout` (SPEC §10): outputs, options, and bad input
ending as `error: <source>: ...`, exit 2, no traceback, no partial output file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zeno_session.cli.main import main
from zeno_session.dmp import DMP
from zeno_session.trajectory import (
    COLUMNS,
    AngleTrajectory,
    arm_columns,
    read_angles_csv,
    write_angles_csv,
)


@pytest.fixture
def angles_csv(tmp_path: Path) -> Path:
    """A two-arm rest-to-rest demonstration as a SPEC §3 CSV (2 s at 50 Hz, one NaN gap)."""
    t = np.arange(101) * 0.02
    u = t / t[-1]
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    bump = np.sin(np.pi * u) ** 2
    vals = np.column_stack([10 + 40 * mj + 5 * k * bump for k in range(8)])
    vals[40:43, 2] = np.nan
    path = tmp_path / "demo.csv"
    write_angles_csv(AngleTrajectory(t, COLUMNS, vals), path)
    return path


def fit(angles: Path, out: Path, *extra: str) -> int:
    return main(["fit", str(angles), "-o", str(out), *extra])


def test_fit_writes_a_model_and_prints_rmse(angles_csv: Path, tmp_path: Path, capsys):
    out = tmp_path / "m.json"
    assert fit(angles_csv, out) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("fit: 8 joints, 101 samples at 50 Hz")
    assert "RMSE deg: right_alpha" in line and "NaN filled: right_gamma 3" in line
    model = DMP.load(out)
    assert model.columns == COLUMNS
    assert model.params["n_basis"] == 25 and model.params["D"] == 20.0
    rmse = max(model.fit_rmse_deg.values())
    assert rmse < 0.5


def test_fit_options_reach_the_model(angles_csv: Path, tmp_path: Path, capsys):
    out = tmp_path / "m.json"
    assert fit(angles_csv, out, "--n-basis", "12", "--alpha", "2", "--K", "64", "--D", "10",
               "--phase", "exponential", "--width", "300", "--method", "trajectory") == 0
    p = json.loads(out.read_text())["params"]
    assert p == {"n_basis": 12, "alpha": 2.0, "K": 64.0, "D": 10.0, "phase": "exponential",
                 "width": 300.0, "method": "trajectory"}


def test_rollout_options_and_summary(angles_csv: Path, tmp_path: Path, capsys):
    model_path = tmp_path / "m.json"
    assert fit(angles_csv, model_path) == 0
    capsys.readouterr()
    out = tmp_path / "out.csv"
    code = main(["rollout", str(model_path), "--tau", "2", "--goal", "right_beta=30",
                 "--start", "left_theta=5,left_alpha=12", "--amplitude", "1.5",
                 "--amplitude", "right_gamma=0.5", "--goal-change", "1.0:right_alpha=70",
                 "-o", str(out)])
    assert code == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("rollout: tau=2 (4.00 s)") and "settled at" in line
    traj = read_angles_csv(out)
    assert traj.columns == COLUMNS and traj.time_s[0] == 0.0
    # the same numbers as the Python API with the same parameters
    model = DMP.load(model_path)
    amp = dict.fromkeys(COLUMNS, 1.5) | {"right_gamma": 0.5}
    ro = model.rollout(tau=2, goal={"right_beta": 30}, start={"left_theta": 5, "left_alpha": 12},
                       amplitude=amp, goal_change=(1.0, {"right_alpha": 70}))
    assert np.allclose(traj.values, ro.trajectory.values, atol=1e-6)  # CSV keeps 6 decimals
    assert abs(traj.column("right_alpha")[-1] - 70) <= 0.1
    assert abs(traj.column("right_beta")[-1] - 30) <= 0.1
    assert traj.column("left_theta")[0] == 5.0
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["dmp_rollout"]["tau"] == 2.0


def test_rollout_range_scale_scales_each_named_joint_about_its_start(angles_csv: Path,
                                                                     tmp_path: Path, capsys):
    # the demo's joints all travel 10 -> 50 deg (start != goal): --range-scale 0.4 makes
    # right_alpha's range 0.4 x, measured on the written CSV; --amplitude 0.4 could not
    model_path = tmp_path / "m.json"
    assert fit(angles_csv, model_path) == 0
    outs = {}
    for name, extra in (("base", []), ("range", ["--range-scale", "right_alpha=0.4"]),
                        ("weights", ["--amplitude", "right_alpha=0.4"])):
        outs[name] = tmp_path / f"{name}.csv"
        assert main(["rollout", str(model_path), *extra, "-o", str(outs[name])]) == 0
    rng = {k: np.ptp(read_angles_csv(v).column("right_alpha")) for k, v in outs.items()}
    assert rng["range"] / rng["base"] == pytest.approx(0.4, rel=0.01)
    assert rng["weights"] / rng["base"] > 0.9
    capsys.readouterr()
    _bad(["rollout", str(model_path), "--range-scale", "right_alpha=-1", "-o",
          str(tmp_path / "x.csv")], capsys, expect_source="--range-scale", expect=">= 0")


def test_rollout_accepts_bare_joint_names_for_a_one_arm_model(tmp_path: Path, capsys):
    t = np.arange(60) / 30
    vals = np.column_stack([np.linspace(0, 30, 60) + k for k in range(4)])
    csv = tmp_path / "right.csv"
    write_angles_csv(AngleTrajectory(t, arm_columns("right"), vals), csv)
    model = tmp_path / "m.json"
    assert fit(csv, model) == 0
    out = tmp_path / "o.csv"
    assert main(["rollout", str(model), "--goal", "beta=50", "--dt", "0.01", "-o", str(out)]) == 0
    traj = read_angles_csv(out)
    assert abs(traj.column("right_beta")[-1] - 50) <= 0.1
    assert np.allclose(np.diff(traj.time_s), 0.01, atol=1e-6)


def _bad(argv: list[str], capsys, *, expect_source: str, expect: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"error: {expect_source}: "), err
    assert expect in err, err
    assert "Traceback" not in err and err.count("\n") == 1
    return err


def test_bad_inputs_exit_2_with_one_line_and_no_output(angles_csv: Path, tmp_path: Path, capsys):
    model = tmp_path / "m.json"
    assert fit(angles_csv, model) == 0
    capsys.readouterr()
    out = tmp_path / "never.csv"
    out_model = tmp_path / "never.json"
    missing = tmp_path / "missing.csv"
    _bad(["fit", str(missing), "-o", str(out_model)], capsys, expect_source=str(missing),
         expect="no such file")
    notjson = tmp_path / "notmodel.json"
    notjson.write_text(json.dumps({"hello": 1}))
    _bad(["rollout", str(notjson), "-o", str(out)], capsys, expect_source=str(notjson),
         expect="not a DMP model")
    _bad(["rollout", str(angles_csv), "-o", str(out)], capsys, expect_source=str(angles_csv),
         expect="not JSON")
    _bad(["rollout", str(tmp_path / "nope.json"), "-o", str(out)], capsys,
         expect_source=str(tmp_path / "nope.json"), expect="no such file")
    old = json.loads(model.read_text())
    old["version"] = 99
    future = tmp_path / "future.json"
    future.write_text(json.dumps(old))
    _bad(["rollout", str(future), "-o", str(out)], capsys, expect_source=str(future),
         expect="version 99 is not supported")
    for argv, src, what in [
        (["--goal", "right_beta"], "--goal", "expected J=DEG"),
        (["--goal", "right_beta=abc"], "--goal", "not a number"),
        (["--goal", "elbow=3"], "--goal", "no joint 'elbow'"),
        (["--start", "=3"], "--start", "expected J=DEG"),
        (["--tau", "0"], "--tau", "positive"),
        (["--tau", "fast"], "--tau", "not a number"),
        (["--amplitude", "big"], "--amplitude", "not a number"),
        (["--goal-change", "right_beta=3"], "--goal-change", "expected T:J=DEG"),
        (["--goal-change", "x:right_beta=3"], "--goal-change", "not a time"),
        (["--max-time-factor", "0.5"], "--max-time-factor", "at least 1"),
    ]:
        _bad(["rollout", str(model), *argv, "-o", str(out)], capsys, expect_source=src,
             expect=what)
    _bad(["fit", str(angles_csv), "--n-basis", "2.5", "-o", str(out_model)], capsys,
         expect_source="--n-basis", expect="not an integer")
    # a demonstration with an untracked joint names the CSV
    t = np.arange(20) / 30
    vals = np.full((20, 4), 10.0)
    vals[:, 1] = np.nan
    nan_csv = tmp_path / "nan.csv"
    write_angles_csv(AngleTrajectory(t, arm_columns("left"), vals), nan_csv)
    _bad(["fit", str(nan_csv), "-o", str(out_model)], capsys, expect_source=str(nan_csv),
         expect="left_beta has no tracked samples")
    # parameters that would make no model or no rollout: one line, not a crash
    for extra, what in [(["--n-basis", "100000"], "at most 500"),
                        (["--alpha", "1.5"], "at most 1 for the linear phase"),
                        (["--alpha", "1e6", "--phase", "exponential"], "centres coincide")]:
        _bad(["fit", str(angles_csv), *extra, "-o", str(out_model)], capsys,
             expect_source=extra[0], expect=what)
    _bad(["rollout", str(model), "--max-time-factor", "1e9", "--settle-tol", "0", "-o",
          str(out)], capsys, expect_source=str(model), expect="integration steps (limit 1,000,000)")
    _bad(["rollout", str(model), "--dt", "1e-7", "-o", str(out)], capsys,
         expect_source=str(model), expect="integration steps (limit 1,000,000)")
    # output paths that cannot take a file name the output path, not a temporary file
    folder = tmp_path / "folder"
    folder.mkdir()
    _bad(["rollout", str(model), "-o", str(folder)], capsys, expect_source=str(folder),
         expect="is a folder")
    _bad(["fit", str(angles_csv), "-o", str(model / "x.json")], capsys,
         expect_source=str(model), expect="is a file, not a folder")  # the file in the way
    assert not out.exists() and not out_model.exists()
    assert not list(tmp_path.glob(".*tmp")) and not list(folder.iterdir())


def test_a_sub_microsecond_rollout_writes_a_csv_that_reads_back(angles_csv: Path,
                                                                 tmp_path: Path, capsys):
    """tau = 1e-9 (steps of 2e-11 s): 6-decimal times would all read 0.000000."""
    model, out = tmp_path / "m.json", tmp_path / "fast.csv"
    assert fit(angles_csv, model) == 0
    assert main(["rollout", str(model), "--tau", "1e-9", "-o", str(out)]) == 0
    back = read_angles_csv(out)
    ro = DMP.load(model).rollout(tau=1e-9)
    assert np.array_equal(back.time_s, ro.trajectory.time_s)
    assert np.allclose(back.values, ro.trajectory.values, atol=5e-7)


def test_cli_via_subprocess_has_no_traceback(tmp_path: Path, angles_csv: Path):
    model = tmp_path / "m.json"
    ok = subprocess.run([sys.executable, "-m", "zeno_session", "fit", str(angles_csv), "-o",
                         str(model)], capture_output=True, text=True)
    assert ok.returncode == 0 and model.is_file(), ok.stderr
    bad = subprocess.run([sys.executable, "-m", "zeno_session", "rollout", str(model),
                          "--goal", "right_beta:3", "-o", str(tmp_path / "o.csv")],
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr == "error: --goal: expected J=DEG, got 'right_beta:3'\n"
    assert not (tmp_path / "o.csv").exists()
