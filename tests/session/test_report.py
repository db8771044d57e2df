"""Reports a person reads (SPEC §13): the session PDF, read back with pypdf.

The session is built with the engine from the bundled Kinect recordings: two loads of the
wave (accepted, then rejected proposal), a left-hand come_here from the bundled library
(proposal left undecided) and a trial never scored. Everything a person could be named by
(the folder, the operator, the recordings' folder and file names) says "Jane Roe".
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from helpers.paths import ASSETS

from zeno_session.cli.main import main
from zeno_session.session import Session

REC = ASSETS / "recordings"
NAME = "Jane Roe"


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    recs = tmp / NAME
    recs.mkdir()
    trainer = shutil.copy(REC / "labanotation-kinect-v2" / "Ges01_wavehand.csv",
                          recs / "jane_roe_trainer.csv")
    subject = shutil.copy(REC / "msr-action3d" / "a01_s01_e01_high_arm_wave_skeleton3D.txt",
                          recs / "jane_roe_subject.txt")
    beckon = shutil.copy(REC / "labanotation-kinect-v2" / "Ges04_comehere.csv",
                         recs / "jane_roe_beckon.csv")
    s = Session.create(tmp, "S07", operator=NAME, folder=tmp / f"{NAME} session")
    t1 = s.new_trial("wave", "right", 0.0)
    t1.capture_trainer(trainer)
    t1.fit()
    for t, weight, decision in ((t1, 0.0, "accept"), (None, 5.0, "reject")):
        if t is None:
            t = s.new_trial("wave", "right", weight)
            t.reuse_trainer(t1)
        t.rollout()
        t.replay(realtime=False)
        t.capture_subject(subject)
        t.score()
        s.decide(t.propose(), decision, note=f"{NAME} found it heavy")
    t3 = s.new_trial("come_here", "left", 5.0)
    t3.capture_trainer(gesture_name="come_here")
    t3.rollout()
    t3.replay(realtime=False)
    t3.capture_subject(beckon)
    t3.score()
    t3.propose()
    s.new_trial("wave", "right", 10.0)  # never scored
    return s.folder


def _pages(path: Path) -> list[str]:
    from pypdf import PdfReader

    return [p.extract_text() for p in PdfReader(path).pages]


def _weighted(folder: Path) -> dict[int, float]:
    s = Session.open(folder)
    return {t.number: t.score_result().weighted for t in s.trials if t.used_take("score")}


def test_report_has_a_summary_and_one_page_per_trial(session_dir: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "r.pdf"
    assert main(["report", str(session_dir), "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    pages = _pages(out)
    assert len(pages) == 1 + 4
    summary = pages[0]
    assert "Subject code S07" in summary
    assert "Gestures wave, come_here" in summary and "Hands right, left" in summary
    assert "Loads 0 lb, 5 lb, 10 lb" in summary
    assert "Trials 4 (3 scored)" in summary and "not scored" in summary
    # every proposal with the operator's decision (or none)
    assert "accepted" in summary and "rejected (parameters kept)" in summary
    assert "not decided" in summary
    weighted = _weighted(session_dir)
    assert sorted(weighted) == [1, 2, 3]
    for n, w in weighted.items():
        page = pages[n]
        assert page.count(f"Trial {n}:") == 1
        assert f"A_w = {w:.2f}" in page  # the stored score, on its trial's page
        assert f"{w:.1f}" in summary  # and on the summary chart's bar
        for joint in ("shoulder flexion", "shoulder abduction", "upper-arm rotation",
                      "elbow flexion"):
            assert joint in page
        assert "angle (°)" in page and "time from the start of the take (s)" in page
        assert "Parameters run tau" in page and "onset lag" in page
    assert "Trial 3: come_here, left hand, 5 lb" in pages[3]
    assert "library gesture come_here v1" in pages[3]
    assert "not decided" in pages[3]
    assert "not scored" in pages[4]


def test_report_names_nobody_and_no_path(session_dir: Path, tmp_path: Path) -> None:
    from pypdf import PdfReader

    out = tmp_path / "r.pdf"
    assert main(["report", str(session_dir), "-o", str(out)]) == 0
    reader = PdfReader(out)
    text = "\n".join(_pages(out)) + "\n" + "\n".join(str(v) for v in reader.metadata.values())
    for word in ("Jane", "Roe", "jane", "roe_", str(tmp_path.parent), "/tmp", "Ges01", ".csv",
                 "ttyUSB"):
        assert word not in text, word
    assert b"Jane" not in out.read_bytes()  # nor in an uncompressed object (metadata, fonts)


def test_default_output_is_report_pdf_in_the_folder_written_atomically(
        session_dir: Path, tmp_path: Path) -> None:
    folder = shutil.copytree(session_dir, tmp_path / "s")
    assert main(["report", str(folder)]) == 0
    assert (folder / "report.pdf").is_file()
    assert not [p for p in folder.iterdir() if p.name.startswith(".report.pdf")]
    assert len(_pages(folder / "report.pdf")) == 5


def test_a_damaged_score_is_left_out_with_a_warning(session_dir: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    folder = shutil.copytree(session_dir, tmp_path / "s")
    (folder / "trial_002" / "score" / "take_01" / "score.json").write_text("{not json")
    assert main(["report", str(folder), "--paper", "letter"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "trial 2: score (take 1) cannot be read" in err
    pages = _pages(folder / "report.pdf")
    assert len(pages) == 5
    assert "the score of this trial cannot be read" in pages[2]
    assert "Trials 4 (2 scored)" in pages[0]


@pytest.mark.parametrize("args, message", [
    (["{missing}"], "no such session folder"),
    (["{file}"], "is a file, not a session folder"),
    (["{empty}"], "not a session folder"),
    (["{session}", "-o", "{tmp}/r.txt"], "must end in .pdf"),
    (["{session}", "-o", "{tmp}"], "is a folder"),
    (["{session}", "--paper", "a3"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_2(session_dir: Path, tmp_path: Path, args: list[str],
                                          message: str, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("x")
    names = {"missing": tmp_path / "missing", "file": tmp_path / "file",
             "empty": tmp_path / "empty", "session": session_dir, "tmp": tmp_path}
    argv = ["report", *(a.format(**names) for a in args)]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err
    assert not list(tmp_path.glob("*.pdf"))


# -- session.xlsx: native charts, read back from the file -----------------------------------
def _title(chart: object) -> str:
    return "".join(r.t for p in chart.title.tx.rich.p for r in (p.r or []))  # type: ignore


def _cells(wb: object, ref: str) -> list[object]:
    """The values of the cells a chart reference ('Sheet'!$A$3:$A$9) points at."""
    from openpyxl.utils import range_boundaries

    sheet, rng = ref.rsplit("!", 1)
    ws = wb[sheet.strip("'")]  # type: ignore[index]
    c0, r0, c1, r1 = range_boundaries(rng.replace("$", ""))
    return [ws.cell(r, c).value for r in range(r0, r1 + 1) for c in range(c0, c1 + 1)]


def test_the_workbook_has_a_chart_per_joint_and_the_score_chart(session_dir: Path,
                                                                tmp_path: Path) -> None:
    from openpyxl import load_workbook

    out = tmp_path / "s.xlsx"
    assert main(["export", str(session_dir), "-o", str(out)]) == 0
    wb = load_workbook(out)
    s = Session.open(session_dir)
    trials = {t.number: t for t in s.trials}
    for n in (1, 2, 3):
        t = trials[n]
        charts = wb[f"Trial {n:03d}"]._charts
        assert [_title(c) for c in charts] == ["shoulder flexion (alpha)",
                                               "shoulder abduction (beta)",
                                               "upper-arm rotation (gamma)",
                                               "elbow flexion (theta)"]
        command, subject = t.command(), t.subject_angles().arm(t.hand)
        feedback = t.feedback()  # what the servos reported: the series the score compared
        assert feedback is not None and len(feedback)
        for chart, j in zip(charts, ("alpha", "beta", "gamma", "theta"), strict=True):
            assert type(chart).__name__ == "ScatterChart"
            robot_s, measured_s, subject_s = chart.series
            assert [s.tx.v for s in chart.series] == ["robot (commanded)", "robot (measured)",
                                                      "subject"]
            # the references point at exactly the take's times and this joint's angles
            col = f"{t.hand}_{j}"
            for ser, traj in ((robot_s, command), (measured_s, feedback), (subject_s, subject)):
                xs = _cells(wb, ser.xVal.numRef.f)
                ys = _cells(wb, ser.yVal.numRef.f)
                assert xs == pytest.approx(traj.time_s.tolist(), abs=1e-9)
                assert ys == pytest.approx(traj.column(col).tolist(), rel=1e-5, abs=1e-6,
                                           nan_ok=True)
            assert robot_s.graphicalProperties.line.solidFill.srgbClr == "0072B2"
            assert measured_s.graphicalProperties.line.solidFill.srgbClr == "56B4E9"
            assert subject_s.graphicalProperties.line.solidFill.srgbClr == "D55E00"
    assert wb["Trial 004"]._charts == []  # nothing recorded, nothing drawn
    assert wb["Trials"]._charts == []  # the table stays a plain table
    (bar,) = wb["Summary"]._charts
    assert type(bar).__name__ == "BarChart"
    groups = [_cells(wb, ser.tx.strRef.f)[0] for ser in bar.series]
    assert groups == ["wave (R), 0 lb", "wave (R), 5 lb", "come_here (L), 5 lb"]
    weighted = {n: t.score_result().weighted for n, t in trials.items() if t.used_take("score")}
    for k, ser in enumerate(bar.series):
        assert _cells(wb, ser.cat.numRef.f) == [1, 2, 3]  # one category per trial
        values = _cells(wb, ser.val.numRef.f)
        assert values[k] == pytest.approx(weighted[k + 1], rel=1e-5)
        assert [v for i, v in enumerate(values) if i != k] == [None, None]
    assert wb.sheetnames[:2] == ["Trials", "Summary"]  # the study reads the first sheet


def test_the_sessions_own_export_writes_the_charts(session_dir: Path, tmp_path: Path) -> None:
    from openpyxl import load_workbook

    folder = shutil.copytree(session_dir, tmp_path / "s")
    out = Session.open(folder).export_xlsx()
    wb = load_workbook(out)
    assert sum(len(ws._charts) for ws in wb.worksheets) == 1 + 3 * 4


def test_a_long_proposals_table_continues_on_the_next_pages() -> None:
    from zeno_session.report import pdf

    rows = [[str(n), f"{n}-1", "ok (meet)", "2.62 (kept)", "1 (kept)",
             "kept; range beta ×0.67, theta ×0.72", "accepted"] for n in range(1, 61)]
    pages = pdf.paginate(rows, pdf._PROPOSAL_W, pdf.SUMMARY_TABLE_Y, pdf.CONTINUED_TABLE_Y)
    assert [r for page in pages for r in page] == rows  # every row once, in order
    assert len(pages) >= 3 and len(pages[0]) < len(pages[1])  # the chart takes room on p. 1
    for page, top in zip(pages, [pdf.SUMMARY_TABLE_Y] + [pdf.CONTINUED_TABLE_Y] * 9,
                         strict=False):
        used = sum(pdf._row_height(pdf._cells(r, pdf._PROPOSAL_W)) for r in page)
        assert top - 0.018 - used >= pdf._BOTTOM  # nothing runs into the footer


def test_json_of_a_wrong_shape_leaves_that_part_out(session_dir: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    import json

    folder = shutil.copytree(session_dir, tmp_path / "s")
    t1 = folder / "trial_001" / "trial.json"
    t1.write_text(json.dumps({**json.loads(t1.read_text()), "used": [1, 2]}))
    score = folder / "trial_002" / "score" / "take_01" / "score.json"
    score.write_text(json.dumps({**json.loads(score.read_text()), "score": [1]}))
    robot = folder / "trial_003" / "robot" / "take_01" / "take.json"
    robot.write_text(json.dumps({**json.loads(robot.read_text()), "params": [2.0]}))
    assert main(["report", str(folder)]) == 0
    err = capsys.readouterr().err
    assert "trial 1 cannot be read: its 'used' is not a mapping" in err
    assert "trial 2: score (take 1) cannot be read" in err
    assert "trial 3 cannot be read: a file has an unexpected shape" in err
    assert err.count("\n") == 3 and "Traceback" not in err
    pages = _pages(folder / "report.pdf")
    assert len(pages) == 1 + 2  # trials 2 and 4 still have their pages
    assert "Some files could not be read" in pages[0]
