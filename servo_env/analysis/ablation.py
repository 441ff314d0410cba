"""Ablation of the model's open choices against the thesis's chapter 5-7 results.

The default plant is the thesis's equations; every choice the thesis leaves open
(``model.options.ModelOptions``, and the relief valve's no-reverse-flow rule in
``orifice.py``) is varied here one at a time, and the numbers the thesis reports
are recomputed for each variant at its standard input ``0.15 + 0.1 sin``, ``t_l``
0.058, 45 degC:

* conventional ``w_d*`` (thesis ~0.7);
* new-configuration resonance at ``p_r`` 0.1, ``x0`` 0.379 / 0.513 / 0.92 (0.45-0.50);
* the 6-turn peak over the conventional's, ``P(0.513, 0.1) - P_c`` (thesis: > 0);
* the master graph (fig. 7.1): lower and upper boundary at ``p_r`` 0.1 (0.358, 0.44),
  whether an upper boundary exists at 0.30 (no) and a zone at 0.40 (no), and the
  range of ``w_d*`` along the boundaries (0.47-0.48).

Variants: the thesis's model; the vacuum floor (``cavitation=True``); ``delta``
halved and doubled; ``phi_eps`` a tenth.  The relief valve's rule is not a variant
but a measurement: :func:`engagement` integrates the steady cycle at resonance of
tunings across the zone and reports how close each addition comes to acting -- the
smallest relief drop ``p2 - p_r`` (the rule acts only below 0), the smallest
``phi / phi_eps`` (``tanh`` departs from 1 by < 4e-9 above 10; the conventional
circuit nearly stops its motor at resonance, at 1.3 ``phi_eps``, which is why
``phi_eps / 10`` -- there the thesis's constant ``t_l`` -- moves its ``w_d*`` by
0.007), the smallest spool
opening (the DCV switches only below 0) -- and the lowest inlet pressure ``p1``,
which is where the thesis's equations go below tank pressure.

``python -m servo_env.cli.ablation --md report/ablation.md --json report/ablation.json``
prints both tables.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from servo_env.analysis.frequency import sine_dwell
from servo_env.analysis.resonance import resonance
from servo_env.analysis.zone import conventional, evaluate, find_zone
from servo_env.model.oil import T_NOMINAL, params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.packing import P1, P2, PHI, X_V, pack_params
from servo_env.model.params import PlantParams

STANDARD = {"v_off": 0.15, "v_amp": 0.1, "t_l": 0.058}
P_R_GRAPH = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
VARIANTS = {
    "thesis (default)": ModelOptions(),
    "vacuum floor": ModelOptions(cavitation=True),
    "delta / 2": ModelOptions(delta=5e-4),
    "delta x 2": ModelOptions(delta=2e-3),
    "phi_eps / 10": ModelOptions(phi_eps=1e-4),
}
# What the thesis reports (read off its plots) and the tolerance of that reading.
THESIS = {
    "conv_w": ("~0.7", 0.70, 0.03),
    "w_379": ("0.45-0.50", (0.45, 0.50), 0.01),
    "w_513": ("0.45-0.50", (0.45, 0.50), 0.01),
    "w_920": ("0.45-0.50", (0.45, 0.50), 0.01),
    "six_over_pc": ("> 0 (peaks too high)", None, None),
    "lower_010": ("0.358", 0.358, 0.025),
    "upper_010": ("0.44", 0.44, 0.035),
    "upper_030": ("none", None, None),
    "zone_040": ("none", None, None),
    "w_d_range": ("0.47-0.48", (0.47, 0.48), 0.05),
}
COLUMNS = {
    "conv_w": "conv. w_d*",
    "w_379": "w_d* 5 turns",
    "w_513": "w_d* 6 turns",
    "w_920": "w_d* 8 turns",
    "six_over_pc": "6-turn P - P_c [dB]",
    "lower_010": "lower @ 0.1",
    "upper_010": "upper @ 0.1",
    "upper_030": "upper @ 0.30",
    "zone_040": "zone @ 0.40",
    "w_d_range": "w_d* on boundaries",
}


def chapter_numbers(model: ModelOptions, params: PlantParams | None = None) -> dict:
    """The thesis's chapter 5-7 numbers (module docstring) for one model variant."""
    base = PlantParams() if params is None else params
    pp = params_at_temperature(T_NOMINAL, base.replace(t_l=STANDARD["t_l"]))
    vo, va = STANDARD["v_off"], STANDARD["v_amp"]
    ref = conventional(pp, vo, va, model=model)
    r = evaluate(pp, "new", np.array([0.379, 0.513, 0.920]), 0.1, vo, va, model=model)
    z = find_zone(vo, va, STANDARD["t_l"], P_R_GRAPH, params=base, model=model)
    k10, k30, k40 = (z.p_r.index(v) for v in (0.1, 0.3, 0.4))
    w_d = [w for w in z.w_d_lower + z.w_d_upper if w is not None]
    return {
        "conv_w": float(ref.w_peak),
        "w_379": float(r.w_peak[0]),
        "w_513": float(r.w_peak[1]),
        "w_920": float(r.w_peak[2]),
        "six_over_pc": float(r.peak_db[1] - ref.peak_db),
        "lower_010": z.lower[k10],
        "upper_010": z.upper[k10],
        "upper_030": z.upper[k30],
        "zone_040": bool(z.exists[k40]),
        "w_d_range": (min(w_d), max(w_d)),
    }


