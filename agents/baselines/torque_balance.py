"""The motor's torque balance, identified by least squares: one kernel, numpy and torch.

From ``alpha dphi/dt* = p1 - p2 - gamma phi - t_l``, integrated from a window's
first sample ``0`` to each sample ``k`` (trapezoids, samples ``h`` apart in ``t*``) so
that no derivative of a noisy signal is taken::

    alpha (phi_k - phi_0) - int_0^k (p1 - p2) dt*  =  c - gamma int_0^k phi dt* - t_l t_k

a linear least-squares problem in ``(c, gamma, t_l)`` per row, solved through the
normal equations with a ridge ``r``: ``(A^T A + r I) beta = A^T y``.  The intercept ``c``
absorbs the noise of the reference sample ``phi_0``.

With ``ramp`` the load may move linearly over the window, ``t_l(t*) = t_l0 + b t*``
(the scenarios ramp it between their breakpoints), and the model gains a column::

    ...  =  c - gamma int_0^k phi dt* - t_l0 t_k - b t_k^2 / 2

A constant-load fit of a ramping load names the load half a window late, and the
ramp's share it cannot place goes into ``gamma``, hence into the oil temperature.

Where the damping is known instead (the nominal one, or one held), the same
integrated balance at the window's last sample gives the load alone,
:func:`load_at_damping`; ``ConditionIdentifier`` uses it before its window holds two
intervals, and ``RestartingIdentifier`` for its held damping and its jump test.

Each function works on numpy arrays (``ConditionIdentifier``, with a mask of the valid
samples of a partly filled window) and on torch tensors (the ``IdentifiedSignals``
features extractor, a full window), through ``servo_env.common.arrays.namespace``.
"""

from __future__ import annotations

import numpy as np

from servo_env.common.arrays import namespace


def cumtrapz(x, h: float, valid=None):
    """``int_0^k x dt*`` ``(n, w)`` by trapezoids, from each row's first valid sample.

    0 before it; ``valid`` ``(n, w)`` bool, default all.
    """
    xp = namespace(x)
    if valid is None:
        seg = 0.5 * h * (x[:, 1:] + x[:, :-1])
    else:
        xz = xp.where(valid, x, 0.0)
        seg = 0.5 * h * (xz[:, 1:] + xz[:, :-1]) * valid[:, :-1]
    return xp.concat([xp.zeros_like(x[:, :1]), xp.cumsum(seg, axis=1)], axis=1)


def lstsq(cols, y, ridge: float, valid=None):
    """Per-row least squares ``y ~ stack(cols) @ beta`` over the valid samples, ``(n, k)``.

    ``ridge`` keeps the normal equations solvable when a row has too few samples (just
    after a reset); its size is the dtype's business (1e-12 in float64, 1e-9 in float32).
    """
    xp = namespace(y)
    a = xp.stack(cols, axis=-1)
    if valid is not None:
        a = a * valid[..., None]
        y = y * valid
    at = xp.swapaxes(a, -1, -2)
    ata = at @ a + ridge * xp.eye(a.shape[-1], dtype=a.dtype)
    if xp is not np and xp.onnx.is_in_onnx_export():
        return cholesky_solve(ata, (at @ y[..., None])[..., 0])
    return xp.linalg.solve(ata, at @ y[..., None])[..., 0]


def cholesky_solve(m, b):
    """``x`` with ``m x = b`` for symmetric positive definite ``m`` ``(n, k, k)``, ``b`` ``(n, k)``.

    Cholesky ``m = L L^T``, then ``L z = b`` and ``L^T x = z`` by substitution, unrolled
    over the (small, static) ``k`` in elementwise operations: the graph an ONNX export
    can hold (ONNX has no linear solve), used by :func:`lstsq` while torch exports.
    """
    xp = namespace(m)
    k = m.shape[-1]
    low: list[list] = [[None] * k for _ in range(k)]
    for j in range(k):
        d = m[:, j, j] - sum((low[j][p] ** 2 for p in range(j)), xp.zeros_like(m[:, 0, 0]))
        low[j][j] = xp.sqrt(d)
        for i in range(j + 1, k):
            acc = sum((low[i][p] * low[j][p] for p in range(j)), xp.zeros_like(d))
            low[i][j] = (m[:, i, j] - acc) / low[j][j]
    z: list = [None] * k
    for i in range(k):
        acc = sum((low[i][p] * z[p] for p in range(i)), xp.zeros_like(b[:, 0]))
        z[i] = (b[:, i] - acc) / low[i][i]
    x: list = [None] * k
    for i in reversed(range(k)):
        acc = sum((low[p][i] * x[p] for p in range(i + 1, k)), xp.zeros_like(b[:, 0]))
        x[i] = (z[i] - acc) / low[i][i]
    return xp.stack(x, axis=-1)


