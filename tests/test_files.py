"""Atomic writes (uavjax.files): whole or not at all, no temporary files left behind."""

import pytest

from uavjax.files import replacing_dir, write_atomic


def _siblings(folder):
    return sorted(p.name for p in folder.iterdir())


def test_write_atomic_replaces_and_leaves_nothing_else(tmp_path):
    path = tmp_path / "a.json"
    write_atomic(path, "one")
    write_atomic(path, b"two", fsync=True)
    assert path.read_text() == "two"
    assert _siblings(tmp_path) == ["a.json"]


def test_write_atomic_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomic(path, 3)  # not bytes or str: fails while writing
    assert path.read_text() == "old"
    assert _siblings(tmp_path) == ["a.txt"]


def test_replacing_dir_swaps_in_the_new_folder(tmp_path):
    out = tmp_path / "sub" / "run"
    with replacing_dir(out) as tmp:
        (tmp / "x").write_text("1")
    with replacing_dir(out) as tmp:
        (tmp / "y").write_text("2")
    assert _siblings(out) == ["y"]
    assert _siblings(out.parent) == ["run"]


def test_replacing_dir_keeps_the_old_folder_on_an_error(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old").write_text("kept")
    with pytest.raises(RuntimeError), replacing_dir(out) as tmp:
        (tmp / "half").write_text("written")
        raise RuntimeError("crash in the middle")
    assert _siblings(out) == ["old"]
    assert _siblings(tmp_path) == ["run"]


def test_replacing_dir_without_replace_keeps_an_existing_folder(tmp_path):
    out = tmp_path / "enc"
    out.mkdir()
    (out / "first").write_text("1")
    with replacing_dir(out, replace=False) as tmp:
        (tmp / "second").write_text("2")
    assert _siblings(out) == ["first"]
    assert _siblings(tmp_path) == ["enc"]
