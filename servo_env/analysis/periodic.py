"""Periodic steady state by the one-period map, warm-started along frequency.

The sine dwell (``frequency.sine_dwell``) starts every frequency from the static
equilibrium and integrates ~40 ``t*`` of transient plus at least two compared
cycles.  Here a plant's steady cycle is the fixed point ``z* = F(z*)`` of its
one-period map ``F`` (the state at input phase 0, integrated one period by
``integrator.simulate``: no second copy of the equations), found from a nearby
orbit instead of from the equilibrium:

* **Shooting without the monodromy.**  Newton on ``F(z) - z`` would step
  ``(I - M)^{-1} (F(z) - z)`` with the monodromy ``M = dF/dz``.  Measured by
  batched finite differences over the atlas's domain, ``M``'s spectral radius is
  0.001-0.02 at the resonances searched (0.2-0.3 only at ``w*`` 2): the
  one-period map's own step ``F(z) - z`` is Newton's step to within ``|M|``, and
  costs one plant-period where the finite-difference monodromy costs four more.
  So each iteration is one integrated period, and the iterate's error is bounded
  by the **periodicity defect**: ``|z - z*| <= |F(z) - z| / (1 - rho)``, ``rho``
  the contraction per period (measured from consecutive defects, else assumed
  ``RHO_UNKNOWN``).  A cycle is accepted when ``DEFECT_GAIN`` times that bound,
  relative to the half swing of ``phi``, is below ``tol`` (``cycle.TOL``,
  about 0.001 dB on the amplitude ratio); ``DEFECT_GAIN`` is the measured worst
  ratio of the cycle's relative amplitude-ratio error to that bound, with margin.
* **Continuation in frequency.**  Each frequency of a plant starts from its
  neighbouring frequency's orbit, linearly extrapolated in ``log w`` when two
  are known, so most frequencies need one period, not a transient and two.
* **A peak search with fewer cycles.**  ``search="sweep"`` (default) evaluates the
  dwell's whole coarse grid outwards from the linearised plant's resonance
  (``A``, ``b`` by finite differences of ``equations.rhs_batch`` at the equilibrium)
  and its two neighbours, each grid point from its neighbour's orbit; then two
  rounds of three points at a third and a ninth of the grid step around the
  parabola's vertex (starts interpolated from the grid's orbits) and the final
  parabola's vertex.  ``search="climb"`` evaluates the new configuration's grid
  only towards larger amplitude ratio until a maximum is bracketed (about 8.5
  frequencies a plant instead of 30); the conventional circuit, whose curve at
  large amplitudes falls, dips and rises to its resonance, is always swept.

Measured against the dwell, side by side (``bench/bench_atlas.py``; its speed is on
the docs' speed page): at 704 tuning-condition pairs of the coarse grid
(``atlas.grid.COARSE_GRID``) the climb takes 5.8x fewer steps, and its peaks are
within 0.0005 dB of a dense search where the dwell's three rounds are within 0.0023 dB.
At the quick grid's corners (``t_l`` 0.232, ``v_amp / v_off`` 0.7, ``x0`` 0.05) the
curves have two maxima: the climb can miss the higher one (0.17 dB), the sweep cannot,
but its peaks still differ from the dwell's by up to 0.018 dB on kinked peaks.
A tuning without resonance in range (grid maximum at its lowest frequency) gets
``P = AR(w_grid[0])``, where the dwell's refinement wanders to ``w*`` ~0.10 (up
to 0.13 dB higher) than the largest ``AR`` in range.  So the dwell stays the default of
the analyses (chapters 5-7 were checked with it), and the atlas -- whose peak is the
largest ``AR`` in range, and which must be built for every rig and model option --
uses the sweep (``atlas.ATLAS_METHOD``; ``bench/bench_atlas.py`` measures both).

Each plant's sequence of frequencies, start states and accepted cycles depends
only on its own values, and ``integrator.simulate`` integrates a plant the same bits
in any batch: a plant's result is the same bits alone or in any batch (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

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
    parabola_vertex,
)
from servo_env.model.equations import rhs_batch
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.packing import CONVENTIONAL, N_AUX, N_STATE, P_CONFIG, PHI, X_V
from servo_env.model.signals import pack_input

# Contraction per period assumed for a cycle whose predecessor was not measured.
RHO_UNKNOWN = 0.5
# A measured contraction is not trusted below this (a lucky ratio of two defects).
RHO_MIN = 0.2
# Worst measured ratio of a first cycle's relative AR error to its defect is 0.85
# (600 plants of both configurations, starts 0-0.4 off in log w); with margin.
DEFECT_GAIN = 2.0
FLAT_DB = 0.02
# Integration tolerance of the cycles: 1e-6 moves the amplitude ratio by at most 6e-5 dB
# from the dwell's 1e-7 (measured over w* 0.12-1, 512 tunings) for 25-35 % fewer steps.
RTOL = 1e-6


@dataclass
class Orbit:
    """Where each plant's steady cycle starts (input phase 0), for warm starts."""

    y: np.ndarray  # (n, 4)
    aux: np.ndarray  # (n, N_AUX): DCV route, its timer, the integrator's last step
    rho: np.ndarray  # (n,) contraction per period last measured (nan if never)

    def take(self, idx) -> Orbit:
        """The plants ``idx`` (any numpy index) of the orbit, copied."""
        return Orbit(self.y[idx].copy(), self.aux[idx].copy(), self.rho[idx].copy())


