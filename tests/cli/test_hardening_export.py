"""`export` of a damaged session folder: what can be exported is, every problem is listed
(stderr and the Problems sheet, with the trial and the file relative to the folder), and a
folder of a newer format is refused. No input changes, no absolute path in the workbook."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers.hardening import error_line, full_disk_after, make_session, state

from zeno_session.cli.main import main


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("built") / "S")


@pytest.fixture
def session(built, tmp_path) -> Path:
    folder = tmp_path / "S"
    shutil.copytree(built, folder, symlinks=True)
    return folder


def _export(session: Path, capsys, *extra: str) -> tuple[int, list[str], Path]:
    out = session.parent / "out.xlsx"
    before = state(session)
    rc = main(["export", str(session), "-o", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    if "--scores-csv" not in extra:
        assert state(session) == before  # export reads the folder, never changes it
    return rc, err, out


def _sheets(path: Path) -> dict[str, list[tuple]]:
    from openpyxl import load_workbook

    wb = load_workbook(path, read_only=True)
    return {ws.title: list(ws.iter_rows(values_only=True)) for ws in wb.worksheets}


def _warned(err: list[str], session: Path) -> list[str]:
    assert all(e.startswith(f"warning: {session}: ") for e in err), err
    return [e[len(f"warning: {session}: "):] for e in err]


def test_a_trial_without_trial_json_is_listed_and_the_rest_exported(session, capsys):
    (session / "trial_002/trial.json").unlink()
    rc, err, out = _export(session, capsys)
    assert rc == 0
    assert _warned(err, session) == [
        "trial 2, trial_002/trial.json: missing (gesture, hand and load unknown); the trial "
        "is left out, its takes stay in the folder"]
    sheets = _sheets(out)
    assert [r[2] for r in sheets["Trials"][1:]] == [1]
    assert sheets["Problems"] == [("trial", "file", "problem"),
                                  (2, "trial_002/trial.json", err[0].split(": ", 3)[3])]
    assert "Trial 001" in sheets and "Trial 002" not in sheets


def test_a_damaged_trial_json_loses_only_that_trial(session, capsys):
    (session / "trial_001/trial.json").write_text('{"gesture": "wave", ')
    rc, err, out = _export(session, capsys)
    assert rc == 0
    [text] = _warned(err, session)
    assert text.startswith("trial 1, trial_001/trial.json: unreadable JSON (")
    assert text.endswith("); the trial is left out, its takes stay in the folder")
    assert [r[2] for r in _sheets(out)["Trials"][1:]] == [2]


def test_missing_angles_and_command_files_are_warned_about(session, capsys):
    (session / "trial_001/subject/take_01/angles.csv").unlink()
    (session / "trial_002/robot/take_01/command.csv").unlink()
    rc, err, out = _export(session, capsys)
    assert rc == 0
    assert _warned(err, session) == [
        "trial 1, trial_001/subject/take_01/angles.csv: missing; left out of the trial's sheet",
        "trial 2, trial_002/robot/take_01/command.csv: missing; left out of the trial's sheet"]
    sheets = _sheets(out)
    assert [r[2] for r in sheets["Trials"][1:]] == [1, 2]  # the scores are still there
    assert not any("subject" in str(h) for h in sheets["Trial 001"][1])
    # the command gone, the measured positions (feedback.csv) and the subject remain
    header = sheets["Trial 002"][1]
    assert header[0] == "robot measured time_s" and "subject time_s" in header
    assert "robot time_s" not in header


def test_a_damaged_feedback_file_is_warned_about_and_a_missing_one_is_not(session, capsys):
    """feedback.csv is optional (a replay without reads logs none): a missing one leaves the
    sheet with the command only, silently; a damaged one is named and left out."""
    (session / "trial_001/robot/take_01/feedback.csv").unlink()
    (session / "trial_002/robot/take_01/feedback.csv").write_text("time_s,right_beta\n0,x\n")
    rc, err, out = _export(session, capsys)
    assert rc == 0
    [text] = _warned(err, session)
    assert text.startswith("trial 2, trial_002/robot/take_01/feedback.csv: ")
    assert text.endswith("left out of the trial's sheet")
    sheets = _sheets(out)
    for n in (1, 2):
        header = sheets[f"Trial 00{n}"][1]
        assert header[0] == "robot time_s" and "subject time_s" in header
        assert not any("measured" in str(h) for h in header)


def test_a_damaged_take_json_and_an_interrupted_take_are_listed(session, capsys):
    (session / "trial_002/score/take_01/take.json").write_text("[")
    (session / "trial_001/subject/take_02").mkdir()  # a crash before its take.json
    rc, err, out = _export(session, capsys)
    assert rc == 0
    texts = _warned(err, session)
    assert texts[0] == ("trial 1, trial_001/subject/take_02: incomplete take (no take.json: "
                        "the step was interrupted); left out")
    assert texts[1].startswith("trial 2, trial_002/score/take_01/take.json: unreadable JSON")
    assert [r[2] for r in _sheets(out)["Trials"][1:]] == [1]


def test_torn_and_damaged_event_lines_are_reported_not_dropped(session, capsys):
    events = session / "events.jsonl"
    lines = events.read_text().splitlines()
    lines.insert(1, '{"time": "2026-12-16T10:00:00.000Z", "action": ')  # damaged middle line
    events.write_text("\n".join(lines) + "\n" + '{"time": "2026-12-16T1')  # torn last line
    n = len(lines) + 1
    rc, err, out = _export(session, capsys)
    assert rc == 0
    assert _warned(err, session) == [
        "events.jsonl: line 2: not a JSON object (a damaged line); left out",
        f"events.jsonl: line {n}: an unfinished last line (cut off while it was written); "
        "left out"]
    sheets = _sheets(out)
    assert len(sheets["Events"]) == len(lines) - 1 + 1  # header + every good line
    assert (None, "events.jsonl", "line 2: not a JSON object (a damaged line); left out") \
        in sheets["Problems"]


def test_an_unreadable_events_file_is_one_warning_not_a_traceback(session, capsys, monkeypatch):
    events = session / "events.jsonl"
    real = Path.read_text

    def read_text(self, *a, **k):
        if self == events:
            raise OSError(5, "Input/output error")
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "read_text", read_text)
    rc, err, out = _export(session, capsys)
    assert rc == 0
    assert _warned(err, session) == ["events.jsonl: cannot read (Input/output error); no "
                                     "events shown"]
    assert _sheets(out)["Events"] == [("time", "action", "trial", "details")]


def test_an_events_folder_is_reported(session, capsys):
    (session / "events.jsonl").unlink()
    (session / "events.jsonl").mkdir()
    rc, err, _ = _export(session, capsys)
    assert rc == 0 and _warned(err, session) == ["events.jsonl: cannot read (is a folder); no "
                                                 "events shown"]


def _deep(levels: int) -> str:
    return "[" * levels + "]" * levels


def test_deeply_nested_json_is_an_input_error_not_a_recursion_error(session, capsys):
    (session / "trial_001/score/take_01/score.json").write_text(_deep(100_000))
    rc, err, out = _export(session, capsys)
    assert rc == 0
    assert _warned(err, session) == [
        "trial 1, trial_001/score/take_01/score.json: JSON nested too deeply (more than about "
        "900 levels); not a file this program wrote; no row for subject take 1"]
    (session / "session.json").write_text(_deep(100_000))
    before = state(session)
    assert main(["export", str(session), "-o", str(out)]) == 2
    assert error_line(capsys) == (f"error: {session / 'session.json'}: JSON nested too deeply "
                                  "(more than about 900 levels); not a file this program wrote")
    assert state(session) == before


def test_a_newer_format_is_refused_by_export_study_and_report(session, tmp_path, capsys):
    info = json.loads((session / "session.json").read_text())
    info["format_version"] = 99
    (session / "session.json").write_text(json.dumps(info))
    before = state(session)
    expected = (f"error: {session / 'session.json'}: session format 99 is newer than this app "
                "reads (1); update zeno-session")
    assert main(["export", str(session), "-o", str(tmp_path / "x.xlsx")]) == 2
    assert error_line(capsys) == expected
    assert main(["study", str(session), "-o", str(tmp_path / "r.xlsx")]) == 2
    assert error_line(capsys) == expected
    assert main(["report", str(session), "-o", str(tmp_path / "r.pdf")]) == 2
    assert error_line(capsys) == expected
    assert state(session) == before and not (tmp_path / "x.xlsx").exists()
    assert not (tmp_path / "r.xlsx").exists()


def test_the_workbook_names_no_absolute_path(session, capsys):
    (session / "trial_001/score/take_01/score.json").write_text("{bad")
    (session / "trial_002/subject/take_01/angles.csv").write_text(
        "time_s,right_alpha,right_beta,right_gamma,right_theta\n0,x,1,2,3\n")
    rc, err, out = _export(session, capsys)
    assert rc == 0 and len(err) == 2
    cells = [str(c) for rows in _sheets(out).values() for r in rows for c in r if c is not None]
    assert not [c for c in cells if str(session.parent) in c]
    assert ("trial 2, trial_002/subject/take_01/angles.csv: row 2, column right_alpha: not a "
            "number: 'x'; left out of the trial's sheet") in err[1]


def test_scores_csv_and_the_workbook_land_together(session, capsys, monkeypatch):
    """A full disk while the workbook is written: scores.csv is not rewritten either."""
    (session / "scores.csv").write_text("stale\n")
    before = state(session)
    full_disk_after(monkeypatch, 1)  # scores.csv is written, then the disk is full
    assert main(["export", str(session), "--scores-csv"]) == 2
    line = error_line(capsys)
    assert line == f"error: {session / 'session.xlsx'}: cannot write: No space left on device"
    assert state(session) == before
    monkeypatch.undo()
    assert main(["export", str(session), "--scores-csv"]) == 0
    assert (session / "scores.csv").read_text().startswith("session,subject,trial")


def test_export_refuses_an_output_that_is_one_of_its_inputs(session, tmp_path, capsys):
    link = tmp_path / "link.xlsx"
    link.symlink_to(session / "session.json")
    before = state(session)
    assert main(["export", str(session), "-o", str(link)]) == 2
    assert error_line(capsys) == (f"error: {session / 'session.json'}: is a file of this "
                                  f"command's input folder; -o {link} would overwrite it (give "
                                  "the output another name)")
    (tmp_path / "hard.xlsx").hardlink_to(session / "trial_001/trial.json")
    assert main(["export", str(session), "-o", str(tmp_path / "hard.xlsx")]) == 2
    assert error_line(capsys).startswith(f"error: {session / 'trial_001/trial.json'}: is a "
                                         "file of this command's input folder")
    (tmp_path / "sc.xlsx").symlink_to(session / "scores.csv")
    assert main(["export", str(session), "-o", str(tmp_path / "sc.xlsx"), "--scores-csv"]) == 2
    assert error_line(capsys) == (f"error: {session / 'scores.csv'}: --scores-csv would "
                                  f"overwrite the -o output {tmp_path / 'sc.xlsx'}, the same "
                                  "file; give each output its own name")
    assert state(session) == before


def test_json_of_the_wrong_shape_is_a_problem_in_words(session, capsys):
    (session / "trial_001/score/take_01/score.json").write_text('{"score": []}')
    trial = json.loads((session / "trial_002/trial.json").read_text())
    trial["used"] = ["not", "a", "mapping"]
    (session / "trial_002/trial.json").write_text(json.dumps(trial))
    rc, err, _ = _export(session, capsys)
    assert rc == 0
    texts = _warned(err, session)
    assert ("trial 1, trial_001/score/take_01/score.json: not a score this program wrote (a "
            "field holds a value of the wrong kind); no row for subject take 1") in texts
    assert ("trial 2, trial_002/trial.json: a field holds a value of the wrong kind (not "
            "written by this program); the trial is left out, its takes stay in the folder") \
        in texts
    assert not any("Error" in t for t in texts)  # no Python exception names
