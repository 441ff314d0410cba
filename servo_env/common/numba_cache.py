"""numba's on-disk cache, kept in step with every source file it was compiled from.

numba keys a cached function by its own file's time stamp and size alone.  The plant's
integrator inlines the equations, the orifice and the signals from three other modules
and bakes in the packing's constants; the atlas lookup takes the grid's.  Editing one of
those files (a ``git pull``, a branch switch, a fix) leaves the integrator's file as it
was, and numba would load machine code compiled from the old equations without a word.

:func:`refresh` hashes the sources of :data:`COMPILED` (the packages whose functions
numba compiles, with what they import); when the hash differs from the one stored beside
the cache (``__pycache__/numba-sources.sha256`` of each package), it removes that
package's ``*.nbi``/``*.nbc`` files, so that numba compiles afresh, and stores the new
hash.  An installed wheel never changes one file alone; this guards a working tree.
Where the cache sits elsewhere (``NUMBA_CACHE_DIR``, or a read-only install, whose
cache numba keeps in the user's cache folder) nothing is touched.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

from servo_env.common.fileio import atomic_write_text, probe_writable

ROOT = Path(__file__).resolve().parent.parent
COMPILED = ("model", "atlas")  # packages of servo_env with numba-compiled functions
STAMP = "numba-sources.sha256"


def sources_hash(root: Path = ROOT, packages=COMPILED) -> str:
    """SHA-256 over the names and contents of the packages' ``.py`` files, in order."""
    h = hashlib.sha256()
    for pkg in packages:
        for p in sorted((root / pkg).glob("*.py")):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


_done = False


def refresh_once() -> None:
    """:func:`refresh`, the first time a process asks (the packages' ``__init__`` do)."""
    global _done
    if not _done:
        _done = True
        refresh()


def refresh(root: Path = ROOT, packages=COMPILED) -> list[Path]:
    """Remove the packages' numba cache files if their sources changed; the removed files."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return []
    digest = sources_hash(root, packages)
    removed: list[Path] = []
    for pkg in packages:
        cache = root / pkg / "__pycache__"
        stamp = cache / STAMP
        try:
            if stamp.read_text().strip() == digest:
                continue
        except OSError:
            pass
        try:
            cache.mkdir(exist_ok=True)  # a fresh tree: nothing to remove, the stamp to write
        except OSError:
            continue
        if probe_writable(cache):  # os.access says yes to root on read-only mounts
            continue
        for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
            with contextlib.suppress(FileNotFoundError):
                f.unlink()
                removed.append(f)
        with contextlib.suppress(OSError):
            atomic_write_text(stamp, digest + "\n")
    return removed
