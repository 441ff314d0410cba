"""The zone atlas an environment scores with: where it comes from and what it covers.

The reward is the atlas's interpolated zone margin, known only inside its grid:
:func:`resolve_atlas` finds the atlas (the shipped file by default, cached by
path and modification time) and :func:`check_scenario` refuses a scenario that
leaves the grid.
"""

from __future__ import annotations

from pathlib import Path

from servo_env.atlas.query import AXES, Atlas
from servo_env.scenarios.scenario import Scenario

_ATLAS_CACHE: dict = {}


def resolve_atlas(atlas, cavitation: bool = False) -> Atlas:
    """An :class:`Atlas` from ``None`` (the shipped one of the model: ``cavitation`` picks
    which), a path (``str`` or ``os.PathLike``) or an ``Atlas``; anything else, a missing
    file or a directory raises ``ValueError``.

    Loaded files are cached by path and modification time (an atlas is read-only).
    """
    if isinstance(atlas, Atlas):
        return atlas
    from servo_env.atlas.query import default_path

    if atlas is not None and not isinstance(atlas, (str, Path)) and not hasattr(atlas,
                                                                                "__fspath__"):
        raise ValueError(f"atlas must be None (the shipped one), a path or an Atlas; "
                         f"got {type(atlas).__name__} {atlas!r}")
    path = default_path(cavitation) if atlas is None else Path(atlas)
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise ValueError(f"atlas file {path} {what} (build it with "
                         "`python -m servo_env.atlas.query`, or pass atlas=<path or Atlas>)")
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _ATLAS_CACHE:
        _ATLAS_CACHE[key] = Atlas.load(path)
    return _ATLAS_CACHE[key]


def check_scenario(atlas, sc: Scenario, name="scenario"):
    """``ValueError`` unless ``sc`` stays within the atlas, where the reward is known."""
    b = atlas.bounds
    env = sc.envelope()
    for ch in (*AXES[2:], "v_amp"):
        lo, hi = env[ch]
        if lo < b[ch][0] - 1e-9 or hi > b[ch][1] + 1e-9:
            raise ValueError(f"{name}: scenario {sc.name!r}: {ch} ranges over [{lo:g}, {hi:g}], "
                             f"outside the atlas's [{b[ch][0]:g}, {b[ch][1]:g}]")
