"""session/store.py at its edges (issue 18, mutation testing): trial.json typed
(`TrialSetup` read and written back key for key, which take is in use, the crash
reconciliation), the manifest's key order, `read_session_info`'s refusals word for word,
the serial port's recorded name and how it is found again, the decision files' numbering,
`names_only`'s paths, and reading a folder whatever the locale. Every expected value is
worked out by hand from SPEC §8, docs/session.md or the docstring's rule, not taken from
the code's output."""

from __future__ import annotations

import json
import locale
import os
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from zeno_session.errors import InputError
from zeno_session.rollout_params import RolloutParams
from zeno_session.session import store
from zeno_session.session.store import TrialSetup, emit_manifest


# -- emit_manifest -----------------------------------------------------------------------
def test_a_manifest_without_an_order_writes_what_the_rule_accepts_then_unknown_keys():
    """No order (a record made here): the values `written(key, value)` accepts, in the
    values' order, then the keys this version does not know."""
    optional = {"opt", "optset"}
    values = {"step": "dmp", "take": 1, "opt": None, "note": None, "optset": 5}
    out = emit_manifest(values, None, {"future": [1]},
                        lambda k, v: v is not None or k not in optional)
    # "opt" is optional and None: left out; "note" is not optional: its null is written;
    # "optset" is optional but set: written
    assert list(out.items()) == [("step", "dmp"), ("take", 1), ("note", None),
                                 ("optset", 5), ("future", [1])]


def test_a_manifest_read_from_disk_keeps_its_key_order_and_its_nulls():
    """With the order read: those keys in that order (a null kept, an unknown key where it
    was, a key gone from both left out), then a value set since, then unknown keys not in
    the order. A key set to None since reading is not added."""
    order = ("take", "future", "note", "step", "gone")
    values = {"step": "dmp", "take": 1, "note": None, "late": 3, "late_none": None}
    extra = {"future": [1], "unknown_last": "x"}
    out = emit_manifest(values, order, extra, lambda k, v: True)
    assert list(out.items()) == [("take", 1), ("future", [1]), ("note", None),
                                 ("step", "dmp"), ("late", 3), ("unknown_last", "x")]


# -- TrialSetup --------------------------------------------------------------------------
#: a trial.json as an older or newer version might have left it: keys out of the class's
#: order, a null, keys this version does not know (one between known ones, one last)
_READ = {"trial": 2, "future_key": {"x": 1}, "gesture": "wave", "library": None,
         "hand": "left", "used": {"trainer": 1, "dmp": None},
         "known_takes": {"trainer": [1]}, "weight_lb": 2.5, "later": "y"}

#: trial.json's keys as docs/session.md lists them, in the order a new trial writes them
_ALL_KEYS = ["format_version", "trial", "gesture", "hand", "weight_lb", "body_weight_lb",
             "created", "planned_params", "params_origin", "library", "used", "known_takes",
             "note"]


def test_a_trial_json_reads_into_its_fields_and_back_key_for_key():
    s = TrialSetup.from_record(_READ)
    assert (s.trial, s.gesture, s.hand, s.weight_lb) == (2, "wave", "left", 2.5)
    assert s.used == {"trainer": 1, "dmp": None} and s.known_takes == {"trainer": [1]}
    assert s.note is None and s.body_weight_lb is None  # absent: the defaults
    assert s.extra == {"future_key": {"x": 1}, "later": "y"}
    assert list(s.to_manifest().items()) == list(_READ.items())
    # a field set since is written after the keys read; the rest stays where it was
    out = replace(s, note="retake").to_manifest()
    assert list(out.items()) == [*_READ.items(), ("note", "retake")]


def test_a_new_trial_json_holds_every_field_nulls_included_then_unknown_keys():
    s = TrialSetup(1, 3, "wave", extra={"future": True})
    out = s.to_manifest()
    assert list(out) == [*_ALL_KEYS, "future"]
    assert (out["format_version"], out["trial"], out["gesture"], out["future"]) == (
        1, 3, "wave", True)
    assert all(out[k] is None for k in _ALL_KEYS[3:])


