"""The batched plant core: both configurations, one set of equations, one integrator.

State ``y = (x_v, p1, p2, phi)`` of each plant, in ``t* = omega_h t`` (``MODEL.md``,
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

Modelling choices the thesis leaves open (each a column of the parameter array,
so it can be varied and shown not to matter):

* ``delta`` -- regularisation of ``sqrt`` near zero drop, ``orifice.DELTA``.
* reverse flow -- servovalve edges pass it, the relief valve does not (``orifice.py``).
* ``t_l`` opposes motion: the load is the rig's Coulomb friction, regularised as
  ``t_l tanh(phi/phi_eps)`` (``phi_eps`` = 1e-3, i.e. 0.24 rad/s).  For
  ``phi >> phi_eps`` (all of the thesis's runs) it is the thesis's constant ``t_l``;
  in the null region it keeps a stopped motor stopped instead of driving it backwards.
* cavitation -- below tank pressure the oil releases air and its effective bulk
  modulus collapses: a *falling* pressure's rate is scaled by
  ``clip((p - p_cav) / (0 - p_cav), 0, 1)`` so it can never pass
  ``p_cav = -14.7 psi / P_s`` (vacuum); a step that overshoots it by truncation
  error is projected back onto it.  Pressures above 0 are untouched.
* ``t_dcv`` -- DCV switching delay (appendix I.6: 4-12 ms, about 8 ms =
  ``t*`` 1.11).  0 (default) is the thesis's ideal switch, ``route = sign(x_v)``.
  Otherwise the route follows ``sign(x_v)`` once it has differed for ``t_dcv``
  (timed over accepted steps, capped at ``t_dcv / 4``: the switch lands within
  one step, i.e. 25 % of the delay, of its exact time);
  meanwhile the servovalve still feeds the old chamber, and the pressure shock at
  the change-over (appendix III) follows from the equations.

Integration: an adaptive Dormand-Prince 5(4) method per plant (FSAL, PI-free
elementary step control), compiled with numba and run in parallel over the
batch; samples between steps come from cubic Hermite interpolation.  Its
accuracy against ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-9) is a test.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .orifice import DELTA, orifice_flow, relief_flow
from .params import PlantParams, check_finite
from .signals import IN_W, N_INPUT, command

CONVENTIONAL, NEW = 0, 1
CONFIGS = {"conventional": CONVENTIONAL, "new": NEW}

# Parameter-array columns.
(P_ALPHA, P_GAMMA, P_CIM, P_CEM, P_TL, P_TAUV, P_X0, P_PR, P_CONFIG, P_DELTA,
 P_PHI_EPS, P_TDCV, P_PCAV) = range(13)
N_PARAM = 13
# State columns.
X_V, P1, P2, PHI = range(4)
N_STATE = 4
# Auxiliary (discrete) state columns: DCV route, time the route has been wrong, last step.
A_ROUTE, A_TIMER, A_H = range(3)
N_AUX = 3

# LLVM may contract a*b+c into FMAs, reassociate and use reciprocals; it may NOT
# assume finite values (no "nnan"/"ninf"), so the non-finite checks stay real.
FASTMATH = {"contract", "arcp", "reassoc", "nsz", "afn"}

PHI_EPS = 1e-3
P_CAV = -14.6959 / 1000.0  # vacuum, as a fraction of P_s = 1000 psi (gauge)


def config_code(config) -> np.ndarray:
    """``'conventional'``/``'new'`` (or codes 0/1, or an array of either) -> float codes."""
    if isinstance(config, str):
        if config not in CONFIGS:
            raise ValueError(f"config must be one of {sorted(CONFIGS)}; got {config!r}")
        return np.asarray(float(CONFIGS[config]))
    arr = np.asarray(config)
    if arr.dtype.kind in "US":
        bad = [c for c in np.unique(arr) if c not in CONFIGS]
        if bad:
            raise ValueError(f"config must be one of {sorted(CONFIGS)}; got {bad[0]!r}")
        return np.vectorize(CONFIGS.get, otypes=[float])(arr)
    arr = arr.astype(float)
    if not np.all(np.isin(arr, [0.0, 1.0])):
        raise ValueError("config codes must be 0 (conventional) or 1 (new)")
    return arr


def pack_params(n: int, params: PlantParams | None = None, *, config="new", x0=0.379,
                p_r=0.1, delta=DELTA, phi_eps=PHI_EPS, t_dcv=0.0, p_cav=P_CAV) -> np.ndarray:
    """Build a validated ``(n, N_PARAM)`` parameter array; every field broadcasts over ``n``.

    Valid ranges (``ValueError`` otherwise, naming the argument): ``x0 > 0``,
    ``0 <= p_r < 1``, ``delta > 0``, ``phi_eps > 0``, ``t_dcv >= 0``, ``p_cav < 0``,
    and those of :class:`PlantParams`.
    """
    params = PlantParams() if params is None else params
    params.validate()
    out = np.empty((n, N_PARAM))
    out[:, P_ALPHA] = params.alpha
    out[:, P_GAMMA] = params.gamma
    out[:, P_CIM] = params.c_im
    out[:, P_CEM] = params.c_em
    out[:, P_TL] = params.t_l
    out[:, P_TAUV] = params.tau_v
    out[:, P_X0] = check_finite("x0", x0, 0.0, lo_open=True)
    out[:, P_PR] = check_finite("p_r", p_r, 0.0, 1.0, hi_open=True)
    out[:, P_CONFIG] = config_code(config)
    out[:, P_DELTA] = check_finite("delta", delta, 0.0, 0.1, lo_open=True)
    out[:, P_PHI_EPS] = check_finite("phi_eps", phi_eps, 0.0, 0.1, lo_open=True)
    out[:, P_TDCV] = check_finite("t_dcv", t_dcv, 0.0, 10.0)
    out[:, P_PCAV] = check_finite("p_cav", p_cav, -1.0, 0.0, hi_open=True)
    return out


@njit(cache=True, inline="always")
def _cavitation(rate: float, p: float, p_cav: float) -> float:
    if rate < 0.0 and p < 0.0:
        f = (p - p_cav) / (-p_cav)
        return rate * (f if f > 0.0 else 0.0)
    return rate


@njit(cache=True, inline="always", fastmath=FASTMATH)
def rhs(t, y, prm, inp, route, dy):
    """Right-hand side ``dy/dt*`` of one plant (module docstring); writes ``dy``."""
    xv = y[X_V]
    p1 = y[P1]
    p2 = y[P2]
    phi = y[PHI]
    alpha = prm[P_ALPHA]
    delta = prm[P_DELTA]
    i = command(t, inp)
    dy[X_V] = (i - xv) / prm[P_TAUV]
    if prm[P_CONFIG] == CONVENTIONAL:
        if xv >= 0.0:
            q1 = orifice_flow(xv, 1.0 - p1, delta)
            q2 = orifice_flow(xv, p2, delta)
        else:
            q1 = orifice_flow(xv, p1, delta)
            q2 = orifice_flow(xv, 1.0 - p2, delta)
    else:
        if prm[P_TDCV] <= 0.0:
            route = 1.0 if xv >= 0.0 else -1.0
        a = abs(xv)
        if route > 0.0:
            q1 = orifice_flow(a, 1.0 - p1, delta)
            q2 = relief_flow(prm[P_X0], p2 - prm[P_PR], delta)
        else:
            q1 = -relief_flow(prm[P_X0], p1 - prm[P_PR], delta)
            q2 = -orifice_flow(a, 1.0 - p2, delta)
    # (alpha/2)(q - phi - (c_im/alpha) dp - (c_em/alpha) p), multiplied out: this runs
    # ~10^9 times a training run, and divisions cost.
    leak_i = prm[P_CIM] * (p1 - p2)
    r1 = 0.5 * (alpha * (q1 - phi) - leak_i - prm[P_CEM] * p1)
    r2 = 0.5 * (alpha * (phi - q2) + leak_i - prm[P_CEM] * p2)
    dy[P1] = _cavitation(r1, p1, prm[P_PCAV])
    dy[P2] = _cavitation(r2, p2, prm[P_PCAV])
    # tanh(phi/phi_eps) is 1.0 in double precision once |phi/phi_eps| > 19.1: skip the
    # call (and the division) off the null region.
    lim = 20.0 * prm[P_PHI_EPS]
    sat = 1.0 if phi > lim else (-1.0 if phi < -lim else math.tanh(phi / prm[P_PHI_EPS]))
    load = prm[P_TL] * sat
    dy[PHI] = (p1 - p2 - prm[P_GAMMA] * phi - load) / alpha


# Dormand-Prince 5(4) tableau.
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200,
                                22 / 525, -1 / 40)

FAIL_OK, FAIL_STEP, FAIL_NONFINITE = 0, 1, 2


@njit(cache=True, fastmath=FASTMATH)
def _simulate_one(y, aux, t0, dt, m, prm, inp, rtol, atol, hmax_user, out, stats):
    """Integrate one plant from ``t0`` to ``t0 + m dt``, sampling ``y`` at ``t0 + (j+1) dt``."""
    n = N_STATE
    k = np.empty((7, n))
    ytmp = np.empty(n)
    ynew = np.empty(n)
    t = t0
    t_end = t0 + m * dt
    w = inp[IN_W]
    hmax = hmax_user
    if w > 0.0:
        hmax = min(hmax, 2.0 * math.pi / w / 24.0)  # resolve the input's own cycle
    t_dcv = prm[P_TDCV]
    if t_dcv > 0.0:
        hmax = min(hmax, 0.25 * t_dcv)
    h = aux[A_H]
    if not (h > 0.0):
        h = 0.01
    h = min(h, hmax)
    route = aux[A_ROUTE]
    pc = prm[P_PCAV]
    rhs(t, y, prm, inp, route, k[0])
    j = 0
    nsteps = 0
    nrej = 0
    hmin = 1e-12 * max(1.0, abs(t_end))
    while j < m:
        if t + h >= t_end:
            h = t_end - t
        hit_end = t + h >= t_end
        for q in range(n):
            ytmp[q] = y[q] + h * _A21 * k[0, q]
        rhs(t + _C2 * h, ytmp, prm, inp, route, k[1])
        for q in range(n):
            ytmp[q] = y[q] + h * (_A31 * k[0, q] + _A32 * k[1, q])
        rhs(t + _C3 * h, ytmp, prm, inp, route, k[2])
        for q in range(n):
            ytmp[q] = y[q] + h * (_A41 * k[0, q] + _A42 * k[1, q] + _A43 * k[2, q])
        rhs(t + _C4 * h, ytmp, prm, inp, route, k[3])
        for q in range(n):
            ytmp[q] = y[q] + h * (_A51 * k[0, q] + _A52 * k[1, q] + _A53 * k[2, q]
                                  + _A54 * k[3, q])
        rhs(t + _C5 * h, ytmp, prm, inp, route, k[4])
        for q in range(n):
            ytmp[q] = y[q] + h * (_A61 * k[0, q] + _A62 * k[1, q] + _A63 * k[2, q]
                                  + _A64 * k[3, q] + _A65 * k[4, q])
        rhs(t + h, ytmp, prm, inp, route, k[5])
        for q in range(n):
            ynew[q] = y[q] + h * (_B1 * k[0, q] + _B3 * k[2, q] + _B4 * k[3, q]
                                  + _B5 * k[4, q] + _B6 * k[5, q])
        rhs(t + h, ynew, prm, inp, route, k[6])
        err = 0.0
        for q in range(n):
            e = h * (_E1 * k[0, q] + _E3 * k[2, q] + _E4 * k[3, q] + _E5 * k[4, q]
                     + _E6 * k[5, q] + _E7 * k[6, q])
            sc = atol + rtol * max(abs(y[q]), abs(ynew[q]))
            err += (e / sc) ** 2
        err = math.sqrt(err / n)
        if not math.isfinite(err):
            err = 1e10
        if err <= 1.0:
            t_new = t_end if hit_end else t + h
            # The exact solution never passes vacuum (the rate vanishes there); a step
            # can, by its truncation error (~1e-6), so the state is projected back.
            projected = ynew[P1] < pc or ynew[P2] < pc
            if projected:
                ynew[P1] = max(ynew[P1], pc)
                ynew[P2] = max(ynew[P2], pc)
            # Samples inside (t, t_new]: cubic Hermite through y, k0 and ynew, k6.
            while j < m:
                ts = t0 + (j + 1) * dt
                if j == m - 1:
                    ts = t_end
                if ts > t_new:
                    break
                s = (ts - t) / h
                h00 = (1 + 2 * s) * (1 - s) ** 2
                h10 = s * (1 - s) ** 2
                h01 = s * s * (3 - 2 * s)
                h11 = s * s * (s - 1)
                for q in range(n):
                    out[j, q] = (h00 * y[q] + h10 * h * k[0, q] + h01 * ynew[q]
                                 + h11 * h * k[6, q])
                out[j, P1] = max(out[j, P1], pc)
                out[j, P2] = max(out[j, P2], pc)
                j += 1
            t = t_new
            for q in range(n):
                y[q] = ynew[q]
                k[0, q] = k[6, q]
            if projected:
                rhs(t, y, prm, inp, route, k[0])
            nsteps += 1
            if t_dcv > 0.0:
                target = 1.0 if y[X_V] >= 0.0 else -1.0
                if target != route:
                    aux[A_TIMER] += h
                    if aux[A_TIMER] >= t_dcv:
                        route = target
                        aux[A_TIMER] = 0.0
                        rhs(t, y, prm, inp, route, k[0])
                else:
                    aux[A_TIMER] = 0.0
            else:
                route = 1.0 if y[X_V] >= 0.0 else -1.0
            fac = 0.9 * err ** -0.2 if err > 1e-10 else 5.0
            h_next = h * min(5.0, max(0.2, fac))
            if not hit_end:
                aux[A_H] = h_next
            h = min(h_next, hmax)
        else:
            nrej += 1
            h = h * max(0.1, 0.9 * err ** -0.2)
            if h < hmin:
                stats[0] = FAIL_STEP
                break
    for q in range(n):
        if not math.isfinite(y[q]):
            stats[0] = FAIL_NONFINITE
    aux[A_ROUTE] = route
    stats[1] += nsteps
    stats[2] += nrej


@njit(cache=True, parallel=True)
def _simulate_batch(y, aux, t0, dt, m, prm, inp, rtol, atol, hmax, out, stats):
    for b in prange(y.shape[0]):
        _simulate_one(y[b], aux[b], t0[b], dt[b], m, prm[b], inp[b], rtol, atol, hmax,
                      out[b], stats[b])


@njit(cache=True)
def rhs_batch(t, y, prm, inp, route):
    """``dy/dt*`` for a batch: ``y`` ``(n, 4)``; ``route`` ``(n,)`` used only if ``t_dcv > 0``."""
    dy = np.empty_like(y)
    for b in range(y.shape[0]):
        rhs(t[b], y[b], prm[b], inp[b], route[b], dy[b])
    return dy


class IntegrationError(RuntimeError):
    """The integrator could not advance a plant (step collapse or a non-finite state)."""


class PlantState:
    """State of a batch of plants: continuous ``y`` ``(n, 4)``, discrete ``aux``, time ``t``.

    ``y`` columns are ``x_v, p1, p2, phi``; ``aux`` holds the DCV route (+1/-1), its
    switching timer and the integrator's last step size (a warm start).
    """

    def __init__(self, y, t=0.0):
        y = np.array(y, dtype=float, ndmin=2)
        if y.shape[1] != N_STATE:
            raise ValueError(f"y must have shape (n, {N_STATE}); got {y.shape}")
        check_finite("y", y)
        self.y = y
        self.t = np.broadcast_to(np.asarray(t, dtype=float), (len(y),)).copy()
        self.aux = np.zeros((len(y), N_AUX))
        self.aux[:, A_ROUTE] = np.where(y[:, X_V] >= 0, 1.0, -1.0)

    def __len__(self):
        return len(self.y)

    def copy(self) -> PlantState:
        s = PlantState.__new__(PlantState)
        s.y, s.t, s.aux = self.y.copy(), self.t.copy(), self.aux.copy()
        return s

    def take(self, idx) -> PlantState:
        s = PlantState.__new__(PlantState)
        s.y, s.t, s.aux = self.y[idx].copy(), self.t[idx].copy(), self.aux[idx].copy()
        return s


RTOL, ATOL = 1e-7, 1e-9


def simulate(state: PlantState, prm: np.ndarray, inp: np.ndarray, duration, n_samples: int,
             *, rtol: float = RTOL, atol: float = ATOL, hmax: float = 0.5,
             out: np.ndarray | None = None) -> np.ndarray:
    """Advance every plant of ``state`` by ``duration`` (t*), in place, in parallel.

    Returns samples ``(n, n_samples, 4)`` of ``y`` at ``t + (j + 1) duration / n_samples``
    (the last one is the new state).  ``duration`` may differ per plant.  Raises
    :class:`IntegrationError` naming the plants whose state could not be advanced;
    their state is then left as it was.
    """
    n = len(state)
    if prm.shape != (n, N_PARAM) or inp.shape != (n, N_INPUT):
        raise ValueError(f"prm must be ({n}, {N_PARAM}) and inp ({n}, {N_INPUT}); "
                         f"got {prm.shape} and {inp.shape}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1; got {n_samples}")
    dur = check_finite("duration", np.broadcast_to(duration, (n,)), 0.0, lo_open=True)
    if out is None:
        out = np.empty((n, n_samples, N_STATE))
    stats = np.zeros((n, 3), dtype=np.int64)
    y_new = state.y.copy()
    aux_new = state.aux.copy()
    _simulate_batch(y_new, aux_new, state.t, dur / n_samples, n_samples, prm, inp, rtol, atol,
                    hmax, out, stats)
    bad = np.flatnonzero(stats[:, 0] != FAIL_OK)
    if bad.size:
        raise IntegrationError(f"integration failed for plants {bad[:10].tolist()} "
                               f"(codes {stats[bad[:10], 0].tolist()}); state unchanged")
    state.y[:] = y_new
    state.aux[:] = aux_new
    state.t += dur
    simulate.last_stats = stats
    return out
