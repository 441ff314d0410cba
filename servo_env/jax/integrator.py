"""The plant integrator in JAX: the numba kernel's Dormand-Prince 5(4), step for step.

:func:`simulate` advances one plant over ``m`` samples of ``dt`` with the algorithm of
``servo_env.model.dopri5_lanes._simulate_chunk`` for one lane, inside one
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

import functools
import math

import jax
import jax.numpy as jnp

from servo_env.jax.equations import (
    columns,
    command_value,
    coulomb_sign,
    loop_current,
    rates_core,
    rhs,
)
from servo_env.model.dopri5_lanes import (
    _A,
    _C,
    _CYCLE_STEPS,
    _E,
    FAIL_NONFINITE,
    FAIL_OK,
    FAIL_STEP,
)
from servo_env.model.dopri5_lanes import _sincos_small as _sincos_numba
from servo_env.model.packing import (
    A_H,
    A_ROUTE,
    A_TIMER,
    P1,
    P2,
    PHI,
    X_V,
)
from servo_env.model.signals import IN_PHASE, IN_W

# The kernel's (sin x, cos x) polynomial for |x| <= 2 pi / 24, its Python function: plain
# arithmetic, which traces as it is.
_sincos_small = _sincos_numba.py_func

# Steps (accepted or rejected) one call may take before it gives up with FAIL_STEP: a
# traced loop needs a bound.  A default interval (t* 13.9 at w* <= 1) takes 50-60.
MAX_STEPS = 20_000


def sample_slots(hmax: float, duration: float, m: int) -> int:
    """Samples one step can reach: ``min(m, floor(hmax / (duration / m)) + 2)``.

    A step is never longer than ``hmax``, so it spans at most ``floor(hmax m /
    duration) + 1`` sample times; one more covers the last sample's rounding (it is
    ``t_end`` exactly, not ``t0 + m dt``).  The loop interpolates only these few
    instead of all ``m``, as the kernel's ``while j < m`` does.
    """
    return min(m, math.floor(hmax / (duration / m)) + 2)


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
    cascade: bool = True,
):
    """Advance one plant by ``duration`` (t*) from ``t0``; ``integrator.simulate`` for one row.

    ``y`` ``(4,)``, ``aux`` ``(3,)`` (route, DCV timer, warm-start step), ``prm`` and
    ``inp`` rows of the parameter and input arrays.  ``duration`` and ``hmax`` are
    static (they size the samples a step can reach, :func:`sample_slots`).
    ``switching`` (static): whether the state or route may jump inside a step (DCV delay
    or vacuum floor on), which needs a fresh first stage after it; ``False`` skips that
    evaluation.  ``enabled`` (a traced bool): ``False`` takes no step at all.

    Under ``vmap`` the plants are scheduled by :func:`_cascade` (its docstring; static
    ``cascade=False``: one ``vmap``-ped loop, half the code to compile): each plant
    still takes its own steps, bit for bit those of the one-plant loop.

    Returns ``(y_new, aux_new, samples (m, 4), code, accepted, rejected)``: the samples
    at ``t0 + (j + 1) duration / m``, the last one the new state.  On failure ``y_new``
    and ``aux_new`` are the inputs, unchanged.
    """
    y = jnp.asarray(y)
    dtype = y.dtype
    fn = _program(
        float(duration),
        int(m),
        float(rtol),
        float(atol),
        float(hmax),
        bool(switching),
        int(max_steps),
        2 if cascade else 1,
    )
    return fn(
        y,
        jnp.asarray(aux, dtype),
        jnp.asarray(t0, dtype),
        jnp.asarray(prm, dtype),
        jnp.asarray(inp, dtype),
        jnp.asarray(enabled, bool),
    )


@functools.cache
def _program(duration, m, rtol, atol, hmax, switching, max_steps, depth):
    """:func:`simulate` of one static configuration: a ``custom_vmap`` function."""
    slots = sample_slots(hmax, duration, m)
    dt = duration / m

    def init(y, aux, t0, prm, inp, enabled):
        """The loop's carry and the plant's constants (one plant)."""
        n = y.shape[0]
        dtype = y.dtype
        t_end = t0 + m * dt
        w = jnp.abs(inp[IN_W])
        hmax_w = jnp.where(w > 0.0, jnp.minimum(hmax, 2.0 * math.pi / w / _CYCLE_STEPS), hmax)
        c = columns(prm)
        t_dcv = c["t_dcv"]
        hmax_w = jnp.where(t_dcv > 0.0, jnp.minimum(hmax_w, 0.25 * t_dcv), hmax_w)
        h_warm = aux[A_H]
        h0 = jnp.minimum(jnp.where(h_warm > 0.0, h_warm, 0.01), hmax_w)
        theta0 = inp[IN_W] * t0 + inp[IN_PHASE]
        route0 = aux[A_ROUTE]
        k0 = rhs(t0, y, prm, inp, route0)
        zero = jnp.zeros((), jnp.int32)
        carry = (
            t0,
            h0,
            tuple(y[q] for q in range(n)),
            tuple(k0[q] for q in range(n)),
            route0,
            aux[A_TIMER],
            h_warm,
            jnp.sin(theta0),
            jnp.cos(theta0),
            zero,  # next sample
            # the samples as m n scalars, so that writing one is an elementwise select
            # in the lanes (a one-hot write into an (m, n) array breaks XLA's fusion of
            # the loop body into many small kernels)
            tuple(jnp.zeros((), dtype) for _ in range(m * n)),
            jnp.full((), FAIL_OK, jnp.int32),
            zero,  # accepted
            zero,  # rejected
            enabled,
        )
        consts = {
            "t0": t0,
            "t_end": t_end,
            "hmax": hmax_w,
            "hmin": 1e-12 * jnp.maximum(1.0, jnp.abs(t_end)),
            "pc": jnp.where(c["cavitation"] > 0.0, c["p_cav"], -jnp.inf),
            "prm": prm,
            "inp": inp,
        }
        return carry, consts

    def active(cr):
        return cr[14] & (cr[9] < m) & (cr[11] == FAIL_OK) & (cr[12] + cr[13] < max_steps)

    def body(cr, k):
        """One step (accepted or rejected) of one plant; the kernel's loop body."""
        t, h, yy, k_0, route, timer, h_aux, sn, cs, jn, samples, code, acc, rej, on = cr
        n, dtype = len(yy), yy[0].dtype
        prm, inp = k["prm"], k["inp"]
        c = columns(prm)
        t_end, pc, t0 = k["t_end"], k["pc"], k["t0"]
        w_in = inp[IN_W]
        t_dcv = c["t_dcv"]
        h = jnp.where(t + h >= t_end, t_end - t, h)

        def f(tt, yt, sin_theta, route):
            i = loop_current(command_value(tt, sin_theta, inp), yt[PHI], c["eps_inv"])
            sat = coulomb_sign(yt[PHI], c["phi_eps"])
            return rates_core(yt[X_V], yt[P1], yt[P2], yt[PHI], i, sat, c, route)

        # The six stages unrolled, each elementwise in the lanes: the command's sine by
        # angle addition from the one carried at t (the kernel's _sincos_small).
        ks = [k_0]
        for s in range(1, 7):
            yt = _combine(yy, ks, h, _A[s, :s])
            tau = float(_C[s]) * h
            sx, cx = _sincos_small(w_in * tau)
            ks.append(f(t + tau, yt, sn * cx + cs * sx, route))
        e = _combine([0.0] * n, ks, h, _E)
        sq = jnp.zeros((), dtype)
        for q in range(n):
            sc = atol + rtol * jnp.maximum(jnp.abs(yy[q]), jnp.abs(yt[q]))
            sq = sq + (e[q] / sc) ** 2
        err = jnp.sqrt(sq / n)
        err = jnp.where(jnp.isfinite(err), err, 1e10)
        ok = jnp.asarray(err <= 1.0)
        # rejected: shrink, or fail below hmin
        h_rej = h * jnp.maximum(0.1, 0.9 * err**-0.2)
        # accepted: the new point, its samples, the route, the next step
        hit_end = t + h >= t_end
        t_new = jnp.where(hit_end, t_end, t + h)
        moved = (yt[P1] < pc) | (yt[P2] < pc)
        yn = tuple(jnp.maximum(v, pc) if q in (P1, P2) else v for q, v in enumerate(yt))
        # Samples inside (t, t_new]: cubic Hermite through y, k0 and yn, k6, for the
        # few sample times a step can reach (sample_slots), written by a one-hot select.
        covered = ok
        taken = jnp.zeros((), jnp.int32)
        samples = list(samples)
        for r in range(slots):
            j = jn + r
            ts = jnp.where(j == m - 1, t_end, t0 + (j + 1) * dt)
            covered = covered & (j < m) & (ts <= t_new)
            u = (ts - t) / h
            h00 = (1 + 2 * u) * (1 - u) ** 2
            h10 = u * (1 - u) ** 2
            h01 = u * u * (3 - 2 * u)
            h11 = u * u * (u - 1)
            row = [
                h00 * yy[q] + h10 * h * ks[0][q] + h01 * yn[q] + h11 * h * ks[6][q]
                for q in range(n)
            ]
            row[P1] = jnp.maximum(row[P1], pc)
            row[P2] = jnp.maximum(row[P2], pc)
            for jj in range(m):
                hit = (j == jj) & covered
                for q in range(n):
                    samples[jj * n + q] = jnp.where(hit, row[q], samples[jj * n + q])
            taken = taken + covered.astype(jnp.int32)
        # the input's phase turns by w h: sin, cos at t_new, renormalised (the kernel's)
        sx, cx = _sincos_small(w_in * h)
        sn1 = sn * cx + cs * sx
        cs1 = cs * cx - sn * sx
        fr = 1.5 - 0.5 * (sn1 * sn1 + cs1 * cs1)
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
            fresh = rhs(t_new, jnp.stack(yn), prm, inp, route_new)
            k_next = tuple(jnp.where(moved | switch, fresh[q], k_next[q]) for q in range(n))
        fac = jnp.where(err > 1e-10, 0.9 * err**-0.2, 5.0)
        h_next = h * jnp.minimum(5.0, jnp.maximum(0.2, fac))
        code_new = jnp.where(ok, code, jnp.where(h_rej < k["hmin"], FAIL_STEP, code))

        def pick(a, b):
            return jnp.where(ok, a, b)

        return (
            pick(t_new, t),
            pick(jnp.minimum(h_next, k["hmax"]), h_rej),
            tuple(pick(a, b) for a, b in zip(yn, yy, strict=True)),
            tuple(pick(a, b) for a, b in zip(k_next, k_0, strict=True)),
            pick(route_new, route),
            pick(timer_new, timer),
            jnp.where(ok & ~hit_end, h_next, h_aux),
            pick(sn1 * fr, sn),
            pick(cs1 * fr, cs),
            pick(jn + taken, jn),
            tuple(samples),
            code_new.astype(jnp.int32),
            acc + ok.astype(jnp.int32),
            rej + (~ok).astype(jnp.int32),
            on,
        )

    def finish(cr, y, aux, enabled):
        _, _, y_t, _, route, timer, h_aux, _, _, jn, flat, code, acc, rej, _ = cr
        y_new = jnp.stack(y_t)
        samples = jnp.stack(flat).reshape(m, len(y_t))
        code = jnp.where((code == FAIL_OK) & (jn < m) & enabled, FAIL_STEP, code)
        code = jnp.where(
            (code == FAIL_OK) & ~jnp.all(jnp.isfinite(y_new)), FAIL_NONFINITE, code
        ).astype(jnp.int32)
        good = code == FAIL_OK
        aux_new = jnp.where(
            good, aux.at[A_ROUTE].set(route).at[A_TIMER].set(timer).at[A_H].set(h_aux), aux
        )
        return jnp.where(good, y_new, y), aux_new, samples, code, acc, rej

    @jax.custom_batching.custom_vmap
    def one(y, aux, t0, prm, inp, enabled):
        carry, consts = init(y, aux, t0, prm, inp, enabled)
        carry = jax.lax.while_loop(active, lambda cr: body(cr, consts), carry)
        return finish(carry, y, aux, enabled)

    @one.def_vmap
    def batched(axis_size, in_batched, *args):
        args = tuple(
            a if b else jnp.broadcast_to(a, (axis_size, *jnp.shape(a)))
            for a, b in zip(args, in_batched, strict=True)
        )
        y, aux, enabled = args[0], args[1], args[5]
        carry, consts = jax.vmap(init)(*args)
        carry = _cascade(jax.vmap(active), jax.vmap(body), carry, consts, depth)
        out = jax.vmap(finish)(carry, y, aux, enabled)
        return out, (True,) * len(out)

    return one


