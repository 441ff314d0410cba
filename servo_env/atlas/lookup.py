"""Fast batched atlas lookup for the environment's reward.

The reward needs two atlas fields, the gain advantage ``A = G - G_c`` and the
peak margin ``B = P_c - P``, at ``n`` points per step.  :meth:`Atlas.query`
evaluates all five fields with scipy, which would be a large share of a vector
step (``bench/bench_env.py`` measures both).  :class:`AtlasLookup`
evaluates the atlas's *own* interpolant (``Atlas.interpolant``,
``servo_env.atlas.interpolant``: its knots, coefficients and degrees are read, nothing
is refitted) for the two fields only, in compiled loops, with the same clipping of
coordinates onto the grid: the 6-axis spline's ``A`` and ``-P`` and the reference's
4-axis ``P_c``, so ``B = P_c + (-P)``.

It is exact to rounding, and checked: at construction it compares itself with
``Atlas.query`` at 64 random points and, should the atlas interpolate some other
way (or the check fail by more than 1e-9 dB), it falls back to calling
``Atlas.query`` -- slower, never different.  ``fast`` says which path is in use.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numba import njit

from servo_env.atlas.atlas import Atlas, random_points
from servo_env.atlas.grid import AXES, QUERY_ARGS
from servo_env.atlas.interpolant import AtlasInterpolant, TensorSpline

FIELDS = ("gain_advantage", "peak_margin")
FIELD_INDEX = (0, 1)  # columns of the atlas spline's coefficient array: A and -P
MATCH_TOL = 1e-9


@njit(cache=True)
def _combos(basis, first, cnt, cstrides, a0, a1, w, off):
    """All products of the basis values of axes ``a0..a1-1``, with their coefficient offsets."""
    w[0] = 1.0
    off[0] = 0
    size = 1
    for a in range(a0, a1):
        c = cnt[a]
        # expand in place, last axis fastest
        for p in range(size - 1, -1, -1):
            wp = w[p]
            op = off[p]
            for r in range(c - 1, -1, -1):
                w[p * c + r] = wp * basis[a, r]
                off[p * c + r] = op + (first[a] + r) * cstrides[a]
        size *= c
    return size


@njit(cache=True, fastmath={"reassoc", "contract", "nsz"}, error_model="numpy")
def _tensor_bspline(knots, kstart, klen, degrees, coef, cstrides, lo, hi, cols, out, log0):
    """Evaluate a tensor-product B-spline with two value columns at points ``cols``.

    ``cols`` ``(d, n)``: coordinate ``a`` of every point (axis 0 taken to ``log`` if
    ``log0``: the atlas's ``x0``); each is clipped to ``[lo[a], hi[a]]`` (the base
    interval).  ``knots`` all axes' knot vectors concatenated (axis ``a`` at ``kstart[a]``, length
    ``klen[a]``); ``coef`` flat ``(prod(ncoef), 2)`` in C order, axis strides
    ``cstrides``.  Returns ``False`` (and leaves ``out`` unspecified) on a
    non-finite coordinate.
    """
    d, n = cols.shape
    if coef.shape[1] != 2:  # also lets LLVM fold the row stride into the addressing
        raise ValueError("coef must have two columns")
    basis = np.zeros((d, 8))
    first = np.empty(d, np.int64)
    cnt = np.empty(d, np.int64)
    left = np.empty(8)
    right = np.empty(8)
    half = d // 2
    maxp = 1
    maxq = 1
    for a in range(d):
        if a < half:
            maxp *= degrees[a] + 1
        else:
            maxq *= degrees[a] + 1
    wp = np.empty(maxp)
    op = np.empty(maxp, np.int64)
    wq = np.empty(maxq)
    oq = np.empty(maxq, np.int64)
    for i in range(n):
        for a in range(d):
            x = cols[a, i]
            if not math.isfinite(x):
                return False
            if a == 0 and log0:
                x = math.log(x) if x > 0.0 else lo[0]
            x = min(max(x, lo[a]), hi[a])
            k = degrees[a]
            s0 = kstart[a]
            jl = k
            jh = klen[a] - k - 2
            # interval j with t[j] <= x < t[j + 1], k <= j <= m - k - 2
            while jl < jh:
                mid = (jl + jh + 1) // 2
                if knots[s0 + mid] <= x:
                    jl = mid
                else:
                    jh = mid - 1
            j = jl
            basis[a, 0] = 1.0
            for q in range(1, k + 1):
                left[q] = x - knots[s0 + j + 1 - q]
                right[q] = knots[s0 + j + q] - x
                saved = 0.0
                for r in range(q):
                    temp = basis[a, r] / (right[r + 1] + left[q - r])
                    basis[a, r] = saved + right[r + 1] * temp
                    saved = left[q - r] * temp
                basis[a, q] = saved
            first[a] = j - k
            cnt[a] = k + 1
        np_ = _combos(basis, first, cnt, cstrides, 0, half, wp, op)
        nq = _combos(basis, first, cnt, cstrides, half, d, wq, oq)
        # Both fields in one pass over the coefficients: the block is read once.
        acc0 = 0.0
        acc1 = 0.0
        for p in range(np_):
            s0 = 0.0
            s1 = 0.0
            base = op[p]
            for q in range(nq):
                r = base + oq[q]
                s0 += wq[q] * coef[r, 0]
                s1 += wq[q] * coef[r, 1]
            acc0 += wp[p] * s0
            acc1 += wp[p] * s1
        out[i, 0] = acc0
        out[i, 1] = acc1
    return True


class AtlasLookup:
    """Gain advantage and peak margin (dB) of an :class:`Atlas`, batched (module docstring).

    ``lookup(x0, p_r, v_off, v_amp, t_l, temperature)`` (1-D arrays of equal
    length ``n``) returns an ``(n, 2)`` array, columns ``FIELDS``.
    """

    def __init__(self, atlas: Atlas):
        self.atlas = atlas
        self.fast = False
        b = atlas.bounds
        self.lo = np.array([np.log(b["x0"][0])] + [b[k][0] for k in AXES[1:]])
        self.hi = np.array([np.log(b["x0"][1])] + [b[k][1] for k in AXES[1:]])
        interp = getattr(atlas, "interpolant", None)
        try:
            self._setup(interp)
            pts = random_points(atlas, 64, np.random.default_rng(0))
            args = [pts[k] for k in QUERY_ARGS]
            q = atlas.query(*args)
            ref = np.stack([q[k] for k in FIELDS], axis=1)
            self.fast = True
            err = float(np.max(np.abs(self(*args) - ref)))
            if not err <= MATCH_TOL:
                raise ValueError(f"fast atlas lookup differs from Atlas.query by {err:g} dB")
        except (AttributeError, TypeError, ValueError, IndexError) as e:
            if self.fast or interp is not None:
                warnings.warn(f"AtlasLookup: using Atlas.query ({e})", stacklevel=2)
            self.fast = False

    def _setup(self, interp: AtlasInterpolant | None):
        if not isinstance(interp, AtlasInterpolant):
            raise AttributeError("atlas has no AtlasInterpolant")
        self._main = _packed(interp.tuning, len(AXES), FIELD_INDEX)
        # The reference's columns (G_c, P_c, w_c): P_c first, G_c to fill the pair.
        self._ref = _packed(interp.reference, len(AXES) - 2, (1, 0))

    def __call__(self, x0, p_r, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """Gain advantage ``A`` and peak margin ``B`` (dB), ``(n, 2)``, per tuning and condition."""
        if not self.fast:
            q = self.atlas.query(x0, p_r, v_off, v_amp, t_l, temperature)
            return np.stack([q[k] for k in FIELDS], axis=1)
        v_off = np.asarray(v_off, dtype=float)
        # The atlas grids the amplitude as a fraction of the offset (atlas.py).
        ratio = np.asarray(v_amp, dtype=float) / np.maximum(v_off, 1e-300)
        cols = np.array([x0, p_r, v_off, ratio, t_l, temperature], dtype=float)
        out = np.empty((cols.shape[1], len(FIELDS)))
        ref = np.empty((cols.shape[1], 2))
        # (numba's Dispatcher.__call__ stub takes no arguments beyond the first few)
        if not (
            _tensor_bspline(*self._main, self.lo, self.hi, cols, out, True)  # type: ignore[call-arg]
            and _tensor_bspline(
                *self._ref,
                self.lo[2:],
                self.hi[2:],
                cols[2:],
                ref,  # type: ignore[call-arg]
                False,
            )
        ):
            raise ValueError("atlas lookup coordinates must be finite")
        # Column 1 of the main spline is -P: the peak margin is P_c - P.
        out[:, 1] += ref[:, 0]
        return out


def _packed(spline: TensorSpline, d: int, columns: tuple) -> tuple:
    """``(knots, kstart, klen, degrees, coef, cstrides)`` of a ``d``-axis :class:`TensorSpline`.

    For :func:`_tensor_bspline`, value columns ``columns`` (two).
    """
    t = [np.asarray(v, dtype=float) for v in spline.knots]
    k = np.asarray(spline.degrees, dtype=np.int64)
    c = np.asarray(spline.coefficients, dtype=float)
    if len(t) != d or c.ndim != d + 1 or np.any(k > 7) or np.any(k < 0):
        raise ValueError(f"atlas interpolant is not a {d}-axis vector-valued spline")
    knots = np.concatenate(t)
    klen = np.array([len(v) for v in t], dtype=np.int64)
    kstart = np.concatenate([[0], np.cumsum(klen)[:-1]]).astype(np.int64)
    shape = c.shape[:-1]
    coef = np.ascontiguousarray(c[..., list(columns)].reshape(-1, len(columns)))
    strides = np.ones(len(shape), dtype=np.int64)
    for a in range(len(shape) - 2, -1, -1):
        strides[a] = strides[a + 1] * shape[a + 1]
    return knots, kstart, klen, k, coef, strides
