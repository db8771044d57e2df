"""Gesture library (SPEC §8): versioned saves with provenance, reuse in later sessions, and
the bundled gestures in assets/gestures are exactly what `build_bundled_gestures` learns
from assets/recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.skeletons import synthetic_recording

from zeno_session.dmp import DMP
from zeno_session.errors import InputError
from zeno_session.session import Session
from zeno_session.session.library import (
    BUNDLED,
    build_bundled_gestures,
    bundled_library_dir,
    find_gesture,
    list_gestures,
    validate_gesture_name,
)
from zeno_session.trajectory import read_angles_csv


def test_shipped_gestures_match_what_the_builder_learns(tmp_path, assets):
    if not (assets / "recordings").is_dir():
        pytest.skip("assets/recordings is absent")
    built = build_bundled_gestures(assets / "recordings", tmp_path)
    shipped = {g.name: g for g in list_gestures(bundled_library_dir(), all_versions=True)}
    assert sorted(shipped) == sorted(s.name for s in BUNDLED)
    assert all(g.version == 1 for g in shipped.values())
    for b in built:
        s = shipped[b.name]
        bj = json.loads((b.folder / "gesture.json").read_text())
        sj = json.loads((s.folder / "gesture.json").read_text())
        for doc in (bj, sj):
            doc.pop("app_version")
        assert bj == sj
        ba, sa = read_angles_csv(b.folder / "angles.csv"), read_angles_csv(s.folder / "angles.csv")
        assert ba.columns == sa.columns
        np.testing.assert_allclose(ba.values, sa.values, atol=1e-6)
        bm, sm = DMP.load(b.folder / "model.json"), DMP.load(s.folder / "model.json")
        np.testing.assert_allclose(bm.weights, sm.weights, rtol=1e-9, atol=1e-6)
        assert (b.folder / "skeleton.csv").read_bytes() == (s.folder / "skeleton.csv").read_bytes()
        # provenance names the recording and its hash
        rec = assets / "recordings" / sj["provenance"]["recording"]
        import hashlib

        assert hashlib.sha256(rec.read_bytes()).hexdigest() == sj["provenance"]["sha256"]


def test_a_good_name_is_kept():
    assert validate_gesture_name("fist_bump") == "fist_bump"


@pytest.mark.parametrize("bad", ["", "Wave", "../wave", "a/b", "wave.v2", "x" * 49, "-wave"])
def test_bad_names_are_refused(bad):
    with pytest.raises(InputError):
        validate_gesture_name(bad)


@pytest.fixture()
def trained(tmp_path):
    rec = synthetic_recording(tmp_path / "trainer.csv")
    s = Session.create(tmp_path / "sessions", "S01", operator="op")
    t = s.new_trial("raise", "right")
    t.capture_trainer(rec)
    t.fit()
    return s, t


def test_save_makes_new_versions_with_provenance(tmp_path, trained):
    s, t = trained
    lib = tmp_path / "lib"
    g1 = t.save_gesture("raise", library=lib, description="arm out")
    g2 = t.save_gesture("raise", library=lib)
    assert (g1.version, g2.version) == (1, 2)
    assert (g1.folder / "skeleton.csv").is_file() and (g1.folder / "model.json").is_file()
    assert g1.provenance["session_id"] == s.session_id and g1.provenance["trial"] == 1
    assert g1.provenance["sha256"] == t.used_take("trainer").manifest["sha256"]
    assert find_gesture("raise", library=lib).version == 2
    assert find_gesture("raise", version=1, library=lib).description == "arm out"
    with pytest.raises(InputError, match="no version 7"):
        find_gesture("raise", version=7, library=lib)
    with pytest.raises(InputError, match="not in the gesture library"):
        find_gesture("kick", library=lib)
    assert s.events()[-1]["action"] == "gesture_saved"
    assert not [p for p in (lib / "raise").iterdir() if p.name.startswith(".")]


def test_a_later_session_reuses_a_gesture_and_records_its_version(tmp_path, trained):
    _, t = trained
    lib = tmp_path / "lib"
    t.save_gesture("raise", library=lib)
    g = t.save_gesture("raise", library=lib)
    s2 = Session.create(tmp_path / "sessions", "S02")
    t2 = s2.new_trial("raise", "right")
    t2.capture_trainer(gesture_name="raise", library=lib)
    assert t2.data["library"]["name"] == "raise" and t2.data["library"]["version"] == g.version
    assert t2.used_take("trainer").manifest["kind"] == "library"
    assert t2.used_take("dmp").manifest["kind"] == "library"  # no refit needed
    np.testing.assert_allclose(t2.model().weights, t.model().weights)
    t2.rollout()
    # the same gesture played on the other arm: mirrored columns, learnt again for that arm
    t3 = s2.new_trial("raise", "left")
    t3.capture_trainer(gesture_name="raise", version=1, library=lib)
    assert t3.model().columns == ("left_alpha", "left_beta", "left_gamma", "left_theta")
    np.testing.assert_allclose(t3.model().weights, t.model().weights, atol=1e-9)
    assert t3.data["library"]["version"] == 1


def test_bundled_gesture_runs_a_trial(tmp_path):
    if not (bundled_library_dir() / "wave").is_dir():
        pytest.skip("no bundled gestures")
    s = Session.create(tmp_path, "S03")
    t = s.new_trial("wave", "right")
    t.capture_trainer(gesture_name="wave", library=bundled_library_dir())
    take = t.rollout()
    assert t.data["library"] == {"name": "wave", "version": 1,
                                 "folder": "wave/v001", "bundled": True}
    # no absolute path (it could hold a home folder's name) reaches the session folder
    for f in s.folder.rglob("*.json*"):
        assert str(bundled_library_dir()) not in f.read_text(encoding="utf-8"), f
    assert take.manifest["params"]["tau"] >= 1.0
