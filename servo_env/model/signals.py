"""Servovalve command signals ``i(t) = v_off(t) + v_amp(t) * s(w t + phase)``.

One row of an *input array* (shape ``(n, N_INPUT)``) describes the command of one
plant; the columns are the ``IN_*`` indices below.  Offset and amplitude may ramp
linearly, ``v_off(t) = v_off + off_rate (t - t_ref)`` (likewise ``v_amp``), so that
a scenario's slow ramps are integrated exactly rather than as staircases.

``s`` is a zero-mean unit waveform:

* ``SINE``:   ``s = sin(theta)`` (the thesis's frequency-response input),
* ``SQUARE``: ``s = sign(sin(theta))`` (the chapter-4 square input),
* ``CONST``:  ``s = 0`` (a constant or stepped command: steps are jumps of ``v_off``).

The same compiled :func:`command` is used by the plant core and by everything
that needs to know the command (observations, analyses).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SINE, SQUARE, CONST = 0, 1, 2
KINDS = {"sine": SINE, "square": SQUARE, "const": CONST}

IN_KIND, IN_OFF, IN_AMP, IN_W, IN_PHASE, IN_OFF_RATE, IN_AMP_RATE, IN_T_REF = range(8)
N_INPUT = 8

# The highest input frequency any tool accepts, in w* = omega / omega_h (220 Hz on the
# rig).  The servovalve's corner is near w* = 2 and the thesis's Bode range ends at 3;
# at 10 the conventional circuit's amplitude ratio is below -50 dB.  A sine dwell's
# cost grows with w (a step is a fraction of a cycle), so the bound also bounds work.
W_MAX = 10.0
# The lowest: at w* 0.001 one period is 2 pi / w* = 6283 t* (45 s on the rig), far past
# every time constant of the plant.  A dwell or a square wave simulates whole periods, so
# its work grows as 1 / w*: below this it would run for minutes or hours to say nothing
# new.  The env's random scenarios, the analyses (``cycle.drive``, ``step.square_response``)
# and the CLIs (``servo-bode --w``, ``servo-step --square``) all refuse it.
W_MIN = 1e-3


@njit(cache=True, inline="always", error_model="numpy")
def waveform(kind: float, sin_theta: float) -> float:
    """Unit waveform ``s`` of the given kind, from ``sin(theta)``: ``sin``, its sign, or 0.

    Written as selects (no branches), so that the plant core's lane loops vectorise.
    """
    sq = 1.0 if sin_theta >= 0.0 else -1.0
    return sin_theta if kind == SINE else (sq if kind == SQUARE else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def command_value(
    t: float,
    sin_theta: float,
    kind: float,
    off: float,
    amp: float,
    off_rate: float,
    amp_rate: float,
    t_ref: float,
) -> float:
    """``i(t) = (v_off + off_rate dt) + (v_amp + amp_rate dt) s``, ``dt = t - t_ref``.

    ``sin_theta = sin(w t + phase)`` is passed in: :func:`command` takes it from
    ``math.sin``; the plant core's lanes carry it from step to step by the
    angle-addition formula (``model/equations.py``), which LLVM can vectorise and ``sin`` not.
    """
    dt = t - t_ref
    return (off + off_rate * dt) + (amp + amp_rate * dt) * waveform(kind, sin_theta)


@njit(cache=True, inline="always", error_model="numpy")
def command(t: float, inp) -> float:
    """``i(t) = (v_off + off_rate dt) + (v_amp + amp_rate dt) s(w t + phase)``, dt = t - t_ref."""
    return command_value(
        t,
        math.sin(inp[IN_W] * t + inp[IN_PHASE]),
        inp[IN_KIND],
        inp[IN_OFF],
        inp[IN_AMP],
        inp[IN_OFF_RATE],
        inp[IN_AMP_RATE],
        inp[IN_T_REF],
    )


@njit(cache=True)
def command_batch(t, inp):
    """``command`` at times ``t[k, j]`` for plant ``k``; returns an array shaped like ``t``."""
    out = np.empty_like(t)
    for k in range(t.shape[0]):
        for j in range(t.shape[1]):
            out[k, j] = command(t[k, j], inp[k])
    return out


def pack_input(
    n: int,
    *,
    kind="sine",
    v_off=0.15,
    v_amp=0.1,
    w=0.5,
    phase=0.0,
    off_rate=0.0,
    amp_rate=0.0,
    t_ref=0.0,
) -> np.ndarray:
    """Build a validated ``(n, N_INPUT)`` input array; every argument broadcasts over ``n``.

    Raises ``ValueError`` naming the argument: ``kind`` not one of ``sine``,
    ``square``, ``const``; ``v_amp < 0``; ``w <= 0`` for a periodic kind; NaN or inf
    anywhere.  ``v_off + v_amp`` beyond +-1.5 (50 % over the rated current) is
    rejected too, since the servovalve's linear area law ends near its rating.
    """
    from servo_env.model.params import check_finite

    if isinstance(kind, str):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {sorted(KINDS)}; got {kind!r}")
        kind_code = np.full(n, KINDS[kind], dtype=float)
    else:
        kind_code = np.broadcast_to(np.asarray(kind, dtype=float), (n,))
        if not np.all(np.isin(kind_code, list(KINDS.values()))):
            raise ValueError(f"kind codes must be in {sorted(KINDS.values())}")
    off = check_finite("v_off", v_off, -1.5, 1.5)
    amp = check_finite("v_amp", v_amp, 0.0, 1.5)
    periodic = kind_code != CONST
    w_arr = check_finite("w", w)
    if np.any(np.broadcast_to(w_arr, (n,))[periodic] <= 0):
        raise ValueError(f"w must be in (0, inf) for a periodic input; got {w!r}")
    if np.any(np.abs(np.broadcast_to(off, (n,))) + np.broadcast_to(amp, (n,)) > 1.5):
        raise ValueError("|v_off| + v_amp must be in [0, 1.5] (servovalve rating +50 %)")
    out = np.empty((n, N_INPUT))
    out[:, IN_KIND] = kind_code
    out[:, IN_OFF] = off
    out[:, IN_AMP] = amp
    out[:, IN_W] = w_arr
    out[:, IN_PHASE] = check_finite("phase", phase)
    out[:, IN_OFF_RATE] = check_finite("off_rate", off_rate)
    out[:, IN_AMP_RATE] = check_finite("amp_rate", amp_rate)
    out[:, IN_T_REF] = check_finite("t_ref", t_ref)
    return out