# The cascade: a batch, then its slowest eighth (at least 8 plants) in a batch of its own.
_SHRINK, _SMALLEST = 8, 8


def _cascade(active, body, carry, consts, depth):
    """Run ``body`` on a batch until no plant is ``active``, on ever smaller sub-batches.

    A ``vmap``-ped ``while_loop`` runs every lane until the slowest is done, and an
    interval's step count has a long tail (a tuning jump's transient: mean ~100 steps,
    the slowest of 1,024 ~600).  So the batch of ``N`` runs only while more than ``N /
    4`` plants are active; those (``jnp.nonzero``, padded) are gathered into a batch of
    ``N / 4``, which runs while more than ``N / 16`` are, and so on down to 8, which
    runs until all are done; each sub-batch is scattered back.  A plant's steps do not
    depend on its lane-mates, so its result is the same, bit for bit.
    """
    size = jax.tree_util.tree_leaves(carry)[0].shape[0]
    nxt = size // _SHRINK if size // _SHRINK >= _SMALLEST and depth > 1 else 0

    def live(c):
        return active(c)

    def step(c):
        on = live(c)
        new = body(c, consts)
        return jax.tree_util.tree_map(
            lambda a, b: jnp.where(on.reshape(on.shape + (1,) * (a.ndim - 1)), a, b), new, c
        )

    carry = jax.lax.while_loop(lambda c: jnp.sum(live(c)) > nxt, step, carry)
    if nxt == 0:
        return carry
    (idx,) = jnp.nonzero(live(carry), size=nxt, fill_value=size)
    valid = idx < size

    def take(a):
        return jnp.take(a, idx, axis=0, mode="clip")

    sub = jax.tree_util.tree_map(take, carry)
    sub = (*sub[:-1], sub[-1] & valid)  # padding lanes: off
    sub = _cascade(active, body, sub, jax.tree_util.tree_map(take, consts), depth - 1)
    sub = (*sub[:-1], jnp.take(carry[-1], idx, axis=0, mode="clip"))

    def put(a, b):
        return a.at[idx].set(b, mode="drop")

    return jax.tree_util.tree_map(put, carry, sub)


def _combine(base, ks, h, coef):
    """``base_q + h sum_r coef_r k_r[q]``, the kernel's terms in its order (zeros skipped)."""
    terms = [(r, float(coef[r])) for r in range(len(coef)) if coef[r] != 0.0]
    out = []
    for q in range(len(ks[0])):
        acc = terms[0][1] * ks[terms[0][0]][q]
        for r, a in terms[1:]:
            acc = acc + a * ks[r][q]
        out.append(h * acc if isinstance(base[q], float) else base[q] + h * acc)
    return tuple(out)
