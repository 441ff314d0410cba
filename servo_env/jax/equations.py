"""The plant's right-hand side in ``jax.numpy``: the JAX twin of ``model/equations.py``.

This is the one second expression of the equations the twin needs (numba's compiled
functions cannot run inside a traced JAX program).  It mirrors, select for select,

* :func:`servo_env.model.equations.rhs` (and the ``rhs_core`` it calls): ``dy/dt*`` of
  one plant from a row of the parameter array and a row of the input array, packed by
  ``model.packing.pack_params`` and ``model.signals.pack_input`` (the column indices are
  imported from there, not repeated);
* :func:`servo_env.model.equations.loop_current` and ``cavitation``;
* :func:`servo_env.model.signals.command` (``i(t) = (v_off + off_rate dt) + (v_amp +
  amp_rate dt) s(w t + phase)``, ``dt = t - t_ref``);

with the constants of ``model.orifice`` (``SQRT2``).  The formulas are those of the
numba module's docstring::

    dx_v/dt* = (i - x_v) / tau_v
    dp1/dt*  = ( alpha (q1 - phi) - c_im (p1 - p2) - c_em p1) / 2
    dp2/dt*  = ( alpha (phi - q2) + c_im (p1 - p2) - c_em p2) / 2
    dphi/dt* = (p1 - p2 - gamma phi - t_l tanh(phi / phi_eps)) / alpha

with ``q = sqrt2 c s(d)``, ``s(d) = d / (d**2 + delta**2) ** (1/4)``, and ``c``, ``d``
selected per configuration and DCV route.  ``tests/test_jax_twin.py`` checks this
against the numba ``rhs`` on random states and parameters to 1e-12.  Every branch is a
``jnp.where``: the functions trace once and ``vmap`` over plants.
"""

from __future__ import annotations

import jax.numpy as jnp

from servo_env.model.orifice import SQRT2
from servo_env.model.packing import (
    CONVENTIONAL,
    P1,
    P2,
    P_ALPHA,
    P_CAVITATION,
    P_CEM,
    P_CIM,
    P_CONFIG,
    P_DELTA,
    P_EPS_INV,
    P_GAMMA,
    P_PCAV,
    P_PHI_EPS,
    P_PR,
    P_TAUV,
    P_TDCV,
    P_TL,
    P_X0,
    PHI,
    X_V,
)
from servo_env.model.signals import (
    IN_AMP,
    IN_AMP_RATE,
    IN_KIND,
    IN_OFF,
    IN_OFF_RATE,
    IN_PHASE,
    IN_T_REF,
    IN_W,
    SINE,
    SQUARE,
)


def command_value(t, sin_theta, inp):
    """``i(t)`` of input row ``inp``, given ``sin_theta = sin(w t + phase)``; ``command_value``.

    ``s`` is ``sin_theta`` (``SINE``), its sign, ``+1`` at zero (``SQUARE``), or 0: the
    integrator's stages pass the sine they carry by angle addition, :func:`command`
    ``jnp.sin``'s.
    """
    kind = inp[IN_KIND]
    sq = jnp.where(sin_theta >= 0.0, 1.0, -1.0)
    s = jnp.where(kind == SINE, sin_theta, jnp.where(kind == SQUARE, sq, 0.0))
    dt = t - inp[IN_T_REF]
    return (inp[IN_OFF] + inp[IN_OFF_RATE] * dt) + (inp[IN_AMP] + inp[IN_AMP_RATE] * dt) * s


def command(t, inp):
    """``i(t)`` of an input row ``inp`` (``signals.command``): offset plus amplitude times ``s``.

    ``s`` is ``sin(w t + phase)`` (``SINE``), its sign, ``+1`` at zero (``SQUARE``), or 0.
    """
    return command_value(t, jnp.sin(inp[IN_W] * t + inp[IN_PHASE]), inp)


def loop_current(v_i, phi, eps_inv):
    """Servovalve current (``equations.loop_current``): ``v_i`` open loop, else eq. 5.6 clipped."""
    ic = jnp.clip((1.0 + eps_inv) * v_i - eps_inv * phi, -1.0, 1.0)
    return jnp.where(eps_inv > 0.0, ic, v_i)


def coulomb_sign(phi, phi_eps):
    """``tanh(phi / phi_eps)`` (``equations.coulomb_sign``, which skips it past 20 ``phi_eps``)."""
    return jnp.tanh(phi / phi_eps)


