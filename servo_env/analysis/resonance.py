"""The resonance peak of a batch of plants, by either search.

``resonance(prm, v_off, v_amp, method=...)``: ``"dwell"`` (the default:
``frequency.dwell_resonance``, cold-start sine dwells at every grid frequency and three
refinement rounds) or ``"periodic"`` (``periodic.resonance``: the one-period map
warm-started along frequency, cheaper (``bench/bench_atlas.py``); not the default
because at the domain's corners its peak differs from the dwell's by up to 0.02 dB,
see ``periodic.py``).  The analyses of chapters 5-7 use the dwell; the atlas uses the
periodic search (``atlas.grid.ATLAS_METHOD``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from servo_env.analysis.cycle import TOL, W_GRID, Resonance
from servo_env.analysis.frequency import dwell_resonance
from servo_env.analysis.periodic import resonance as periodic_resonance

METHODS = ("periodic", "dwell")
DEFAULT_METHOD = "dwell"


def resonance(
    prm: np.ndarray,
    v_off=0.15,
    v_amp=0.1,
    *,
    w_grid=W_GRID,
    rounds: int | None = None,
    tol: float = TOL,
    method: str | None = None,
) -> Resonance:
    """Peak ``AR`` (dB) and ``w_d*`` of each plant, all plants batched, by ``method``.

    See the module docstring; ``rounds`` of refinement (default: the method's own).
    """
    method = DEFAULT_METHOD if method is None else method
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {method!r}")
    kw: dict[str, Any] = {} if rounds is None else {"rounds": rounds}
    if method == "periodic":
        return periodic_resonance(prm, v_off, v_amp, w_grid=w_grid, tol=tol, **kw)
    return dwell_resonance(prm, v_off, v_amp, w_grid=w_grid, tol=tol, **kw)