def test_has_tells_the_keys_of_the_file_it_was_read_from():
    s = TrialSetup.from_record({"gesture": "wave", "library": None})
    assert s.has("gesture") and s.has("library")  # a null is held
    assert not s.has("used") and not s.has("note")
    # taking a take in use writes "used", but the file read did not hold it
    assert not s.using("dmp", 1).has("used")
    made = TrialSetup(gesture="wave")  # not read: it holds what it would write
    assert made.has("note") and made.has("used") and not made.has("future")


@pytest.mark.parametrize(("record", "ok"), [
    ({}, True),  # nothing given: nothing of the wrong kind
    ({"used": {"dmp": 1}, "gesture": "wave", "hand": "right"}, True),
    ({"used": {}}, True),
    ({"used": [1]}, False),  # not a mapping
    ({"used": None}, False),
    ({"used": {}, "gesture": 5}, False),
    ({"gesture": None}, False),  # present and not text
    ({"hand": ["right"]}, False),
    ({"gesture": "wave", "hand": 0}, False),
])
def test_well_formed_refuses_a_field_of_the_wrong_kind(record, ok):
    assert TrialSetup.from_record(record).well_formed() is ok


def test_used_take_is_a_number_or_none():
    s = TrialSetup(used={"trainer": 2, "dmp": True, "robot": "3", "subject": None,
                         "score": 2.0})
    assert s.used_take("trainer") == 2
    # a bool, text, null or a float is not a take number; a step never used has none
    for step in ("dmp", "robot", "subject", "score", "replay"):
        assert s.used_take(step) is None
    assert TrialSetup().used_take("trainer") is None  # no "used" at all


def test_using_a_take_marks_it_used_and_known_without_touching_the_rest():
    s = TrialSetup(gesture="wave", used={"trainer": 1, "dmp": 1},
                   known_takes={"trainer": [1], "dmp": [1]})
    t = s.using("dmp", 2)
    assert t.used == {"trainer": 1, "dmp": 2}
    assert t.known_takes == {"trainer": [1], "dmp": [1, 2]}
    assert t.gesture == "wave"
    assert s.used == {"trainer": 1, "dmp": 1} and s.known_takes == {"trainer": [1], "dmp": [1]}
    back = t.using("dmp", 1)  # pointing back to an older take: known once
    assert back.used == {"trainer": 1, "dmp": 1}
    assert back.known_takes == {"trainer": [1], "dmp": [1, 2]}
    robot = s.using("robot", 1)  # a step with no take yet
    assert robot.used == {"trainer": 1, "dmp": 1, "robot": 1}
    assert robot.known_takes == {"trainer": [1], "dmp": [1], "robot": [1]}
    first = TrialSetup().using("trainer", 1)  # from a trial.json without either key
    assert (first.used, first.known_takes) == ({"trainer": 1}, {"trainer": [1]})


def test_reconciled_after_a_crash_uses_each_take_completed_but_not_yet_known():
    s = TrialSetup(gesture="wave", used={"trainer": 1, "dmp": 1, "robot": None},
                   known_takes={"trainer": [1], "dmp": [1, 2], "robot": []})
    # nothing new on disk: nothing to write (the operator's choice of dmp take 1 stays)
    assert s.reconciled({"trainer": [1], "dmp": [1, 2], "robot": []}) is None
    assert s.reconciled({}) is None
    r = s.reconciled({"trainer": [1], "dmp": [1, 2, 3], "robot": [1, 2], "subject": [1]})
    assert r is not None and r.gesture == "wave"
    # the newest take not yet known becomes the one in use; known ones are not re-added
    assert r.used == {"trainer": 1, "dmp": 3, "robot": 2, "subject": 1}
    assert r.known_takes == {"trainer": [1], "dmp": [1, 2, 3], "robot": [1, 2],
                             "subject": [1]}
    assert s.used == {"trainer": 1, "dmp": 1, "robot": None}  # the original is unchanged
    assert s.known_takes == {"trainer": [1], "dmp": [1, 2], "robot": []}
    bare = TrialSetup(gesture="wave").reconciled({"trainer": [1]})
    assert bare is not None
    assert (bare.used, bare.known_takes, bare.gesture) == ({"trainer": 1}, {"trainer": [1]},
                                                           "wave")


