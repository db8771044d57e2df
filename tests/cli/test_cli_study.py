"""`zeno-session study` (SPEC §10): outputs, `--json` shape, options, and bad input → exit 2."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest
from helpers.study import study_sessions, write_long

from zeno_session.cli.main import main


def test_study_writes_all_outputs_and_json(tmp_path, capsys):
    root = study_sessions(tmp_path / "sessions")
    out = tmp_path / "report.xlsx"
    code = main(["study", str(root), "-o", str(out), "--json", "--alpha", "0.01",
                 "--csv", str(tmp_path / "s.csv"), "--plots", str(tmp_path / "png")])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["alpha"] == 0.01 and doc["removed"] == [] and doc["skipped"] == []
    assert len(doc["tests"]) == 10  # 5 joints × (5, 10 lb)
    for t in doc["tests"]:
        assert set(t) >= {"gesture", "hand", "joint", "weight_lb", "n", "n_0", "mean",
                          "mean_0", "t", "df", "p", "effect_size", "reject"}
        assert t["gesture"] == "tummy rub" and t["hand"] == "right" and t["n"] == 6
        assert t["reject"] is True and t["p"] < 0.01
    assert out.read_bytes()[:2] == b"PK"
    assert (tmp_path / "png" / "tummy_rub_right.png").is_file()
    with open(tmp_path / "s.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 10


def test_study_text_summary(tmp_path, capsys):
    root = study_sessions(tmp_path / "sessions")
    code = main(["study", str(root / "sess_1"), *(str(root / f"sess_{i}") for i in range(2, 7)),
                 "-o", str(tmp_path / "r.xlsx")])
    assert code == 0
    text = capsys.readouterr().out
    assert "tummy rub  right  weighted  Reject H0" in text


def test_study_thesis_preset_is_printed_and_in_the_json(tmp_path, capsys):
    root = study_sessions(tmp_path / "sessions")
    args = ["study", str(root), "-o", str(tmp_path / "r.xlsx"), "--preset", "thesis"]
    assert main([*args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["preset"]["stated"]["decision"]["value"] == "Reject H0 when t > 1.645"
    assert "degrees of freedom" in doc["preset"]["open"]
    assert all(t["decision"] == "t > 1.645" for t in doc["tests"])
    assert main(args) == 0
    assert "left open by the thesis" in capsys.readouterr().out


@pytest.mark.parametrize("bad", [["--alpha", "0.01"], ["--select-by-variance"]], ids=" ".join)
def test_the_thesis_preset_refuses_an_option_it_sets(tmp_path, capsys, bad):
    root = study_sessions(tmp_path / "sessions")
    args = ["study", str(root), "-o", str(tmp_path / "r.xlsx"), "--preset", "thesis"]
    assert main([*args, *bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--preset thesis sets" in err[0]


def test_select_by_variance_without_robot_trajectories_is_one_error_line(tmp_path):
    # the selection is by the robot's joint variance: a long table (or sessions whose robot
    # takes are gone) cannot give it, and nothing is written
    path = write_long(tmp_path / "t.csv", [["S1", "wave", "left", 0, "theta", 3.0]])
    for target in (path, study_sessions(tmp_path / "sessions") / "sess_1"):
        res = subprocess.run([sys.executable, "-m", "zeno_session", "study", str(target), "-o",
                              str(tmp_path / "r.xlsx"), "--select-by-variance"],
                             capture_output=True, text=True)
        assert res.returncode == 2
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "robot" in lines[0]
        assert not (tmp_path / "r.xlsx").exists()


def test_bad_cells_are_reported_and_the_rest_runs(tmp_path, capsys):
    rows = [[f"S{s}", "wave", "left", w, "theta", 10 + s + 2 * w] for s in range(1, 6)
            for w in (0, 5)]
    rows.append(["S6", "wave", "left", 5, "theta", "n/a"])
    path = write_long(tmp_path / "t.csv", rows)
    assert main(["study", str(path), "-o", str(tmp_path / "r.xlsx"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    [skip] = doc["skipped"]
    assert skip["rows"] == [12] and skip["column"] == "dtw" and skip["source"] == "t.csv"
    assert "not a number: 'n/a'" in skip["message"]
    assert len(doc["tests"]) == 1


@pytest.mark.parametrize("content, message", [
    ("subject,gesture,hand,joint,dtw\nS1,wave,left,theta,3\n", "missing column weight_lb"),
    ("subject,gesture,hand,weight_lb,joint,dtw\nS1,wave,left,heavy,theta,3\n",
     "row 2, column weight_lb: not a number: 'heavy'"),
    ("subject,gesture,hand,weight_lb,joint,dtw\n", "no data rows"),
])
def test_unusable_input_exits_2_without_output(tmp_path, capsys, content, message):
    path = tmp_path / "t.csv"
    path.write_text(content)
    out = tmp_path / "r.xlsx"
    assert main(["study", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]


def test_missing_input_and_empty_folder_exit_2(tmp_path, capsys):
    assert main(["study", str(tmp_path / "none"), "-o", str(tmp_path / "r.xlsx")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["study", str(tmp_path / "empty"), "-o", str(tmp_path / "r.xlsx")]) == 2
    assert "not a session folder" in capsys.readouterr().err
    assert not (tmp_path / "r.xlsx").exists()


def test_unknown_load_with_known_loads_option(tmp_path, capsys):
    rows = [[f"S{s}", "wave", "left", w, "theta", 10 + s + 2 * w] for s in range(1, 6)
            for w in (0, 5, 7)]
    path = write_long(tmp_path / "t.csv", rows)
    assert main(["study", str(path), "-o", str(tmp_path / "r.xlsx"), "--loads", "0,5,10,15",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [t["weight_lb"] for t in doc["tests"]] == [5.0]
    assert "unknown load 7 lb" in doc["skipped"][0]["text"]


def test_bad_alpha_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["study", str(tmp_path), "-o", str(tmp_path / "r.xlsx"), "--alpha", "1.5"])
    assert exc.value.code == 2
    assert "alpha must lie strictly between 0 and 1" in capsys.readouterr().err


@pytest.mark.parametrize("loads", ["0,nan", "inf", "0,-5", "0,x", ","])
def test_bad_loads_are_a_usage_error(tmp_path, capsys, loads):
    with pytest.raises(SystemExit) as exc:
        main(["study", str(tmp_path), "-o", str(tmp_path / "r.xlsx"), "--loads", loads])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--loads" in err and ("loads must be finite numbers" in err
                                 or "not a list of numbers" in err), err
    assert not (tmp_path / "r.xlsx").exists()


def test_console_entry_exit_status(tmp_path):
    path = write_long(tmp_path / "t.csv", [["S1", "wave", "sideways", 0, "theta", 1.0]])
    proc = subprocess.run([sys.executable, "-m", "zeno_session", "study", str(path), "-o",
                           str(tmp_path / "r.xlsx")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"error: {path}: row 2, column hand: hand must be right or "
                                   "left, not 'sideways'; row skipped (no usable DTW value in "
                                   "the input)")


# {tmp} is the test's folder, holding a file "a_file"; r.xlsx is the good report name
STUDY_OUTPUT_ERRORS = [
    (["-o", "{tmp}/r.csv"], "{tmp}/r.csv: the report name must end"),
    (["-o", "{tmp}"], "is a folder, not a file"),
    (["-o", "{tmp}/a_file/r.xlsx"], "{tmp}/a_file: is a file, not a folder"),
    (["-o", "{tmp}/r.xlsx", "--csv", "{tmp}/a_file/x.csv"],
     "{tmp}/a_file: is a file, not a folder"),
    (["-o", "{tmp}/r.xlsx", "--csv", "{tmp}"], "is a folder, not a file"),
    (["-o", "{tmp}/r.xlsx", "--plots", "{tmp}/a_file"], "{tmp}/a_file: is a file, not a folder"),
]


@pytest.mark.parametrize(("extra", "what"), STUDY_OUTPUT_ERRORS,
                         ids=[" ".join(extra) for extra, _ in STUDY_OUTPUT_ERRORS])
def test_unwritable_or_wrong_outputs_write_nothing(tmp_path, capsys, extra, what):
    """A bad --csv or --plots is found before the workbook is written (no partial output)."""
    root = study_sessions(tmp_path / "sessions")
    out = tmp_path / "r.xlsx"
    (tmp_path / "a_file").write_text("")
    assert main(["study", str(root), *(a.format(tmp=tmp_path) for a in extra)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    what = what.format(tmp=tmp_path)
    assert len(err) == 1 and err[0].startswith("error: ") and what in err[0], err
    assert not out.exists() and not (tmp_path / "r.csv").exists()


def test_output_folders_that_do_not_exist_yet_are_made(tmp_path, capsys):
    root = study_sessions(tmp_path / "sessions")
    out = tmp_path / "r.xlsx"
    assert main(["study", str(root), "-o", str(out), "--csv", str(tmp_path / "n/x.csv"),
                 "--plots", str(tmp_path / "n/plots")]) == 0
    assert out.is_file() and (tmp_path / "n/x.csv").is_file()
    assert [p.suffix for p in (tmp_path / "n/plots").iterdir()] == [".png"]
