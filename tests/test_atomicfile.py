"""atomicfile.write_text: the file whole or not at all, the missing folders made on request
and removed again when the write fails."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from nomad_pymunk.atomicfile import write_text


def test_a_write_replaces_the_file_whole_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "w.toml"
    write_text(target, "a = 1\n")
    write_text(target, "b = 2\n")
    assert target.read_text(encoding="utf-8") == "b = 2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.toml"]
    umask = os.umask(0o022)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_missing_folders_are_made_only_when_asked(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "x.txt"
    with pytest.raises(FileNotFoundError):
        write_text(target, "x")
    assert not (tmp_path / "a").exists()
    write_text(target, "x", make_folders=True)
    assert target.read_text(encoding="utf-8") == "x"


def test_a_failed_write_leaves_neither_file_nor_the_folders_it_made(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    target = tmp_path / "a" / "b" / "c" / "x.txt"
    with pytest.raises(UnicodeEncodeError):  # a lone surrogate has no UTF-8
        write_text(target, "ok \ud800", make_folders=True)
    assert list((tmp_path / "a").iterdir()) == []  # b and c removed again, a kept
    old = tmp_path / "old.txt"
    old.write_text("kept", encoding="utf-8")
    with pytest.raises(UnicodeEncodeError):
        write_text(old, "\ud800")
    assert old.read_text(encoding="utf-8") == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "old.txt"]
