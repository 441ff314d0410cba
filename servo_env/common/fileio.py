"""Atomic file writes: a reader sees the old file or the new one, never half of either.

:func:`atomic_write` yields a temporary path in the target's own directory (so the
final :func:`os.replace` is a rename within one file system, atomic on POSIX and
Windows); the caller writes the whole file there, and on a clean exit it is flushed
to disk and renamed over the target.  On any exception -- a full disk, a size limit,
``KeyboardInterrupt`` -- the temporary file is removed and the old target is left
untouched.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    ``suffix`` (default: ``path``'s own) is the temporary file's suffix, for writers
    that append one (``numpy.savez`` adds ``.npz``, SB3's ``save`` adds ``.zip``
    unless the name has one).  The parent directory is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix, dir=path.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        # mkstemp makes the file 0600; the result gets the mode a plain open() would give
        # (the old file's, or 0666 less the umask), so shared and packaged files stay readable.
        os.chmod(tmp, _target_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _target_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding=encoding)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    with atomic_write(path) as tmp:
        tmp.write_bytes(data)


def unwritable_reason(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be written (``None`` if it can), checked before any work.

    The nearest existing ancestor must be a writable directory (missing ones are
    created at write time), and ``path`` itself must not be a directory.
    """
    path = Path(path)
    if path.is_dir():
        return f"{path} is a directory"
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{parent} is not writable"
    return None


def refuse_unwritable(ap: argparse.ArgumentParser, *paths: str | os.PathLike[str] | None) -> None:
    """``ap.error`` (an argparse usage error, exit 2) for the first unwritable of ``paths``.

    ``None`` paths are skipped.  CLIs call it before any work.
    """
    for p in paths:
        if p is not None and (why := unwritable_reason(p)):
            ap.error(f"cannot write {p}: {why}")