def periodic_dwell(
    prm: np.ndarray,
    w,
    v_off=0.15,
    v_amp=0.1,
    start: Orbit | None = None,
    *,
    tol: float = TOL,
    n_per_cycle: int = N_PER_CYCLE,
    max_cycles: int = 600,
    keep_cycle: bool = False,
    rtol: float = RTOL,
) -> tuple[DwellResult, Orbit]:
    """Steady cycle of ``n`` plants at ``w`` by the one-period map (module docstring).

    ``start``: each plant's first iterate (default the static equilibrium at
    ``v_off``).  Returns the same metrics as ``frequency.sine_dwell`` (from the
    accepted cycle) and the orbit's start state, to warm-start a neighbour.
    """
    n = len(prm)
    w, v_off, v_amp = drive(n, w, v_off, v_amp)
    inp = pack_input(n, kind="sine", v_off=v_off, v_amp=v_amp, w=w)
    period = 2 * np.pi / w
    if start is None:
        state = PlantState(equilibria(prm, v_off))
        rho_prev = np.full(n, np.nan)
    else:
        state = PlantState(start.y)
        state.aux[:] = start.aux
        rho_prev = start.rho.copy()
    res = {k: np.full(n, np.nan) for k in METRICS}
    cycles = np.zeros(n, dtype=int)
    converged = np.zeros(n, dtype=bool)
    d_prev = np.full(n, np.nan)  # previous cycle's periodicity defect
    m_prev = np.full((n, 3), np.nan)  # previous cycle's (AR, |X_1|, phase)
    dm_prev = np.full(n, np.nan)  # previous cycle's change of them
    rho = rho_prev.copy()
    last = np.empty((n, n_per_cycle, N_STATE)) if keep_cycle else None
    active = np.arange(n)
    while active.size:
        sub = state.take(active)
        sub.t[:] = 0.0  # every cycle starts at input phase 0 exactly
        z_start = sub.y.copy()
        samples = simulate(sub, prm[active], inp[active], period[active], n_per_cycle, rtol=rtol)
        cycles[active] += 1
        ar, g1, ph, thd, mean = cycle_metrics(samples[:, :, PHI], v_amp[active])
        # Defect relative to phi's half swing, (max phi - min phi) / 2 = AR v_amp.
        d = np.max(np.abs(sub.y - z_start), axis=1) / (ar * v_amp[active])
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.clip(d / d_prev[active], RHO_MIN, 0.95)
        measured = np.isfinite(r)
        # This cycle's metrics against the last: the remaining change is the tail of a
        # geometric series of ratio rho.
        mp = m_prev[active]
        dm = np.max(
            np.abs(
                np.stack(
                    [
                        (ar - mp[:, 0]) / ar,
                        (g1 - mp[:, 1]) / g1,
                        np.angle(np.exp(1j * (ph - mp[:, 2]))),
                    ],
                    axis=1,
                )
            ),
            axis=1,
        )
        # The metrics' own ratio too, once two changes are known: the state's defect can
        # shrink faster than a slow mode that still moves the amplitude ratio.
        with np.errstate(divide="ignore", invalid="ignore"):
            r_m = np.clip(dm / dm_prev[active], RHO_MIN, 0.95)
        r = np.where(np.isfinite(r_m), np.fmax(r, r_m), r)
        by_change = measured & (dm * r / (1.0 - r) < tol)
        # A first cycle is accepted only if its start was already (nearly) periodic.
        by_defect = ~measured & (DEFECT_GAIN * d / (1.0 - RHO_UNKNOWN) < tol)
        done = (by_change | by_defect) & np.isfinite(d)
        for key, val in zip(METRICS, (ar, g1, ph, thd, mean), strict=True):
            res[key][active] = val
        if last is not None:  # keep_cycle
            last[active] = samples
        rho[active] = np.where(measured, r, rho[active])
        d_prev[active] = d
        m_prev[active] = np.stack([ar, g1, ph], axis=1)
        dm_prev[active] = dm
        state.y[active], state.aux[active] = sub.y, sub.aux
        converged[active[done]] = True
        active = active[~done & (cycles[active] < max_cycles)]
    out = DwellResult.assemble(w, res, cycles, converged, last)
    # The accepted cycle's end is one more step of the map: the orbit's best estimate.
    return out, Orbit(state.y.copy(), state.aux.copy(), rho)


