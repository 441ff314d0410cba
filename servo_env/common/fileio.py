"""Atomic file writes: a reader sees the old file or the new one, never half of either.

:func:`atomic_write` yields a temporary path in the target's own directory (so the
final :func:`os.replace` is a rename within one file system, atomic on POSIX and
Windows); the caller writes the whole file there, and on a clean exit it is flushed
to disk and renamed over the target.  On any exception -- a full disk, a size limit,
``KeyboardInterrupt`` -- the temporary file is removed and the old target is left
untouched.

A process killed outright (SIGKILL, power loss) cannot remove its temporary file.  Each
writer therefore holds an advisory lock (``flock``) on its temporary file while it
writes, and every later write of the same target removes the temporary files whose lock
nobody holds: the debris of writers that died.  (Where ``fcntl`` is missing, Windows,
the debris stays.)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None  # type: ignore[assignment]

LOCKS = fcntl is not None  # advisory locks exist here (not on Windows)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    ``suffix`` (default: ``path``'s own) is the temporary file's suffix, for writers
    that append one (``numpy.savez`` adds ``.npz``, SB3's ``save`` adds ``.zip``
    unless the name has one).  The parent directory is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sfx = path.suffix if suffix is None else suffix
    remove_dead_temporaries(path, sfx)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=sfx, dir=path.parent)
    tmp = Path(tmp_name)
    try:
        try_lock(fd)  # a fresh file: nobody else holds it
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
    finally:
        os.close(fd)  # releases the lock


def try_lock(fd: int) -> bool:
    """Take the exclusive advisory lock (``flock``) of the open file ``fd``, not waiting.

    True if taken, False if another process holds it.  The lock goes when ``fd`` is
    closed or its process dies, however it dies: a lock nobody holds marks the file of
    a writer that is gone.  Where there are no locks (:data:`LOCKS` false) it is True.
    """
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def remove_dead_temporaries(path: str | os.PathLike[str], suffix: str | None = None) -> int:
    """Remove the temporary files of :func:`atomic_write` to ``path`` whose writer died.

    A temporary file is ``.NAME.XXXXXXXX`` plus the suffix, beside ``path``; it is
    removed only if no process holds its lock.  Returns how many were removed.
    """
    if fcntl is None:
        return 0
    path = Path(path)
    sfx = path.suffix if suffix is None else suffix
    pattern = re.compile(re.escape(f".{path.name}.") + r"[A-Za-z0-9_]{8}" + re.escape(sfx) + "$")
    removed = 0
    try:
        siblings = list(os.scandir(path.parent))
    except OSError:
        return 0
    for entry in siblings:
        if not pattern.match(entry.name):
            continue
        try:
            fd = os.open(entry.path, os.O_RDONLY)
        except OSError:
            continue
        try:
            if try_lock(fd):  # else a live writer holds it
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
                    removed += 1
        finally:
            os.close(fd)
    return removed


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


def probe_writable(directory: str | os.PathLike[str]) -> str | None:
    """Why no file can be made in ``directory`` (``None`` if one can), by making one.

    A temporary file is created there and removed at once: the one test that holds
    where ``os.access`` says yes and the write fails (``/proc``, a read-only mount, which
    ``os.access`` grants to root).  Every output check of the project goes through it.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".servo-probe-")
    except OSError as e:
        return f"cannot write in {directory} ({e.strerror or e})"
    os.close(fd)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    return None


def unwritable_reason(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be written (``None`` if it can), checked before any work.

    The nearest existing ancestor must be a directory in which a file can be made
    (:func:`probe_writable`; missing ones are created at write time), and ``path``
    itself must not be a directory.
    """
    path = Path(path)
    if path.is_dir():
        return f"{path} is a directory"
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a directory"
    return probe_writable(parent)


def figure_format_reason(path: str | os.PathLike[str]) -> str | None:
    """Why matplotlib cannot save a figure as ``path`` (its suffix), or ``None``."""
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix in formats:
        return None
    return (
        f"{path}: a figure's name must end in one of {', '.join('.' + f for f in sorted(formats))}"
    )


def refuse_bad_outputs(
    ap: argparse.ArgumentParser,
    outputs: dict[str, str | os.PathLike[str] | None],
    *,
    figures: tuple[str, ...] = (),
) -> None:
    """``ap.error`` (exit 2) for the first output a CLI could not write, before any work.

    ``outputs`` maps each flag to its path (``None``: not asked for).  Refused: a path
    that cannot be written, two flags naming the same file, and for the flags in
    ``figures`` a suffix matplotlib has no format for.
    """
    seen: dict[Path, str] = {}
    for flag, p in outputs.items():
        if p is None:
            continue
        if why := unwritable_reason(p):
            ap.error(f"{flag}: cannot write {p}: {why}")
        if flag in figures and (why := figure_format_reason(p)):
            ap.error(f"{flag}: {why}")
        key = Path(p).resolve()
        if key in seen:
            ap.error(f"{seen[key]} and {flag} both name {p}: give each its own file")
        seen[key] = flag
