"""Static equilibrium of the plant for a constant command, solved directly.

For a constant command ``i`` the fixed point has ``x_v = i`` and ``(p1, p2, phi)``
solving ``dp1/dt* = dp2/dt* = dphi/dt* = 0`` of the plant core's own right-hand
side (``equations.rhs``: no second copy of the equations).  The batch is solved by a
damped Newton iteration on all plants at once (finite-difference Jacobian of
``equations.rhs_batch``), started from the leak-free closed form:

* conventional, ``i > 0``: ``phi**2 / i**2 + gamma phi + t_l - 1 = 0``,
  ``p1 = 1 - phi**2 / (2 i**2)``, ``p2 = 1 - p1``;
* new, ``i > 0``: ``(1/i**2 + 1/x0**2) phi**2 / 2 + gamma phi + t_l - 1 + p_r = 0``,
  ``p1 = 1 - phi**2 / (2 i**2)``, ``p2 = p_r + phi**2 / (2 x0**2)``;

mirrored for ``i < 0``.

**Closed loop** (``P_EPS_INV = 1/eps > 0``, ``equations.loop_current``): the command
``v`` sets the current ``i = clip((1 + 1/eps) v - phi/eps, -1, 1)``, and the fixed
point is the open-loop one at the current ``i*`` that solves
``h(i) = i + phi_open(i)/eps - (1 + 1/eps) v = 0``.  ``phi_open`` rises with ``i``,
so ``h`` is monotone and ``i*`` is bracketed by the amplifier's limits ``[-1, 1]``
(``scipy.optimize.elementwise.find_root``, batched); where ``h`` keeps one sign
there, the amplifier saturates and ``i*`` is the limit.

``tests/test_equilibrium.py`` checks the result against
``scipy.optimize.root`` plant by plant and that it is a fixed point of the dynamics.
"""

from __future__ import annotations

import numpy as np

from servo_env.model.equations import rhs_batch
from servo_env.model.packing import (
    CONVENTIONAL,
    N_STATE,
    P1,
    P2,
    P_CONFIG,
    P_EPS_INV,
    P_GAMMA,
    P_PCAV,
    P_PR,
    P_TL,
    P_X0,
    PHI,
    X_V,
)
from servo_env.model.params import check_finite
from servo_env.model.signals import pack_input


