"""Input errors that used to end as internal errors (exit 1) or as files our own readers
refuse: each is now exit 2 with one line naming the file or the option (and its valid
range), no output written, no input changed, no numpy warning."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pytest
from helpers.hardening import WAVE, error_line, state

from zeno_session.cli.main import main

DEEP = "[" * 100_000 + "]" * 100_000
NESTED = "JSON nested too deeply (more than about 900 levels); not a file this program wrote"


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("made")
    assert main(["angles", str(WAVE), "-o", str(folder / "A.csv"), "--side", "right"]) == 0
    assert main(["fit", str(folder / "A.csv"), "-o", str(folder / "M.json")]) == 0
    return folder


@pytest.fixture
def work(made, tmp_path, monkeypatch, capsys) -> Path:
    folder = tmp_path / "w"
    shutil.copytree(made, folder)
    monkeypatch.chdir(folder)
    capsys.readouterr()
    return folder


def _refused(argv: list[str], capsys, work: Path, line: str) -> None:
    before = state(work)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow warning would fail the test
        assert main(argv) == 2
    assert error_line(capsys) == line
    assert state(work) == before  # no output, no input changed


def test_angles_on_a_symbolic_link_loop(work, capsys):
    Path("loop.csv").symlink_to("loop.csv")
    _refused(["angles", "loop.csv", "-o", "o.csv"], capsys, work,
             "error: loop.csv: cannot read: Too many levels of symbolic links")
    _refused(["angles", str(WAVE), "-o", "loop.csv"], capsys, work,
             "error: loop.csv: is a symbolic link loop")


def test_deeply_nested_json_inputs(work, capsys):
    Path("deep.json").write_text(DEEP)
    _refused(["rollout", "deep.json", "-o", "r.csv"], capsys, work, f"error: deep.json: {NESTED}")
    Path("deep.toml").write_text("a = " + DEEP)
    _refused(["replay", "A.csv", "--config", "deep.toml", "--dry-run"], capsys, work,
             "error: deep.toml: TOML nested too deeply; not a robot config")


def test_a_deeply_nested_sidecar_is_noted_not_fatal(work, capsys):
    Path("A.meta.json").write_text(DEEP)  # the optional sidecar of the angle CSV
    assert main(["fit", "A.csv", "-o", "m2.json"]) == 0
    assert json.loads(Path("m2.json").read_text())["columns"]


def test_a_study_session_json_nested_too_deeply_is_a_skipped_input(work, capsys):
    folder = Path("S")
    folder.mkdir()
    (folder / "session.json").write_text(DEEP)
    rows = ["subject,gesture,hand,used,Weight Lifted,Beta"]
    rows += [f"K{s},wave,right,1,{w},{10 + s + w}" for s in range(1, 7) for w in (0, 5)]
    (folder / "scores.csv").write_text("\n".join(rows) + "\n")
    assert main(["study", "S", "-o", "r.xlsx"]) == 0
    out = capsys.readouterr().out
    assert f"S/session.json: unreadable ({NESTED}); the scores' subject column is used" in out


@pytest.mark.parametrize(("options", "line"), [
    (["--K", "1e12"], "error: --K: K (stiffness) must be from 1 to 1e+06, not 1e+12"),
    (["--K", "0.5"], "error: --K: K (stiffness) must be from 1 to 1e+06, not 0.5"),
    (["--D", "1e308"], "error: --D: D (damping) must be above 0 and at most 10000, not 1e+308"),
])
def test_fit_parameters_out_of_range(work, capsys, options, line):
    _refused(["fit", "A.csv", "-o", "m2.json", *options], capsys, work, line)


def test_fit_at_the_range_ends_writes_a_model_rollout_reads(work, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k, d in (("1", "10000"), ("1e6", "0.01"), ("1e6", "10000")):
            assert main(["fit", "A.csv", "--K", k, "--D", d, "-o", "m2.json"]) == 0
            assert main(["rollout", "m2.json", "-o", "r.csv"]) == 0
            assert main(["fit", "r.csv", "-o", "m3.json"]) == 0  # our reader takes it back


def test_rollout_of_a_model_with_a_huge_weight(work, capsys):
    doc = json.loads(Path("M.json").read_text())
    doc["weights"]["right_alpha"][3] = 1e308
    Path("W.json").write_text(json.dumps(doc))
    _refused(["rollout", "W.json", "-o", "r.csv"], capsys, work,
             "error: W.json: the rollout diverges: right_alpha leaves ±100000 degrees at t = "
             "0.0333 s (its largest weight x amplitude is 1e+308); the model's weights, or the "
             "amplitude, are too large for an angle")


@pytest.mark.parametrize(("options", "line"), [
    (["--goal", "right_alpha=1e9"], "error: --goal: goal of right_alpha must be an angle from "
                                    "-100000 to 100000 degrees, not 1e+09"),
    (["--start", "beta=-2e5"], "error: --start: start of right_beta must be an angle from "
                               "-100000 to 100000 degrees, not -200000"),
    (["--dt", "100"], "error: --dt: dt must be at most 1.292 s (tau x duration / 4: at least 5 "
                      "samples over the movement), not 100"),
])
def test_rollout_options_out_of_range(work, capsys, options, line):
    _refused(["rollout", "M.json", "-o", "r.csv", *options], capsys, work, line)


def test_a_body_weight_of_zero_is_refused(work, capsys):
    from helpers.hardening import SUBJECT

    _refused(["run", "--trainer", str(WAVE), "--subject", str(SUBJECT), "--fast", "--out", "S",
              "--body-weight-lb", "0"], capsys, work,
             "error: --body-weight-lb: a body weight must be above 0 and below 10000 lb, not 0.0")
    assert not Path("S").exists()


@pytest.mark.parametrize(("loads", "why"), [
    ("0,0", "each load once, not '0,0'"),
    ("5,10", "give 0 (the baseline each load is tested against) and at least one more load, "
             "not '5,10'"),
    ("0", "give 0 (the baseline each load is tested against) and at least one more load, "
          "not '0'"),
])
def test_study_loads_that_cannot_be_tested_are_refused(work, capsys, loads, why):
    before = state(work)
    with pytest.raises(SystemExit) as exc:
        main(["study", "A.csv", "-o", "r.xlsx", "--loads", loads])
    assert exc.value.code == 2
    assert error_line(capsys) == (f"error: zeno-session study: argument --loads: {why} (see "
                                  "zeno-session study --help)")
    assert state(work) == before


def test_an_arm_never_tracked_is_left_out_with_a_warning(work, capsys):
    import dataclasses

    import numpy as np

    from zeno_session.capture import load_skeleton, write_skeleton_csv
    from zeno_session.trajectory import read_angles_csv

    sk = load_skeleton(WAVE)
    pos, conf = sk.positions.copy(), sk.confidence.copy()
    for j in ("left_elbow", "left_wrist"):
        pos[:, sk.joints.index(j)] = np.nan
        conf[:, sk.joints.index(j)] = 0.0
    write_skeleton_csv(dataclasses.replace(sk, positions=pos, confidence=conf), "noleft.csv")
    assert main(["angles", "noleft.csv", "-o", "nl.csv"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == ("warning: noleft.csv: the left arm is never tracked (its shoulder, elbow "
                      "or wrist is missing in every frame); its columns are left out")
    assert ", arms right;" in err[1]
    traj = read_angles_csv("nl.csv")
    assert traj.arms == ("right",) and traj.meta["untracked_arms"] == ["left"]
    assert main(["fit", "nl.csv", "-o", "nl.json"]) == 0  # the file is usable as it is
