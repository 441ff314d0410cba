"""Frequency response by sine dwell (``docs/model.md``, section 5.5), batched.

Input ``v_i = v_off + v_amp sin(w t*)``.  Each plant of a batch (its own
parameters, tuning and frequency) starts at the static equilibrium for ``v_off``
and is integrated one input cycle at a time until its output cycle is steady.
Per steady cycle (``m`` uniform samples of ``phi``):

* **amplitude ratio** (the thesis's): ``AR = (max phi - min phi) / (2 v_amp)``,
  in dB ``20 log10 AR``; max and min are refined by a parabola through the
  three samples around each;
* **first harmonic** by lock-in over the whole cycle,
  ``X_k = (2/m) sum_j phi_j exp(-i k w t_j)``: gain ``|X_1| / v_amp`` and phase
  ``angle(i X_1)`` of the output behind the input (negative = lag), in degrees;
* **harmonic distortion** ``THD = sqrt(sum_{k=2..10} |X_k|**2) / |X_1|``.

**Steady state** is detected from cycle to cycle, not by a fixed count: with
``d_k`` the largest relative change of (AR, ``|X_1|``) and the change of phase
(rad) between cycles ``k-1`` and ``k``, and ``rho = d_k / d_{k-1}`` the transient's
decay per cycle, a plant is steady once the remaining change
``d_k / (1 - min(rho, 0.95))`` is below ``tol`` (default 1e-4, about 0.001 dB).

**Steady-state gain** is the quasi-static limit ``w -> 0`` of ``AR``:
``G = (phi_ss(v_off + v_amp) - phi_ss(v_off - v_amp)) / (2 v_amp)`` from the
static characteristic (``equilibrium.py``), exact and cheap; a test shows a
dwell at ``w* = 0.01`` lands within 0.05 dB of it.

**Peak** ``P`` is the largest ``AR`` over frequency and ``w_d*`` where it is.
:func:`dwell_resonance`: a log-spaced coarse grid of dwells, then three rounds of
batched bracket refinement around the best point and a final parabola in ``log w``
(``resonance.resonance``'s default; ``periodic.py`` finds the peak from the
one-period map warm-started along frequency, with fewer cycles).
"""

from __future__ import annotations

import numpy as np

from servo_env.analysis.cycle import (
    METRICS,
    N_PER_CYCLE,
    TOL,
    W_GRID,
    DwellResult,
    Resonance,
    cycle_metrics,
    drive,
    equilibria,
    parabola_peak,
)
from servo_env.model.equilibrium import static_speed
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.packing import PHI
from servo_env.model.params import check_finite
from servo_env.model.signals import pack_input


def sine_dwell(
    prm: np.ndarray,
    w,
    v_off=0.15,
    v_amp=0.1,
    *,
    tol: float = TOL,
    n_per_cycle: int = N_PER_CYCLE,
    min_cycles: int = 3,
    max_cycles: int = 600,
    keep_cycle: bool = False,
) -> DwellResult:
    """Steady sine-dwell response of ``n`` plants (``prm`` ``(n, N_PARAM)``) at frequencies ``w``.

    ``w``, ``v_off`` and ``v_amp`` broadcast over the batch.  ``keep_cycle``: also
    return each plant's last (steady) cycle of states, ``n_per_cycle`` samples.
    Raises ``ValueError`` for ``w <= 0``, ``v_amp <= 0`` or NaN (naming the argument).
    """
    n = len(prm)
    w, v_off, v_amp = drive(n, w, v_off, v_amp)
    inp = pack_input(n, kind="sine", v_off=v_off, v_amp=v_amp, w=w)
    state = PlantState(equilibria(prm, v_off))
    period = 2 * np.pi / w
    res = {k: np.full(n, np.nan) for k in METRICS}
    prev = np.full((n, 3), np.nan)
    d_prev = np.full(n, np.nan)
    cycles = np.zeros(n, dtype=int)
    converged = np.zeros(n, dtype=bool)
    active = np.arange(n)
    last = np.empty((n, n_per_cycle, 4)) if keep_cycle else None
    # A first transient stretch of ~40 t* (at least one cycle) in one call.
    warm = np.maximum(1, np.ceil(40.0 / period)).astype(int)
    first = True
    while active.size:
        sub = state.take(active)
        ncyc = warm[active] if first else np.ones(active.size, dtype=int)
        if first:
            # Integrate the warm-up, then one measured cycle, each plant its own count.
            for c in np.unique(ncyc):
                g = np.flatnonzero(ncyc == c)
                s2 = sub.take(g)
                simulate(s2, prm[active[g]], inp[active[g]], c * period[active[g]], 1)
                sub.y[g], sub.aux[g], sub.t[g] = s2.y, s2.aux, s2.t
            cycles[active] += ncyc
            first = False
        samples = simulate(sub, prm[active], inp[active], period[active], n_per_cycle)
        cycles[active] += 1
        state.y[active], state.aux[active], state.t[active] = sub.y, sub.aux, sub.t
        if last is not None:  # keep_cycle
            last[active] = samples
        ar, g1, ph, thd, mean = cycle_metrics(samples[:, :, PHI], v_amp[active])
        cur = np.stack([ar, g1, ph], axis=1)
        p = prev[active]
        d = np.max(
            np.abs(
                np.stack(
                    [
                        (cur[:, 0] - p[:, 0]) / cur[:, 0],
                        (cur[:, 1] - p[:, 1]) / cur[:, 1],
                        np.angle(np.exp(1j * (cur[:, 2] - p[:, 2]))),
                    ],
                    axis=1,
                )
            ),
            axis=1,
        )
        rho = np.clip(np.nan_to_num(d / d_prev[active], nan=0.95), 0.0, 0.95)
        remaining = d / (1.0 - rho)
        done = (cycles[active] >= min_cycles) & (remaining < tol) & np.isfinite(d)
        prev[active] = cur
        d_prev[active] = d
        for key, val in zip(METRICS, (ar, g1, ph, thd, mean), strict=True):
            res[key][active] = val
        converged[active[done]] = True
        keep = ~done & (cycles[active] < max_cycles)
        active = active[keep]
    return DwellResult.assemble(w, res, cycles, converged, last)


