"""Session engine (SPEC §8): folder layout, takes and retakes, reopen, events, export.

Recordings are synthetic generic skeleton CSVs whose arm angles are known by construction
(`synthetic_recording`), so these tests need no ../shared data; the real recordings are
exercised in test_cli_run.py.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers.session import scored_trial
from helpers.skeletons import synthetic_recording

from zeno_session import __version__
from zeno_session.adapt import RolloutParams
from zeno_session.errors import InputError
from zeno_session.session import Session, store
from zeno_session.session.summary import COLUMNS, SCORE_COLUMNS
from zeno_session.trajectory import read_angles_csv


@pytest.fixture(scope="module")
def recs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("recs")
    return {"trainer": synthetic_recording(d / "trainer.csv"),
            "slow": synthetic_recording(d / "slow.csv", duration=4.5),
            "small": synthetic_recording(d / "small.csv", amplitude=0.6),
            "same": synthetic_recording(d / "same.csv")}


def _run_trial(s: Session, recs: dict[str, Path], subject: str = "same", weight_lb=5.0):
    return scored_trial(s, recs["trainer"], recs[subject], weight_lb=weight_lb,
                        body_weight_lb=150.0)


def test_synthetic_recording_has_the_angles_it_was_built_with(recs, tmp_path):
    from zeno_session.capture import angles_from_source

    _, a = angles_from_source(recs["trainer"])
    assert np.nanmax(a.column("right_beta")) == pytest.approx(70.0, abs=0.5)
    assert np.nanmin(a.column("right_theta")) == pytest.approx(20.0, abs=0.5)
    assert np.nanmax(a.column("right_theta")) == pytest.approx(60.0, abs=0.5)
    assert np.nanmax(np.abs(a.column("right_alpha"))) < 1.0


def test_create_writes_session_json(tmp_path):
    s = Session.create(tmp_path, "S01", operator="RB", note="pilot")
    info = json.loads((s.folder / "session.json").read_text())
    for key in ("subject_code", "operator", "created", "app_version", "robot", "capture"):
        assert key in info
    assert info["subject_code"] == "S01" and info["operator"] == "RB"
    assert info["app_version"] == __version__
    assert info["robot"]["kind"] == "sim"
    assert info["robot"]["config"]["joints"]["right_alpha"]["max_speed_dps"] > 0
    assert info["capture"]["rate_hz"] == 30.0
    assert s.folder.parent == tmp_path and s.folder.name.endswith("_S01")
    # the config recorded in session.json is the one the engine enforces after reopening
    again = Session.open(s.folder)
    assert again.robot_config.joints["right_theta"].max_deg == \
        info["robot"]["config"]["joints"]["right_theta"]["max_deg"]
    assert [e["action"] for e in again.events()] == ["session_created", "session_reopened"]


def test_an_unusable_adapt_setting_in_session_json_is_named_when_a_proposal_needs_it(
        tmp_path, recs):
    """session.json edited by hand: the session still opens (its data can be exported), and
    the proposal step refuses with the file and the setting named, making no proposal."""
    s = Session.create(tmp_path, "S01")
    t = scored_trial(s, recs["trainer"], recs["same"])
    info = json.loads((s.folder / "session.json").read_text())
    info["adapt"]["timing_tol"] = -0.1
    (s.folder / "session.json").write_text(json.dumps(info))
    again = Session.open(s.folder)
    trial = again.trials[t.number - 1]
    with pytest.raises(InputError) as err:
        trial.propose()
    assert str(err.value) == (f"{s.folder / 'session.json'}: adapt settings: timing_tol must "
                              "be at least 0, not -0.1")
    assert not list((s.folder / f"trial_{t.number:03d}").rglob("proposal_*"))
    info["adapt"] = "fast"
    (s.folder / "session.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match="'adapt' must be an object of settings, not 'fast'"):
        _ = Session.open(s.folder).adapt_config


def test_bad_subject_code_makes_no_folder(tmp_path):
    with pytest.raises(InputError, match="no digit"):
        Session.create(tmp_path, "Anna")
    with pytest.raises(InputError, match=r"'\.\.'"):
        Session.create(tmp_path, "..S1")
    assert list(tmp_path.iterdir()) == []


def test_full_chain_saves_every_step(tmp_path, recs):
    s = Session.create(tmp_path, "S02", operator="op")
    t = _run_trial(s, recs, "slow")
    assert t.next_step() is None
    assert t.status() == {"trainer": 1, "dmp": 1, "robot": 1, "subject": 1, "score": 1}
    f = t.folder
    for rel in ("trainer/take_01/skeleton.csv", "trainer/take_01/angles.csv",
                "dmp/take_01/model.json", "robot/take_01/command.csv",
                "robot/take_01/feedback.csv", "robot/take_01/playback.json",
                "subject/take_01/skeleton.csv", "subject/take_01/angles.csv",
                "score/take_01/score.json"):
        assert (f / rel).is_file(), rel
    man = json.loads((f / "trainer/take_01/take.json").read_text())
    import hashlib

    assert man["sha256"] == hashlib.sha256(recs["trainer"].read_bytes()).hexdigest()
    assert t.robot_played()
    fb = read_angles_csv(f / "robot/take_01/feedback.csv")
    cmd = read_angles_csv(f / "robot/take_01/command.csv")
    assert fb.columns == cmd.columns == ("right_alpha", "right_beta", "right_gamma",
                                         "right_theta")
    # scores.csv: the contract's leading columns, values from score.json / trial / robot take
    with open(s.folder / "scores.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0][:len(SCORE_COLUMNS)]) == SCORE_COLUMNS
    assert tuple(rows[0]) == COLUMNS
    row = dict(zip(rows[0], rows[1], strict=True))
    score = json.loads((f / "score/take_01/score.json").read_text())["score"]
    tau = json.loads((f / "robot/take_01/take.json").read_text())["params"]["tau"]
    assert row["session"] == s.session_id and row["subject"] == "S02"
    assert (row["trial"], row["take"], row["used"]) == ("1", "1", "1")
    assert row["gesture"] == "raise" and row["hand"] == "right"
    assert row["Type of Motion"] == "R raise"  # as in thesis Table 5.1 ("R Hand Wave")
    assert float(row["Human Weight"]) == 150.0 and float(row["Weight Lifted"]) == 5.0
    assert float(row["Speed"]) == pytest.approx(tau, rel=1e-5)
    for col, j in (("Theta", "theta"), ("Gamma", "gamma"), ("Beta", "beta"), ("Alpha", "alpha")):
        assert float(row[col]) == pytest.approx(score["joints"][f"right_{j}"]["dtw"], rel=1e-5)
    assert float(row["Weighted"]) == pytest.approx(score["weighted"], rel=1e-5)
    # the engine's default joint set is beta + theta (thesis §4.2.2), recorded with the score
    assert score["selected_joints"] == ["right_beta", "right_theta"]
    assert score["params"]["joints_used"] == ["right_beta", "right_theta"]
    assert row["selected_joints"] == "right_beta right_theta"
    js = score["joints"]
    assert score["weighted"] == pytest.approx(
        sum(js[c]["range"] * js[c]["dtw"] for c in ("right_beta", "right_theta"))
        / sum(js[c]["range"] for c in ("right_beta", "right_theta")), rel=1e-12)
    # the subject was 1.5x slower: the timing metric says so
    assert float(row["duration_ratio"]) == pytest.approx(1.5, abs=0.15)
    actions = [e["action"] for e in s.events()]
    for a in ("trial_created", "trainer_captured", "dmp_fitted", "rollout", "replay_started",
              "replay_finished", "subject_captured", "scored"):
        assert a in actions


def test_retakes_add_and_never_overwrite(tmp_path, recs):
    s = Session.create(tmp_path, "S03")
    t = _run_trial(s, recs, "same")
    first = (t.folder / "subject/take_01/angles.csv").read_bytes()
    first_score = (t.folder / "score/take_01/score.json").read_bytes()
    t.capture_subject(recs["small"])
    assert t.stale_steps() == ["score"] and t.next_step() == "score"
    t.score()
    assert t.next_step() is None
    assert [k.number for k in t.takes("subject")] == [1, 2]
    assert t.status()["subject"] == 2 and t.status()["score"] == 2
    assert (t.folder / "subject/take_01/angles.csv").read_bytes() == first
    assert (t.folder / "score/take_01/score.json").read_bytes() == first_score
    with open(s.folder / "scores.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["take"], r["used"]) for r in rows] == [("1", "0"), ("2", "1")]
    # the operator goes back to take 1: it is used again, take 2 stays on disk
    t.use_take("subject", 1)
    t.score()
    with open(s.folder / "scores.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["take"], r["used"]) for r in rows] == [("1", "1"), ("2", "0")]
    assert [k.number for k in t.takes("score")] == [1, 2, 3]
    # replaying an already-played robot take makes a new robot take
    t.replay(realtime=False)
    assert [k.number for k in t.takes("robot")] == [1, 2]
    assert json.loads((t.folder / "robot/take_02/take.json").read_text())["retake_of"] == 1
    assert t.next_step() == "score"  # the score compared the subject with robot take 1
    # a trainer retake makes everything downstream due again, in order
    t.capture_trainer(recs["same"])
    assert t.stale_steps() == ["dmp", "score"] and t.next_step() == "dmp"
    t.fit()
    assert t.next_step() == "robot"
    t.rollout()
    assert t.next_step() == "replay"
    t.replay(realtime=False)
    assert t.next_step() == "score"
    t.score()
    assert t.next_step() is None and t.stale_steps() == []
    # scores.csv traces the latest score back: robot take 3 <- dmp take 2 <- trainer take 2
    with open(s.folder / "scores.csv", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["take"] == "1")
    assert (row["robot_take"], row["dmp_take"], row["trainer_take"], row["score_take"]) \
        == ("3", "2", "2", "4")
    with pytest.raises(InputError, match="no complete take 9"):
        t.use_take("subject", 9)


def test_reopen_keeps_everything_and_continues(tmp_path, recs):
    s = Session.create(tmp_path, "S04")
    _run_trial(s, recs)
    t2 = s.new_trial("raise", "right", 10)
    t2.capture_trainer(recs["trainer"])
    del s, t2  # "the app was closed" mid-trial
    folder = next(tmp_path.iterdir())
    s = Session.open(folder)
    t1, t2 = s.trials
    assert t1.next_step() is None
    assert t2.next_step() == "dmp"
    t2.fit()
    t2.rollout()
    t2.replay(realtime=False)
    t2.capture_subject(recs["same"])
    t2.score()
    with open(s.folder / "scores.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["trial"], r["Weight Lifted"]) for r in rows] == [("1", "5.0"), ("2", "10.0")]
    assert Session.list(tmp_path)[0].n_trials == 2


def test_reopen_after_crash_between_take_and_trial_json(tmp_path, recs):
    s = Session.create(tmp_path, "S05")
    t = s.new_trial("raise")
    t.capture_trainer(recs["trainer"])
    # crash 1: a take finished (manifest written) but trial.json was not yet updated
    n, folder = store.new_take_dir(t.folder, "trainer")
    (folder / "angles.csv").write_bytes((t.folder / "trainer/take_01/angles.csv").read_bytes())
    store.complete_take(folder, {"step": "trainer", "take": n, "kind": "recording",
                                 "arm": "right"})
    # crash 2: a take folder without its manifest (killed mid-write) and a stray temp file
    _, broken = store.new_take_dir(t.folder, "trainer")
    (broken / "angles.csv").write_text("time_s,right_al")
    (broken / ".angles.csv.abc.tmp").write_text("partial")
    s = Session.open(s.folder)
    t = s.trial(1)
    assert [k.number for k in t.takes("trainer")] == [1, 2]
    assert t.status()["trainer"] == 2  # the completed take is in use
    assert not (broken / ".angles.csv.abc.tmp").exists()
    assert (broken / "angles.csv").exists()  # nothing deleted that could be data
    ev = s.events()[-1]
    assert ev["action"] == "session_reopened"
    assert ev["incomplete_takes"] == ["trial_001/trainer/take_03"]
    # the broken take's number is never reused
    n4, _ = store.new_take_dir(t.folder, "trainer")
    assert n4 == 4


def test_events_are_append_only_and_a_torn_line_is_skipped(tmp_path):
    s = Session.create(tmp_path, "S06")
    s.add_note("first")
    before = (s.folder / "events.jsonl").read_bytes()
    with open(s.folder / "events.jsonl", "a") as fh:
        fh.write('{"time": "x", "action": "torn')  # a crash mid-append
    s2 = Session.open(s.folder)
    s2.add_note("after")
    data = (s.folder / "events.jsonl").read_bytes()
    assert data.startswith(before)
    actions = [e["action"] for e in s2.events()]
    # the torn line is ended (kept, skipped), so the reopen event is not glued onto it and lost
    assert actions == ["session_created", "note", "session_reopened", "note"]
    assert all("time" in e for e in s2.events())


def test_decisions_are_logged_and_feed_the_next_trial(tmp_path, recs):
    s = Session.create(tmp_path, "S07")
    t = _run_trial(s, recs, "slow")
    p = t.propose()
    assert p.id == "1-1" and p.params.tau > t.used_take("robot").manifest["params"]["tau"]
    assert (t.folder / "decisions/proposal_01.json").is_file()
    assert (t.folder / "decisions/proposal_01_preview.csv").is_file()
    rec = s.decide(p, "accept")
    assert rec["decision"] == "accept"
    saved = json.loads((t.folder / "decisions/decision_01.json").read_text())
    assert saved["params"] == p.params.to_dict()
    ev = [e for e in s.events() if e["action"] == "decision"]
    assert ev and ev[-1]["proposal_id"] == "1-1" and ev[-1]["decision"] == "accept"
    t2 = s.new_trial("raise", "right", 5.0)
    assert t2.planned_params == p.params
    assert t2.data["params_origin"]["proposal"] == "1-1"
    # an edit that breaks a limit is refused and logged; a safe edit is recorded
    with pytest.raises(InputError, match="limits"):
        s.decide(p, "edit", RolloutParams(tau=1.0, amplitude=1.0,
                                          goal={"right_theta": 170.0}))
    assert s.events()[-1]["action"] == "decision_refused"
    # a trial made since carries its params forward
    assert s.new_trial("raise", "right").data["params_origin"] == {"kind": "carried",
                                                                   "trial": 2}
    rec = s.decide(p, "edit", RolloutParams(tau=2.0, amplitude=0.9))
    assert rec["params"]["tau"] == 2.0
    t4 = s.new_trial("raise", "right")
    assert t4.planned_params == RolloutParams(tau=2.0, amplitude=0.9)
    assert t4.data["params_origin"]["decision"] == "edit"
    # rejecting keeps the parameters of the trial the proposal was made for (the ideal here)
    s.decide(p, "reject", note="subject tired")
    t5 = s.new_trial("raise", "right")
    assert t5.planned_params == RolloutParams() == t.planned_params
    assert t5.data["params_origin"]["decision"] == "reject"
    # another gesture or hand starts from the ideal
    assert s.new_trial("raise", "left").data["params_origin"] == {"kind": "ideal"}
    with pytest.raises(InputError):
        s.decide(p, "maybe")


def test_trial_reuses_trainer_and_rollout_follows_planned_params(tmp_path, recs):
    s = Session.create(tmp_path, "S08")
    t1 = _run_trial(s, recs)
    t2 = s.new_trial("raise", "right", params=RolloutParams(tau=2.0))
    t2.reuse_trainer(t1)
    assert t2.model().to_dict()["weights"] == t1.model().to_dict()["weights"]
    take = t2.rollout()
    assert take.manifest["params"]["tau"] == 2.0
    c1, c2 = t1.command(), t2.command()
    assert c2.duration == pytest.approx(2.0 * c1.duration, rel=0.01)


def test_step_order_is_enforced(tmp_path, recs):
    s = Session.create(tmp_path, "S09")
    t = s.new_trial("raise")
    with pytest.raises(InputError, match="no trainer take"):
        t.fit()
    with pytest.raises(InputError, match="no dmp take"):
        t.rollout()
    with pytest.raises(InputError, match="either"):
        t.capture_trainer()
    with pytest.raises(InputError, match="no such file"):
        t.capture_trainer(tmp_path / "missing.csv")
    assert t.takes("trainer") == []
    with pytest.raises(InputError, match="right or left"):
        s.new_trial("raise", "both")
    with pytest.raises(InputError, match="lb"):
        s.new_trial("raise", "right", -5)


def test_cancel_leaves_no_take(tmp_path, recs):
    import threading

    s = Session.create(tmp_path, "S10")
    t = s.new_trial("raise")
    ev = threading.Event()
    ev.set()
    with pytest.raises(InputError, match="cancelled"):
        t.capture_trainer(recs["trainer"], cancel=ev)
    assert t.takes("trainer") == [] and t.status()["trainer"] is None
    # not even an incomplete take folder is left behind, and the cancel is not a capture
    assert store.incomplete_takes(t.folder, "trainer") == []
    assert not any((t.folder / "trainer").glob("take_*"))
    assert not any(e["action"] == "trainer_captured" for e in s.events())


def test_export_xlsx_matches_scores_csv(tmp_path, recs):
    from openpyxl import load_workbook

    s = Session.create(tmp_path, "S11")
    _run_trial(s, recs, "slow")
    t2 = _run_trial(s, recs, "small", weight_lb=10.0)
    t2.capture_subject(recs["same"])
    t2.score()
    out = s.export_xlsx(tmp_path / "out.xlsx")
    wb = load_workbook(out, read_only=True)
    assert wb.sheetnames == ["Trials", "Summary", "Session", "Events", "Trial 001", "Trial 002"]
    trials = list(wb["Trials"].iter_rows(values_only=True))
    assert trials[0] == COLUMNS
    with open(s.folder / "scores.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(trials) - 1 == len(rows) == 3
    for xrow, crow in zip(trials[1:], rows, strict=True):
        x = dict(zip(COLUMNS, xrow, strict=True))
        for col in ("trial", "take", "used", "Theta", "Weighted", "Speed"):
            assert float(x[col]) == pytest.approx(float(crow[col]), rel=1e-5)
    sheet = list(wb["Trial 002"].iter_rows(values_only=True))
    assert sheet[1][0] == "robot time_s" and "subject time_s" in sheet[1]
    cmd = t2.command()
    assert sheet[2][1] == pytest.approx(cmd.values[0, 0], abs=1e-6)
    assert len([r for r in sheet[2:] if r[0] is not None]) == len(cmd)
    session = dict(r for r in wb["Session"].iter_rows(values_only=True))
    assert session["subject_code"] == "S11"


def test_session_list(tmp_path, recs):
    a = Session.create(tmp_path, "S12")
    b = Session.create(tmp_path, "S12")
    assert a.folder != b.folder  # same second, same code: never the same folder
    (tmp_path / "not-a-session").mkdir()
    found = Session.list(tmp_path)
    assert [x.folder for x in found] == sorted([a.folder, b.folder])
    assert all(x.subject_code == "S12" for x in found)
    assert Session.list(tmp_path / "absent") == []


def test_open_rejects_non_sessions(tmp_path):
    with pytest.raises(InputError, match="no such session folder"):
        Session.open(tmp_path / "nope")
    with pytest.raises(InputError, match="not a session folder"):
        Session.open(tmp_path)


def test_folder_never_holds_a_name_beyond_the_note(tmp_path, recs):
    s = Session.create(tmp_path, "S13", operator="op1")
    _run_trial(s, recs)
    s.add_note("Jane Roe said the weight was heavy")
    hits = [p for p in s.folder.rglob("*") if p.is_file()
            and "Jane Roe" in p.read_text(errors="ignore")]
    assert [p.name for p in hits] == ["events.jsonl"]


def test_engine_score_default_is_the_scorer_default_beta_theta():
    from zeno_session.score import DEFAULT_JOINTS, ScoreParams

    assert ScoreParams().joints == DEFAULT_JOINTS == ("beta", "theta")


def test_score_values_are_finite(tmp_path, recs):
    s = Session.create(tmp_path, "S14")
    t = _run_trial(s, recs, "small")
    sc = t.score_result()
    assert math.isfinite(sc.weighted)
    # the subject's range was 0.6x: the scorer's amplitude ratio sees it on beta and theta
    assert sc.joints["right_beta"].amplitude_ratio == pytest.approx(0.6, abs=0.05)


def test_rollout_clamps_positions_and_slows_down_for_the_robot(tmp_path, recs):
    text = Path("assets/zeno.toml").read_text()
    # the synthetic gesture's elbow reaches 60°: allow 50°; its shoulder moves ~60°/s: allow 30
    text = text.replace("[joints.right_theta]       # elbow flexion, 0 = straight\nid = 4\n"
                        "offset_deg = 150.0\ndirection = -1\nmin_deg = 0.0\nmax_deg = 135.0",
                        "[joints.right_theta]\nid = 4\noffset_deg = 150.0\ndirection = -1\n"
                        "min_deg = 0.0\nmax_deg = 50.0")
    text = text.replace("min_deg = -10.0\nmax_deg = 120.0\nmax_speed_dps = 180.0",
                        "min_deg = -10.0\nmax_deg = 120.0\nmax_speed_dps = 30.0", 1)
    cfg = tmp_path / "tight.toml"
    cfg.write_text(text)
    s = Session.create(tmp_path / "s", "S15", robot_config=cfg)
    assert s.robot_config.joints["right_theta"].max_deg == 50.0
    assert s.robot_config.joints["right_beta"].max_speed_dps == 30.0
    t = s.new_trial("raise")
    t.capture_trainer(recs["trainer"])
    t.fit()
    raw, violations = t.preview()
    assert raw.column("right_theta").max() > 55
    assert any("right_beta" in v and "max speed" in v for v in violations)
    with pytest.raises(InputError, match=r"right_beta.*exceeds its max speed"):
        t.rollout(time_stretch=False)
    assert s.events()[-1]["action"] == "rollout_refused" and t.takes("robot") == []
    take = t.rollout()
    cmd = t.command()
    assert cmd.column("right_theta").max() == pytest.approx(50.0)
    speed = np.abs(np.diff(cmd.column("right_beta"))) / np.diff(cmd.time_s)
    assert speed.max() <= 30.0
    assert take.manifest["params"]["tau"] > 1.5 and take.manifest["requested_params"]["tau"] == 1
    notes = " ".join(take.manifest["limit_notes"])
    assert "clamped to the joint limit: right_theta" in notes and "max speed" in notes
    t.replay(realtime=False)
    assert t.robot_played()


def test_open_refuses_a_newer_format(tmp_path):
    s = Session.create(tmp_path, "S16")
    info = json.loads((s.folder / "session.json").read_text())
    info["format_version"] = 99
    (s.folder / "session.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match="newer"):
        Session.open(s.folder)