@dataclass
class Linearisation:
    """The plant linearised at its static equilibrium for the input's offset."""

    y_eq: np.ndarray  # (n, 4)
    a: np.ndarray  # (n, 4, 4) df/dy
    b: np.ndarray  # (n, 4) df/di

    def response(self, w) -> np.ndarray:
        """Complex steady response of the state per unit command, ``(n, len(w), 4)``."""
        w = np.atleast_1d(np.asarray(w, float))
        m = 1j * w[None, :, None, None] * np.eye(N_STATE) - self.a[:, None]
        rhs = np.broadcast_to(self.b[:, None, :, None], (*m.shape[:-1], 1))
        return np.linalg.solve(m, rhs)[..., 0]

    def orbit_start(self, w, v_amp) -> np.ndarray:
        """State at input phase 0 of the linear steady response to ``v_amp sin(w t)``."""
        w = np.broadcast_to(np.asarray(w, float), (len(self.y_eq),))
        x = np.stack([self.response(wi)[j, 0] for j, wi in enumerate(w)])  # w is 1-D
        return self.y_eq + np.asarray(v_amp, float)[..., None] * x.imag


def linearise(prm: np.ndarray, v_off) -> Linearisation:
    """``A = df/dy`` and ``b = df/di`` at the static equilibrium.

    By central finite differences of ``equations.rhs_batch``: starting guesses only,
    never a result.
    """
    n = len(prm)
    v_off = np.broadcast_to(np.asarray(v_off, float), (n,))
    y = equilibria(prm, v_off)
    route = np.where(y[:, X_V] >= 0, 1.0, -1.0)
    t = np.zeros(n)
    eps = 1e-6

    def f(yy, i):
        inp = pack_input(n, kind="const", v_off=i, v_amp=0.0, w=0.0)
        return rhs_batch(t, yy, prm, inp, route)

    a = np.empty((n, N_STATE, N_STATE))
    for c in range(N_STATE):
        yp, ym = y.copy(), y.copy()
        yp[:, c] += eps
        ym[:, c] -= eps
        a[:, :, c] = (f(yp, v_off) - f(ym, v_off)) / (2 * eps)
    b = (f(y, v_off + eps) - f(y, v_off - eps)) / (2 * eps)
    return Linearisation(y, a, b)


