"""The session folder layer (session/store.py) function by function, on hand-made folders:
numbering that never reuses a number, what counts as a complete take, the event log's
reading of damaged lines, stale temporary files, and the read errors' wording."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
import os
import re

import pytest

from zeno_session.errors import InputError
from zeno_session.session import store


def test_now_iso_is_utc_with_milliseconds():
    s = store.now_iso()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", s)
    t = dt.datetime.strptime(s, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=dt.UTC)
    assert abs((dt.datetime.now(dt.UTC) - t).total_seconds()) < 5


def test_read_json_errors_name_the_file(tmp_path):
    p = tmp_path / "x.json"
    with pytest.raises(InputError, match=r"x\.json: no such file"):
        store.read_json(p)
    p.write_bytes(b'{"a": "\xff"}')
    with pytest.raises(InputError, match=r"x\.json: not text \(not UTF-8\), not JSON"):
        store.read_json(p)
    p.write_text("[1, 2]")
    with pytest.raises(InputError, match=r"x\.json: expected a JSON object"):
        store.read_json(p)
    p.write_text('{"a": "é"}', encoding="utf-8")
    assert store.read_json(p) == {"a": "é"}
    with pytest.raises(InputError, match="cannot read"):
        store.read_json(tmp_path)  # a folder


@pytest.mark.parametrize("version", [store.FORMAT_VERSION + 1, True, "1", 1.0, None])
def test_check_format_refuses_newer_or_odd_versions(tmp_path, version):
    with pytest.raises(InputError, match=rf"session format {re.escape(repr(version))} is "
                                         rf"newer than this app reads \({store.FORMAT_VERSION}\)"):
        store.check_format(tmp_path / "session.json", {"format_version": version})


def test_check_format_accepts_this_and_older_versions(tmp_path):
    for info in ({}, {"format_version": store.FORMAT_VERSION}, {"format_version": 0}):
        store.check_format(tmp_path / "session.json", info)


def _take(trial, step, name, manifest=None):
    d = trial / step / name
    d.mkdir(parents=True)
    if manifest is not None:
        (d / store.TAKE_FILE).write_text(json.dumps(manifest) if isinstance(manifest, dict)
                                         else manifest)
    return d


def test_list_takes_counts_complete_takes_in_number_order(tmp_path):
    trial = tmp_path / "trial_001"
    _take(trial, "dmp", "take_10", {"n": 10})
    _take(trial, "dmp", "take_02", {"n": 2})
    _take(trial, "dmp", "take_01", {"n": 1})
    _take(trial, "dmp", "take_03")                # no manifest: interrupted
    _take(trial, "dmp", "take_4", {"n": 4})       # one digit: not ours
    _take(trial, "dmp", "take_05", "{damaged")    # not JSON
    (trial / "dmp" / "take_06").write_text("{}")  # a file, not a folder
    damaged: list[InputError] = []
    takes = store.list_takes(trial, "dmp", damaged)
    assert [(t.step, t.number, t.manifest) for t in takes] == [
        ("dmp", 1, {"n": 1}), ("dmp", 2, {"n": 2}), ("dmp", 10, {"n": 10})]
    assert takes[0].folder == trial / "dmp" / "take_01"
    assert takes[0].file("model.json") == trial / "dmp" / "take_01" / "model.json"
    assert len(damaged) == 1 and "take_05" in str(damaged[0])
    assert store.list_takes(trial, "dmp") == takes  # without the list: skipped quietly
    assert store.list_takes(trial, "robot") == []   # no such step folder
    assert store.incomplete_takes(trial, "dmp") == [trial / "dmp" / "take_03"]
    assert store.incomplete_takes(trial, "robot") == []


def test_new_take_dir_never_reuses_a_number(tmp_path):
    trial = tmp_path / "trial_001"
    assert store.new_take_dir(trial, "trainer") == (1, trial / "trainer" / "take_01")
    _take(trial, "trainer", "take_02")  # incomplete: its number is still used
    assert store.new_take_dir(trial, "trainer") == (3, trial / "trainer" / "take_03")
    assert (trial / "trainer" / "take_03").is_dir()
    _take(trial, "trainer", "take_99")
    assert store.new_take_dir(trial, "trainer")[0] == 100
    with pytest.raises(ValueError, match="unknown step 'replay'"):
        store.new_take_dir(trial, "replay")


def test_complete_take_writes_the_manifest_last_and_returns_it(tmp_path):
    folder = tmp_path / "take_01"
    folder.mkdir()
    m = store.complete_take(folder, {"kind": "recording"})
    assert m["format_version"] == store.FORMAT_VERSION and m["kind"] == "recording"
    assert re.fullmatch(r".*T.*\.\d{3}Z", m["completed"])
    assert json.loads((folder / store.TAKE_FILE).read_text()) == m
    kept = store.complete_take(folder, {"completed": "then", "format_version": 0})
    assert kept["completed"] == "then" and kept["format_version"] == 0


def test_trial_dirs_and_new_trial_dir(tmp_path):
    for name, with_json in (("trial_002", True), ("trial_001", True), ("trial_003", False),
                            ("trial_01", True)):
        (tmp_path / name).mkdir()
        if with_json:
            (tmp_path / name / store.TRIAL_FILE).write_text("{}")
    (tmp_path / "trial_004").write_text("a file")
    assert store.trial_dirs(tmp_path) == [(1, tmp_path / "trial_001"),
                                          (2, tmp_path / "trial_002")]
    assert store.trial_dirs(tmp_path, all_numbered=True) == [
        (1, tmp_path / "trial_001"), (2, tmp_path / "trial_002"), (3, tmp_path / "trial_003")]
    # the next number is past every name, even the broken folder and the file
    assert store.new_trial_dir(tmp_path) == (5, tmp_path / "trial_005")
    assert (tmp_path / "trial_005").is_dir()


def test_reserve_skips_a_folder_made_meanwhile(tmp_path, monkeypatch):
    """mkdir decides a race: a folder appearing between the scan and the mkdir is skipped."""
    real_mkdir = type(tmp_path).mkdir
    made = []

    def racing_mkdir(self, *a, **kw):
        if self.name == "trial_001" and not made:
            made.append(self)
            real_mkdir(self)  # another process got there first
        return real_mkdir(self, *a, **kw)

    monkeypatch.setattr(type(tmp_path), "mkdir", racing_mkdir)
    assert store.new_trial_dir(tmp_path) == (2, tmp_path / "trial_002")


def test_file_sha256_over_several_blocks(tmp_path):
    data = os.urandom((5 << 20) // 2)  # 2.5 MiB: three 1 MiB reads
    p = tmp_path / "rec.bin"
    p.write_bytes(data)
    assert store.file_sha256(p) == hashlib.sha256(data).hexdigest()


def test_events_round_trip_utf8_and_nan(tmp_path):
    ev = store.append_event(tmp_path, "note", text="Zoë – ✓", value=math.nan)
    assert ev["action"] == "note" and ev["time"].endswith("Z")
    raw = (tmp_path / store.EVENTS_FILE).read_bytes()
    assert "Zoë – ✓".encode() in raw and b'"value": null' in raw  # UTF-8, not \\u escapes
    assert store.read_events(tmp_path) == [{**ev, "value": None}]


def test_read_events_describes_what_it_leaves_out(tmp_path):
    assert store.read_events(tmp_path) == []  # no log yet
    lines = [b'{"action": "a"}', b"[1, 2]", b"", b'{"action": "b\xff"}', b'{"action": "tor']
    (tmp_path / store.EVENTS_FILE).write_bytes(b"\n".join(lines))
    problems: list[str] = []
    events = store.read_events(tmp_path, problems)
    # an undecodable byte is replaced, not a crash; blank lines are not problems
    assert events == [{"action": "a"}, {"action": "b\ufffd"}]
    assert problems == ["line 2: not a JSON object (a damaged line); left out",
                        "line 5: an unfinished last line (cut off while it was written); "
                        "left out"]
    assert store.read_events(tmp_path) == events  # without a list: skipped quietly


def test_an_unreadable_event_log_is_a_problem_not_a_crash(tmp_path):
    (tmp_path / store.EVENTS_FILE).mkdir()
    problems: list[str] = []
    assert store.read_events(tmp_path, problems) == []
    assert problems == ["cannot read (is a folder); no events shown"]


def test_remove_stale_temp_files_only_removes_ours(tmp_path):
    (tmp_path / "trial_001" / "dmp").mkdir(parents=True)
    stale = [tmp_path / ".session.json.ab12.tmp", tmp_path / "trial_001" / "dmp" / ".m.tmp"]
    keep = [tmp_path / "notes.tmp", tmp_path / ".hidden", tmp_path / "scores.csv"]
    for f in stale + keep:
        f.write_text("x")
    assert sorted(store.remove_stale_temp_files(tmp_path)) == sorted(stale)
    assert all(f.exists() for f in keep) and not any(f.exists() for f in stale)
    assert store.remove_stale_temp_files(tmp_path) == []


def test_is_session_dir(tmp_path):
    assert not store.is_session_dir(tmp_path)
    (tmp_path / store.SESSION_FILE).mkdir()
    assert not store.is_session_dir(tmp_path)  # a folder of that name is not the file
    (tmp_path / store.SESSION_FILE).rmdir()
    (tmp_path / store.SESSION_FILE).write_text("{}")
    assert store.is_session_dir(tmp_path)


def test_now_iso_is_utc_whatever_the_local_zone(monkeypatch):
    import time

    monkeypatch.setenv("TZ", "Asia/Tokyo")  # UTC+9, no daylight saving
    time.tzset()
    try:
        t = dt.datetime.strptime(store.now_iso(), "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=dt.UTC)
        assert abs((dt.datetime.now(dt.UTC) - t).total_seconds()) < 5
    finally:
        monkeypatch.undo()
        time.tzset()


def test_read_json_says_why_it_cannot_read(tmp_path):
    with pytest.raises(InputError) as err:
        store.read_json(tmp_path)  # a folder
    assert str(err.value) == f"{tmp_path}: cannot read: Is a directory"


@pytest.mark.parametrize(("exc", "reason"), [
    (PermissionError(13, "Permission denied"), "Permission denied"),
    (OSError("the disk went away"), "the disk went away"),
])
def test_an_event_log_that_cannot_be_read_says_why(tmp_path, monkeypatch, exc, reason):
    (tmp_path / store.EVENTS_FILE).write_text('{"action": "a"}\n')

    def refuse(self, *a, **kw):
        raise exc

    monkeypatch.setattr(type(tmp_path), "read_text", refuse)
    problems: list[str] = []
    assert store.read_events(tmp_path, problems) == []
    assert problems == [f"cannot read ({reason}); no events shown"]
