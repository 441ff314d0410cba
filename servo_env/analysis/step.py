"""Step and square-wave responses of the plant, and their time-domain metrics, batched.

A **step** of the command ``v_i`` from ``v_from`` to ``v_to``: each plant starts at
its static equilibrium for ``v_from`` (``model.equilibrium``; in closed loop the
loop's own fixed point) and is integrated at the constant command ``v_to``.  A
**square wave** ``v_off + v_amp sign(sin(w t*))`` starts at the equilibrium for
``v_off - v_amp`` and runs ``cycles`` periods; its metrics are those of the last
rising edge.  Either works open loop (``i = v_i``) or closed loop (``eps`` in the
parameter array, ``equations.loop_current``).

Metrics (:func:`step_metrics`) of a response ``phi(t)`` from ``phi_0`` towards the
final value ``phi_ss`` (the static equilibrium at ``v_to``: exact, not read off the
end of the record), with ``r(t) = (phi(t) - phi_0) / (phi_ss - phi_0)``:

* ``rise_time``: from ``r = 0.1`` to ``r = 0.9``, first crossings (t*);
* ``overshoot``: ``100 (max r - 1)`` percent, 0 if ``r`` never exceeds 1;
* ``peak_time``: where ``r`` is largest (t*);
* ``settling_2``, ``settling_5``: the last time ``|r - 1|`` leaves 0.02 (0.05), inf
  if the record ends outside the band (``settled_2`` false);
* ``w_d``: damped natural frequency ``2 pi / T_d`` from the first two overshoot
  peaks of ``r`` (``T_d`` their spacing), NaN where ``r`` has fewer than two peaks
  above 1 (no oscillation to time);
* ``phi_ss`` and ``error_ss = phi_ref - phi_ss``, the steady-state error in speed
  units, with ``phi_ref`` the speed that zeroes the loop's error voltage,
  ``(1 + eps) v_to`` (eq. 5.6 with ``i = 0``); in open loop ``phi_ref = v_to``, the
  speed the thesis's scaling gives a command (``phi = i`` at no load and no drop).

Times are in ``t* = omega_h t``; ``1 t*`` is 7.2 ms on the thesis's rig.  Crossings
and the band's last exit are interpolated linearly between samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servo_env.model.equilibrium import equilibrium, static_speed
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.packing import P_EPS_INV, PHI
from servo_env.model.params import check_finite
from servo_env.model.signals import pack_input

STEP_METRICS = (
    "rise_time",
    "overshoot",
    "peak_time",
    "settling_2",
    "settling_5",
    "w_d",
    "phi_ss",
    "error_ss",
)
# Samples per unit t*: the fastest closed loop here rings at w* ~1.2 (a period of
# 5 t*), so 20 a unit puts 100 samples in a period.
SAMPLES_PER_T = 20


@dataclass(frozen=True)
class StepResponse:
    """A batch's responses: times ``t`` ``(m,)`` (from the edge), ``phi`` and ``v`` ``(n, m)``.

    ``metrics`` maps each name of ``STEP_METRICS`` (and ``settled_2``, ``settled_5``)
    to an array ``(n,)``; ``phi_0`` is the speed at the edge.
    """

    t: np.ndarray
    phi: np.ndarray
    v: np.ndarray
    phi_0: np.ndarray
    metrics: dict[str, np.ndarray]

    def row(self, k: int) -> dict:
        """Plant ``k``'s metrics as plain floats (inf and NaN as ``None``), for JSON."""
        return {
            key: (bool(v[k]) if v.dtype == bool else (float(v[k]) if np.isfinite(v[k]) else None))
            for key, v in self.metrics.items()
        }


def speed_reference(prm: np.ndarray, v) -> np.ndarray:
    """``phi_ref``: ``(1 + eps) v`` in closed loop, ``v`` in open loop (module docstring)."""
    e_inv = prm[:, P_EPS_INV]
    closed = e_inv > 0.0
    return np.where(closed, 1.0 + 1.0 / np.where(closed, e_inv, 1.0), 1.0) * v