def linear_gain(prm: np.ndarray, v_off, w) -> np.ndarray:
    """Small-signal gain ``|H(i w)|`` of ``phi`` per unit command, ``(n, len(w))``."""
    return np.abs(linearise(prm, v_off).response(w)[..., PHI])


def resonance(
    prm: np.ndarray,
    v_off=0.15,
    v_amp=0.1,
    *,
    w_grid=W_GRID,
    tol: float = TOL,
    rounds: int = 2,
    rtol: float = RTOL,
    search: str = "sweep",
) -> Resonance:
    """Peak ``AR`` (dB) and ``w_d*`` of each plant by the climbed search (module docstring).

    The peak is the largest ``AR`` over ``[w_grid[0], w_grid[-1]]``; ``resonant`` is
    False where the grid's maximum is its lowest frequency, as in
    ``frequency.dwell_resonance``.
    """
    n = len(prm)
    v_off = np.broadcast_to(np.asarray(v_off, dtype=float), (n,))
    v_amp = np.broadcast_to(np.asarray(v_amp, dtype=float), (n,))
    lw = np.log(np.asarray(w_grid, dtype=float))
    g = len(lw)
    step = lw[1] - lw[0]
    ar = np.full((n, g), np.nan)
    zs = np.full((n, g, N_STATE), np.nan)
    auxs = np.zeros((n, g, N_AUX))
    rhos = np.full((n, g), np.nan)
    allr = np.arange(n)

    def run(rows, x, start):
        d, orb = periodic_dwell(
            prm[rows], np.exp(x), v_off[rows], v_amp[rows], start, tol=tol, rtol=rtol
        )
        return d.ar_db, orb

    def grid_point(rows, k, start):
        val, orb = run(rows, lw[k], start)
        ar[rows, k] = val
        zs[rows, k], auxs[rows, k], rhos[rows, k] = orb.y, orb.aux, orb.rho

    # The linearised peak and its neighbours from the equilibrium, in one call: a warm
    # start one grid step away takes as many cycles as a cold one.  The conventional
    # circuit gets its whole grid: at large amplitudes its curve falls, dips and rises
    # to its resonance (jump phenomena nearby), which no climb can see; an analysis has
    # one conventional plant per condition, so that costs little.
    k0 = np.clip(np.argmax(linear_gain(prm, v_off, np.exp(lw)), axis=1), 1, g - 2)
    conv = prm[:, P_CONFIG] == CONVENTIONAL
    first = np.zeros((n, g), bool)
    first[allr, k0 - 1] = first[allr, k0] = first[allr, k0 + 1] = True
    first[conv] = True
    rows, kk = np.nonzero(first)
    grid_point(rows, kk, None)
    sweep = search == "sweep"
    # Climb: evaluate the best point's missing neighbours until every best is bracketed.
    # A best at the lowest frequency must also beat every point up to the first one
    # FLAT_DB below it: a weak resonance can sit behind a flat start and a shallow dip.
    while True:
        best = np.nanargmax(ar, axis=1)
        known = np.isfinite(ar)
        top = np.argmin(np.concatenate([known, np.zeros((n, 1), bool)], axis=1), axis=1) - 1
        flat = (
            (best == 0)
            & (top >= 1)
            & (top < g - 1)
            & (ar[:, 0] - ar[allr, np.clip(top, 0, g - 1)] < FLAT_DB)
        )
        todo = []
        if sweep:
            # The whole grid, outwards from the first points, each from its neighbour.
            lo_k = np.argmax(known, axis=1)
            hi_k = g - 1 - np.argmax(known[:, ::-1], axis=1)
            todo.append((allr[lo_k > 0], lo_k[lo_k > 0] - 1, lo_k[lo_k > 0]))
            todo.append((allr[hi_k < g - 1], hi_k[hi_k < g - 1] + 1, hi_k[hi_k < g - 1]))
        for nb, fk, cand in (
            (best - 1, best, best > 0),
            (best + 1, best, best < g - 1),
            (top + 1, top, flat),
        ):
            need = cand & ~known[allr, np.clip(nb, 0, g - 1)] & (not sweep)
            todo.append((allr[need], nb[need], fk[need]))
        rows, kk, kf = (np.concatenate(v) for v in zip(*todo, strict=True))
        if not rows.size:
            break
        grid_point(rows, kk, _extrapolated(zs, auxs, rhos, rows, kf, kk))
    best = np.nanargmax(ar, axis=1)
    resonant = best > 0
    kc = np.clip(best, 1, g - 2)
    ks = np.stack([kc - 1, kc, kc + 1], axis=1)
    xv, _, concave = parabola_vertex(lw[ks], ar[allr[:, None], ks])
    peak = ar[allr, best]
    w_pk = lw[best].copy()
    # Refine where the grid's parabola peaks inside the range (else the range's end is
    # the maximum); starts interpolated from the three grid orbits.
    rows = allr[concave & (xv > lw[0]) & (xv < lw[-1])]
    center = xv[rows]
    kr = ks[rows]
    d = step
    for _ in range(rounds):
        d = d / 3
        pts = center[:, None] + d * np.array([-1.0, 0.0, 1.0])[None, :]
        r3 = np.repeat(rows, 3)
        start = _interpolated(zs, auxs, rhos, r3, np.repeat(kr, 3, axis=0), lw, pts.ravel())
        val, _ = run(r3, pts.ravel(), start)
        val = val.reshape(-1, 3)
        xv_r, fv_r, conc_r = parabola_vertex(pts, val)
        j = np.argmax(val, axis=1)
        top = val[np.arange(len(rows)), j]
        inside = conc_r & (xv_r > pts[:, 0]) & (xv_r < pts[:, 2])
        center = np.clip(np.where(inside, xv_r, pts[np.arange(len(rows)), j]), lw[0], lw[-1])
        f_new = np.where(inside, np.maximum(fv_r, top), top)
    if rows.size:
        better = f_new > peak[rows]
        peak[rows] = np.where(better, f_new, peak[rows])
        w_pk[rows] = np.where(better, center, w_pk[rows])
    return Resonance(peak_db=peak, w_peak=np.exp(w_pk), resonant=resonant)