def test_rollout_params_are_the_planned_ones_or_the_ideal():
    s = TrialSetup(planned_params={"tau": 1.5, "amplitude": 0.8})
    assert s.rollout_params() == RolloutParams(tau=1.5, amplitude=0.8)
    assert TrialSetup().rollout_params() == RolloutParams()  # tau 1, amplitude 1


# -- read_session_info -------------------------------------------------------------------
def _refusal(folder: Path) -> str:
    with pytest.raises(InputError) as err:
        store.read_session_info(folder)
    return str(err.value)


def test_read_session_info_refuses_what_is_not_a_session_folder_word_for_word(tmp_path):
    missing = tmp_path / "S01"
    assert _refusal(missing) == f"{missing}: no such session folder"
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    assert _refusal(a_file) == f"{a_file}: is a file, not a session folder"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _refusal(empty) == f"{empty}: not a session folder (no session.json)"
    (empty / "session.json").write_text("[1]")
    assert _refusal(empty) == f"{empty / 'session.json'}: expected a JSON object"
    (empty / "session.json").write_text('{"format_version": 2}')
    assert _refusal(empty) == (f"{empty / 'session.json'}: session format 2 is newer than "
                               "this app reads (1); update zeno-session")


def test_read_session_info_returns_session_json(tmp_path):
    info = {"format_version": 1, "subject": "S01", "robot": {"kind": "sim"}}
    (tmp_path / "session.json").write_text(json.dumps(info))
    assert store.read_session_info(tmp_path) == info


# -- names of files in a session folder --------------------------------------------------
def test_a_data_files_sidecar_is_its_name_with_meta_json():
    """trajectory writes `<name>.meta.json` beside a CSV, its `.csv` dropped, and after the
    whole name otherwise (docs/trajectory: angles.csv -> angles.meta.json)."""
    assert store.meta_file("command.csv") == "command.meta.json"
    assert store.meta_file("angles.csv") == "angles.meta.json"
    assert store.meta_file("notes.txt") == "notes.txt.meta.json"


def test_take_and_trial_folders_are_numbered_as_spec_8_shows(tmp_path):
    assert store.trial_dir(tmp_path, 7) == tmp_path / "trial_007"
    assert store.trial_dir(tmp_path, 1234) == tmp_path / "trial_1234"
    trial = store.trial_dir(tmp_path, 1)
    assert store.take_dir(trial, "dmp", 3) == tmp_path / "trial_001" / "dmp" / "take_03"
    assert store.take_dir(trial, "robot", 100) == trial / "robot" / "take_100"


def test_a_proposals_preview_is_beside_it():
    p = Path("/s/trial_001/decisions/proposal_03.json")
    assert store.preview_file(p) == Path("/s/trial_001/decisions/proposal_03_preview.csv")


# -- decision files ----------------------------------------------------------------------
def test_decision_files_are_numbered_from_01_each_kind_on_its_own(tmp_path):
    trial = tmp_path / "trial_001"
    trial.mkdir()
    path, k = store.next_decision_file(trial, "proposal")
    assert (path, k) == (trial / "decisions" / "proposal_01.json", 1)
    assert (trial / "decisions").is_dir()
    assert store.next_decision_file(trial, "proposal") == (path, 1)  # nothing written yet
    path.write_text("{}")
    store.preview_file(path).write_text("t\n")  # a preview is not a proposal
    assert store.next_decision_file(trial, "proposal") == (
        trial / "decisions" / "proposal_02.json", 2)
    assert store.next_decision_file(trial, "decision") == (
        trial / "decisions" / "decision_01.json", 1)


