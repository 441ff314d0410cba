"""A computed, not yet applied call of the batched core: the core's compute-then-commit.

``EnvCore.prepare_step``/``prepare_reset`` compute every new row into a
:class:`Pending` without touching the core; ``EnvCore.commit`` applies it with
plain assignments.  The helpers here make the private copies that keeps honest:
:func:`copy_rows` (an array's rows) and :func:`clone_generator` (a generator in the same state).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def copy_rows(arr: np.ndarray, sel: slice | np.ndarray) -> np.ndarray:
    """A private copy of ``arr``'s rows ``sel`` (a slice gives a view, an index array a copy)."""
    return arr.copy() if isinstance(sel, slice) else arr[sel]


def clone_generator(g: np.random.Generator) -> np.random.Generator:
    """An independent generator in the same state (drawing from it leaves ``g`` alone)."""
    bg = g.bit_generator
    c = np.random.Generator(type(bg)(0))
    c.bit_generator.state = bg.state
    return c


class Pending:
    """A computed, not yet applied call of the core: new values for the environments ``sel``.

    ``rows`` maps core array names to their new rows, ``state`` holds the plant's
    ``(y, aux, t)`` rows, ``lists`` the per-environment objects (generators,
    scenarios) a reset replaces, ``tables`` a reset's scenario tables and
    ``table`` a step's grown table (or ``None``).  ``out`` is the call's result
    ``(obs, reward, terminated, truncated, info)``; ``obs`` is ``None`` until
    :meth:`EnvCore.observe` has taken the readings.
    """

    __slots__ = ("lists", "out", "rows", "sel", "sensed", "state", "table", "tables", "warned")

    sel: slice | np.ndarray
    rows: dict[str, np.ndarray]
    state: tuple[np.ndarray, np.ndarray, np.ndarray]
    lists: dict[str, list[Any]] | None
    tables: np.ndarray | None
    table: np.ndarray | None
    warned: bool
    out: tuple[Any, ...]
    sensed: tuple[Any, ...] | None

    def __init__(
        self,
        sel: slice | np.ndarray,
        rows: dict[str, np.ndarray],
        state: tuple[np.ndarray, np.ndarray, np.ndarray],
        out: tuple[Any, ...],
    ) -> None:
        self.sel, self.rows, self.state, self.out = sel, rows, state, out
        self.lists, self.tables, self.table, self.warned = None, None, None, False
        self.sensed = None  # what EnvCore.observe needs, until it has run
