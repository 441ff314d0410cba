"""A model set's manifest: the size and SHA-256 of each of its files, written last.

``NAME.manifest.json`` beside ``NAME.zip`` (``agents.runs.model_set`` explains when it is
written)::

    {"format": 1, "files": {ROLE: {"name": ..., "bytes": ..., "sha256": ...}, ...}}

with ``ROLE`` one of ``model``, ``vecnormalize``, ``replay_buffer``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from agents.runs.errors import RunError
from servo_env.common.fileio import atomic_write_text

MANIFEST_FORMAT = 1


def sha256(path: Path) -> str:
    """The SHA-256 of the file at ``path``, hex."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def manifest_of(files: dict[str, Path]) -> dict:
    """The manifest of ``files`` (role -> path) as they are on disk now."""
    return {
        "format": MANIFEST_FORMAT,
        "files": {
            role: {"name": p.name, "bytes": p.stat().st_size, "sha256": sha256(p)}
            for role, p in files.items()
        },
    }


def write_manifest(path: Path, files: dict[str, Path]) -> None:
    """Write the manifest of ``files`` to ``path``, atomically."""
    atomic_write_text(path, json.dumps(manifest_of(files), indent=1))


def verify_manifest(path: Path, files: dict[str, Path], what: str) -> None:
    """Check ``files`` (the set ``what``'s, role -> path) against the manifest at ``path``.

    No manifest passes (rl-zoo3's sets, or written before 0.2.1: their zip was written
    after their companions).  A file listed but missing, a file present but not listed,
    or a size or hash that differs raises :class:`RunError`: the set was being
    overwritten when its writer stopped.
    """
    if not path.is_file():
        return
    try:
        doc = json.loads(path.read_text())
        listed = doc["files"]
        if doc.get("format") != MANIFEST_FORMAT or not isinstance(listed, dict):
            raise ValueError(f"format {doc.get('format')!r}")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RunError(f"{path} is not a readable manifest ({type(e).__name__}: {e})") from None
    cut = f"the set {what} was being overwritten when its writer stopped"
    for role in sorted(set(listed) | set(files)):
        entry = listed.get(role)
        if role not in files:
            raise RunError(f"{cut}: its manifest lists a {role} file that is missing")
        if not isinstance(entry, dict):
            raise RunError(f"{cut}: {files[role]} is not in its manifest {path}")
        p = files[role]
        if p.stat().st_size != entry.get("bytes") or sha256(p) != entry.get("sha256"):
            raise RunError(f"{cut}: {p} does not match its manifest {path}")


def listed_sha256(path: Path, role: str) -> str | None:
    """The SHA-256 the manifest at ``path`` lists for ``role``; ``None`` without a manifest."""
    if not path.is_file():
        return None
    try:
        entry = json.loads(path.read_text())["files"][role]
        return str(entry["sha256"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise RunError(f"{path} is not a readable manifest ({type(e).__name__}: {e})") from None