def test_a_new_decision_file_comes_after_every_one_there(tmp_path):
    """One past the highest: a gap (a file removed) is never filled, so the new record is
    still read last (`decision_files`: oldest first), and 100 follows 99."""
    d = tmp_path / "decisions"
    d.mkdir()
    (d / "decision_03.json").write_text('{"n": 3}')
    assert store.next_decision_file(tmp_path, "decision") == (d / "decision_04.json", 4)
    (d / "decision_99.json").write_text('{"n": 99}')
    path, k = store.next_decision_file(tmp_path, "decision")
    assert (path.name, k) == ("decision_100.json", 100)
    path.write_text('{"n": 100}')
    (d / "decision_11.json").write_text('{"n": 11}')
    assert [r["n"] for r in store.decision_files(tmp_path, "decision")] == [3, 11, 99, 100]


def test_decision_files_reads_one_kind_oldest_first_and_passes_over_a_damaged_one(tmp_path):
    assert store.decision_files(tmp_path, "proposal") == []  # no decisions folder
    d = tmp_path / "decisions"
    d.mkdir()
    for name, text in (("proposal_10.json", '{"n": 10}'), ("proposal_02.json", '{"n": 2}'),
                       ("proposal_01.json", '{"n": 1}'), ("proposal_03.json", "{damaged"),
                       ("proposal_01_preview.csv", "t\n"), ("decision_01.json", '{"d": 1}'),
                       ("proposal_x.json", '{"n": "x"}')):
        (d / name).write_text(text)
    damaged: list[InputError] = []
    assert store.decision_files(tmp_path, "proposal", damaged) == [
        {"n": 1}, {"n": 2}, {"n": 10}]
    assert [os.path.basename(e.source) for e in damaged] == ["proposal_03.json"]
    assert store.decision_files(tmp_path, "proposal") == [{"n": 1}, {"n": 2}, {"n": 10}]
    assert store.decision_files(tmp_path, "decision") == [{"d": 1}]


# -- the serial port ---------------------------------------------------------------------
@pytest.mark.parametrize(("port", "name"), [
    (None, None),
    ("/dev/ttyUSB0", "ttyUSB0"),           # docs/session.md: /dev/ttyUSB0 -> ttyUSB0
    (Path("/dev/ttyACM1"), "ttyACM1"),
    ("/dev/pts/3", "pts/3"),               # relative to /dev, not only the last part
    ("COM3", "COM3"),                      # a Windows port stays
    ("/home/jane/ptys/robot", "robot"),    # a pty under a home folder: its file name only
    ("C:\\Users\\Jane\\robot", "robot"),
    ("/dev/", "dev"),                      # the folder /dev itself: never an empty name
    ("", ""),
])
def test_a_port_is_recorded_by_its_device_name(port, name):
    assert store.port_name(port) == name


@pytest.fixture
def devices(monkeypatch):
    """Pretend these paths under /dev exist (and no other there); elsewhere the real test."""
    present: set[str] = set()
    real = os.path.exists

    def exists(p):
        p = os.fspath(p)  # None raises TypeError, as os.path.exists(None) does
        if p == "/dev" or p.startswith("/dev/"):
            return p in present
        return real(p)

    monkeypatch.setattr(os.path, "exists", exists)
    return present


