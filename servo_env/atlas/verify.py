"""Checking an atlas against direct computation at random points."""

from __future__ import annotations

import numpy as np

from servo_env.analysis.zone import conventional, evaluate
from servo_env.atlas.atlas import Atlas, random_points
from servo_env.atlas.quantities import zone_quantities
from servo_env.model.oil import params_at_temperature


def direct(atlas: Atlas, pts: dict) -> dict:
    """Direct frequency-response computation at atlas points, for checking interpolation."""
    base = atlas.params()
    pp = params_at_temperature(pts["temperature"], base.replace(t_l=pts["t_l"]))
    method = atlas.meta.get("method", "dwell")  # files before the periodic search: dwell
    ref = conventional(pp, pts["v_off"], pts["v_amp"], model=atlas.model, method=method)
    r = evaluate(
        pp,
        "new",
        pts["x0"],
        pts["p_r"],
        pts["v_off"],
        pts["v_amp"],
        model=atlas.model,
        method=method,
    )
    return zone_quantities(r.gain_db - ref.gain_db, ref.peak_db - r.peak_db)


def check(atlas: Atlas, n: int = 200, seed: int = 0) -> dict:
    """Interpolation error (dB) at ``n`` random points: max, 99th and 95th percentiles."""
    pts = random_points(atlas, n, np.random.default_rng(seed))
    d = direct(atlas, pts)
    q = atlas.query(**pts)
    out = {}
    for k in ("gain_advantage", "peak_margin", "margin"):
        e = np.abs(q[k] - d[k])
        out[k] = {
            "max": float(e.max()),
            "p99": float(np.percentile(e, 99)),
            "p95": float(np.percentile(e, 95)),
            "mean": float(e.mean()),
        }
    return out
