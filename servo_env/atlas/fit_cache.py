"""The atlas splines' fitted coefficients, kept on disk beside numba's cache.

Every process that makes an env loads the atlas, and loading fits its two splines
(:meth:`servo_env.atlas.interpolant.TensorSpline.fit`: ``make_interp_spline`` along each
of six axes through 13.6 MB of nodes).  The fit is a pure function of its inputs, so
:func:`fitted` keeps its result, the knots and the coefficients, in
``servo_env/atlas/__pycache__/spline-<key>.npz`` and later processes read it back: the
same float64 arrays, bit for bit, so nothing downstream can tell.

The key is the SHA-256 of everything the fit reads and of what computes it::

    key = sha256(FORMAT, scipy and numpy versions, machine, degrees,
                 each axis's nodes, the values' shape, dtype and bytes)

so a changed atlas, another scipy or another CPU architecture is a miss, never a stale
hit.  A file that is not whole (a killed writer's, a truncated or altered one: numpy's
zip reader checks each member's CRC) or whose arrays do not fit the spline's shapes is
a miss too, refitted and rewritten.  Small fits (under :data:`MIN_BYTES` of values, the
tests' toy atlases) are not kept, and at most :data:`KEEP` files are: the oldest go.
Where the folder is not writable (a read-only install) nothing is kept.
"""

from __future__ import annotations

import contextlib
import hashlib
import platform
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from servo_env.common.fileio import atomic_write

FORMAT = "servo_env.atlas.fit_cache/1"
DIR = Path(__file__).resolve().parent / "__pycache__"
MIN_BYTES = 1 << 18  # smaller values (the tests' toy atlases) refit as fast as they load
KEEP = 8  # spline files kept: the shipped atlas, its floor variant and a few built ones

Fit = tuple[tuple[np.ndarray, ...], np.ndarray, tuple[int, ...]]  # knots, coefficients, degrees


def key(points: Sequence[np.ndarray], values: np.ndarray, degrees: Sequence[int]) -> str:
    """The cache key of a fit (module docstring), 64 hex digits."""
    h = hashlib.sha256()
    for part in (FORMAT, scipy.__version__, np.__version__, platform.machine()):
        h.update(part.encode() + b"\0")
    h.update(np.asarray(degrees, np.int64).tobytes())
    for p in points:
        p = np.ascontiguousarray(p, np.float64)
        h.update(np.int64(len(p)).tobytes() + p.tobytes())
    v = np.ascontiguousarray(values)
    h.update(repr((v.shape, v.dtype.str)).encode())
    h.update(v.data)
    return h.hexdigest()


def _read(path: Path, d: int, f: int) -> Fit | None:
    """The fit stored at ``path``, or None if it is missing, not whole or misshapen."""
    try:
        with np.load(path, allow_pickle=False) as z:
            knots = tuple(z[f"knots_{j}"] for j in range(d))
            c, ks = z["coefficients"], tuple(int(k) for k in z["degrees"])
        c = np.moveaxis(c, 0, d - 1)  # the fit's own layout (:func:`_write`)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    shape = tuple(len(t) - k - 1 for t, k in zip(knots, ks, strict=False))
    if len(ks) != d or c.dtype != np.float64 or c.shape != (*shape, f):
        return None
    return knots, c, ks


def _write(path: Path, fit: Fit) -> None:
    knots, c, ks = fit
    # The fit ends on a view, its last axis moved out of a C-ordered array; that array is
    # what is stored, so that a read gives the same strides (numpy's reductions follow
    # them) as well as the same values.
    c = np.moveaxis(c, c.ndim - 2, 0)
    arrays: dict[str, Any] = {f"knots_{j}": t for j, t in enumerate(knots)}
    arrays["coefficients"], arrays["degrees"] = c, np.asarray(ks, np.int64)
    with atomic_write(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, allow_pickle=False, **arrays)
    files = sorted(DIR.glob("spline-*.npz"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in files[KEEP:]:
        with contextlib.suppress(FileNotFoundError):
            old.unlink()


def fitted(
    points: Sequence[np.ndarray],
    values: np.ndarray,
    degrees: Sequence[int],
    fit: Callable[[Sequence[np.ndarray], np.ndarray, Sequence[int]], Fit],
) -> Fit:
    """``fit(points, values, degrees)``, read from the cache when it holds it, else kept.

    ``values`` is ``(len(p_1), ..., len(p_d), f)``; ``fit`` returns ``(knots,
    coefficients, degrees)`` with coefficients ``(n_1, ..., n_d, f)``.
    """
    if values.nbytes < MIN_BYTES:
        return fit(points, values, degrees)
    path = DIR / f"spline-{key(points, values, degrees)[:32]}.npz"
    if path.is_file():
        got = _read(path, len(points), values.shape[-1])
        if got is not None:
            return got
    result = fit(points, values, degrees)
    with contextlib.suppress(OSError):  # a read-only install keeps nothing
        _write(path, result)
    return result