def agrees(key: str, value) -> bool:
    """Whether a variant's number agrees with the thesis's reading within its tolerance."""
    _, target, tol = THESIS[key]
    if key == "six_over_pc":
        return value > 0
    if key == "upper_030":
        return value is None
    if key == "zone_040":
        return value is False
    if value is None:
        return False
    if isinstance(target, tuple):
        lo, hi = (value, value) if not isinstance(value, tuple) else value
        return target[0] - tol <= lo and hi <= target[1] + tol
    return abs(value - target) <= tol


def engagement(
    x0=(0.294, 0.379, 0.44, 0.513, 0.92),
    p_r=(0.0, 0.1, 0.2, 0.3),
    model: ModelOptions | None = None,
    params: PlantParams | None = None,
) -> list:
    """Steady cycle at each tuning's own resonance: how near each addition comes to acting.

    Per tuning ``(x0, p_r)`` of the new configuration at the standard input, and first
    the conventional circuit (``x0`` and ``p_r`` ``None``): ``w_d*``, the lowest
    ``p1`` (below 0 is below tank pressure), the lowest relief drop ``p2 - p_r``
    (``None`` for the conventional, which has no relief valve), the lowest ``phi``
    over ``phi_eps`` and the lowest spool opening.
    """
    model = ModelOptions() if model is None else model
    base = PlantParams() if params is None else params
    pp = params_at_temperature(T_NOMINAL, base.replace(t_l=STANDARD["t_l"]))
    X, R = (
        a.ravel() for a in np.meshgrid(np.asarray(x0, float), np.asarray(p_r, float), indexing="ij")
    )
    cfg = np.array(["conventional"] + ["new"] * len(X))
    X, R = np.concatenate([[1.0], X]), np.concatenate([[0.0], R])
    prm = pack_params(len(X), pp, config=cfg, x0=X, p_r=R, **model.pack_kwargs())
    vo, va = STANDARD["v_off"], STANDARD["v_amp"]
    w = resonance(prm, vo, va).w_peak
    cyc = cast(
        np.ndarray,
        sine_dwell(
            prm,
            w,
            vo,
            va,
            n_per_cycle=256,  # keep_cycle: an array
            keep_cycle=True,
        ).last_cycle,
    )
    new = cfg == "new"
    return [
        {
            "x0": float(X[k]) if new[k] else None,
            "p_r": float(R[k]) if new[k] else None,
            "w_d": float(w[k]),
            "p1_min": float(cyc[k, :, P1].min()),
            "relief_drop_min": float((cyc[k, :, P2] - R[k]).min()) if new[k] else None,
            "phi_over_eps_min": float(cyc[k, :, PHI].min() / model.phi_eps),
            "x_v_min": float(cyc[k, :, X_V].min()),
        }
        for k in range(len(X))
    ]


def _fmt(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, tuple):
        return f"{v[0]:.3f}-{v[1]:.3f}"
    return f"{v:.3f}"


def markdown(rows: dict, eng: list) -> str:
    """Both tables as Markdown: the ablation, then the engagement of each addition."""
    keys = list(COLUMNS)
    out = [
        "| model | " + " | ".join(COLUMNS[k] for k in keys) + " |",
        "|---|" + "---|" * len(keys),
        "| **thesis reads** | " + " | ".join(THESIS[k][0] for k in keys) + " |",
    ]
    for name, nums in rows.items():
        cells = [_fmt(nums[k]) + ("" if agrees(k, nums[k]) else " ✗") for k in keys]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += [
        "",
        "✗: outside the thesis's reading by more than its tolerance "
        "(w_d* 0.01-0.03, boundaries 0.025/0.035, w_d* on the boundaries 0.05).",
        "",
        "| x0 | p_r | w_d* | min p1 | min (p2 - p_r) | min phi/phi_eps | min x_v |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e in eng:
        conv = e["x0"] is None
        head = "conv. | - " if conv else f"{e['x0']:.3f} | {e['p_r']:.2f}"
        drop = "-" if conv else f"{e['relief_drop_min']:+.4f}"
        out.append(
            f"| {head} | {e['w_d']:.3f} | {e['p1_min']:+.3f} | {drop} | "
            f"{e['phi_over_eps_min']:.1f} | {e['x_v_min']:.3f} |"
        )
    return "\n".join(out) + "\n"
