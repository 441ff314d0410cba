"""A dataset folder replaced whole: built beside its place, then renamed into it.

:func:`staged` gives a build its own staging folder ``ROOT/.build-XXXXXXXX`` (the
datasets root, so that every rename stays within one file system); Minari writes the
new dataset there, under its id.  :func:`install` then renames the dataset into place:
an old one first moves aside into the staging folder (``.old``), the new one takes its
place, and the staging folder goes.  A reader of ``ROOT`` therefore sees the old
dataset or the complete new one, never a half-written one (Minari writes a dataset's
``metadata.json`` with ``total_episodes`` 0 first and fills it in at the end).

A build that fails removes its staging folder at once.  A build killed outright (SIGKILL,
power loss) cannot, so each holds an advisory lock (``flock``) on ``.lock`` in its
staging folder, and :func:`remove_leftovers`, called by every later run, clears the
folders whose lock nobody holds: a dead build's ``.old`` dataset goes back into place
if nothing took its place (the kill fell between the two renames), and the rest is
removed.  (The lock is ``servo_env.common.fileio``'s, as for its temporary files; where
there are no locks, Windows, the leftovers stay.)
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from servo_env.common.fileio import LOCKS, atomic_write_text, try_lock

PREFIX = ".build-"
LOCK = ".lock"
TARGET = ".target"  # the dataset id the folder builds, for remove_leftovers
OLD = ".old"
# A folder without its lock is a build killed in the instant between making the folder
# and its lock file -- or one being made right now: it is cleared only once this old.
LOCKLESS_AGE_S = 3600.0


@dataclass(frozen=True)
class Stage:
    """A staging folder (``path``, the Minari root of the build) for ``dataset_id`` in ``root``."""

    root: Path
    path: Path
    dataset_id: str

    @property
    def built(self) -> Path:
        """Where Minari writes the new dataset."""
        return self.path / self.dataset_id

    @property
    def target(self) -> Path:
        """The dataset's place in ``root``."""
        return self.root / self.dataset_id


@contextlib.contextmanager
def staged(root: Path, dataset_id: str) -> Iterator[Stage]:
    """A locked staging folder in ``root`` for ``dataset_id``, removed on leaving."""
    path = Path(tempfile.mkdtemp(prefix=PREFIX, dir=root))
    try:
        fd = os.open(path / LOCK, os.O_CREAT | os.O_RDWR, 0o600)
        try:
            try_lock(fd)  # a new file: nobody else holds it
            (path / TARGET).write_text(dataset_id, encoding="utf-8")
            yield Stage(root, path, dataset_id)
        finally:
            os.close(fd)
    finally:
        shutil.rmtree(path, ignore_errors=True)


def install(stage: Stage) -> None:
    """Rename the dataset built in ``stage`` into its place, over an old one.

    Files Minari wrote beside it (each namespace's ``namespace_metadata.json``) are
    copied first where ``root`` has none.
    """
    for src in sorted(stage.path.rglob("*")):
        rel = src.relative_to(stage.path)
        if (
            src.is_file()
            and rel.parts[0] not in (LOCK, TARGET, OLD)
            and not src.is_relative_to(stage.built)
        ):
            dst = stage.root / rel
            if not dst.exists():
                atomic_write_text(dst, src.read_text(encoding="utf-8"))
    stage.target.parent.mkdir(parents=True, exist_ok=True)
    if stage.target.exists():
        os.replace(stage.target, stage.path / OLD)
    os.replace(stage.built, stage.target)


def remove_leftovers(root: Path) -> list[str]:
    """Clear the staging folders of dead builds in ``root``; what was done, one line each.

    A folder whose lock a live build holds is left alone.
    """
    done: list[str] = []
    if not LOCKS or not root.is_dir():
        return done
    for path in sorted(root.glob(f"{PREFIX}*")):
        if not path.is_dir():
            continue
        try:
            fd = os.open(path / LOCK, os.O_RDWR)
        except FileNotFoundError:
            if time.time() - path.stat().st_mtime > LOCKLESS_AGE_S:
                done += _clear(root, path)
            continue
        except OSError:
            continue
        try:
            if try_lock(fd):  # else a live build holds it
                done += _clear(root, path)
        finally:
            os.close(fd)
    return done


def _clear(root: Path, path: Path) -> list[str]:
    done = []
    old = path / OLD
    try:
        dataset_id = (path / TARGET).read_text(encoding="utf-8").strip()
    except OSError:
        dataset_id = ""
    rel = Path(dataset_id)
    inside = bool(dataset_id) and not rel.is_absolute() and ".." not in rel.parts
    if inside and old.is_dir() and not (root / rel).exists():
        os.replace(old, root / rel)
        done.append(f"restored {dataset_id}, whose replacement was killed")
    shutil.rmtree(path, ignore_errors=True)
    done.append(f"removed {path.name}, the staging folder of a killed build")
    return done
