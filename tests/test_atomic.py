"""Atomic writes: whole files only, with the mode a plain open() gives."""

from __future__ import annotations

import os
import stat

import pytest

from sma_opt.atomic import write_json_atomic, write_text_atomic


def test_atomic_write_replaces_whole_file_with_the_usual_mode(tmp_path):
    target = tmp_path / "out" / "a.txt"
    write_text_atomic("first", target)
    write_text_atomic("second", target)
    assert target.read_text() == "second"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask  # not mkstemp's private 0600
    assert [p.name for p in target.parent.iterdir()] == ["a.txt"]  # no temporary left behind


def test_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "b.json"
    write_json_atomic({"a": 1}, target)
    with pytest.raises(TypeError):
        write_json_atomic({"a": object()}, target)
    assert target.read_text() == '{\n  "a": 1\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["b.json"]
