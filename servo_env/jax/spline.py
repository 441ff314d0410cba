"""The atlas's tensor-product B-splines evaluated in JAX: the reward's lookup.

The JAX twin of ``servo_env.atlas.lookup.AtlasLookup``: the gain advantage ``A`` and
the peak margin ``B = P_c - P`` of the atlas's own interpolant
(``atlas.interpolant.AtlasInterpolant``: its knots, coefficients and degrees, nothing
refitted), at coordinates ``(log x0, p_r, v_off, v_amp / v_off, t_l, T)`` clipped onto
the grid exactly as ``AtlasLookup`` clips them (its ``lo``, ``hi``).  Per axis of
degree ``k`` the knot interval ``j`` with ``t_j <= x < t_{j+1}`` (``k <= j <= len(t) -
k - 2``) and the ``k + 1`` non-zero basis values come from de Boor's recursion, as in
``lookup._tensor_bspline``::

    F(x) = sum_{r_1..r_d} C[j_1 - k_1 + r_1, ..., j_d - k_d + r_d] B_1[r_1] ... B_d[r_d]

the block's rows over the leading axes gathered as contiguous slabs that hold the
trailing axes whole (:func:`evaluate`).  The two agree to rounding
(``tests/test_jax_twin.py``: 1e-9 dB).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from servo_env.atlas.interpolant import TensorSpline
from servo_env.atlas.lookup import FIELD_INDEX, AtlasLookup


def _basis(x, t, k: int, n_knots: int):
    """``(j - k, [B_{j-k}(x), ..., B_j(x)])`` of degree ``k`` on knots ``t`` (``x`` in range)."""
    j = jnp.clip(jnp.searchsorted(t, x, side="right") - 1, k, n_knots - k - 2)
    b = [jnp.ones_like(x)]
    # left[q] = x - t[j + 1 - q], right[q] = t[j + q] - x (index 0 unused)
    left = [x - t[j + 1 - q] for q in range(k + 1)]
    right = [t[j + q] - x for q in range(k + 1)]
    for q in range(1, k + 1):
        saved = jnp.zeros_like(x)
        nb = []
        for r in range(q):
            temp = b[r] / (right[r + 1] + left[q - r])
            nb.append(saved + right[r + 1] * temp)
            saved = left[q - r] * temp
        nb.append(saved)
        b = nb
    return j - k, jnp.stack(b)


def trailing_whole(shape, degrees) -> int:
    """How many trailing axes :func:`evaluate` reads whole: the count of least cost.

    Reading the last ``w`` axes whole makes each of the ``prod_{a < d - w} (k_a + 1)``
    rows of the block one contiguous slab of ``prod_{a >= d - w} n_a`` coefficients (one
    gather each, ``+16`` its overhead in this cost model) instead of a gather per
    coefficient.
    """
    d = len(degrees)

    def cost(w):
        rows = math.prod(k + 1 for k in degrees[: d - w])
        return rows * (math.prod(shape[d - w : d]) * shape[-1] + 16)

    return min(range(d + 1), key=cost)


def evaluate(knots, coef, degrees, x):
    """``F(x)`` ``(f,)`` of a tensor spline at one point ``x`` ``(d,)`` inside its box.

    The block's rows over the leading axes are gathered as slabs holding the trailing
    axes whole (:func:`trailing_whole`); the leading axes' bases weight the rows (their
    outer product), the trailing axes' bases, set into vectors of their axes' length
    (zero outside the ``k + 1`` non-zero ones), contract the rest.
    """
    d = len(degrees)
    shape, f = coef.shape[:-1], coef.shape[-1]
    whole = trailing_whole(shape, degrees)
    lead = d - whole
    starts, bases = [], []
    for a, (t, k) in enumerate(zip(knots, degrees, strict=True)):
        s, b = _basis(x[a], t, k, t.shape[0])
        starts.append(s)
        bases.append(b)
    strides = [math.prod(shape[a + 1 : lead]) for a in range(lead)]
    grid = np.indices(tuple(k + 1 for k in degrees[:lead])).reshape(lead, -1)
    offsets = jnp.asarray(np.asarray(strides, dtype=np.int64) @ grid if lead else np.zeros(1, int))
    first = sum((starts[a] * strides[a] for a in range(lead)), jnp.zeros((), jnp.int32))
    slabs = coef.reshape(math.prod(shape[:lead]), -1)
    rows = jnp.take(slabs, first + offsets, axis=0, mode="clip")
    weight = jnp.ones((), x.dtype)
    for b in bases[:lead]:
        weight = (weight[..., None] * b).reshape(-1) if weight.ndim else b
    # multiply and sum, not dot: a vmapped dot is a batched matmul call per lane on a CPU
    block = (jnp.sum(weight[:, None] * rows, axis=0) if lead else rows[0]).reshape(*shape[lead:], f)
    for a in range(lead, d):
        n_a, k = shape[a], degrees[a]
        hit = jnp.arange(n_a)[:, None] == starts[a] + jnp.arange(k + 1)[None, :]
        spread = jnp.sum(jnp.where(hit, bases[a][None, :], 0.0), axis=1)
        block = jnp.sum(spread.reshape(n_a, *(1,) * (block.ndim - 1)) * block, axis=0)
    return block


class JaxAtlasLookup:
    """``A`` and ``B`` (dB) of an atlas in JAX (module docstring); built from an ``AtlasLookup``.

    :meth:`arrays` gives the splines' arrays (for ``EnvParams``, in a dtype);
    :meth:`__call__` evaluates them at one query.
    """

    def __init__(self, lookup: AtlasLookup):
        if not lookup.fast:
            raise ValueError(
                "the atlas has no tensor-spline interpolant that AtlasLookup evaluates "
                "directly; the JAX twin needs one"
            )
        interp = lookup.atlas.interpolant
        self.degrees = tuple(int(k) for k in interp.tuning.degrees)
        self.ref_degrees = tuple(int(k) for k in interp.reference.degrees)
        self._main = self._pack(interp.tuning, FIELD_INDEX)
        self._ref = self._pack(interp.reference, (1,))  # P_c
        self.lo, self.hi = np.asarray(lookup.lo), np.asarray(lookup.hi)

    @staticmethod
    def _pack(spline: TensorSpline, columns) -> tuple:
        c = np.asarray(spline.coefficients, dtype=float)[..., list(columns)]
        return tuple(np.asarray(t, dtype=float) for t in spline.knots), c

    def arrays(self, dtype) -> dict:
        """The knots, coefficients and clipping box, as ``jnp`` arrays of ``dtype``."""

        def conv(v):
            return jnp.asarray(v, dtype=dtype)

        return {
            "knots": tuple(conv(t) for t in self._main[0]),
            "coef": conv(self._main[1]),
            "ref_knots": tuple(conv(t) for t in self._ref[0]),
            "ref_coef": conv(self._ref[1]),
            "lo": conv(self.lo),
            "hi": conv(self.hi),
        }

    def __call__(self, arr: dict, x0, p_r, v_off, v_amp, t_l, temperature):
        """``(A, B)`` at one query; ``arr`` from :meth:`arrays`."""
        tiny = jnp.finfo(jnp.asarray(v_off).dtype).tiny
        lo, hi = arr["lo"], arr["hi"]
        cols = jnp.stack(
            [
                jnp.where(x0 > 0.0, jnp.log(jnp.where(x0 > 0.0, x0, 1.0)), lo[0]),
                p_r,
                v_off,
                v_amp / jnp.maximum(v_off, tiny),
                t_l,
                temperature,
            ]
        )
        return _in_chunks(self._at)(arr, jnp.clip(cols, lo, hi))

    def _at(self, arr: dict, cols):
        main = evaluate(arr["knots"], arr["coef"], self.degrees, cols)
        ref = evaluate(arr["ref_knots"], arr["ref_coef"], self.ref_degrees, cols[2:])
        # column 1 of the tuning spline is -P: B = P_c + (-P)
        return main[0], ref[0] + main[1]


# Queries a vmapped lookup evaluates at a time (_in_chunks).
CHUNK = 16


def _in_chunks(fn):
    """``fn``, whose ``vmap`` runs ``CHUNK`` queries at a time (``lax.map``'s ``batch_size``).

    A vmapped query gathers a block of coefficients per lane (thousands of values each);
    for a whole batch at once that is tens of megabytes, written out and read back, where
    a chunk's blocks stay in cache.  The values are the same, query by query.
    """
    one = jax.custom_batching.custom_vmap(fn)

    @one.def_vmap
    def batched(axis_size, in_batched, *args):
        flat, tree = jax.tree_util.tree_flatten(args)
        flags = jax.tree_util.tree_leaves(in_batched)
        mapped = [a for a, b in zip(flat, flags, strict=True) if b]

        def lane(xs):
            it = iter(xs)
            full = [next(it) if b else a for a, b in zip(flat, flags, strict=True)]
            return fn(*jax.tree_util.tree_unflatten(tree, full))

        out = jax.lax.map(lane, mapped, batch_size=min(CHUNK, axis_size))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return one