def integrated(phi, p1, p2, h: float, alpha: float, valid=None, first=None) -> dict:
    """The torque balance integrated over each row of the window ``(n, w)``.

    ``alpha dphi/dt* = p1 - p2 - gamma phi - t_l`` integrated from each row's first
    valid sample ``0`` to each sample ``k`` (trapezoids) is
    ``y_k = c - gamma i_phi_k - t_l t_k`` with::

        y_k     = alpha (phi_k - phi_0) - int_0^k (p1 - p2) dt*
        i_phi_k = int_0^k phi dt*
        t_k     = k h

    returned as ``{"y", "i_phi", "t"}``, each ``(n, w)`` (``t`` from each row's first
    sample).  ``valid``/``first``: the valid samples of each row and the index of its
    first one (default: the whole window).  What :func:`torque_balance` regresses and
    :func:`load_at_damping` solves.
    """
    xp = namespace(phi)
    w = phi.shape[1]
    if first is None:
        t = xp.arange(w, dtype=phi.dtype) * h
        t = t[None, :] + xp.zeros_like(phi)
        phi0 = phi[:, :1]
    else:
        t = (xp.arange(w)[None, :] - first[:, None]) * h
        phi0 = phi[xp.arange(len(phi)), first][:, None]
    y = alpha * (phi - phi0) - cumtrapz(p1 - p2, h, valid)
    i_phi = cumtrapz(phi, h, valid)
    return {"y": y, "i_phi": i_phi, "t": t}


def load_at_damping(terms: dict, gamma, h: float):
    """The constant load ``t_l`` ``(n,)`` of the window at a given damping ``gamma``.

    The integrated balance (:func:`integrated`, ``terms``) at the window's last sample
    ``K``, with ``c = 0`` (``phi_0`` taken as exact), solved for ``t_l``::

        t_l = (-y_K - gamma i_phi_K) / t_K
            = (int (p1 - p2) dt* - gamma int phi dt* - alpha (phi_K - phi_0)) / t_K

    ``t_K`` is floored at ``h`` so that a row of one sample stays finite.  ``gamma``: a
    scalar or ``(n,)``.
    """
    xp = namespace(terms["y"])
    span = xp.clip(terms["t"][:, -1], h, None)
    return (-terms["y"][:, -1] - gamma * terms["i_phi"][:, -1]) / span


def torque_balance(
    phi, p1, p2, h: float, alpha: float, ridge: float, valid=None, first=None, ramp=False
) -> dict:
    """``gamma``, ``t_l`` (and ``c``) per row of the window ``(n, w)`` by least squares.

    Regresses :func:`integrated`'s ``y_k = c - gamma i_phi_k - t_l t_k`` (with ``ramp``,
    ``- b t_k^2 / 2`` too) over the valid samples of each row (:func:`lstsq`, ridge
    ``ridge``); the module docstring derives it.  ``valid``/``first``: the valid samples
    of each row and the index of its first one (default: the whole window).  Also
    returns :func:`integrated`'s ``y``, ``i_phi`` and ``t``.  ``ramp``: the load moves
    linearly; ``t_l`` is then its value at the window's last sample and ``t_l_rate`` its
    slope ``b`` per unit ``t*`` (0 without ``ramp``).
    """
    xp = namespace(phi)
    terms = integrated(phi, p1, p2, h, alpha, valid, first)
    t = terms["t"]
    cols = [xp.ones_like(t), terms["i_phi"], t] + ([0.5 * t * t] if ramp else [])
    beta = lstsq(cols, terms["y"], ridge, valid)
    t_l, rate = -beta[:, 2], xp.zeros_like(beta[:, 0])
    if ramp:
        rate = -beta[:, 3]
        t_l = t_l + rate * t[:, -1]
    return {"c": beta[:, 0], "gamma": -beta[:, 1], "t_l": t_l, "t_l_rate": rate, **terms}
