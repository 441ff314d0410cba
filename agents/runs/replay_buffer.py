"""An off-policy model's replay buffer as data: ``replay_buffer.npz``, read without unpickling.

SB3's ``save_replay_buffer`` pickles the whole ``ReplayBuffer``.  A run folder keeps its
arrays instead (``allow_pickle=False``)::

    observations, next_observations, actions, rewards, dones, timeouts   as SB3 holds them
    pos (), full ()                                                       where it writes next

and :func:`restore` puts them into the buffer the loaded model built for itself (same
class, size and number of envs, from ``config.yml``), after checking each array's shape
and dtype against it.  ``next_observations`` is absent with ``optimize_memory_usage``.
"""

from __future__ import annotations

import numpy as np

from agents.runs.arrays import read_arrays
from agents.runs.errors import RunError

ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_buffer(rb, path) -> None:
    """Write the arrays of SB3's ``ReplayBuffer`` ``rb`` at ``path`` (the caller: atomically)."""
    if not all(isinstance(getattr(rb, k, None), np.ndarray | None) for k in ARRAYS):
        raise ValueError(f"{type(rb).__name__}: only SB3's array ReplayBuffer is saved as data")
    arrays = {k: getattr(rb, k) for k in ARRAYS if getattr(rb, k, None) is not None}
    with open(path, "wb") as f:
        np.savez(
            f, allow_pickle=False, pos=np.asarray(int(rb.pos)), full=np.asarray(bool(rb.full)),
            **arrays,
        )  # fmt: skip


def read_buffer(path) -> dict[str, np.ndarray]:
    """The arrays saved at ``path``; :class:`RunError` naming the file if it is unreadable."""
    keys = ("observations", "actions", "rewards", "dones", "pos", "full")
    return read_arrays(path, "a replay buffer", keys)


def restore(rb, arrays: dict[str, np.ndarray], what: str) -> None:
    """Fill SB3's ``ReplayBuffer`` ``rb`` with ``arrays``; :class:`RunError` if they do not fit."""
    for key in ARRAYS:
        own = getattr(rb, key, None)
        saved = arrays.get(key)
        if own is None and saved is None:
            continue
        if own is None or saved is None or own.shape != saved.shape or own.dtype != saved.dtype:
            raise RunError(
                f"{what}: {key} is {None if saved is None else (saved.shape, str(saved.dtype))}, "
                f"the run's buffer holds {None if own is None else (own.shape, str(own.dtype))}"
            )
    pos, full = arrays["pos"], arrays["full"]
    if pos.shape != () or full.shape != () or not 0 <= int(pos) < rb.buffer_size:
        raise RunError(f"{what}: pos must be in [0, {rb.buffer_size}); got {pos!r}")
    for key in ARRAYS:
        if getattr(rb, key, None) is not None:
            setattr(rb, key, arrays[key].copy())
    rb.pos, rb.full = int(pos), bool(full)
