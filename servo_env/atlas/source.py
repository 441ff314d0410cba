"""The zone atlas an environment scores with: where it comes from and what it covers.

The reward is the atlas's interpolated zone margin, known only inside its grid
(``Atlas.require_within``): :func:`resolve_atlas` finds the atlas (the shipped file by
default, cached by path and modification time).
"""

from __future__ import annotations

from pathlib import Path

from servo_env.atlas.atlas import Atlas, default_path

_ATLAS_CACHE: dict = {}


def resolve_atlas(atlas, cavitation: bool = False) -> Atlas:
    """An :class:`Atlas` from ``None``, a path or an ``Atlas``.

    ``None``: the shipped one of the model (``cavitation`` picks which); a path: ``str``
    or ``os.PathLike``.  Anything else, a missing file or a directory raises
    ``ValueError``.

    Loaded files are cached by path and modification time (an atlas is read-only).
    """
    if isinstance(atlas, Atlas):
        return atlas
    if (
        atlas is not None
        and not isinstance(atlas, (str, Path))
        and not hasattr(atlas, "__fspath__")
    ):
        raise ValueError(
            f"atlas must be None (the shipped one), a path or an Atlas; "
            f"got {type(atlas).__name__} {atlas!r}"
        )
    path = default_path(cavitation) if atlas is None else Path(atlas)
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise ValueError(
            f"atlas file {path} {what} (build it with "
            "`python -m servo_env.cli.atlas`, or pass atlas=<path or Atlas>)"
        )
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _ATLAS_CACHE:
        _ATLAS_CACHE[key] = Atlas.load(path)
    return _ATLAS_CACHE[key]
