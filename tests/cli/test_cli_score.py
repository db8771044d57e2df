"""`zeno-session score` (SPEC §10): table, --json document, options, bad input → exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers.trajectories import bump

from zeno_session.cli.main import main
from zeno_session.score import score_trial
from zeno_session.trajectory import AngleTrajectory, read_angles_csv, write_angles_csv

COLS = ("right_alpha", "right_beta", "right_gamma", "right_theta",
        "left_alpha", "left_beta", "left_gamma", "left_theta")


@pytest.fixture
def pair(tmp_path):
    t = np.arange(0, 4, 1 / 50)
    ts = np.arange(0, 4.5, 1 / 30)
    amps = (60, 30, 5, 80, 20, 40, 10, 50)
    robot = AngleTrajectory(t, COLS, np.column_stack([bump(t, 1, 2, a) for a in amps]))
    subject = AngleTrajectory(ts, COLS, np.column_stack([bump(ts, 1.4, 2.4, 0.8 * a)
                                                         for a in amps]))
    r, s = tmp_path / "robot.csv", tmp_path / "subject.csv"
    write_angles_csv(robot, r)
    write_angles_csv(subject, s)
    return r, s


def test_json_document_matches_the_api(pair, capsys):
    r, s = pair
    argv = ["score", str(r), str(s), "--json", "--joints", "beta,theta", "--window", "15"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    want = score_trial(read_angles_csv(r), read_angles_csv(s), joints="beta,theta", window=15)
    assert doc["weighted"] == pytest.approx(want.weighted, rel=1e-12)
    assert doc["selected_joints"] == ["right_beta", "right_theta"]
    assert set(doc["joints"]) == {"right_alpha", "right_beta", "right_gamma", "right_theta"}
    for col, v in doc["joints"].items():
        assert {"dtw", "dtw_per_step", "range"} <= set(v)
        js = want.joints[col]
        assert v["dtw"] == pytest.approx(js.dtw, rel=1e-12)
        assert v["dtw_per_step"] == pytest.approx(js.dtw_per_step, rel=1e-12)
        assert v["range"] == pytest.approx(js.range, rel=1e-12)
        assert v["selected"] == (col in ("right_beta", "right_theta"))
    assert doc["timing"]["duration_ratio"] == pytest.approx(want.timing["duration_ratio"])
    assert doc["timing"]["lag_s"] == pytest.approx(want.timing["lag_s"])
    assert doc["params"]["window"] == 15 and doc["params"]["joints"] == "beta,theta"
    assert doc["params"]["version"]


def test_default_joints_are_beta_and_theta_and_recorded(pair, capsys):
    r, s = pair
    assert main(["score", str(r), str(s), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["selected_joints"] == ["right_beta", "right_theta"]
    assert doc["params"]["joints_used"] == ["right_beta", "right_theta"]
    j = doc["joints"]
    by_hand = ((j["right_beta"]["range"] * j["right_beta"]["dtw"]
                + j["right_theta"]["range"] * j["right_theta"]["dtw"])
               / (j["right_beta"]["range"] + j["right_theta"]["range"]))
    assert doc["weighted"] == pytest.approx(by_hand, rel=1e-12)
    assert main(["score", str(r), str(s), "--json", "--joints", "all"]) == 0
    assert json.loads(capsys.readouterr().out)["selected_joints"] == list(COLS[:4])


def test_help_says_the_thesis_never_states_its_normalisation(capsys):
    with pytest.raises(SystemExit):
        main(["score", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "never says how" in text and "none: degrees" in text and "beta,theta (default" in text


def test_thesis_preset_records_what_is_stated_and_what_is_left_open(pair, capsys):
    r, s = pair
    assert main(["score", str(r), str(s), "--json", "--preset", "thesis"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["selected_joints"] == ["right_beta", "right_theta"]
    preset = doc["params"]["preset"]
    assert preset["name"] == "thesis"
    assert preset["stated"]["joints"]["value"] == ["beta", "theta"]
    assert "§4.2.2" in preset["stated"]["joints"]["source"]
    assert preset["stated"]["window"]["value"] is None and doc["params"]["window"] is None
    assert preset["open"]["normalize"]["value"] == "robot"
    assert "never how" in preset["open"]["normalize"]["note"]
    assert main(["score", str(r), str(s), "--preset", "thesis", "--normalize", "none"]) == 0
    text = capsys.readouterr().out
    assert "left open by the thesis" in text and "normalize = none" in text


@pytest.mark.parametrize("bad", [["--joints", "all"], ["--window", "5"]], ids=" ".join)
def test_the_thesis_preset_refuses_an_option_it_sets(pair, capsys, bad):
    r, s = pair
    assert main(["score", str(r), str(s), "--preset", "thesis", *bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {bad[0]}: --preset thesis sets")


def test_table_left_arm_and_options(pair, capsys):
    r, s = pair
    assert main(["score", str(r), str(s), "--arm", "left", "--normalize", "zscore",
                 "--joints", "auto", "--rate", "25"]) == 0
    out = capsys.readouterr().out
    for col in ("left_alpha", "left_beta", "left_gamma", "left_theta"):
        assert col in out
    assert "weighted A_w = " in out and "onset lag" in out and "normalize=zscore" in out
    assert "rate=25 Hz" in out
    want = score_trial(read_angles_csv(r), read_angles_csv(s), arm="left", joints="auto",
                       normalize="zscore", rate_hz=25.0)
    assert f"weighted A_w = {want.weighted:.3f}" in out


@pytest.mark.parametrize(("args", "message"), [
    (["--joints", "elbow"], "error: --joints: unknown joint 'elbow'"),
    (["--window", "-3"], "error: --window: must be >= 0"),
    (["--rate", "0"], "error: --rate: must be a number of Hz in (0, 1000]"),
    (["--rate", "inf"], "error: --rate: must be a number of Hz in (0, 1000]"),
    (["--rate", "1e9"], "error: --rate: must be a number of Hz in (0, 1000]"),
])
def test_bad_options_exit_2(pair, capsys, args, message):
    r, s = pair
    assert main(["score", str(r), str(s), *args]) == 2
    err = capsys.readouterr()
    assert err.out == ""
    assert err.err.strip().startswith(message)
    assert len(err.err.strip().splitlines()) == 1


def test_bad_files_exit_2(pair, tmp_path, capsys):
    r, s = pair
    missing = tmp_path / "nope.csv"
    assert main(["score", str(r), str(missing)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {missing}: no such file"
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("hello,world\n1,2\n")
    assert main(["score", str(garbage), str(s)]) == 2
    assert capsys.readouterr().err.startswith(f"error: {garbage}: header must start")
    # tracking lost for most of the selected joint: refused, naming the subject file
    lossy = tmp_path / "lossy.csv"
    tr = read_angles_csv(s)
    vals = tr.values.copy()
    vals[20:100, 3] = np.nan
    write_angles_csv(AngleTrajectory(tr.time_s, tr.columns, vals), lossy)
    assert main(["score", str(r), str(lossy)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {lossy}: right_theta:") and "missing" in err
    # a left-arm-only subject scored on the right arm
    left_only = tmp_path / "left.csv"
    write_angles_csv(tr.arm("left"), left_only)
    assert main(["score", str(r), str(left_only)]) == 2
    assert "has no right arm" in capsys.readouterr().err


def test_subprocess_exit_code_and_no_traceback(pair, tmp_path):
    r, _ = pair
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    res = subprocess.run([sys.executable, "-m", "zeno_session", "score", str(r), str(empty),
                          "--json"], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr.strip() == f"error: {empty}: empty file"
    ok = subprocess.run([sys.executable, "-m", "zeno_session", "score", str(r), str(r), "--json"],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["weighted"] == 0.0
