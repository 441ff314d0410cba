"""The plant integrator in JAX: the numba kernel's Dormand-Prince 5(4), step for step.

:func:`simulate` advances one plant over ``m`` samples of ``dt`` with the algorithm of
``servo_env.model.integrator._simulate_chunk`` for one lane, inside one
``jax.lax.while_loop`` (``vmap`` it over plants):

* the tableau ``_A``, ``_C``, ``_E`` and the tolerances ``RTOL``, ``ATOL`` are that
  module's own, imported;
* the same step-size control: the error norm ``err = rms(h sum_s E_s k_s / (atol + rtol
  max(|y|, |y_new|)))`` (``1e10`` if not finite), a rejected step shrinks by
  ``max(0.1, 0.9 err**-0.2)``, an accepted one grows by ``min(5, max(0.2, 0.9
  err**-0.2))`` (5 at ``err <= 1e-10``), capped at ``hmax = min(hmax_user, 2 pi / w / 24)``
  (and ``t_dcv / 4``), trimmed to land on the interval's end; a step below ``hmin =
  1e-12 max(1, |t_end|)`` fails;
* the same warm start: the last step proposed before the interval's final step is kept
  in ``aux[A_H]`` and starts the next interval (so consecutive env steps take the
  numba env's steps);
* the same samples, by cubic Hermite interpolation between accepted steps, the same
  DCV switching timer and the same vacuum projection.

It differs from the kernel only in rounding: the stages' command is ``jnp.sin`` of its
argument where the kernel carries ``sin``/``cos`` by angle addition, the stage sums are
dot products, and XLA contracts products into FMAs where LLVM's choices differ.  So the
two take the same steps, and their samples agree to ``1e-14``-``1e-10``, unless an error
estimate falls within rounding of an accept/reject threshold (a stiff transient can
amplify rounding that far, as it does between two runs of the kernel itself one ulp
apart); ``tests/test_jax_twin.py`` checks it, ``docs/jax.md`` has the figures.  A
diffrax ``Dopri5`` with a ``PIDController`` would integrate as accurately, but with its
own step-size sequence, so its state would differ from the numba env's by the
integrator's error (``rtol`` ~1e-6), not by rounding.

Failures do not raise (a traced program cannot): :func:`simulate` returns a code
(``FAIL_OK``, ``FAIL_STEP`` including ``max_steps`` exhausted, ``FAIL_NONFINITE``) and
the caller decides.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from servo_env.jax.equations import rhs
from servo_env.model.integrator import (
    _A,
    _C,
    _CYCLE_STEPS,
    _E,
    FAIL_NONFINITE,
    FAIL_OK,
    FAIL_STEP,
)
from servo_env.model.packing import (
    A_H,
    A_ROUTE,
    A_TIMER,
    P1,
    P2,
    P_CAVITATION,
    P_PCAV,
    P_TDCV,
    X_V,
)
from servo_env.model.signals import IN_W

# Steps (accepted or rejected) one call may take before it gives up with FAIL_STEP: a
# traced loop needs a bound.  A default interval (t* 13.9 at w* <= 1) takes 50-60.
MAX_STEPS = 20_000


def simulate(
    y,
    aux,
    t0,
    duration,
    m: int,
    prm,
    inp,
    *,
    rtol: float,
    atol: float,
    hmax: float = 0.5,
    switching: bool = False,
    max_steps: int = MAX_STEPS,
    enabled=True,
):
    """Advance one plant by ``duration`` (t*) from ``t0``; ``integrator.simulate`` for one row.

    ``y`` ``(4,)``, ``aux`` ``(3,)`` (route, DCV timer, warm-start step), ``prm`` and
    ``inp`` rows of the parameter and input arrays.  ``switching`` (static): whether
    the state or route may jump inside a step (DCV delay or vacuum floor on), which needs
    a fresh first stage after it; ``False`` skips that evaluation.  ``enabled`` (a traced
    bool): ``False`` takes no step at all (the loop's condition is false from the start;
    a ``vmap`` lane that needs no integration costs nothing once every lane is done).

    Returns ``(y_new, aux_new, samples (m, 4), code, accepted, rejected)``: the samples
    at ``t0 + (j + 1) duration / m``, the last one the new state.  On failure ``y_new``
    and ``aux_new`` are the inputs, unchanged.
    """
    dtype = y.dtype
    t0 = jnp.asarray(t0, dtype)
    a_tab = jnp.asarray(np.pad(_A, ((0, 0), (0, 1))), dtype)  # (7, 7): k_6 never feeds a stage
    c_tab = jnp.asarray(_C, dtype)
    e_tab = jnp.asarray(_E, dtype)
    dt = duration / m
    t_end = t0 + m * dt
    j_idx = jnp.arange(m)
    ts = jnp.where(j_idx == m - 1, t_end, t0 + (j_idx + 1) * dt)
    w = jnp.abs(inp[IN_W])
    hmax_w = jnp.where(w > 0.0, jnp.minimum(hmax, 2.0 * math.pi / w / _CYCLE_STEPS), hmax)
    t_dcv = prm[P_TDCV]
    hmax_w = jnp.where(t_dcv > 0.0, jnp.minimum(hmax_w, 0.25 * t_dcv), hmax_w)
    h_warm = aux[A_H]
    h0 = jnp.minimum(jnp.where(h_warm > 0.0, h_warm, 0.01), hmax_w)
    hmin = 1e-12 * jnp.maximum(1.0, jnp.abs(t_end))
    pc = jnp.where(prm[P_CAVITATION] > 0.0, prm[P_PCAV], -jnp.inf)
    route0 = aux[A_ROUTE]
    k0 = rhs(t0, y, prm, inp, route0)
    zero = jnp.zeros((), jnp.int32)
    carry0 = (
        t0,
        h0,
        y,
        k0,
        route0,
        aux[A_TIMER],
        h_warm,
        zero,  # next sample
        jnp.zeros((m, y.shape[0]), dtype),
        jnp.full((), FAIL_OK, jnp.int32),
        zero,  # accepted
        zero,  # rejected
    )

    def cond(c):
        return jnp.asarray(enabled) & (c[7] < m) & (c[9] == FAIL_OK) & (c[10] + c[11] < max_steps)

    def body(c):
        t, h, yy, k_0, route, timer, h_aux, jn, samples, code, acc, rej = c
        h = jnp.where(t + h >= t_end, t_end - t, h)
        # The six stages in a rolled loop (one traced rhs: XLA compiles it once); the
        # rows of A are zero past the diagonal, and k holds zeros there.
        k_all = jnp.zeros((7, yy.shape[0]), dtype).at[0].set(k_0)

        def stage(s, carry):
            k_all, _ = carry
            yt = yy + h * (a_tab[s] @ k_all)
            return k_all.at[s].set(rhs(t + c_tab[s] * h, yt, prm, inp, route)), yt

        k_all, yt = jax.lax.fori_loop(1, 7, stage, (k_all, yy))
        ks = [k_all[r] for r in range(7)]
        e = h * (e_tab @ k_all)
        sc = atol + rtol * jnp.maximum(jnp.abs(yy), jnp.abs(yt))
        err = jnp.sqrt(jnp.mean((e / sc) ** 2))
        err = jnp.where(jnp.isfinite(err), err, 1e10)
        ok = err <= 1.0
        # rejected: shrink, or fail below hmin
        h_rej = h * jnp.maximum(0.1, 0.9 * err**-0.2)
        # accepted: the new point, its samples, the route, the next step
        hit_end = t + h >= t_end
        t_new = jnp.where(hit_end, t_end, t + h)
        yn = yt.at[P1].max(pc).at[P2].max(pc)
        moved = (yt[P1] < pc) | (yt[P2] < pc)
        u = ((ts - t) / h)[:, None]
        h00 = (1 + 2 * u) * (1 - u) ** 2
        h10 = u * (1 - u) ** 2
        h01 = u * u * (3 - 2 * u)
        h11 = u * u * (u - 1)
        interp = h00 * yy + h10 * h * ks[0] + h01 * yn + h11 * h * ks[6]
        interp = interp.at[:, P1].max(pc).at[:, P2].max(pc)
        take = ok & (j_idx >= jn) & (ts <= t_new)
        samples = jnp.where(take[:, None], interp, samples)
        jn_new = jn + jnp.sum(take, dtype=jnp.int32)
        target = jnp.where(yn[X_V] >= 0.0, 1.0, -1.0)
        wrong = target != route
        timer_up = timer + h
        switch = (t_dcv > 0.0) & wrong & (timer_up >= t_dcv)
        route_new = jnp.where((t_dcv <= 0.0) | switch, target, route)
        timer_new = jnp.where(
            t_dcv <= 0.0, timer, jnp.where(wrong, jnp.where(switch, 0.0, timer_up), 0.0)
        )
        k_next = ks[6]
        if switching:
            k_next = jnp.where(moved | switch, rhs(t_new, yn, prm, inp, route_new), k_next)
        fac = jnp.where(err > 1e-10, 0.9 * err**-0.2, 5.0)
        h_next = h * jnp.minimum(5.0, jnp.maximum(0.2, fac))
        code_new = jnp.where(ok, code, jnp.where(h_rej < hmin, FAIL_STEP, code))
        return (
            jnp.where(ok, t_new, t),
            jnp.where(ok, jnp.minimum(h_next, hmax_w), h_rej),
            jnp.where(ok, yn, yy),
            jnp.where(ok, k_next, k_0),
            jnp.where(ok, route_new, route),
            jnp.where(ok, timer_new, timer),
            jnp.where(ok & ~hit_end, h_next, h_aux),
            jnp.where(ok, jn_new, jn),
            samples,
            code_new.astype(jnp.int32),
            acc + ok.astype(jnp.int32),
            rej + (~ok).astype(jnp.int32),
        )

    c = jax.lax.while_loop(cond, body, carry0)
    _, _, y_new, _, route, timer, h_aux, jn, samples, code, acc, rej = c
    code = jnp.where((code == FAIL_OK) & (jn < m) & jnp.asarray(enabled), FAIL_STEP, code)
    code = jnp.where(
        (code == FAIL_OK) & ~jnp.all(jnp.isfinite(y_new)), FAIL_NONFINITE, code
    ).astype(jnp.int32)
    good = code == FAIL_OK
    aux_new = jnp.where(
        good, aux.at[A_ROUTE].set(route).at[A_TIMER].set(timer).at[A_H].set(h_aux), aux
    )
    return jnp.where(good, y_new, y), aux_new, samples, code, acc, rej
