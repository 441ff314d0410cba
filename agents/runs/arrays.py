"""A run folder's ``.npz`` data files, read without unpickling.

:func:`read_arrays` opens ``path`` with ``allow_pickle=False`` (an object array, that is
a pickle, is refused, not loaded) and checks that the ``required`` keys are there; every
failure is a :class:`~agents.runs.errors.RunError` naming the file and ``what`` it
should hold (``VecNormalize statistics``, ``a replay buffer``).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from agents.runs.errors import RunError


def read_arrays(path, what: str, required) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` at ``path``, each key of ``required`` among them."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except FileNotFoundError:
        raise RunError(f"missing {what}: {path}") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise RunError(f"{path} is not readable as {what} ({type(e).__name__}: {e})") from None
    missing = sorted(set(required) - set(arrays))
    if missing:
        raise RunError(f"{path} lacks {', '.join(missing)} (not {what})")
    return arrays