def steady_state_gain_db(prm: np.ndarray, v_off=0.15, v_amp=0.1) -> np.ndarray:
    """Quasi-static steady-state gain in dB (module docstring), per plant."""
    n = len(prm)
    v_off = np.broadcast_to(check_finite("v_off", v_off, -1.5, 1.5), (n,))
    v_amp = np.broadcast_to(check_finite("v_amp", v_amp, 0.0, 1.5, lo_open=True), (n,))
    both = np.concatenate([prm, prm])
    phi = static_speed(both, np.concatenate([v_off + v_amp, v_off - v_amp]))
    return 20 * np.log10((phi[:n] - phi[n:]) / (2 * v_amp))


def dwell_resonance(
    prm: np.ndarray, v_off=0.15, v_amp=0.1, *, w_grid=W_GRID, rounds: int = 3, tol: float = TOL
) -> Resonance:
    """Peak ``AR`` (dB) and ``w_d*`` of each plant by sine dwells (module docstring).

    Cold-start dwells at every grid frequency, ``rounds`` rounds of bracket refinement.
    """
    n = len(prm)
    v_off = np.broadcast_to(np.asarray(v_off, dtype=float), (n,))
    v_amp = np.broadcast_to(np.asarray(v_amp, dtype=float), (n,))
    lw = np.log(np.asarray(w_grid, dtype=float))
    g = len(lw)
    rows = np.repeat(np.arange(n), g)
    ar = sine_dwell(
        prm[rows], np.exp(np.tile(lw, n)), v_off[rows], v_amp[rows], tol=tol
    ).ar_db.reshape(n, g)
    k = np.argmax(ar, axis=1)
    resonant = k > 0
    best_lw = lw[k]
    best = ar[np.arange(n), k]
    step = np.full(n, lw[1] - lw[0])
    # Bracket [best - step, best + step]; each round probes 4 points inside it.
    offsets = np.array([-2 / 3, -1 / 3, 1 / 3, 2 / 3])
    for _ in range(rounds):
        probe = best_lw[:, None] + step[:, None] * offsets[None, :]
        rows = np.repeat(np.arange(n), 4)
        val = sine_dwell(
            prm[rows], np.exp(probe.ravel()), v_off[rows], v_amp[rows], tol=tol
        ).ar_db.reshape(n, 4)
        allv = np.concatenate([val[:, :2], best[:, None], val[:, 2:]], axis=1)
        alll = np.concatenate([probe[:, :2], best_lw[:, None], probe[:, 2:]], axis=1)
        j = np.argmax(allv, axis=1)
        r = np.arange(n)
        # Parabola through the best point and its neighbours (uniform spacing step/3).
        jj = np.clip(j, 1, 3)
        a, b, c = allv[r, jj - 1], allv[r, jj], allv[r, jj + 1]
        h = step / 3
        off, _, concave = parabola_peak(a, b, c)
        off = np.clip(off, -1, 1)
        fit_val = b - 0.25 * (a - c) * off
        fit_lw = alll[r, jj] + off * h
        use_fit = concave & (fit_val >= allv[r, j])
        best = np.where(use_fit, fit_val, allv[r, j])
        best_lw = np.where(use_fit, fit_lw, alll[r, j])
        step = h
    return Resonance(peak_db=best, w_peak=np.exp(best_lw), resonant=resonant)