def _crossing(t: np.ndarray, r: np.ndarray, level: float) -> np.ndarray:
    """First time each row of ``r`` reaches ``level`` (linear interpolation), NaN if never."""
    above = r >= level
    k = np.argmax(above, axis=1)
    hit = above[np.arange(len(r)), k]
    k0 = np.maximum(k - 1, 0)
    rows = np.arange(len(r))
    r0, r1 = r[rows, k0], r[rows, k]
    frac = np.where(r1 != r0, (level - r0) / np.where(r1 != r0, r1 - r0, 1.0), 0.0)
    tk = np.where(k > 0, t[k0] + np.clip(frac, 0.0, 1.0) * (t[k] - t[k0]), t[k])
    return np.where(hit, tk, np.nan)


def _last_exit(t: np.ndarray, r: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Last time each row of ``|r - 1|`` leaves ``band`` (interpolated), and settled flags."""
    out = np.abs(r - 1.0) > band
    settled = ~out[:, -1]
    rows = np.arange(len(r))
    # Index of the last sample outside the band (0 if none: settled from the start).
    last = r.shape[1] - 1 - np.argmax(out[:, ::-1], axis=1)
    never = ~out.any(axis=1)
    k1 = np.minimum(last + 1, r.shape[1] - 1)
    e0, e1 = np.abs(r[rows, last] - 1.0), np.abs(r[rows, k1] - 1.0)
    frac = np.where(e0 != e1, (e0 - band) / np.where(e0 != e1, e0 - e1, 1.0), 0.0)
    ts = t[last] + np.clip(frac, 0.0, 1.0) * (t[k1] - t[last])
    ts = np.where(never, 0.0, ts)
    return np.where(settled, ts, np.inf), settled


def _damped_frequency(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``2 pi / T_d`` from the first two local maxima of ``r`` above 1, NaN without two."""
    mid = r[:, 1:-1]
    peak = (mid > r[:, :-2]) & (mid >= r[:, 2:]) & (mid > 1.0)
    out = np.full(len(r), np.nan)
    for k in np.flatnonzero(peak.sum(axis=1) >= 2):
        j = np.flatnonzero(peak[k])[:2] + 1
        out[k] = 2.0 * np.pi / (t[j[1]] - t[j[0]])
    return out


def step_metrics(
    t: np.ndarray, phi: np.ndarray, phi_0: np.ndarray, phi_ss: np.ndarray, phi_ref: np.ndarray
) -> dict[str, np.ndarray]:
    """The metrics of the module docstring for responses ``phi`` ``(n, m)`` at times ``t``.

    ``phi_0`` is the speed at the edge, ``phi_ss`` the final value, ``phi_ref`` the
    speed reference; a row whose step ``phi_ss - phi_0`` is below 1e-9 raises
    ``ValueError`` (its normalised response is undefined).
    """
    size = phi_ss - phi_0
    if np.any(np.abs(size) < 1e-9):
        raise ValueError("a step must change the steady speed (|phi_ss - phi_0| >= 1e-9)")
    r = (phi - phi_0[:, None]) / size[:, None]
    rows = np.arange(len(r))
    kmax = np.argmax(r, axis=1)
    s2, ok2 = _last_exit(t, r, 0.02)
    s5, ok5 = _last_exit(t, r, 0.05)
    return {
        "rise_time": _crossing(t, r, 0.9) - _crossing(t, r, 0.1),
        "overshoot": 100.0 * np.maximum(r[rows, kmax] - 1.0, 0.0),
        "peak_time": t[kmax],
        "settling_2": s2,
        "settling_5": s5,
        "w_d": _damped_frequency(t, r),
        "phi_ss": phi_ss,
        "error_ss": phi_ref - phi_ss,
        "settled_2": ok2,
        "settled_5": ok5,
    }


def _record(state, prm, inp, duration: float, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(m + 1,)`` from 0 and speeds ``(n, m + 1)`` from the state's, over ``duration``."""
    phi_0 = state.y[:, PHI].copy()
    phi = simulate(state, prm, inp, duration, m)[:, :, PHI]
    t = np.concatenate([[0.0], duration * np.arange(1, m + 1) / m])
    return t, np.concatenate([phi_0[:, None], phi], axis=1)


def step_response(
    prm: np.ndarray, v_from=0.05, v_to=0.25, *, duration: float = 80.0
) -> StepResponse:
    """Responses of ``n`` plants (``prm`` ``(n, N_PARAM)``) to a step ``v_from -> v_to``.

    ``v_from``, ``v_to`` broadcast over the batch; ``duration`` (t*, in ``(0, 2000]``)
    is the record's length.  ``ValueError`` names a bad argument.
    """
    n = len(prm)
    v0 = np.broadcast_to(check_finite("v_from", v_from, -1.5, 1.5), (n,)).astype(float)
    v1 = np.broadcast_to(check_finite("v_to", v_to, -1.5, 1.5), (n,)).astype(float)
    duration = float(check_finite("duration", duration, 0.0, 2000.0, lo_open=True))
    m = int(np.ceil(duration * SAMPLES_PER_T))
    state = PlantState(equilibrium(prm, v0))
    inp = pack_input(n, kind="const", v_off=v1, v_amp=0.0, w=0.0)
    t, phi = _record(state, prm, inp, duration, m)
    phi_0 = phi[:, 0]
    metrics = step_metrics(t, phi, phi_0, static_speed(prm, v1), speed_reference(prm, v1))
    return StepResponse(t, phi, np.broadcast_to(v1[:, None], phi.shape), phi_0, metrics)


def square_response(
    prm: np.ndarray, v_off=0.15, v_amp=0.1, w=0.1, *, cycles: int = 3
) -> StepResponse:
    """Responses to ``v_off + v_amp sign(sin(w t*))``; metrics of the last rising edge.

    The record returned is the last cycle, its time measured from that edge.  The
    final value is the equilibrium at ``v_off + v_amp``: a half period ``pi / w``
    shorter than the settling time leaves ``settled_2`` false.  ``w`` in
    ``[W_MIN, W_MAX]`` (``model.signals``: the work grows as ``cycles / w``), ``cycles``
    an int in ``[1, 100]``.
    """
    from servo_env.model.signals import W_MAX, W_MIN

    n = len(prm)
    off = np.broadcast_to(check_finite("v_off", v_off, -1.5, 1.5), (n,)).astype(float)
    amp = np.broadcast_to(check_finite("v_amp", v_amp, 0.0, 1.5, lo_open=True), (n,))
    w = float(check_finite("w (w*)", w, W_MIN, W_MAX))
    if (
        isinstance(cycles, bool)
        or not isinstance(cycles, (int, np.integer))
        or not (1 <= cycles <= 100)
    ):
        raise ValueError(f"cycles must be an int in [1, 100]; got {cycles!r}")
    period = 2.0 * np.pi / w
    m = int(np.ceil(period * SAMPLES_PER_T))
    state = PlantState(equilibrium(prm, off - amp))
    inp = pack_input(n, kind="square", v_off=off, v_amp=amp, w=w)
    if cycles > 1:
        simulate(state, prm, inp, (cycles - 1) * period, 1)
    t, phi = _record(state, prm, inp, period, m)
    phi_0 = phi[:, 0]
    # Judge the rising half only: the falling edge is a step of its own.
    half = t <= 0.5 * period
    hi = off + amp
    metrics = step_metrics(
        t[half], phi[:, half], phi_0, static_speed(prm, hi), speed_reference(prm, hi)
    )
    v = np.where(t[None, :] < 0.5 * period, hi[:, None], (off - amp)[:, None])
    return StepResponse(t, phi, v, phi_0, metrics)
