"""No command writes onto one of its inputs, or two of its outputs onto one file (SPEC §10):
exit 2, one line naming the file, nothing changed. Compared by resolved path and inode, so
symbolic and hard links are caught. A command's outputs land as a set (a full disk on the
last leaves none), with the user's umask, and a symbolic link output is written through."""

from __future__ import annotations

import csv
import os
import shutil
import stat
from pathlib import Path

import pytest
from helpers.hardening import WAVE, error_line, full_disk_after, state

from zeno_session.cli.main import main


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A.csv (the bundled wave's angles, with its sidecar), M.json (its DMP), L.csv/L.xlsx
    (a long table the study can test)."""
    folder = tmp_path_factory.mktemp("made")
    assert main(["angles", str(WAVE), "-o", str(folder / "A.csv"), "--side", "right"]) == 0
    assert main(["fit", str(folder / "A.csv"), "-o", str(folder / "M.json")]) == 0
    rows = [[f"S{s}", "wave", "right", load, joint, 10 + s + load + (s % 3)]
            for s in range(1, 7) for load in (0, 5) for joint in ("beta", "theta")]
    with open(folder / "L.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["subject", "gesture", "hand", "weight_lb", "joint", "dtw"])
        w.writerows(rows)
    from openpyxl import Workbook

    wb = Workbook()
    wb.active.append(["subject", "gesture", "hand", "weight_lb", "joint", "dtw"])
    for r in rows:
        wb.active.append(r)
    wb.save(folder / "L.xlsx")
    return folder


@pytest.fixture
def work(made, tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "w"
    shutil.copytree(made, folder)
    monkeypatch.chdir(folder)
    return folder


def _refused(argv: list[str], capsys, work: Path, line: str) -> None:
    before = state(work)
    assert main(argv) == 2
    assert error_line(capsys) == line
    assert state(work) == before


def _input_msg(inp: str, option: str, out: str) -> str:
    return (f"error: {inp}: is an input of this command; {option} {out} would overwrite it "
            "(give the output another name)")


def _twice_msg(out: str, option: str, first: str, first_path: str | None = None) -> str:
    same = f" {first_path}, the same file" if first_path else ""
    return (f"error: {out}: {option} would overwrite the {first} output{same}; give each "
            "output its own name")


# -- an output onto an input ------------------------------------------------------------------
def test_fit_onto_its_demonstration(work, capsys):
    _refused(["fit", "A.csv", "-o", "A.csv"], capsys, work, _input_msg("A.csv", "-o", "A.csv"))
    _refused(["fit", "A.csv", "-o", "A.meta.json"], capsys, work,  # the CSV's sidecar is read
             _input_msg("A.meta.json", "-o", "A.meta.json"))
    os.link("A.csv", "hard.json")
    _refused(["fit", "A.csv", "-o", "hard.json"], capsys, work,
             _input_msg("A.csv", "-o", "hard.json"))


def test_rollout_onto_its_model(work, capsys):
    _refused(["rollout", "M.json", "-o", "M.json"], capsys, work,
             _input_msg("M.json", "-o", "M.json"))
    Path("link.csv").symlink_to("M.json")
    _refused(["rollout", "M.json", "-o", "link.csv"], capsys, work,
             _input_msg("M.json", "-o", "link.csv"))


def test_replay_onto_its_trajectory_and_two_logs_onto_one_file(work, capsys):
    _refused(["replay", "A.csv", "--fast", "--command-log", "A.csv"], capsys, work,
             _input_msg("A.csv", "--command-log", "A.csv"))
    _refused(["replay", "A.csv", "--fast", "--command-log", "X.csv", "--feedback-log", "X.csv"],
             capsys, work, _twice_msg("X.csv", "--feedback-log", "--command-log"))
    os.mkdir("out")
    shutil.copy("A.csv", "out/command.csv")
    _refused(["replay", "out/command.csv", "--fast", "-o", "out"], capsys, work,
             _input_msg("out/command.csv", "--command-log", "out/command.csv"))


def test_study_onto_its_tables_and_two_outputs_onto_one_file(work, capsys):
    _refused(["study", "L.xlsx", "-o", "L.xlsx"], capsys, work,
             _input_msg("L.xlsx", "-o", "L.xlsx"))
    _refused(["study", "L.csv", "-o", "r.xlsx", "--csv", "L.csv"], capsys, work,
             _input_msg("L.csv", "--csv", "L.csv"))
    _refused(["study", "L.csv", "-o", "r.xlsx", "--csv", "r.xlsx"], capsys, work,
             _twice_msg("r.xlsx", "--csv", "-o"))
    Path("r2.xlsx").symlink_to("r.xlsx")
    _refused(["study", "L.csv", "-o", "r.xlsx", "--csv", "r2.xlsx"], capsys, work,
             _twice_msg("r2.xlsx", "--csv", "-o", "r.xlsx"))
    os.mkdir("S")
    shutil.copy("L.csv", "S/scores.csv")
    _refused(["study", "S", "-o", "r.xlsx", "--csv", "S/scores.csv"], capsys, work,
             f"error: {work / 'S/scores.csv'}: is a file of this command's input folder; --csv "
             "S/scores.csv would overwrite it (give the output another name)")


def test_angles_onto_its_source_through_a_hard_link(work, capsys, tmp_path):
    src = tmp_path / "wave.csv"
    shutil.copy(WAVE, src)
    os.link(src, work / "o.csv")
    before = src.read_bytes()
    _refused(["angles", str(src), "-o", "o.csv"], capsys, work,
             _input_msg(str(src), "-o", "o.csv"))
    assert src.read_bytes() == before
    _refused(["angles", str(src), "-o", "x.csv", "--skeleton-out", "x.csv"], capsys, work,
             _twice_msg("x.csv", "--skeleton-out", "-o"))


# -- output sets --------------------------------------------------------------------------------
def test_replay_logs_land_together_on_a_full_disk(work, capsys, monkeypatch):
    disk = full_disk_after(monkeypatch, 1)  # command.csv is written, then the disk is full
    before = state(work)
    assert main(["replay", "A.csv", "--fast", "--stretch", "-o", "logs"]) == 2
    *warnings, line = capsys.readouterr().err.strip().splitlines()
    assert all(w.startswith("warning: time-stretched") for w in warnings)
    assert line.startswith("error: logs/") and line.endswith(": No space left on device")
    assert not Path("logs").exists() or not any(Path("logs").iterdir())
    assert {k: v for k, v in state(work).items() if k != "logs"} == before
    disk["files"] = None
    assert main(["replay", "A.csv", "--fast", "--stretch", "-o", "logs"]) == 0
    assert sorted(p.name for p in Path("logs").iterdir()) == [
        "command.csv", "command.meta.json", "feedback.csv", "feedback.meta.json"]


def test_study_outputs_land_together_on_a_full_disk(work, capsys, monkeypatch):
    full_disk_after(monkeypatch, 2)  # the workbook and the CSV, then no room for the plots
    before = state(work)
    assert main(["study", "L.csv", "-o", "r.xlsx", "--csv", "s.csv", "--plots", "png"]) == 2
    line = error_line(capsys)
    assert line.startswith("error: png/wave_right.png: ") and "No space left" in line
    assert not Path("r.xlsx").exists() and not Path("s.csv").exists()
    assert not Path("png").exists() or not any(Path("png").iterdir())
    assert {k: v for k, v in state(work).items() if k != "png"} == before


# -- modes and links ---------------------------------------------------------------------------
def test_outputs_get_the_umask_and_a_link_output_is_written_through(work, capsys):
    old = os.umask(0o022)
    try:
        assert main(["fit", "A.csv", "-o", "new.json"]) == 0
        assert stat.S_IMODE(os.stat("new.json").st_mode) == 0o644  # not mkstemp's 0600
        os.mkdir("keep")
        Path("keep/r.csv").write_text("old")
        Path("r.csv").symlink_to("keep/r.csv")
        assert main(["rollout", "M.json", "-o", "r.csv"]) == 0
        assert Path("r.csv").is_symlink() and os.readlink("r.csv") == "keep/r.csv"
        assert Path("keep/r.csv").read_text().startswith("time_s,")
        assert Path("r.meta.json").is_file()  # the sidecar goes beside the name given
    finally:
        os.umask(old)
    capsys.readouterr()
