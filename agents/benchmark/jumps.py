"""How an identifying tuner's estimates recover after a jump of the condition.

A **jump** is a step ``k`` whose true ``v_off``, ``v_amp`` or ``t_l`` differs from
step ``k - 1``'s by more than :data:`JUMP` (the scenarios' ramps move them at most
0.0135 a step).  At step ``k`` every causal tuner still acts on the old condition, so
its error there is the jump itself; after it, a sliding window blends both
conditions until the jump has left it.

* :func:`after_jumps` -- the mean ``|estimate - truth|`` of a channel at each lag
  ``0 .. lags - 1`` after the jumps;
* :func:`steps_to_reconverge` -- per jump, the lag after the last step whose error is
  at least ``tol``, looking no further than the next jump or ``lags`` steps.
"""

from __future__ import annotations

import numpy as np

JUMP = 0.02
CHANNELS = ("v_off", "v_amp", "t_l")
TL_TOL = 0.02  # a load error the zone's optimum barely moves for (tests/test_agents.py)


def jump_mask(rec: dict) -> np.ndarray:
    """``(episodes, steps)``: where the true condition jumped (module docstring)."""
    d = np.zeros(np.shape(rec["t_l"]), dtype=bool)
    for q in CHANNELS:
        d[:, 1:] |= np.abs(np.diff(rec[q], axis=1)) > JUMP
    return d


def after_jumps(rec: dict, channel: str, lags: int = 6) -> np.ndarray:
    """Mean ``|est - true|`` of ``channel`` at lags ``0 .. lags - 1`` after each jump."""
    err = np.abs(rec[f"est_{channel}"] - rec[channel])
    ep, k = np.nonzero(jump_mask(rec))
    out = np.full(lags, np.nan)
    for lag in range(lags):
        ok = k + lag < err.shape[1]
        if ok.any():
            out[lag] = float(np.mean(err[ep[ok], k[ok] + lag]))
    return out


def steps_to_reconverge(rec: dict, channel: str = "t_l", tol: float = TL_TOL, lags: int = 10):
    """Per jump, the lag from which ``channel``'s error stays below ``tol`` (module docstring)."""
    err = np.abs(rec[f"est_{channel}"] - rec[channel])
    mask = jump_mask(rec)
    out = []
    for e, k in zip(*np.nonzero(mask), strict=True):
        later = np.nonzero(mask[e, k + 1 :])[0]
        end = min(err.shape[1], k + 1 + (later[0] if len(later) else err.shape[1]), k + lags)
        bad = np.nonzero(err[e, k:end] >= tol)[0]
        out.append(0 if len(bad) == 0 else int(bad[-1]) + 1)
    return np.array(out, dtype=int)
