"""Dynamic programming over a set-point path: the kernel of the ``zone-planner`` bound.

The problem (``planner.py`` builds it from an env): choose set-points ``s_1 .. s_H``
(``s = (x0, p_r)``, ``p_r`` the relief valve's dial) from a known start ``s_0`` to
maximise

    R = sum_k  W_k(s_k) - c (|u_x(s_k) - u_x(s_{k-1})| + |u_p(s_k) - u_p(s_{k-1})|)

subject to ``|x0_k - x0_{k-1}| <= r_x`` and ``|p_r_k - p_r_{k-1}| <= r_p`` (the rate
limiter's reachable box; ``inf`` for an axis without a limit), with ``W_k`` the
step's reward at zero travel, ``u`` the action coordinates and ``c`` half the
reward's travel weight.  The states of a step are a product grid ``gx x gp`` plus
``S`` *special* states per step (the set-points of candidate paths, e.g. the greedy
oracle's), so that the optimum is at least as good as every candidate path.

Backward recursion, ``V_H = W_H`` and

    V_k(s) = W_k(s) + max_{s' reachable from s} [V_{k+1}(s') - c d(s, s')]

over the grid states and the next step's specials.  The travel cost is a sum over
the axes and the reachable set a box, so on the grid the max separates into two
one-axis transforms, each a windowed max-plus product (or, on an axis without a
limit, the exact two-pass distance transform of an L1 cost, linear in the grid
size).  The forward pass follows the stored successors from ``s_0``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

REACH_TOL = 1e-9  # relative slack of the reachability test: set-points rounded by the env


def windows(coords: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Per grid point ``i`` the index range ``[lo_i, hi_i)`` of points within ``limit``."""
    if not np.isfinite(limit):
        n = len(coords)
        return np.zeros(n, np.int64), np.full(n, n, np.int64)
    slack = limit * (1 + REACH_TOL)
    lo = np.searchsorted(coords, coords - slack, side="left")
    hi = np.searchsorted(coords, coords + slack, side="right")
    return lo.astype(np.int64), hi.astype(np.int64)


@njit(cache=True)
def _transform(g, u, c, free, lo, hi, out, arg):  # pragma: no cover - compiled
    """Rows of ``g`` ``(m, n)``: ``out[r, i] = max_{j in [lo_i, hi_i)} g[r, j] - c|u_i - u_j|``.

    ``free``: the window is the whole axis; then two passes (forward and backward
    running maxima, each decayed by ``c`` per unit of ``u``) give the same maximum in
    linear time.  ``arg`` receives the maximising ``j``.
    """
    m, n = g.shape
    for r in range(m):
        if free:
            best = g[r, 0]
            bi = 0
            for i in range(n):
                if i > 0:
                    best -= c * (u[i] - u[i - 1])
                if g[r, i] >= best:
                    best = g[r, i]
                    bi = i
                out[r, i] = best
                arg[r, i] = bi
            best = g[r, n - 1]
            bi = n - 1
            for i in range(n - 1, -1, -1):
                if i < n - 1:
                    best -= c * (u[i + 1] - u[i])
                if g[r, i] >= best:
                    best = g[r, i]
                    bi = i
                if best > out[r, i]:
                    out[r, i] = best
                    arg[r, i] = bi
        else:
            for i in range(n):
                best = -np.inf
                bi = lo[i]
                for j in range(lo[i], hi[i]):
                    v = g[r, j] - c * abs(u[i] - u[j])
                    if v > best:
                        best = v
                        bi = j
                out[r, i] = best
                arg[r, i] = bi


@njit(cache=True)
def _from_point(g, gx, gp, ux, up, px, pp, pux, pup, rx, rp, c):  # pragma: no cover
    """Best grid state reachable from the point ``(px, pp)``: ``(value, flat index)``."""
    nx, np_ = g.shape
    sx = rx * (1 + REACH_TOL)
    sp = rp * (1 + REACH_TOL)
    best = -np.inf
    bi = -1
    for i in range(nx):
        if abs(gx[i] - px) > sx:
            continue
        ci = c * abs(ux[i] - pux)
        for j in range(np_):
            if abs(gp[j] - pp) > sp:
                continue
            v = g[i, j] - ci - c * abs(up[j] - pup)
            if v > best:
                best = v
                bi = i * np_ + j
    return best, bi


@njit(cache=True)
def _reachable(ax, ap, bx, bp, rx, rp):  # pragma: no cover
    return abs(ax - bx) <= rx * (1 + REACH_TOL) and abs(ap - bp) <= rp * (1 + REACH_TOL)


@njit(cache=True)
def _best_move(ax, ap, aux, aup, v, x, p, ux, up, k, rx, rp, c):  # pragma: no cover
    """``(value, q)`` of the best move from ``(ax, ap)`` to one of step ``k``'s points.

    ``max_q v[q] - c (|aux - ux[k, q]| + |aup - up[k, q]|)`` over the points ``(x[k, q],
    p[k, q])`` the rate limits reach from ``(ax, ap)`` (coordinates ``aux``, ``aup``); the
    first ``q`` of the maximum, ``(-inf, -1)`` if none is reached.
    """
    best = -np.inf
    code = -1
    for q in range(x.shape[1]):
        if _reachable(ax, ap, x[k, q], p[k, q], rx, rp):
            val = v[q] - c * (abs(aux - ux[k, q]) + abs(aup - up[k, q]))
            if val > best:
                best = val
                code = q
    return best, code


