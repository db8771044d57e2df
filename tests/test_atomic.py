"""Atomic writes leave either the old file or the new one, never a half-written one."""

from __future__ import annotations

import pytest

from zeno_session.atomic import append_line, atomic_open, atomic_write_json, atomic_write_text


def test_failed_write_keeps_old_content_and_leaves_no_temp(tmp_path):
    p = tmp_path / "x.txt"
    atomic_write_text(p, "old")
    with pytest.raises(RuntimeError), atomic_open(p) as fh:
        fh.write("new half")
        raise RuntimeError("crash mid-write")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["x.txt"]


def test_json_nan_becomes_null_and_append_line(tmp_path):
    atomic_write_json(tmp_path / "a.json", {"v": float("nan"), "w": [1.0, float("inf")]})
    assert '"v": null' in (tmp_path / "a.json").read_text()
    append_line(tmp_path / "e.jsonl", '{"a": 1}')
    append_line(tmp_path / "e.jsonl", '{"a": 2}')
    assert (tmp_path / "e.jsonl").read_text() == '{"a": 1}\n{"a": 2}\n'
    with pytest.raises(ValueError):
        append_line(tmp_path / "e.jsonl", "two\nlines")
