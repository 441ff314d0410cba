"""The integrator's kernel: Dormand-Prince 5(4) in numba, plants side by side in lanes.

Each thread takes a chunk of the batch (:func:`_simulate_batch`) and integrates 8 to 16
of its plants side by side (:data:`LANES`, :func:`_simulate_chunk`): every lane has its
own step, error test and samples, but the stages of all lanes are evaluated in one loop
that LLVM vectorises, and a lane whose plant is done takes the next.  That needs the
right-hand side to be branch-free (``equations.rhs_core``) and the command's ``sin`` to
come from the lane's ``sin``/``cos`` by angle addition (:func:`_sincos_small`).  No
reassociation is allowed, so a plant's result is the same bits whichever lane it runs
in.  ``integrator.simulate`` is the checked entry point; nothing else calls these.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from servo_env.model.equations import (
    FASTMATH,
    coulomb_sign,
    loop_current,
    rhs,
    rhs_core,
)
from servo_env.model.packing import (
    A_H,
    A_ROUTE,
    A_TIMER,
    N_PARAM,
    N_STATE,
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
    N_INPUT,
    command_value,
)

# Dormand-Prince 5(4) tableau.  Row s of _A gives stage s's state y + h sum_r A[s, r] k_r;
# row 6 is the 5th-order solution (FSAL: stage 6 is f at the new point).  _E are the
# weights of the embedded error estimate.
_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    ]
)
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])

FAIL_OK, FAIL_STEP, FAIL_NONFINITE = 0, 1, 2

# Plants integrated side by side in one thread's lane loops: 8 to 16 doubles, one or two
# AVX-512 registers.  More lanes hide more latency; but when the queue runs dry, lanes
# idle until the chunk's slowest plant is done, so a chunk gives each lane at least
# PLANTS_PER_LANE plants (the lane counts were chosen by bench/bench_plant.py).
LANES_MIN, LANES = 8, 16
PLANTS_PER_LANE = 8


# A step never turns the input's phase by more than 2 pi / 24 (see _load_lane).
_CYCLE_STEPS = 24.0


@njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _sincos_small(x: float):
    """``(sin x, cos x)`` by their Taylor series, for ``|x| <= 2 pi / 24``.

    The first omitted terms, ``x**15 / 15!`` and ``x**16 / 16!``, are below 3e-21 there,
    far under the rounding error of the result.  ``math.sin`` is a libm call, which LLVM
    cannot vectorise; this polynomial it can.
    """
    x2 = x * x
    s = x * (
        1.0
        - x2
        / 6.0
        * (
            1.0
            - x2
            / 20.0
            * (
                1.0
                - x2
                / 42.0
                * (1.0 - x2 / 72.0 * (1.0 - x2 / 110.0 * (1.0 - x2 / 156.0 * (1.0 - x2 / 210.0))))
            )
        )
    )
    c = 1.0 - x2 / 2.0 * (
        1.0
        - x2
        / 12.0
        * (
            1.0
            - x2
            / 30.0
            * (
                1.0
                - x2
                / 56.0
                * (1.0 - x2 / 90.0 * (1.0 - x2 / 132.0 * (1.0 - x2 / 182.0 * (1.0 - x2 / 240.0))))
            )
        )
    )
    return s, c


# Rows of a chunk's per-lane scalar work array.
(
    _W_T,
    _W_H,
    _W_SIN,
    _W_COS,
    _W_SAT,
    _W_ROUTE,
    _W_ERR,
    _W_TEND,
    _W_HMAX,
    _W_HMIN,
    _W_TIMER,
    _W_I,
) = range(12)
_N_W = 12


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _lane_k0(ln, b, Y, K, lw, prm, inp):
    """``K[0] = f(t, y)`` of one lane by the scalar ``rhs``.

    At a load, or after ``y`` or the route jumped (a projection onto vacuum, a DCV
    change-over).
    """
    yv = np.empty(N_STATE)
    dy = np.empty(N_STATE)
    for q in range(N_STATE):
        yv[q] = Y[q, ln]
    rhs(lw[_W_T, ln], yv, prm[b], inp[b], lw[_W_ROUTE, ln], dy)
    for q in range(N_STATE):
        K[0, q, ln] = dy[q]


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _load_lane(ln, b, y, aux, t0, dt, m, prm, inp, hmax_user, Y, K, lw, P, In):
    """Put plant ``b`` into lane ``ln``: its state, parameters, input and first stage."""
    for q in range(N_STATE):
        Y[q, ln] = y[b, q]
    for c in range(N_PARAM):
        P[c, ln] = prm[b, c]
    for c in range(N_INPUT):
        In[c, ln] = inp[b, c]
    t = t0[b]
    t_end = t + m * dt[b]
    hmax = hmax_user
    w = abs(inp[b, IN_W])
    if w > 0.0:
        # Resolve the input's own cycle; this also keeps _sincos_small in range.
        hmax = min(hmax, 2.0 * math.pi / w / _CYCLE_STEPS)
    t_dcv = prm[b, P_TDCV]
    if t_dcv > 0.0:
        hmax = min(hmax, 0.25 * t_dcv)
    h = aux[b, A_H]
    if not (h > 0.0):
        h = 0.01
    theta = inp[b, IN_W] * t + inp[b, IN_PHASE]
    lw[_W_T, ln] = t
    lw[_W_H, ln] = min(h, hmax)
    lw[_W_SIN, ln] = math.sin(theta)
    lw[_W_COS, ln] = math.cos(theta)
    lw[_W_ROUTE, ln] = aux[b, A_ROUTE]
    lw[_W_TEND, ln] = t_end
    lw[_W_HMAX, ln] = hmax
    lw[_W_HMIN, ln] = 1e-12 * max(1.0, abs(t_end))
    lw[_W_TIMER, ln] = aux[b, A_TIMER]
    _lane_k0(ln, b, Y, K, lw, prm, inp)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _simulate_chunk(lo, hi, y, aux, t0, dt, m, prm, inp, rtol, atol, hmax_user, out, stats):
    """Integrate plants ``lo..hi-1``, each from ``t0`` to ``t0 + m dt``, in up to ``LANES`` lanes.

    Each lane runs its own adaptive Dormand-Prince 5(4) integration (its own step,
    error test and samples); the lanes share only the loops that evaluate the stages,
    which LLVM vectorises across them.  A lane whose plant is done takes the next one,
    so lanes stay busy however different the plants' step counts are.  The hot loops
    call no function that takes an array: numba would reference-count it, with atomic
    instructions, at every call.
    """
    n = N_STATE
    nl = min(hi - lo, max(LANES_MIN, min(LANES, (hi - lo) // PLANTS_PER_LANE)))
    Y = np.empty((n, nl))
    YT = np.empty((n, nl))  # a stage's state; after stage 6, the new solution
    K = np.empty((7, n, nl))
    P = np.empty((N_PARAM, nl))
    In = np.empty((N_INPUT, nl))
    lw = np.zeros((_N_W, nl))
    plant_of = np.full(nl, -1, dtype=np.int64)
    jnext = np.zeros(nl, dtype=np.int64)
    nxt = lo
    for ln in range(nl):
        _load_lane(ln, nxt, y, aux, t0, dt, m, prm, inp, hmax_user, Y, K, lw, P, In)
        plant_of[ln] = nxt
        nxt += 1
    active = nl
    closed = False  # any plant of the chunk in closed loop (eq. 5.6)
    for b in range(lo, hi):
        if prm[b, P_EPS_INV] > 0.0:
            closed = True
    while active > 0:
        for ln in range(nl):
            if lw[_W_T, ln] + lw[_W_H, ln] >= lw[_W_TEND, ln]:
                lw[_W_H, ln] = lw[_W_TEND, ln] - lw[_W_T, ln]
        for s in range(1, 7):
            # Stage s's state, y + h sum_r A[s, r] k_r: one loop nest per stage (a loop
            # per term would cost a loop entry, with its alias checks, per term).
            if s == 1:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (_A[1, 0] * K[0, q, ln])
            elif s == 2:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (
                            _A[2, 0] * K[0, q, ln] + _A[2, 1] * K[1, q, ln]
                        )
            elif s == 3:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (
                            _A[3, 0] * K[0, q, ln] + _A[3, 1] * K[1, q, ln] + _A[3, 2] * K[2, q, ln]
                        )
            elif s == 4:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (
                            _A[4, 0] * K[0, q, ln]
                            + _A[4, 1] * K[1, q, ln]
                            + _A[4, 2] * K[2, q, ln]
                            + _A[4, 3] * K[3, q, ln]
                        )
            elif s == 5:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (
                            _A[5, 0] * K[0, q, ln]
                            + _A[5, 1] * K[1, q, ln]
                            + _A[5, 2] * K[2, q, ln]
                            + _A[5, 3] * K[3, q, ln]
                            + _A[5, 4] * K[4, q, ln]
                        )
            else:
                for q in range(n):
                    for ln in range(nl):
                        YT[q, ln] = Y[q, ln] + lw[_W_H, ln] * (
                            _A[6, 0] * K[0, q, ln]
                            + _A[6, 2] * K[2, q, ln]
                            + _A[6, 3] * K[3, q, ln]
                            + _A[6, 4] * K[4, q, ln]
                            + _A[6, 5] * K[5, q, ln]
                        )
            for ln in range(nl):
                lw[_W_SAT, ln] = coulomb_sign(YT[PHI, ln], P[P_PHI_EPS, ln])
            c = _C[s]
            for ln in range(nl):
                # sin(w (t + c h) + phase) by angle addition from the lane's sin, cos at t.
                tau = c * lw[_W_H, ln]
                sx, cx = _sincos_small(In[IN_W, ln] * tau)
                lw[_W_I, ln] = command_value(
                    lw[_W_T, ln] + tau,
                    lw[_W_SIN, ln] * cx + lw[_W_COS, ln] * sx,
                    In[IN_KIND, ln],
                    In[IN_OFF, ln],
                    In[IN_AMP, ln],
                    In[IN_OFF_RATE, ln],
                    In[IN_AMP_RATE, ln],
                    In[IN_T_REF, ln],
                )
            if closed:
                # In its own loop: a select on the speed inside the rates' loop stops
                # LLVM vectorising it, open-loop batches included (1.6x the time).
                for ln in range(nl):
                    lw[_W_I, ln] = loop_current(lw[_W_I, ln], YT[PHI, ln], P[P_EPS_INV, ln])
            for ln in range(nl):
                d0, d1, d2, d3 = rhs_core(
                    YT[X_V, ln],
                    YT[P1, ln],
                    YT[P2, ln],
                    YT[PHI, ln],
                    lw[_W_I, ln],
                    lw[_W_SAT, ln],
                    P[P_ALPHA, ln],
                    P[P_GAMMA, ln],
                    P[P_CIM, ln],
                    P[P_CEM, ln],
                    P[P_TL, ln],
                    P[P_TAUV, ln],
                    P[P_X0, ln],
                    P[P_PR, ln],
                    P[P_CONFIG, ln],
                    P[P_DELTA, ln],
                    P[P_TDCV, ln],
                    P[P_PCAV, ln],
                    P[P_CAVITATION, ln],
                    lw[_W_ROUTE, ln],
                )
                K[s, X_V, ln] = d0
                K[s, P1, ln] = d1
                K[s, P2, ln] = d2
                K[s, PHI, ln] = d3
        for ln in range(nl):
            err = 0.0
            for q in range(n):
                e = lw[_W_H, ln] * (
                    _E[0] * K[0, q, ln]
                    + _E[2] * K[2, q, ln]
                    + _E[3] * K[3, q, ln]
                    + _E[4] * K[4, q, ln]
                    + _E[5] * K[5, q, ln]
                    + _E[6] * K[6, q, ln]
                )
                sc = atol + rtol * max(abs(Y[q, ln]), abs(YT[q, ln]))
                err += (e / sc) ** 2
            err = math.sqrt(err / n)
            lw[_W_ERR, ln] = err if math.isfinite(err) else 1e10
        # Accept or reject each lane's step (scalar code: branches, samples, switching).
        for ln in range(nl):
            b = plant_of[ln]
            if b < 0:
                continue
            err = lw[_W_ERR, ln]
            h = lw[_W_H, ln]
            done = False
            if err > 1.0:
                stats[b, 2] += 1
                h = h * max(0.1, 0.9 * err**-0.2)
                lw[_W_H, ln] = h
                if h < lw[_W_HMIN, ln]:
                    stats[b, 0] = FAIL_STEP
                    done = True
            else:
                t = lw[_W_T, ln]
                t_end = lw[_W_TEND, ln]
                # Without the vacuum floor no pressure is clipped (-inf is no floor).
                pc = P[P_PCAV, ln] if P[P_CAVITATION, ln] > 0.0 else -math.inf
                hit_end = t + h >= t_end
                t_new = t_end if hit_end else t + h
                # With the floor the exact solution never passes vacuum (the rate vanishes
                # there); a step can, by its truncation error (~1e-6), so the state is
                # projected back.
                refresh = YT[P1, ln] < pc or YT[P2, ln] < pc
                YT[P1, ln] = max(YT[P1, ln], pc)
                YT[P2, ln] = max(YT[P2, ln], pc)
                # Samples inside (t, t_new]: cubic Hermite through y, k0 and ynew, k6.
                j = jnext[ln]
                while j < m:
                    ts = t_end if j == m - 1 else t0[b] + (j + 1) * dt[b]
                    if ts > t_new:
                        break
                    u = (ts - t) / h
                    h00 = (1 + 2 * u) * (1 - u) ** 2
                    h10 = u * (1 - u) ** 2
                    h01 = u * u * (3 - 2 * u)
                    h11 = u * u * (u - 1)
                    for q in range(n):
                        out[b, j, q] = (
                            h00 * Y[q, ln]
                            + h10 * h * K[0, q, ln]
                            + h01 * YT[q, ln]
                            + h11 * h * K[6, q, ln]
                        )
                    out[b, j, P1] = max(out[b, j, P1], pc)
                    out[b, j, P2] = max(out[b, j, P2], pc)
                    j += 1
                jnext[ln] = j
                # The input's phase turns by w h: sin and cos at t_new by angle addition,
                # renormalised (a Newton step to sin^2 + cos^2 = 1) against drift.
                sx, cx = _sincos_small(In[IN_W, ln] * h)
                sn = lw[_W_SIN, ln] * cx + lw[_W_COS, ln] * sx
                cs = lw[_W_COS, ln] * cx - lw[_W_SIN, ln] * sx
                f = 1.5 - 0.5 * (sn * sn + cs * cs)
                lw[_W_SIN, ln] = sn * f
                lw[_W_COS, ln] = cs * f
                lw[_W_T, ln] = t_new
                for q in range(n):
                    Y[q, ln] = YT[q, ln]
                    K[0, q, ln] = K[6, q, ln]
                stats[b, 1] += 1
                target = 1.0 if Y[X_V, ln] >= 0.0 else -1.0
                t_dcv = P[P_TDCV, ln]
                if t_dcv <= 0.0:
                    lw[_W_ROUTE, ln] = target
                elif target != lw[_W_ROUTE, ln]:
                    lw[_W_TIMER, ln] += h
                    if lw[_W_TIMER, ln] >= t_dcv:
                        lw[_W_ROUTE, ln] = target
                        lw[_W_TIMER, ln] = 0.0
                        refresh = True
                else:
                    lw[_W_TIMER, ln] = 0.0
                if refresh:
                    _lane_k0(ln, b, Y, K, lw, prm, inp)
                fac = 0.9 * err**-0.2 if err > 1e-10 else 5.0
                h_next = h * min(5.0, max(0.2, fac))
                if not hit_end:
                    aux[b, A_H] = h_next
                lw[_W_H, ln] = min(h_next, lw[_W_HMAX, ln])
                done = j >= m
            if done:
                for q in range(n):
                    y[b, q] = Y[q, ln]
                    if not math.isfinite(Y[q, ln]):
                        stats[b, 0] = FAIL_NONFINITE
                aux[b, A_ROUTE] = lw[_W_ROUTE, ln]
                aux[b, A_TIMER] = lw[_W_TIMER, ln]
                if nxt < hi:
                    _load_lane(ln, nxt, y, aux, t0, dt, m, prm, inp, hmax_user, Y, K, lw, P, In)
                    plant_of[ln] = nxt
                    jnext[ln] = 0
                    nxt += 1
                else:
                    plant_of[ln] = -1
                    lw[_W_H, ln] = 0.0
                    active -= 1


@njit(cache=True, parallel=True)
def _simulate_batch(y, aux, t0, dt, m, prm, inp, rtol, atol, hmax, out, stats, n_chunks):
    n = y.shape[0]
    for c in prange(n_chunks):
        _simulate_chunk(
            c * n // n_chunks,
            (c + 1) * n // n_chunks,
            y,
            aux,
            t0,
            dt,
            m,
            prm,
            inp,
            rtol,
            atol,
            hmax,
            out,
            stats,
        )
