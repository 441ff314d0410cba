"""Atomic writes: an interrupted write leaves the old file whole and no temporary behind."""

import pytest

from servo_env.common.fileio import atomic_write, atomic_write_text


def test_atomic_write_replaces_on_success(tmp_path):
    p = tmp_path / "sub" / "a.json"
    atomic_write_text(p, "old")
    atomic_write_text(p, "new")
    assert p.read_text() == "new"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.json"]


def test_failed_write_keeps_old_file(tmp_path):
    p = tmp_path / "a.json"
    p.write_text("old and valid")

    def write_half():
        with atomic_write(p) as tmp:
            tmp.write_text("half")
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_half()
    assert p.read_text() == "old and valid"
    assert [x.name for x in tmp_path.iterdir()] == ["a.json"]


def test_interrupt_keeps_old_file(tmp_path):
    p = tmp_path / "m.zip"
    p.write_bytes(b"PK-old")

    def write_partial():
        with atomic_write(p) as tmp:
            tmp.write_bytes(b"PK-partial")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_partial()
    assert p.read_bytes() == b"PK-old"
    assert [x.name for x in tmp_path.iterdir()] == ["m.zip"]


def test_suffix_for_writers_that_append_one(tmp_path):
    import numpy as np

    p = tmp_path / "x.npz"
    with atomic_write(p) as tmp:
        assert tmp.suffix == ".npz"
        np.savez(tmp, a=np.arange(3))
    with np.load(p) as z:
        assert z["a"].tolist() == [0, 1, 2]


def test_mode_is_a_plain_files_not_mkstemps(tmp_path):
    import os

    p = tmp_path / "new.json"
    atomic_write_text(p, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask
    p.chmod(0o640)
    atomic_write_text(p, "y")
    assert p.stat().st_mode & 0o777 == 0o640
