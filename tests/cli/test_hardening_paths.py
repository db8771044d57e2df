"""No path reaches a session folder or a study report (SPEC §8): a recording, a port or an
input table under a folder named after a person is recorded by its name (and SHA-256)."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import pytest
from helpers.hardening import SUBJECT, WAVE, error_line

from zeno_session.cli.main import main
from zeno_session.session import store


def _files_naming(folder: Path, word: bytes) -> list[str]:
    """Files under `folder` whose bytes (xlsx: unzipped) contain `word`."""
    import zipfile

    hits = []
    for p in folder.rglob("*"):
        if not p.is_file():
            continue
        if p.suffix == ".xlsx":
            with zipfile.ZipFile(p) as z:
                data = b"".join(z.read(n) for n in z.namelist())
        else:
            data = p.read_bytes()
        if word in data:
            hits.append(p.relative_to(folder).as_posix())
    return hits


@pytest.fixture
def jane(tmp_path) -> Path:
    folder = tmp_path / "Jane Roe"
    folder.mkdir()
    shutil.copy(WAVE, folder / "trainer.csv")
    shutil.copy(SUBJECT, folder / "subject.txt")
    (folder / "one_frame.csv").write_text("time_s,joint,x,y,z,confidence\n"
                                          "0.0,left_shoulder,0,0,0,1\n")
    return folder


def test_a_run_failing_on_a_later_recording_logs_its_name_only(jane, tmp_path, capsys):
    out = tmp_path / "S"
    assert main(["run", "--trainer", str(jane / "trainer.csv"), "--subject",
                 str(jane / "subject.txt"), "--subject", str(jane / "one_frame.csv"), "--fast",
                 "--out", str(out)]) == 2
    line = error_line(capsys)  # the terminal is told where the file is
    assert line.startswith(f"error: {jane / 'one_frame.csv'}: ") and "kept in" in line
    failed = [e for e in store.read_events(out) if e["action"] == "headless_run_failed"]
    assert len(failed) == 1 and failed[0]["error"].startswith("one_frame.csv: ")
    assert main(["export", str(out)]) == 0
    capsys.readouterr()
    assert _files_naming(out, b"Jane") == []  # events.jsonl, session.xlsx, takes: none


def test_a_serial_port_is_recorded_by_its_device_name(jane, tmp_path, capsys):
    out = tmp_path / "S"
    port = jane / "ttyNOPE"
    assert main(["run", "--trainer", str(jane / "trainer.csv"), "--subject",
                 str(jane / "subject.txt"), "--robot", "serial", "--port", str(port),
                 "--out", str(out)]) == 2
    assert str(port) in error_line(capsys)  # the operator's terminal names the port in full
    info = json.loads((out / "session.json").read_text())
    assert info["robot"]["port"] == "ttyNOPE"
    assert main(["export", str(out)]) == 0
    capsys.readouterr()
    assert _files_naming(out, b"Jane") == []
    assert any("ttyNOPE" in json.dumps(e) for e in store.read_events(out))


def test_a_recorded_port_name_finds_its_device_again():
    assert store.port_name("/dev/ttyUSB0") == "ttyUSB0" and store.port_name("COM3") == "COM3"
    assert store.port_path("null") == "/dev/null"  # /dev/null stands in for /dev/ttyUSB0
    assert store.port_path("/dev/ttyS99") == "/dev/ttyS99"  # a path of an older folder
    assert store.port_path("COM3") == "COM3"  # not found: kept, the error names it


def test_names_only_reduces_absolute_paths_and_the_paths_given():
    text = "cannot open /dev/ttyUSB0 at 1000000 bps (logs so far: /tmp/a/c.csv, /tmp/a/f.csv)"
    assert store.names_only(text) == "cannot open ttyUSB0 at 1000000 bps (logs so far: c.csv, " \
                                     "f.csv)"
    assert store.names_only("C:\\Users\\jane\\x.csv: no") == "x.csv: no"
    keep = "trial_001/subject/take_02 at 180°/s, see http://a/b"
    assert store.names_only(keep) == keep
    assert store.names_only({"e": ["/home/x/Jane Roe/w.txt: bad"]},
                            ("/home/x/Jane Roe/w.txt",)) == {"e": ["w.txt: bad"]}


def _table(path: Path, bump: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["subject", "gesture", "hand", "weight_lb", "joint", "dtw"])
        for s in range(1, 7):
            for load in (0, 5):
                w.writerow([f"S{s}{bump}", "wave", "right", load, "beta", 10 + s + load])
        w.writerow(["S1", "wave", "right", 5, "beta", "x"])  # one bad cell: a listed problem
    return path


def test_study_reports_name_inputs_by_file_name_and_sha256(jane, tmp_path, capsys):
    from openpyxl import load_workbook

    a = _table(jane / "a" / "L.csv")
    b = _table(jane / "b" / "L.csv", bump=1)
    out = tmp_path / "r.xlsx"
    assert main(["study", str(a), str(b), "-o", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["inputs"] == ["L.csv", "L.csv (2)"]
    assert doc["input_files"] == [
        {"name": "L.csv", "sha256": hashlib.sha256(a.read_bytes()).hexdigest()},
        {"name": "L.csv (2)", "sha256": hashlib.sha256(b.read_bytes()).hexdigest()}]
    assert [p["source"] for p in doc["skipped"]] == ["L.csv", "L.csv (2)"]
    assert "Jane" not in json.dumps({k: v for k, v in doc.items() if k != "outputs"})
    wb = load_workbook(out, read_only=True)
    cells = [str(c) for ws in wb.worksheets for r in ws.iter_rows(values_only=True)
             for c in r if c is not None]
    assert not [c for c in cells if "Jane" in c]
    inputs = list(wb["inputs"].iter_rows(values_only=True))
    assert inputs[0] == ("file", "sha256") and [r[0] for r in inputs[1:]] == ["L.csv",
                                                                              "L.csv (2)"]


def test_study_names_a_session_table_by_its_folder(jane, tmp_path, capsys):
    out = tmp_path / "S"
    assert main(["run", "--trainer", str(jane / "trainer.csv"), "--subject",
                 str(jane / "subject.txt"), "--fast", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["study", str(out), "-o", str(tmp_path / "r.xlsx"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["inputs"] == ["S/scores.csv"] and str(tmp_path) not in json.dumps(doc["skipped"])