def closed_form_guess(prm: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Leak-free, unregularised equilibrium ``(n, 4)`` (module docstring)."""
    n = len(prm)
    a = np.maximum(np.abs(i), 1e-9)
    g, tl, x0, pr = prm[:, P_GAMMA], prm[:, P_TL], prm[:, P_X0], prm[:, P_PR]
    conv = prm[:, P_CONFIG] == CONVENTIONAL
    qa = np.where(conv, 1.0 / a**2, 0.5 * (1.0 / a**2 + 1.0 / x0**2))
    qc = np.where(conv, tl - 1.0, tl - 1.0 + pr)
    # With qc >= 0 (p_r + t_l >= 1) the motor cannot turn: phi = 0, and the root's
    # discriminant, unused there, may be negative (clipped so numpy does not warn).
    disc = np.maximum(g * g - 4 * qa * qc, 0.0)
    phi = np.where(qc < 0, (-g + np.sqrt(disc)) / (2 * qa), 0.0)
    p_hi = 1.0 - phi**2 / (2 * a**2)
    p_lo = np.where(conv, 1.0 - p_hi, pr + phi**2 / (2 * x0**2))
    y = np.zeros((n, N_STATE))
    y[:, X_V] = i
    pos = i >= 0
    y[:, P1] = np.where(pos, p_hi, p_lo)
    y[:, P2] = np.where(pos, p_lo, p_hi)
    y[:, PHI] = np.where(pos, phi, -phi)
    return y


def _residual(prm, inp, y):
    n = len(prm)
    return rhs_batch(np.zeros(n), y, prm, inp, np.where(y[:, X_V] >= 0, 1.0, -1.0))[:, 1:]


def _newton(prm, inp, y, tol, max_iter):
    """Damped Newton on ``(p1, p2, phi)`` for every plant; returns ``y`` and residuals."""
    r = _residual(prm, inp, y)
    eps = 1e-7
    for _ in range(max_iter):
        norm = np.max(np.abs(r), axis=1)
        active = norm > tol
        if not active.any():
            break
        idx = np.flatnonzero(active)
        ya, ra = y[idx], r[idx]
        jac = np.empty((len(idx), 3, 3))
        for c in range(3):
            yp = ya.copy()
            yp[:, c + 1] += eps
            jac[:, :, c] = (_residual(prm[idx], inp[idx], yp) - ra) / eps
        try:
            dx = np.linalg.solve(jac, -ra[..., None])[..., 0]
        except np.linalg.LinAlgError:
            # One singular Jacobian must not change the others' Newton step: each plant
            # gets what it would get alone (solve, or lstsq if its own is singular).
            dx = np.stack([_solve_one(j, -r) for j, r in zip(jac, ra, strict=True)])
        dx = np.where(np.isfinite(dx), dx, 0.0)
        # Backtracking keeps Newton inside the basin where sqrt's kink is near.
        step = np.ones(len(idx))
        n0 = np.max(np.abs(ra), axis=1)
        for _ in range(20):
            yt = ya.copy()
            yt[:, 1:] += step[:, None] * dx
            rt = _residual(prm[idx], inp[idx], yt)
            worse = np.max(np.abs(rt), axis=1) >= n0
            if not worse.any():
                break
            step = np.where(worse, step * 0.5, step)
        y[idx], r[idx] = yt, rt
    return y, r


def _solve_one(jac, rhs):
    try:
        return np.linalg.solve(jac, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(jac, rhs, rcond=None)[0]


TOL = 1e-12  # the residual's target of :func:`equilibrium`; accepted below sqrt(TOL)
MAX_ITER = 60  # Newton's iterations
SETTLE_TIME = 400.0  # t* of the fallback's integration at the constant command


def equilibrium(
    prm: np.ndarray, i, *, tol: float = TOL, max_iter: int = MAX_ITER, on_failure: str = "raise"
) -> np.ndarray:
    """Fixed points ``(n, 4)`` of ``n`` plants (``prm``: ``plant.pack_params``) at command ``i``.

    Closed-loop plants (``prm[:, P_EPS_INV] > 0``) are solved for their current first
    (module docstring); ``i`` is then the command ``v_i``.  Open loop: Newton from the
    closed-form guess; where that fails (near ``i = 0`` the relief
    valve's kink and the vanishing flows leave Newton without a useful slope) the
    plant is first integrated for ``t* = 400`` at the constant command, then
    polished by Newton again.  A plant that still misses ``max|rhs| < sqrt(tol)``
    raises ``RuntimeError`` (``on_failure="raise"``) or gets the leak-free closed
    form (``on_failure="closed_form"``).  Each plant's result is the same bits
    whichever plants share its batch.
    """
    if on_failure not in ("raise", "closed_form"):
        raise ValueError(f"on_failure must be 'raise' or 'closed_form'; got {on_failure!r}")
    n = len(prm)
    i = np.broadcast_to(check_finite("i", i, -1.5, 1.5), (n,)).astype(float)
    closed = prm[:, P_EPS_INV] > 0.0
    if closed.any():
        return _closed_loop(prm, i, closed, tol, max_iter, on_failure)
    inp = pack_input(n, kind="const", v_off=i, v_amp=0.0, w=0.0)
    y, r = _newton(prm, inp, closed_form_guess(prm, i), tol, max_iter)
    bad = np.flatnonzero(~_accepted(prm, y, r, tol))
    if bad.size:
        from servo_env.model.integrator import PlantState, simulate

        st = PlantState(closed_form_guess(prm[bad], i[bad]))
        simulate(st, prm[bad], inp[bad], SETTLE_TIME, 1)
        yb, rb = _newton(prm[bad], inp[bad], st.y, tol, max_iter)
        # Where Newton wanders off a degenerate fixed point (i = 0 without external
        # leakage leaves the pressure level free), the integrated state stands.
        keep = _accepted(prm[bad], yb, rb, tol)
        y[bad] = np.where(keep[:, None], yb, st.y)
        r[bad] = np.where(keep[:, None], rb, _residual(prm[bad], inp[bad], st.y))
    ok = _accepted(prm, y, r, tol)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        if on_failure == "raise":
            raise RuntimeError(f"equilibrium did not converge for plants {bad[:10].tolist()}")
        y[bad] = closed_form_guess(prm[bad], i[bad])
    return y


def _closed_loop(prm, v, closed, tol, max_iter, on_failure):
    """The fixed points of a batch with closed-loop plants (module docstring)."""
    from scipy.optimize.elementwise import find_root

    open_prm = prm.copy()
    open_prm[:, P_EPS_INV] = 0.0
    i = v.copy()
    idx = np.flatnonzero(closed)
    e = prm[idx, P_EPS_INV]

    def h(cur, e, v, rows):
        rows = rows.astype(int)
        phi = equilibrium(open_prm[rows], cur, tol=tol, max_iter=max_iter)[:, PHI]
        return cur + e * phi - (1.0 + e) * v

    res = find_root(
        h,
        (np.full(idx.size, -1.0), np.full(idx.size, 1.0)),
        args=(e, v[idx], idx.astype(float)),
        tolerances={"xatol": 1e-15, "xrtol": 1e-15},
    )
    # Where h keeps one sign over [-1, 1] (an invalid bracket, status -1) the amplifier
    # saturates: at +1 if h is still <= 0 there, else at -1.
    saturated = np.where(res.f_bracket[1] <= 0.0, 1.0, -1.0)
    i[idx] = np.where(res.status == -1, saturated, res.x)
    return equilibrium(open_prm, i, tol=tol, max_iter=max_iter, on_failure=on_failure)


def _accepted(prm, y, r, tol):
    """Converged, and physical: a static pressure lies between vacuum and supply."""
    p = y[:, 1:3]
    return (np.max(np.abs(r), axis=1) <= np.sqrt(tol)) & np.all(
        (p >= prm[:, P_PCAV, None] - 1e-9) & (p <= 1.0 + 1e-9), axis=1
    )


def static_speed(prm: np.ndarray, i) -> np.ndarray:
    """Steady speed ``phi`` for a constant command ``i`` (the static characteristic)."""
    return equilibrium(prm, i)[:, PHI]
