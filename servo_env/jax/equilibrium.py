"""The plant's static equilibrium in JAX: the twin of ``model/equilibrium.py`` (open loop).

A reset starts the plant at rest at the warm-up's constant command ``i``, as the numba
env does with ``model.equilibrium.equilibrium(..., on_failure="closed_form")``: the
same leak-free closed-form start (``closed_form_guess``, re-expressed here)::

    new, i > 0: (1/i**2 + 1/x0**2) phi**2 / 2 + gamma phi + t_l - 1 + p_r = 0,
                p1 = 1 - phi**2 / (2 i**2),  p2 = p_r + phi**2 / (2 x0**2)

(mirrored for ``i < 0``; conventional likewise), the same damped Newton iteration on
``(p1, p2, phi)`` of ``equations.rhs`` with its backtracking (the step halved up to 20
times until the residual falls), the same acceptance (``max|rhs| <= sqrt(tol)`` and
pressures between vacuum and supply), the same fallback (integrate ``t* = 400`` at the
constant command, :func:`servo_env.jax.integrator.simulate` with the kernel's default
tolerances, and polish by Newton), and the closed form where even that fails.  One
difference: the Jacobian is ``jax.jacfwd``'s exact one where numpy's is a forward
difference; both iterations converge to the same root, within the acceptance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from servo_env.jax.equations import rhs
from servo_env.jax.integrator import simulate
from servo_env.model.equilibrium import MAX_ITER, SETTLE_TIME, TOL
from servo_env.model.integrator import ATOL, RTOL
from servo_env.model.packing import (
    A_ROUTE,
    CONVENTIONAL,
    N_AUX,
    P1,
    P2,
    P_CONFIG,
    P_GAMMA,
    P_PCAV,
    P_PR,
    P_TL,
    P_X0,
    PHI,
    X_V,
)
from servo_env.model.signals import CONST, IN_KIND, IN_OFF, N_INPUT


def closed_form_guess(prm, i):
    """Leak-free, unregularised equilibrium ``(4,)`` (``equilibrium.closed_form_guess``)."""
    a = jnp.maximum(jnp.abs(i), 1e-9)
    g, tl, x0, pr = prm[P_GAMMA], prm[P_TL], prm[P_X0], prm[P_PR]
    conv = prm[P_CONFIG] == CONVENTIONAL
    qa = jnp.where(conv, 1.0 / a**2, 0.5 * (1.0 / a**2 + 1.0 / x0**2))
    qc = jnp.where(conv, tl - 1.0, tl - 1.0 + pr)
    disc = jnp.maximum(g * g - 4 * qa * qc, 0.0)
    phi = jnp.where(qc < 0, (-g + jnp.sqrt(disc)) / (2 * qa), 0.0)
    p_hi = 1.0 - phi**2 / (2 * a**2)
    p_lo = jnp.where(conv, 1.0 - p_hi, pr + phi**2 / (2 * x0**2))
    pos = i >= 0
    y = jnp.zeros(4, dtype=jnp.result_type(prm))
    y = y.at[X_V].set(i)
    y = y.at[P1].set(jnp.where(pos, p_hi, p_lo))
    y = y.at[P2].set(jnp.where(pos, p_lo, p_hi))
    return y.at[PHI].set(jnp.where(pos, phi, -phi))


def _const_input(i):
    return jnp.zeros(N_INPUT, dtype=jnp.result_type(i)).at[IN_KIND].set(CONST).at[IN_OFF].set(i)


def _residual(prm, inp, y):
    return rhs(0.0, y, prm, inp, jnp.where(y[X_V] >= 0.0, 1.0, -1.0))[1:]


def _newton(prm, inp, y, tol, enabled=True):
    """Damped Newton on ``(p1, p2, phi)`` (``equilibrium._newton``); ``(y, residual)``."""

    def res_of(z):
        return _residual(prm, inp, y.at[1:].set(z))

    def cond(c):
        it, _z, r = c
        return jnp.asarray(enabled) & (it < MAX_ITER) & (jnp.max(jnp.abs(r)) > tol)

    def body(c):
        it, z, r = c
        jac = jax.jacfwd(res_of)(z)
        dx = jnp.linalg.solve(jac, -r)
        dx = jnp.where(jnp.isfinite(dx), dx, 0.0)
        n0 = jnp.max(jnp.abs(r))

        def bt_cond(b):
            k, _step, _zt, rt = b
            return (k < 20) & (jnp.max(jnp.abs(rt)) >= n0)

        def bt_body(b):
            k, step, _, _ = b
            step = step * 0.5
            zt = z + step * dx
            return k + 1, step, zt, res_of(zt)

        z1 = z + dx
        one = jnp.ones((), z.dtype)
        _, _, zt, rt = jax.lax.while_loop(bt_cond, bt_body, (0, one, z1, res_of(z1)))
        return it + 1, zt, rt

    z0 = y[1:]
    _, z, r = jax.lax.while_loop(cond, body, (0, z0, res_of(z0)))
    return y.at[1:].set(z), r


def _accepted(prm, y, r, tol):
    p = y[1:3]
    return (jnp.max(jnp.abs(r)) <= jnp.sqrt(tol)) & jnp.all(
        (p >= prm[P_PCAV] - 1e-9) & (p <= 1.0 + 1e-9)
    )


def equilibrium(prm, i, tol: float = TOL, enabled=True):
    """Fixed point ``(4,)`` of one open-loop plant at constant command ``i`` (module docstring).

    ``equilibrium.equilibrium(prm, i, on_failure="closed_form")`` for one row.
    ``enabled`` (a traced bool) false runs no loop (the result is then meaningless).
    """
    inp = _const_input(i)
    guess = closed_form_guess(prm, i)
    y, r = _newton(prm, inp, guess, tol, enabled)
    ok = _accepted(prm, y, r, tol)
    retry = jnp.asarray(enabled) & ~ok
    aux = jnp.zeros(N_AUX, dtype=y.dtype).at[A_ROUTE].set(jnp.where(guess[X_V] >= 0, 1.0, -1.0))
    # The fallback's loop takes no step unless Newton failed (``enabled``); it is rare,
    # so not worth the cascade's second copy of the loop to compile.
    ys, _, _, _, _, _ = simulate(
        guess,
        aux,
        0.0,
        SETTLE_TIME,
        1,
        prm,
        inp,
        rtol=RTOL,
        atol=ATOL,
        enabled=retry,
        cascade=False,
    )
    yb, rb = _newton(prm, inp, ys, tol, enabled=retry)
    keep = _accepted(prm, yb, rb, tol)
    y2 = jnp.where(keep, yb, ys)
    r2 = jnp.where(keep, rb, _residual(prm, inp, ys))
    y = jnp.where(ok, y, y2)
    r = jnp.where(ok, r, r2)
    return jnp.where(_accepted(prm, y, r, tol), y, guess)
