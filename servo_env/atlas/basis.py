"""B-spline basis matrices on the atlas's knots, in numpy and in torch.

For an axis with knots ``t`` and degree ``k`` there are ``n = len(t) - k - 1`` basis
functions, given by the Cox-de Boor recursion

    B_{i,0}(x) = 1 if t_i <= x < t_{i+1} else 0,
    B_{i,d}(x) = (x - t_i) / (t_{i+d} - t_i) B_{i,d-1}(x)
                 + (t_{i+d+1} - x) / (t_{i+d+1} - t_{i+1}) B_{i+1,d-1}(x),

a term with a zero denominator being 0, and the right end ``x = t_n`` belonging to
the last non-empty interval.  The design matrix of points ``x`` is
``D[j, i] = B_{i,k}(x_j)``, so that a 1-D spline with coefficients ``c`` is ``D c``
and a tensor-product one contracts one such matrix per axis
(``servo_env.atlas.interpolant``).  Both functions here evaluate the atlas's own
knots (``TensorSpline.knots``, ``degrees``), nothing refitted: :func:`design_matrix`
with scipy, :func:`design_matrix_torch` differentiably in ``x``.  torch is imported
only when a tensor is given, so servo_env imports without it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from servo_env.common.arrays import ArrayOrTensor


def design_matrix(x: ArrayLike, t: np.ndarray, k: int) -> np.ndarray:
    """Dense design matrix ``(len(x), len(t) - k - 1)`` of points ``x`` inside the knots.

    ``scipy.interpolate.BSpline.design_matrix``: ``x`` must lie in ``[t[k], t[-k-1]]``.
    """
    return BSpline.design_matrix(np.asarray(x, float), t, k).toarray()


def design_matrix_torch(x: ArrayOrTensor, t: np.ndarray, k: int) -> ArrayOrTensor:
    """The design matrix of :func:`design_matrix` at a 1-D torch tensor ``x``.

    The Cox-de Boor recursion of the module docstring, in ``x``'s dtype; ``x`` is
    first clamped onto ``[t[k], t[n]]`` (there the matrix is scipy's).  Differentiable
    in ``x``.
    """
    import torch

    tt = torch.as_tensor(t, dtype=x.dtype)
    n = len(t) - k - 1
    x = x.clamp(tt[k], tt[n])
    x_ = x[:, None]
    # Degree 0: the knot interval holding x (the last non-empty one for x = t[n]).
    b = ((x_ >= tt[None, :-1]) & (x_ < tt[None, 1:])).to(x.dtype)
    last = torch.nonzero(tt[:-1] < tt[1:]).max()
    b[:, last] = torch.where(x == tt[n], torch.ones_like(x), b[:, last])
    for d in range(1, k + 1):
        left_den = tt[d:-1] - tt[: -d - 1]
        right_den = tt[d + 1 :] - tt[1:-d]
        # The inner where keeps 0/0 out of the graph: its NaN gradient would survive
        # the outer where.
        left = torch.where(
            left_den > 0,
            (x_ - tt[None, : -d - 1])
            / torch.where(left_den > 0, left_den, torch.ones_like(left_den)),
            torch.zeros(1, dtype=x.dtype),
        )
        right = torch.where(
            right_den > 0,
            (tt[None, d + 1 :] - x_)
            / torch.where(right_den > 0, right_den, torch.ones_like(right_den)),
            torch.zeros(1, dtype=x.dtype),
        )
        b = left * b[:, :-1] + right * b[:, 1:]
    return b[:, :n]