def test_a_recorded_port_name_is_found_under_dev_then_by_id_then_by_path(devices, tmp_path,
                                                                         monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert store.port_path(None) is None
    assert store.port_path("ttyUSB0") == "ttyUSB0"  # nowhere: the name as it is
    devices.update({"/dev/serial/by-path/pci-0:1.0-port0"})
    assert store.port_path("pci-0:1.0-port0") == "/dev/serial/by-path/pci-0:1.0-port0"
    devices.update({"/dev/serial/by-id/usb-FTDI-if00", "/dev/serial/by-path/usb-FTDI-if00"})
    assert store.port_path("usb-FTDI-if00") == "/dev/serial/by-id/usb-FTDI-if00"
    devices.update({"/dev/ttyUSB0", "/dev/serial/by-id/ttyUSB0"})
    assert store.port_path("ttyUSB0") == "/dev/ttyUSB0"
    devices.add("/dev/pts/3")
    assert store.port_path("pts/3") == "/dev/pts/3"
    # an older folder's path is itself, found or not
    assert store.port_path("/dev/ttyS9") == "/dev/ttyS9"
    # a name that exists as it is (here, in the working folder) is itself
    (tmp_path / "ttyUSB0").write_text("")
    assert store.port_path("ttyUSB0") == "ttyUSB0"


# -- names_only --------------------------------------------------------------------------
def test_names_only_reduces_every_absolute_path_to_its_last_part():
    assert store.names_only("cannot read /home/jane/rec.csv: bad") == "cannot read rec.csv: bad"
    assert store.names_only("C:\\Users\\Jane\\rec.csv (one frame)") == "rec.csv (one frame)"
    assert store.names_only("port /dev/ttyUSB0 lost; /dev/pts/3 too") == (
        "port ttyUSB0 lost; pts/3 too")
    assert store.names_only("data/rec.csv") == "data/rec.csv"  # relative: no home folder
    assert store.names_only(3) == 3 and store.names_only(None) is None


def test_names_only_removes_a_given_path_whole_even_with_spaces(tmp_path, monkeypatch):
    """A path with a space is not found by the pattern (it stops at the space), so the paths
    given are replaced first, as given and resolved, the longest first."""
    base = tmp_path.resolve() / "Jane Roe"
    (base / "data").mkdir(parents=True)
    monkeypatch.chdir(base)
    # given relative: its resolved form is what an error names
    text = f"error: {base}/data/rec.csv: one frame"
    assert store.names_only(text, ("data/rec.csv",)) == "error: rec.csv: one frame"
    assert store.names_only("error: data/rec.csv: one frame", ("data/rec.csv",)) == (
        "error: rec.csv: one frame")
    given = base / "rec 1.csv"
    assert store.names_only(f"cannot open {given}", (given,)) == "cannot open rec 1.csv"
    # inside dicts and lists (a tuple becomes a list, as JSON has no tuple)
    nested = {"error": text, "all": [text, 3, None], "deep": {"x": (text,)}}
    assert store.names_only(nested, ("data/rec.csv",)) == {
        "error": "error: rec.csv: one frame", "all": ["error: rec.csv: one frame", 3, None],
        "deep": {"x": ["error: rec.csv: one frame"]}}
    for out in (store.names_only(text, ("data/rec.csv",)), json.dumps(
            store.names_only(nested, ("data/rec.csv",)))):
        assert "Jane" not in out


# -- reading whatever the locale ---------------------------------------------------------
@pytest.fixture
def c_locale():
    """The C locale (ASCII) for text files opened without an encoding, for this test only:
    a session folder written under UTF-8 must read the same on a computer set up so."""
    if sys.flags.utf8_mode:
        pytest.skip("Python's UTF-8 mode is on: the locale does not decide the encoding")
    old = locale.setlocale(locale.LC_CTYPE)
    try:
        locale.setlocale(locale.LC_CTYPE, "C")
        if locale.getencoding().lower().replace("-", "") in ("utf8",):
            pytest.skip("the C locale is UTF-8 here")
        yield
    finally:
        locale.setlocale(locale.LC_CTYPE, old)


def test_json_and_events_read_as_utf_8_under_an_ascii_locale(tmp_path, c_locale):
    (tmp_path / "x.json").write_bytes('{"operator": "Zoë"}'.encode())
    assert store.read_json(tmp_path / "x.json") == {"operator": "Zoë"}
    (tmp_path / store.EVENTS_FILE).write_bytes('{"action": "note", "text": "✓ Zoë"}\n'.encode())
    assert store.read_events(tmp_path) == [{"action": "note", "text": "✓ Zoë"}]
