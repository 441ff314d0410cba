"""The model's step-response trends against the ones the thesis reports (chapters 1 and 8).

The thesis cites earlier step-response work on the new configuration (a linear
actuator, so trends, not numbers):

* as the orifice is made smaller: more damping, lower steady-state velocity, no
  appreciable change in rise time or damped natural frequency;
* as the back pressure is raised: less overshoot, some reduction in settling time,
  lower steady-state velocity;

and concludes (chapter 8) that the new configuration's damped natural frequency is
about ``1/sqrt2`` of the conventional's and its settling time is increased.

:func:`step_trends` computes each claim's metric (``analysis.step``) along a sweep
of the knob, open loop and closed loop, and judges it:

* a direction ("more", "less", "lower", "reduction"): the Spearman rank
  correlation ``rho`` of the metric against the knob's change the claim names must
  have the claimed sign with ``|rho| >= 0.8`` (``agrees``); the opposite sign with
  ``|rho| >= 0.8`` is ``disagrees``; anything between is ``no clear trend``;
* "no appreciable change": the sweep's spread ``(max - min) / mean`` must stay
  below ``APPRECIABLE`` (15 %);
* the two chapter-8 ratios at the 5-turn tuning (``x0`` 0.379, ``p_r`` 0.1): the
  ``w_d`` ratio agrees within ``[0.6, 0.85]`` (``1/sqrt2`` +- 15 %), the settling
  time agrees if the new configuration's is longer.

More damping is read as less overshoot (the step's damping is what overshoot
measures; ``w_d`` is tabulated beside it).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr

from servo_env.analysis.step import step_response
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams

# The thesis's metering-valve turns 2 .. 8 and back pressures 0 .. 400 psi.
X0_SWEEP = (0.166, 0.294, 0.379, 0.513, 0.92)
PR_SWEEP = (0.0, 0.1, 0.2, 0.3, 0.4)
X0_AT, PR_AT = 0.513, 0.1  # the other knob's value along each sweep (figs. 6.x)
NOMINAL = (0.379, 0.1)  # five turns at 100 psi: the thesis's desirable tuning
APPRECIABLE = 0.15
CLEAR = 0.8

# (knob, claim, metric, expected sign of d metric / d knob as the claim moves it)
# The orifice claims are "as it is made smaller": a sign of +1 means the metric
# falls as x0 falls.  None: "no appreciable change".
CLAIMS = (
    ("x0", "more damping (less overshoot)", "overshoot", +1),
    ("x0", "lower steady-state velocity", "phi_ss", +1),
    ("x0", "no appreciable change in rise time", "rise_time", None),
    ("x0", "no appreciable change in damped natural frequency", "w_d", None),
    ("p_r", "less overshoot", "overshoot", -1),
    ("p_r", "some reduction in settling time (2 %)", "settling_2", -1),
    ("p_r", "some reduction in settling time (5 %)", "settling_5", -1),
    ("p_r", "lower steady-state velocity", "phi_ss", -1),
)

# Chapter 8's two statements at the 5-turn tuning: (claim, metric, rule on new / conventional).
CHAPTER_8 = (
    (
        "damped natural frequency about 1/sqrt2 of the conventional's",
        "w_d",
        lambda r: 0.6 <= r <= 0.85,
    ),
    ("settling time increased (2 %)", "settling_2", lambda r: r > 1.0),
    ("settling time increased (5 %)", "settling_5", lambda r: r > 1.0),
)


def _judge(knob: np.ndarray, vals: np.ndarray, sign: int | None) -> tuple[str, float]:
    finite = np.isfinite(vals)
    if sign is None:
        v = vals[finite]
        if v.size < 2:
            return "undefined (no oscillation)", float("nan")
        spread = float((v.max() - v.min()) / abs(v.mean()))
        return ("agrees" if spread < APPRECIABLE else "disagrees"), spread
    if finite.sum() < 3:
        return "undefined", float("nan")
    rho = float(spearmanr(knob[finite], vals[finite]).statistic)
    if not np.isfinite(rho):  # a constant metric
        return "no clear trend", 0.0
    if rho * sign >= CLEAR:
        return "agrees", rho
    if rho * sign <= -CLEAR:
        return "disagrees", rho
    return "no clear trend", rho


def step_trends(
    eps_values=(None, 1.0), v_from: float = 0.05, v_to: float = 0.25, params=None
) -> dict:
    """Every claim (module docstring) for each loop setting of ``eps_values``.

    Returns ``{"input": ..., "rows": [...]}``; a row holds the claim, the knob's range,
    the metric along the sweep, ``rho`` or the spread, and the verdict.
    """
    params = PlantParams() if params is None else params
    rows = []
    for eps in eps_values:
        model = ModelOptions(eps=eps)
        loop = "open loop" if eps is None else f"eps {eps:g}"
        x0 = np.r_[X0_SWEEP, np.full(len(PR_SWEEP), X0_AT), NOMINAL[0], 1.0]
        pr = np.r_[np.full(len(X0_SWEEP), PR_AT), PR_SWEEP, NOMINAL[1], 0.0]
        cfg = ["new"] * (len(x0) - 1) + ["conventional"]
        prm = pack_params(len(x0), params, config=cfg, x0=x0, p_r=pr, **model.pack_kwargs())
        m = step_response(prm, v_from, v_to, duration=60.0).metrics
        nx = len(X0_SWEEP)
        sweeps = {
            "x0": (np.asarray(X0_SWEEP), slice(0, nx), f"p_r {PR_AT:g}"),
            "p_r": (np.asarray(PR_SWEEP), slice(nx, nx + len(PR_SWEEP)), f"x0 {X0_AT:g}"),
        }
        for knob, claim, metric, sign in CLAIMS:
            k, sl, other = sweeps[knob]
            vals = m[metric][sl]
            verdict, stat = _judge(k, vals, sign)
            rows.append(
                {
                    "loop": loop,
                    "knob": knob,
                    "range": f"{knob} {k[0]:g} .. {k[-1]:g} at {other}",
                    "claim": claim,
                    "metric": metric,
                    "values": [None if not np.isfinite(v) else float(v) for v in vals],
                    "statistic": "spread" if sign is None else "rho",
                    "value": stat,
                    "verdict": verdict,
                }
            )
        new, conv = -2, -1
        versus = f"new x0 {NOMINAL[0]:g} p_r {NOMINAL[1]:g} vs conventional"
        for claim, metric, agrees in CHAPTER_8:
            ratio = float(m[metric][new] / m[metric][conv])
            rows.append(
                {
                    "loop": loop,
                    "knob": "config",
                    "range": versus,
                    "claim": claim,
                    "metric": metric,
                    "values": [float(m[metric][new]), float(m[metric][conv])],
                    "statistic": "ratio",
                    "value": ratio,
                    "verdict": "agrees" if agrees(ratio) else "disagrees",
                }
            )
    return {"input": {"v_from": v_from, "v_to": v_to}, "rows": rows}


def trends_markdown(data: dict) -> str:
    """The trend table as Markdown, one row per claim and loop setting."""
    inp = data["input"]
    lines = [
        f"Step {inp['v_from']:g} -> {inp['v_to']:g} of the thesis's model.  rho: Spearman "
        f"rank correlation of the metric with the knob; spread: (max - min) / mean, "
        f"appreciable above {100 * APPRECIABLE:g} %; ratio: new / conventional.  Times in "
        "t* (7.2 ms each on the rig).",
        "",
        "| loop | claim (thesis) | range | metric along the range | statistic | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for r in data["rows"]:
        vals = ", ".join("-" if v is None else f"{v:.3g}" for v in r["values"])
        stat = f"{r['statistic']} {r['value']:.2f}" if np.isfinite(r["value"]) else "-"
        lines.append(
            f"| {r['loop']} | {r['claim']} | {r['range']} | {r['metric']}: {vals} | "
            f"{stat} | {r['verdict']} |"
        )
    return "\n".join(lines) + "\n"
