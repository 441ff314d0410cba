"""The plant's equations: both configurations, one branch-free right-hand side.

State ``y = (x_v, p1, p2, phi)`` of each plant, in ``t* = omega_h t`` (``docs/model.md``,
equations 5.34-5.37 and 5.40)::

    dx_v/dt* = (i - x_v) / tau_v
    dp1/dt*  = (alpha/2) ( q1 - phi - (c_im/alpha)(p1 - p2) - (c_em/alpha) p1 )
    dp2/dt*  = (alpha/2) (-q2 + phi + (c_im/alpha)(p1 - p2) - (c_em/alpha) p2 )
    dphi/dt* = (p1 - p2 - gamma phi - t_l tanh(phi / phi_eps)) / alpha

Flows (``orifice.py``; ``a = |x_v|``):

* conventional, ``x_v >= 0``: ``q1 = sqrt2 x_v s(1 - p1)``, ``q2 = sqrt2 x_v s(p2)``;
  ``x_v < 0``: ``q1 = sqrt2 x_v s(p1)``, ``q2 = sqrt2 x_v s(1 - p2)``.
* new, DCV routing to chamber 1 (``route = +1``): ``q1 = sqrt2 a s(1 - p1)``,
  ``q2 = sqrt2 x0 s+(p2 - p_r)``; to chamber 2: ``q1 = -sqrt2 x0 s+(p1 - p_r)``,
  ``q2 = -sqrt2 a s(1 - p2)``.  With ``route = sign(x_v)`` this is the thesis's table;
  both servovalve ports feed the one supply line, so the line receives
  ``sqrt2 |x_v| s(1 - p)`` whichever way the spool moves.

The velocity loop (eq. 5.6, ``loop_current``): the command ``v_i`` sets the current
``i = clip((1 + 1/eps) v_i - phi/eps, -1, 1)``; open loop (``eps`` infinite, the
default and all the thesis computes) is ``i = v_i``.

Modelling choices the thesis leaves open (each a column of the parameter array,
so it can be varied and shown not to matter):

* ``delta`` -- regularisation of ``sqrt`` near zero drop, ``orifice.DELTA``.
* reverse flow -- servovalve edges pass it, the relief valve does not (``orifice.py``).
* ``t_l`` opposes motion: the load is the rig's Coulomb friction, regularised as
  ``t_l tanh(phi/phi_eps)`` (``phi_eps`` = 1e-3, i.e. 0.24 rad/s).  For
  ``phi >> phi_eps`` (all of the thesis's runs) it is the thesis's constant ``t_l``;
  in the null region it keeps a stopped motor stopped instead of driving it backwards.
* pressures below tank pressure -- the thesis's equations have no floor, and the
  default (``cavitation=False``) is those equations exactly: near the new
  configuration's resonance the inlet chamber dips to -0.1 to -0.25 ``P_s``
  (README, "Where the model and the thesis differ").  ``cavitation=True`` is an
  option, off by default, that floors both chambers at vacuum: below tank
  pressure the oil releases air and its effective bulk modulus collapses, so a
  *falling* pressure's rate is scaled by ``clip((p - p_cav) / (0 - p_cav), 0, 1)``
  and can never pass ``p_cav = -14.7 psi / P_s``; a step that overshoots it by
  truncation error is projected back onto it.  Pressures above 0 are untouched.
  It lowers the new configuration's resonance from ``w*`` ~0.46 to ~0.33 at the
  thesis's input.  Off is exactly off: the rates are not scaled at all.
* ``t_dcv`` -- DCV switching delay (appendix I.6: 4-12 ms, about 8 ms =
  ``t*`` 1.11).  0 (default) is the thesis's ideal switch, ``route = sign(x_v)``.
  Otherwise the route follows ``sign(x_v)`` once it has differed for ``t_dcv``
  (timed over accepted steps, capped at ``t_dcv / 4``: the switch lands within
  one step, i.e. 25 % of the delay, of its exact time);
  meanwhile the servovalve still feeds the old chamber, and the pressure shock at
  the change-over (appendix III) follows from the equations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from servo_env.model.orifice import orifice_flow, relief_drop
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
    command,
)

# LLVM may contract a*b+c into FMAs and use reciprocals; it may NOT assume finite values
# (no "nnan"/"ninf"), so the non-finite checks stay real, nor reassociate ("reassoc"),
# which would let a vectorised lane round differently from a scalar one.
FASTMATH = {"contract", "arcp", "nsz", "afn"}


@njit(cache=True, inline="always", error_model="numpy")
def coulomb_sign(phi: float, phi_eps: float) -> float:
    """``tanh(phi / phi_eps)``, the regularised sign of the Coulomb load.

    ``tanh`` is 1.0 in double precision once ``|phi / phi_eps| > 19.1``, so off the
    null region the call (and the division) is skipped.
    """
    lim = 20.0 * phi_eps
    return 1.0 if phi > lim else (-1.0 if phi < -lim else math.tanh(phi / phi_eps))


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def rhs_core(
    xv,
    p1,
    p2,
    phi,
    i,
    sat,
    alpha,
    gamma,
    c_im,
    c_em,
    t_l,
    tau_v,
    x0,
    p_r,
    config,
    delta,
    t_dcv,
    p_cav,
    cav,
    route,
):
    """``dy/dt*`` of one plant (module docstring), as a tuple, from scalars.

    ``i`` is the servovalve current at this time (:func:`loop_current` of the command;
    the command itself in open loop) and ``sat = coulomb_sign(phi, phi_eps)``; both
    are passed in so that this function holds no call LLVM cannot vectorise.  Each
    chamber's flow is one orifice, ``q = sqrt2 c s(d)``, whose coefficient ``c`` and
    drop ``d`` are selected from the table in the module docstring (a relief valve's
    drop is ``max(p - p_r, 0)``), so every branch is a select.  ``cav > 0`` applies
    the optional vacuum floor (:func:`cavitation`); otherwise the rates are the
    thesis's, untouched.
    """
    if t_dcv <= 0.0:
        route = 1.0 if xv >= 0.0 else -1.0
    a = abs(xv)
    if config == CONVENTIONAL:
        c1 = xv
        c2 = xv
        d1 = 1.0 - p1 if xv >= 0.0 else p1
        d2 = p2 if xv >= 0.0 else 1.0 - p2
    else:
        c1 = a if route > 0.0 else -x0
        c2 = x0 if route > 0.0 else -a
        d1 = 1.0 - p1 if route > 0.0 else relief_drop(p1 - p_r)
        d2 = relief_drop(p2 - p_r) if route > 0.0 else 1.0 - p2
    q1 = orifice_flow(c1, d1, delta)
    q2 = orifice_flow(c2, d2, delta)
    # (alpha/2)(q - phi - (c_im/alpha) dp - (c_em/alpha) p), multiplied out: this runs
    # ~10^9 times a training run, and divisions cost.
    leak_i = c_im * (p1 - p2)
    r1 = 0.5 * (alpha * (q1 - phi) - leak_i - c_em * p1)
    r2 = 0.5 * (alpha * (phi - q2) + leak_i - c_em * p2)
    if cav > 0.0:
        r1 = cavitation(r1, p1, p_cav)
        r2 = cavitation(r2, p2, p_cav)
    return ((i - xv) / tau_v, r1, r2, (p1 - p2 - gamma * phi - t_l * sat) / alpha)


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def loop_current(v_i: float, phi: float, eps_inv: float) -> float:
    """Servovalve current ``i`` from the command ``v_i`` and the speed ``phi`` (eq. 5.6).

    Open loop (``eps_inv = 1/eps = 0``, eq. 5.7): ``i = v_i``, untouched, so the
    thesis's runs keep their bits.  Closed loop: ``i = clip((1 + 1/eps) v_i - phi/eps,
    -1, 1)``, eq. 5.6 solved for ``i``.  The clip is the servo amplifier's limit at the
    torque motor's rated current ``I_max`` (``|i| <= 1``, thesis section 5.3): the
    thesis does not say what the amplifier does beyond it, and we take the simplest
    amplifier that protects the torque motor, a hard current limit.  The
    open-loop command keeps its own range (``|v_i| <= 1.5``, ``signals.pack_input``).
    """
    ic = min(max((1.0 + eps_inv) * v_i - eps_inv * phi, -1.0), 1.0)
    return ic if eps_inv > 0.0 else v_i


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def cavitation(rate: float, p: float, p_cav: float) -> float:
    """A falling pressure's rate, scaled by ``clip((p - p_cav) / (0 - p_cav), 0, 1)``.

    The division is written as a product with the reciprocal: ``FASTMATH`` allows LLVM
    that rewrite (``arcp``), and it made it in the integrator's vector lanes but not in
    its scalar path, so a plant's result depended on its batch.  Spelled out, both paths
    round alike.
    """
    f = min(max((p - p_cav) * (1.0 / (-p_cav)), 0.0), 1.0)
    return rate * f if rate < 0.0 else rate


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def rhs(t, y, prm, inp, route, dy):
    """Right-hand side ``dy/dt*`` of one plant (module docstring); writes ``dy``.

    ``prm`` and ``inp`` are one row of the parameter and input arrays; ``route`` is the
    DCV route (+1/-1), used only if ``t_dcv > 0``.
    """
    d = rhs_core(
        y[X_V],
        y[P1],
        y[P2],
        y[PHI],
        loop_current(command(t, inp), y[PHI], prm[P_EPS_INV]),
        coulomb_sign(y[PHI], prm[P_PHI_EPS]),
        prm[P_ALPHA],
        prm[P_GAMMA],
        prm[P_CIM],
        prm[P_CEM],
        prm[P_TL],
        prm[P_TAUV],
        prm[P_X0],
        prm[P_PR],
        prm[P_CONFIG],
        prm[P_DELTA],
        prm[P_TDCV],
        prm[P_PCAV],
        prm[P_CAVITATION],
        route,
    )
    dy[X_V], dy[P1], dy[P2], dy[PHI] = d


@njit(cache=True)
def rhs_batch(t, y, prm, inp, route):
    """``dy/dt*`` for a batch: ``y`` ``(n, 4)``; ``route`` ``(n,)`` used only if ``t_dcv > 0``."""
    dy = np.empty_like(y)
    for b in range(y.shape[0]):
        rhs(t[b], y[b], prm[b], inp[b], route[b], dy[b])
    return dy