def _extrapolated(zs, auxs, rhos, rows, k_from, k_to) -> Orbit:
    """Start each row's grid point ``k_to`` from its ``k_from`` orbit.

    Extrapolated linearly in ``log w`` through the point on the far side when that is
    known.
    """
    g = zs.shape[1]
    y = zs[rows, k_from].copy()
    kb = 2 * k_from - k_to
    prev = zs[rows, np.clip(kb, 0, g - 1)]
    ok = (kb >= 0) & (kb < g) & np.isfinite(prev[:, 0])
    y = np.where(ok[:, None], 2 * y - prev, y)
    return Orbit(y, auxs[rows, k_from].copy(), rhos[rows, k_from].copy())


def _interpolated(zs, auxs, rhos, rows, ks, lw, x) -> Orbit:
    """Start at ``log w = x`` interpolated quadratically from three grid orbits ``ks``.

    The orbits are uniformly spaced in ``log w``.
    """
    u = (x - lw[ks[:, 1]]) / (lw[1] - lw[0])
    wts = np.stack([0.5 * u * (u - 1), (1 - u) * (1 + u), 0.5 * u * (u + 1)], axis=1)
    y = np.einsum("nk,nkj->nj", wts, zs[rows[:, None], ks])
    mid = ks[:, 1]
    return Orbit(y, auxs[rows, mid].copy(), rhos[rows, mid].copy())