@njit(cache=True)
def _backtrack(succ, code):  # pragma: no cover
    """The path ``(H,)`` from the first step's ``code`` along the successors ``succ``."""
    h = succ.shape[0]
    codes = np.empty(h, np.int64)
    codes[0] = code
    for k in range(1, h):
        codes[k] = succ[k - 1, codes[k - 1]]
    return codes


@njit(cache=True)
def plan_path(
    wg, gx, gp, ux, up, ws, sx, sp, sux, sup, start, rx, rp, c, lox, hix, lop, hip
):  # pragma: no cover - compiled
    """The optimal path (module docstring): ``(codes (H,), value)``.

    ``wg`` ``(H, nx, np)`` grid rewards; ``gx``, ``gp`` the grid's set-points and ``ux``,
    ``up`` their action coordinates; ``ws``, ``sx``, ``sp``, ``sux``, ``sup`` ``(H, S)``
    the specials' rewards, set-points and coordinates; ``start`` ``(x0, p_r, u_x, u_p)``;
    ``lo*``, ``hi*`` the grid's windows (:func:`windows`).  A code below ``nx * np`` is
    the flat grid index ``ix * np + ip``, else ``nx * np + s`` for special ``s``.
    """
    h, nx, np_ = wg.shape
    ns = ws.shape[1]
    ng = nx * np_
    succ = np.empty((h, ng + ns), np.int64)
    free_x = not np.isfinite(rx)
    free_p = not np.isfinite(rp)
    v = wg[h - 1].copy()
    vs = ws[h - 1].copy()
    d = np.empty((nx, np_))
    dp_arg = np.empty((nx, np_), np.int64)
    cx = np.empty((np_, nx))
    cx_arg = np.empty((np_, nx), np.int64)
    for k in range(h - 2, -1, -1):
        # grid -> grid: over p_r within each x0 row, then over x0
        _transform(v, up, c, free_p, lop, hip, d, dp_arg)
        _transform(np.ascontiguousarray(d.T), ux, c, free_x, lox, hix, cx, cx_arg)
        nv = np.empty((nx, np_))
        for i in range(nx):
            for j in range(np_):
                jx = cx_arg[j, i]
                best = cx[j, i]
                code = jx * np_ + dp_arg[jx, j]
                # grid -> the next step's specials
                val, q = _best_move(
                    gx[i], gp[j], ux[i], up[j], vs, sx, sp, sux, sup, k + 1, rx, rp, c
                )
                if val > best:
                    best = val
                    code = ng + q
                nv[i, j] = wg[k, i, j] + best
                succ[k, i * np_ + j] = code
        nvs = np.empty(ns)
        for s in range(ns):  # specials -> grid and specials
            best, code = _from_point(
                v, gx, gp, ux, up, sx[k, s], sp[k, s], sux[k, s], sup[k, s], rx, rp, c
            )
            val, q = _best_move(
                sx[k, s], sp[k, s], sux[k, s], sup[k, s], vs, sx, sp, sux, sup, k + 1, rx, rp, c
            )
            if val > best:
                best = val
                code = ng + q
            nvs[s] = ws[k, s] + best
            succ[k, ng + s] = code
        v = nv
        vs = nvs
    # the first step, from the start
    best, code = _from_point(v, gx, gp, ux, up, start[0], start[1], start[2], start[3], rx, rp, c)
    val, q = _best_move(start[0], start[1], start[2], start[3], vs, sx, sp, sux, sup, 0, rx, rp, c)
    if val > best:
        best = val
        code = ng + q
    return _backtrack(succ, code), best


@njit(cache=True)
def plan_states(w, x, p, ux, up, start, rx, rp, c):  # pragma: no cover - compiled
    """The optimal path over ``S`` states of each step's own: ``(codes (H,), value)``.

    The recursion of the module docstring without the grid: ``w``, ``x``, ``p``,
    ``ux``, ``up`` ``(H, S)`` the states' rewards, set-points and coordinates,
    ``start`` ``(x0, p_r, u_x, u_p)``; ``codes[k]`` the state of step ``k``.  A state
    with no reachable successor is worth ``-inf``.
    """
    h, ns = w.shape
    succ = np.full((h, ns), -1, np.int64)
    v = w[h - 1].copy()
    for k in range(h - 2, -1, -1):
        nv = np.empty(ns)
        for s in range(ns):
            best, q = _best_move(
                x[k, s], p[k, s], ux[k, s], up[k, s], v, x, p, ux, up, k + 1, rx, rp, c
            )
            succ[k, s] = q
            nv[s] = w[k, s] + best
        v = nv
    best, code = _best_move(start[0], start[1], start[2], start[3], v, x, p, ux, up, 0, rx, rp, c)
    return _backtrack(succ, code), best
