"""Bode plots of the plant by sine dwell: every curve and frequency in one batch.

Each curve is one configuration and tuning, ``("conventional",)`` or
``("new", x0, p_r)``; every curve shares the input ``v_off + v_amp sin(w t*)``, the
frequencies and the plant parameters.  :func:`bode` returns per curve ``w``,
``ar_db``, ``gain1_db``, ``phase_deg``, ``thd``, plus the quasi-static steady-state
gain, the refined peak and ``w_d*`` (closed-loop curves also ``bandwidth_w``,
:func:`bandwidth`); :func:`plot_bode` draws the thesis-style figure
(amplitude ratio in dB and phase against ``w*``).  The command line is
``servo_env.cli.bode``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from servo_env.analysis.frequency import sine_dwell, steady_state_gain_db
from servo_env.analysis.resonance import resonance
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams

MODEL_TAGS = {"thesis": ModelOptions(), "floor": ModelOptions(cavitation=True)}


def bode(
    curves,
    w,
    v_off=0.15,
    v_amp=0.1,
    params: PlantParams | None = None,
    *,
    model: ModelOptions | dict | None = None,
) -> list[dict]:
    """Sine-dwell data for each ``(config, x0, p_r)`` of ``curves`` at frequencies ``w``.

    ``curves`` may also hold ``(config, x0, p_r, model)`` entries, each curve with its
    own model options (``model.options.ModelOptions``); the others take ``model``
    (default: the thesis's equations, no pressure floor).
    """
    params = PlantParams() if params is None else params
    curves = [(*c[:3], ModelOptions.coerce(c[3] if len(c) == 4 else model)) for c in curves]
    models = [c[3] for c in curves]
    w = np.asarray(w, dtype=float)
    nc, nw = len(curves), len(w)
    prm1 = curve_params(curves, params)
    d = sine_dwell(np.repeat(prm1, nw, axis=0), np.tile(w, nc), v_off, v_amp)
    gain = steady_state_gain_db(prm1, v_off, v_amp)
    res = resonance(prm1, v_off, v_amp)
    out = []
    tag = {m.label() for m in models}
    for k, (c, x, p, _) in enumerate(curves):
        sl = slice(k * nw, (k + 1) * nw)
        label = curve_label(c, x, p)
        if len(tag) > 1:  # mixed models: say which is which
            label += f" ({models[k].label()})"
        out.append(
            {
                "label": label,
                "config": c,
                "x0": x,
                "p_r": p,
                "model": models[k].as_dict(),
                "w": w.tolist(),
                "ar_db": d.ar_db[sl].tolist(),
                "gain1_db": d.gain1_db[sl].tolist(),
                "phase_deg": np.degrees(np.unwrap(np.radians(d.phase_deg[sl]))).tolist(),
                "thd": d.thd[sl].tolist(),
                "cycles": d.cycles[sl].tolist(),
                "steady_state_gain_db": float(gain[k]),
                "peak_db": float(res.peak_db[k]),
                "w_peak": float(res.w_peak[k]),
                "resonant": bool(res.resonant[k]),
            }
        )
        if models[k].closed_loop:
            bw = bandwidth(w, d.ar_db[sl], float(gain[k]))
            out[-1]["bandwidth_w"] = None if bw is None else float(bw)
    return out


def curve_params(curves, params: PlantParams) -> np.ndarray:
    """One parameter row per ``(config, x0, p_r, ModelOptions)`` curve, as one array."""
    return np.concatenate(
        [pack_params(1, params, config=c, x0=x, p_r=p, **m.pack_kwargs()) for c, x, p, m in curves]
    )


def curve_label(config: str, x0: float, p_r: float) -> str:
    """``conventional`` or ``new x0=X p_r=P``, a curve's name in figures and tables."""
    return "conventional" if config == "conventional" else f"new x0={x0:g} p_r={p_r:g}"


def bandwidth(w: np.ndarray, ar_db: np.ndarray, gain_db: float) -> float | None:
    """The closed loop's bandwidth: the lowest ``w`` where ``AR <= G - 3 dB``.

    ``G`` is the steady-state gain; between grid points the crossing is interpolated
    linearly in ``(log w, dB)``.  ``None`` if ``AR`` stays above ``G - 3 dB`` on ``w``.
    """
    below = np.flatnonzero(ar_db <= gain_db - 3.0)
    if below.size == 0:
        return None
    k = below[0]
    if k == 0:
        return float(w[0])
    a0, a1 = ar_db[k - 1] - (gain_db - 3.0), ar_db[k] - (gain_db - 3.0)
    lw = np.log(w[k - 1]) + a0 / (a0 - a1) * (np.log(w[k]) - np.log(w[k - 1]))
    return float(np.exp(lw))


def plot_bode(data: list[dict], path: str, title: str = "") -> None:
    """Amplitude ratio (dB) and phase (deg) against ``w*``, one line per curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    # One colour per tuning; the vacuum-floored model dashed beside the thesis's solid.
    colours: dict[tuple[str, float, float], Any] = {}
    for c in data:
        key = (c["config"], c["x0"], c["p_r"])
        colours.setdefault(key, f"C{len(colours)}")
        ls = "--" if c.get("model", {}).get("cavitation") else "-"
        a1.semilogx(c["w"], c["ar_db"], ls, color=colours[key], label=c["label"])
        a1.plot(c["w_peak"], c["peak_db"], "v", color=colours[key])
        a2.semilogx(c["w"], c["phase_deg"], ls, color=colours[key])
    # The resonance is a few dB tall: keep it legible above the roll-off.
    top = max(max(c["ar_db"]) for c in data)
    a1.set_ylim(max(min(min(c["ar_db"]) for c in data), top - 15.0) - 0.5, top + 1.0)
    a1.set_ylabel("amplitude ratio (max-min)/(2 v_amp) [dB]")
    a2.set_ylabel("phase of phi behind v_i [deg]")
    a2.set_xlabel("input frequency w* = omega_r/omega_h")
    a1.grid(True, which="both", alpha=0.3)
    a2.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=8)
    a1.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