def _signed_sqrt(dp, delta):
    return dp / jnp.sqrt(jnp.sqrt(dp * dp + delta * delta))


def _cavitation(rate, p, p_cav):
    f = jnp.clip((p - p_cav) * (1.0 / (-p_cav)), 0.0, 1.0)
    return jnp.where(rate < 0.0, rate * f, rate)


# The parameter columns rates_core reads, by name.
_COLUMNS = {
    "x0": P_X0,
    "p_r": P_PR,
    "config": P_CONFIG,
    "delta": P_DELTA,
    "alpha": P_ALPHA,
    "c_im": P_CIM,
    "c_em": P_CEM,
    "cavitation": P_CAVITATION,
    "p_cav": P_PCAV,
    "phi_eps": P_PHI_EPS,
    "gamma": P_GAMMA,
    "t_l": P_TL,
    "tau_v": P_TAUV,
    "t_dcv": P_TDCV,
    "eps_inv": P_EPS_INV,
}


def columns(prm) -> dict:
    """The parameter row ``prm``'s columns that :func:`rates_core` reads, by name."""
    return {name: prm[c] for name, c in _COLUMNS.items()}


def rates_core(xv, p1, p2, phi, i, sat, c, route):
    """``dy/dt*`` as a tuple ``(x_v, p1, p2, phi)`` from scalars (``equations.rhs_core``).

    ``sat = coulomb_sign(phi, phi_eps)``, ``c`` the row's :func:`columns`.  Scalars, not a
    stacked vector, so that a ``vmap``-ped integrator's stages are elementwise over the
    batch (one fused loop each) with no gather, stack or slice between them.
    """
    route = jnp.where(c["t_dcv"] <= 0.0, jnp.where(xv >= 0.0, 1.0, -1.0), route)
    a = jnp.abs(xv)
    pos = xv >= 0.0
    fwd = route > 0.0
    x0, p_r = c["x0"], c["p_r"]
    conv = c["config"] == CONVENTIONAL
    c1 = jnp.where(conv, xv, jnp.where(fwd, a, -x0))
    c2 = jnp.where(conv, xv, jnp.where(fwd, x0, -a))
    d1 = jnp.where(
        conv, jnp.where(pos, 1.0 - p1, p1), jnp.where(fwd, 1.0 - p1, jnp.maximum(p1 - p_r, 0.0))
    )
    d2 = jnp.where(
        conv, jnp.where(pos, p2, 1.0 - p2), jnp.where(fwd, jnp.maximum(p2 - p_r, 0.0), 1.0 - p2)
    )
    delta = c["delta"]
    q1 = SQRT2 * c1 * _signed_sqrt(d1, delta)
    q2 = SQRT2 * c2 * _signed_sqrt(d2, delta)
    alpha, c_im, c_em = c["alpha"], c["c_im"], c["c_em"]
    leak_i = c_im * (p1 - p2)
    r1 = 0.5 * (alpha * (q1 - phi) - leak_i - c_em * p1)
    r2 = 0.5 * (alpha * (phi - q2) + leak_i - c_em * p2)
    cav = c["cavitation"] > 0.0
    r1 = jnp.where(cav, _cavitation(r1, p1, c["p_cav"]), r1)
    r2 = jnp.where(cav, _cavitation(r2, p2, c["p_cav"]), r2)
    dphi = (p1 - p2 - c["gamma"] * phi - c["t_l"] * sat) / alpha
    return (i - xv) / c["tau_v"], r1, r2, dphi


def rates(y, i, prm, route):
    """``dy/dt*`` ``(4,)`` of state ``y = (x_v, p1, p2, phi)`` at current ``i``; ``rhs_core``.

    ``prm`` a parameter row; ``route`` the DCV route (+1/-1), used only if ``t_dcv > 0``.
    """
    sat = coulomb_sign(y[PHI], prm[P_PHI_EPS])
    d = rates_core(y[X_V], y[P1], y[P2], y[PHI], i, sat, columns(prm), route)
    # the state's column order, X_V, P1, P2, PHI
    return jnp.stack(d)


def rhs(t, y, prm, inp, route):
    """``dy/dt*`` of one plant at time ``t`` (``equations.rhs``): command, loop, rates."""
    return rates(y, loop_current(command(t, inp), y[PHI], prm[P_EPS_INV]), prm, route)
