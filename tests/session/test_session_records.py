"""Typed take and decision records (session/records.py): every manifest the engine writes
reads back into its step's record and gives the same manifest again; the typed accessors
answer what the app and the CLI used to read by key (and the engine's staleness rule)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers.session import scored_trial
from helpers.skeletons import synthetic_recording

from zeno_session.session import Session, store
from zeno_session.session.records import (
    TAKE_TYPES,
    Decision,
    DmpTake,
    RobotTake,
    ScoreTake,
    SubjectTake,
    TrainerTake,
    typed_take,
)


@pytest.fixture(scope="module")
def played(tmp_path_factory) -> tuple[Session, Path, Path]:
    d = tmp_path_factory.mktemp("rec")
    trainer = synthetic_recording(d / "trainer.csv")
    subject = synthetic_recording(d / "subject.csv", duration=4.0)
    s = Session.create(d / "sessions", "S01")
    t = s.new_trial("raise", "right", 5.0)
    t.capture_trainer(trainer)
    t.fit()
    t.rollout()
    t.replay(realtime=False)
    t.replay(realtime=False)  # a retake of a played take: retake_of, a second robot take
    t.capture_subject(subject)
    t.score()
    s.decide(t.propose(), "reject", note="kept")
    t2 = s.new_trial("raise", "right", 5.0)
    t2.reuse_trainer(t)
    return s, trainer, subject


@pytest.mark.parametrize("step", store.STEPS)
def test_every_manifest_written_reads_back_into_its_record_and_out_unchanged(played, step):
    s, _, _ = played
    takes = [rec for t in s.trials for rec in t.takes(step)]
    assert takes, f"the fixture made no {step} take"
    for rec in takes:
        typed = typed_take(rec)
        assert type(typed) is TAKE_TYPES[step] and typed.number == rec.number
        assert typed.to_manifest() == rec.manifest
        # key for key in the order read: a take written again is the same file
        assert list(typed.to_manifest()) == list(rec.manifest)
        assert typed.extra == {}, f"keys the record does not know: {sorted(typed.extra)}"


def test_trial_json_score_json_and_playback_json_read_back_unchanged(played):
    from zeno_session.session.records import Playback, ScoreFile, TrialSetup

    s, _, _ = played
    for t in s.trials:
        setup = TrialSetup.from_record(t.data)
        assert setup.to_manifest() == t.data and list(setup.to_manifest()) == list(t.data)
        assert setup.well_formed() and setup.gesture == t.gesture
    t1 = s.trials[0]
    for sc in t1.typed_takes("score"):
        raw = json.loads(sc.score_file.read_text())
        assert ScoreFile.read(sc.score_file).to_manifest() == raw
    for rb in t1.typed_takes("robot"):
        raw = json.loads(rb.file(store.PLAYBACK_FILE).read_text())
        pb = rb.playback()
        assert isinstance(pb, Playback) and pb.to_manifest() == raw and pb.stretch() == 1.0


def test_a_new_take_keeps_its_fields_in_the_order_given_and_a_none_given(tmp_path):
    take = RobotTake.new(3, tmp_path, status="planned", dmp_take=1, settled_s=None)
    assert take.to_manifest() == {"step": "robot", "take": 3, "status": "planned",
                                  "dmp_take": 1, "settled_s": None}
    assert list(take.to_manifest()) == ["step", "take", "status", "dmp_take", "settled_s"]
    stamped = take.stamped("2026-01-01T00:00:00.000Z")
    assert list(stamped.to_manifest())[:2] == ["created", "step"]
    assert stamped.stamped("later").created == "2026-01-01T00:00:00.000Z"
    played = stamped.played_as("fault", "fault", "servo 3 overheated", "now", False, [],
                               RobotTake.fault_entry("ttyUSB0", "servo 3 overheated", "fault"))
    m = played.to_manifest()
    assert list(m)[-6:] == ["playback_status", "playback_message", "played", "realtime",
                            "warnings", "fault"]
    assert played.fault_text() == "ttyUSB0: servo 3 overheated" and take.fault_text() is None
    again = played.retake_as(4, tmp_path)
    assert again.to_manifest() == {"step": "robot", "take": 4, "status": "planned",
                                   "retake_of": 3, "dmp_take": 1, "settled_s": None}


def test_a_copied_dmp_keeps_its_manifest_renumbered(played):
    s, _, _ = played
    t1, t2 = s.trials[0], s.trials[1]
    src, copy = t1.dmp_take(), t2.dmp_take()
    assert copy.from_ == {"trial": 1, "take": src.number} and copy.trainer_take == 1
    # the copy is the source's manifest but for its number, origin and completion
    same = {k: v for k, v in src.to_manifest().items() if k not in ("take", "completed")}
    got = {k: v for k, v in copy.to_manifest().items()
           if k not in ("take", "completed", "from", "trainer_take")}
    assert got == {k: v for k, v in same.items() if k != "trainer_take"}
    assert list(copy.to_manifest())[-3:] == ["take", "from", "completed"]


def test_typed_fields_are_the_manifest_values(played):
    s, trainer, subject = played
    t1, t2 = s.trials
    tr, dm, rb, sj, sc = (t1.trainer_take(), t1.dmp_take(), t1.robot_take(),
                          t1.subject_take(), t1.score_take())
    assert isinstance(tr, TrainerTake) and tr.source_name == trainer.name == tr.source_label
    assert tr.kind == "recording" and tr.arm == "right" and tr.reused_from is None
    assert isinstance(dm, DmpTake) and dm.trainer_take == tr.number and dm.kind == "fit"
    assert dm.fit_params().n_basis == 25 and dm.model_file.is_file()
    assert isinstance(rb, RobotTake) and rb.number == 2 and rb.retake_of == 1
    assert rb.status == "played" and rb.rollout_params() == t1.played_params()
    assert rb.command_file.is_file() and rb.warning_list == list(rb.warnings or [])
    assert isinstance(sj, SubjectTake) and sj.source_name == subject.name
    assert isinstance(sc, ScoreTake) and sc.made_from(sj.number, rb.number)
    assert sc.score().weighted == pytest.approx(sc.weighted)
    assert sc.score().to_dict() == json.loads(sc.score_file.read_text())["score"]
    reused = t2.trainer_take()
    assert reused.kind == "reused" and reused.reused_from == (1, tr.number)
    assert t2.subject_take() is None and t2.score_take() is None


def test_decisions_are_typed_and_round_trip(played):
    s, _, _ = played
    t1 = s.trials[0]
    [raw] = t1.decisions()
    d = t1.last_decision()
    assert isinstance(d, Decision) and d.decision == "reject" and d.note == "kept"
    assert d.rollout_params() is None and d.to_manifest() == raw
    # the next trial carried the rejected trial's robot params, read through the record
    assert s.trials[1].planned_params == t1.played_params()


def test_an_unknown_manifest_key_is_kept_and_written_back(played, tmp_path):
    s, _, _ = played
    rec = s.trials[0].used_take("score")
    newer = store.TakeRecord("score", rec.number, rec.folder,
                             {**rec.manifest, "from_a_newer_version": [1, 2]})
    typed = ScoreTake.from_record(newer)
    assert typed.extra == {"from_a_newer_version": [1, 2]}
    assert typed.to_manifest() == newer.manifest
    # an older manifest without a key stays without it (no null added on the way back)
    older = {k: v for k, v in rec.manifest.items() if k != "robot_series"}
    back = ScoreTake.from_record(store.TakeRecord("score", rec.number, rec.folder, older))
    assert back.robot_series is None and back.to_manifest() == older


def test_score_is_current_follows_the_engine_staleness_rule(played, tmp_path):
    s, trainer, subject = played
    t = s.new_trial("raise", "right", 0.0)
    assert not t.score_is_current()  # nothing scored yet
    t.capture_trainer(trainer)
    t.fit()
    t.rollout()
    t.replay(realtime=False)
    t.capture_subject(subject)
    t.score()
    assert t.score_is_current() and "score" not in t.stale_steps()
    t.capture_subject(subject)  # a subject retake: the score in use compares the old take
    assert not t.score_is_current() and "score" in t.stale_steps()
    t.score()
    assert t.score_is_current()
    t.rollout()  # a new robot take makes it stale too
    assert not t.score_is_current()


def test_trial_summary_says_what_the_takes_say(played):
    from zeno_session.session.summary import trial_summary, type_of_motion

    s, _, _ = played
    t1, t2 = s.trials[0], s.trials[1]
    sm = trial_summary(t1)
    sc = t1.score_take()
    assert (sm.trial, sm.gesture, sm.hand, sm.weight_lb) == (1, "raise", "right", 5.0)
    assert sm.weighted == pytest.approx(sc.score().weighted) and sm.score_current
    assert (sm.subject_take, sm.robot_take) == (sc.subject_take, sc.robot_take) == (1, 2)
    assert sm.params == t1.played_params() and sm.decision == "reject"
    assert sm.status == t1.status() and sm.type_of_motion == type_of_motion("raise", "right")
    empty = trial_summary(t2)
    assert empty.weighted is None and not empty.score_current and empty.decision is None
    assert empty.params is None and empty.subject_take is None


def test_a_damaged_score_file_gives_a_summary_without_a_score(played, tmp_path):
    from zeno_session.session.summary import trial_summary

    s, trainer, subject = played
    t = scored_trial(s, trainer, subject, hand="left", weight_lb=0.0)
    t.score_take().score_file.write_text("{ not json")
    sm = trial_summary(t)
    assert sm.weighted is None and sm.robot_take == t.robot_take().number
