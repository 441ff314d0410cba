"""Argument checks of the environments' public entry points.

Every check either returns the value in canonical form or raises before anything
has changed, naming the argument, the environment index (for per-environment
arguments) and the valid range.  Strict types throughout: a number is an ``int``,
``float`` or numpy integer/floating scalar, never a ``bool`` or a string (a string
is a sequence, and ``float("0.5")`` would quietly accept it); a pair is a
list, tuple or 1-D array of exactly two such numbers.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np
from gymnasium import error as gym_error

_REAL_KINDS = "fiu"  # float, signed and unsigned integer dtypes


class SeedError(ValueError, gym_error.Error):
    """An invalid seed: a ``ValueError`` and the ``gymnasium.error.Error`` seeding raises."""


class ResetNeededError(gym_error.ResetNeeded, RuntimeError):
    """``step`` or ``render`` before ``reset``: Gymnasium's ``ResetNeeded``, a ``RuntimeError``."""


def is_real(v: object) -> bool:
    """A real scalar of Python or numpy type, not a ``bool``."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def is_int(v: object) -> bool:
    """A Python or numpy integer, not a ``bool``."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def check_real(
    name: str,
    v: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """``v`` as a float if it is a finite real in the interval; else ``ValueError``."""
    ok = (
        is_real(v)
        and math.isfinite(v)
        and (v > lo if lo_open else v >= lo)
        and (v < hi if hi_open else v <= hi)
    )
    if not ok:
        raise ValueError(
            f"{name} must be a finite number in {'(' if lo_open else '['}{lo:g}, "
            f"{hi:g}{')' if hi_open else ']'}; got {v!r}"
        )
    return float(v)


def check_int(name: str, v: Any, lo: int, hi: int) -> int:
    """``v`` as an ``int`` if an integer in ``[lo, hi]``, else a ``ValueError`` naming it."""
    if not (is_int(v) and lo <= v <= hi):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}]; got {v!r}")
    return int(v)


def check_pair(
    name: str, v: Any, *, allow_inf: bool = False, what: str = "(min, max)"
) -> tuple[float, float]:
    """A list, tuple or 1-D array of exactly two real numbers, as floats.

    Finite unless ``allow_inf`` (then ``+-inf`` pass, NaN never).  A string is refused
    rather than read character by character.
    """
    if isinstance(v, np.ndarray):
        items = v.tolist() if v.ndim == 1 and v.dtype.kind in _REAL_KINDS else None
    elif isinstance(v, (list, tuple)):
        items = list(v)
    else:
        items = None
    if items is None or len(items) != 2 or not all(is_real(x) for x in items):
        raise ValueError(f"{name} must be a {what} pair of numbers; got {v!r}")
    a, b = float(items[0]), float(items[1])
    if math.isnan(a) or math.isnan(b) or not (allow_inf or (math.isfinite(a) and math.isfinite(b))):
        raise ValueError(
            f"{name} must be a {what} pair of {'' if allow_inf else 'finite '}numbers; got {v!r}"
        )
    return a, b


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """``None`` or an integer >= 0 (Python or numpy) as a Python int; else :class:`SeedError`."""
    if seed is None:
        return None
    if not (is_int(seed) and seed >= 0):
        raise SeedError(
            f"{name} must be None or an integer >= 0; got {seed!r} ({type(seed).__name__})"
        )
    return int(seed)


def check_options(options: Any, valid: Collection[str], name: str = "options") -> dict[str, Any]:
    """``None`` or a mapping whose keys are all in ``valid``, as a new dict."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(
            f"{name} must be None or a dict with keys from {sorted(valid)}; "
            f"got {type(options).__name__} {options!r}"
        )
    unknown = [k for k in options if k not in valid]
    if unknown:
        raise ValueError(f"{name} has unknown key(s) {unknown}; valid: {sorted(valid)}")
    return dict(options)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Actions of exactly ``shape``, real and finite, as a float64 array.

    Whole-array checks only (this runs every step).  An array must have a real
    dtype; a list or tuple must hold real numbers (a ``bool`` among floats, which
    numpy would silently promote, is refused too); a masked array is refused, since
    its own finiteness test skips the masked entries.  Out-of-box values pass: the
    core clips and counts them.
    """
    if isinstance(actions, np.ma.MaskedArray):
        # its isfinite().all() skips the masked entries, while the data go on as they are
        raise ValueError(
            f"actions must be a plain array of real numbers of shape {shape}, not a masked "
            f"array (fill it first: actions.filled(value))"
        )
    if type(actions) is np.ndarray:
        a = actions
    else:
        a = np.asarray(actions)
        if a.dtype.kind in _REAL_KINDS and a.size <= 4096:
            # numpy promotes [True, 0.5] to float; a list is the slow path anyway.
            flat = np.asarray(actions, dtype=object).ravel()
            if any(isinstance(x, (bool, np.bool_)) for x in flat):
                a = flat  # object dtype: refused below
    if a.dtype.kind not in _REAL_KINDS:
        raise ValueError(
            f"actions must be real numbers of shape {shape}; got dtype "
            f"{a.dtype} ({type(actions).__name__})"
        )
    if a.shape != shape:
        raise ValueError(
            f"actions must have shape {shape} (environments, set-points); got {a.shape}"
        )
    a = a.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        rows = np.flatnonzero(~np.isfinite(a.reshape(-1, 2)).all(axis=1))
        raise ValueError(
            f"actions must be finite: NaN or inf in environment(s) "
            f"{rows[:10].tolist()}; nothing was changed"
        )
    return a
