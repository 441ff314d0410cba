"""Bode plots of the plant by sine dwell: ``python -m servo_env.bode``.

Each ``--curve`` is one configuration and tuning, ``conventional`` or
``new:X0:P_R`` (e.g. ``new:0.379:0.1``); every curve shares the input
``--v-off + --v-amp sin(w t*)``, the frequencies and the plant parameters.
All curves and frequencies run as one batch.  Writes the thesis-style figure
(amplitude ratio in dB and phase against ``w*``, one line per curve) and the data
(JSON: per curve, ``w``, ``ar_db``, ``gain1_db``, ``phase_deg``, ``thd``, plus the
quasi-static steady-state gain, the refined peak and ``w_d*``).

Example, the thesis's figure of ``x0`` at ``p_r`` = 0.1 against the conventional::

    python -m servo_env.bode --curve conventional --curve new:0.166:0.1 \\
        --curve new:0.379:0.1 --curve new:0.920:0.1 --png bode.png --json bode.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from .frequency import resonance, sine_dwell, steady_state_gain_db
from .oil import T_NOMINAL, params_at_temperature
from .params import PlantParams
from .plant import pack_params


def parse_curve(text: str) -> tuple[str, float, float]:
    """``conventional`` or ``new:X0:P_R`` -> ``(config, x0, p_r)``."""
    if text == "conventional":
        return "conventional", 1.0, 0.0
    parts = text.split(":")
    if len(parts) != 3 or parts[0] != "new":
        raise ValueError(f"--curve must be 'conventional' or 'new:X0:P_R'; got {text!r}")
    return "new", float(parts[1]), float(parts[2])


def bode(curves, w, v_off=0.15, v_amp=0.1, params: PlantParams | None = None) -> list[dict]:
    """Sine-dwell data for each ``(config, x0, p_r)`` of ``curves`` at frequencies ``w``."""
    params = PlantParams() if params is None else params
    w = np.asarray(w, dtype=float)
    nc, nw = len(curves), len(w)
    cfg = [c[0] for c in curves]
    x0 = np.array([c[1] for c in curves])
    pr = np.array([c[2] for c in curves])
    prm1 = pack_params(nc, params, config=np.array(cfg), x0=x0, p_r=pr)
    d = sine_dwell(np.repeat(prm1, nw, axis=0), np.tile(w, nc), v_off, v_amp)
    gain = steady_state_gain_db(prm1, v_off, v_amp)
    res = resonance(prm1, v_off, v_amp)
    out = []
    for k, (c, x, p) in enumerate(curves):
        sl = slice(k * nw, (k + 1) * nw)
        out.append({
            "label": "conventional" if c == "conventional" else f"new x0={x:g} p_r={p:g}",
            "config": c, "x0": x, "p_r": p,
            "w": w.tolist(), "ar_db": d.ar_db[sl].tolist(), "gain1_db": d.gain1_db[sl].tolist(),
            "phase_deg": np.degrees(np.unwrap(np.radians(d.phase_deg[sl]))).tolist(),
            "thd": d.thd[sl].tolist(), "cycles": d.cycles[sl].tolist(),
            "steady_state_gain_db": float(gain[k]), "peak_db": float(res.peak_db[k]),
            "w_peak": float(res.w_peak[k]), "resonant": bool(res.resonant[k]),
        })
    return out


def plot_bode(data: list[dict], path: str, title: str = "") -> None:
    """Amplitude ratio (dB) and phase (deg) against ``w*``, one line per curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for c in data:
        (line,) = a1.semilogx(c["w"], c["ar_db"], label=c["label"])
        a1.plot(c["w_peak"], c["peak_db"], "v", color=line.get_color())
        a2.semilogx(c["w"], c["phase_deg"], color=line.get_color())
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m servo_env.bode",
                                 description="Sine-dwell Bode plot of the servo model.")
    ap.add_argument("--curve", action="append", default=None,
                    help="'conventional' or 'new:X0:P_R' (repeatable)")
    ap.add_argument("--v-off", type=float, default=0.15)
    ap.add_argument("--v-amp", type=float, default=0.1)
    ap.add_argument("--w", default="0.05:3:40", help="START:STOP:N, log-spaced")
    ap.add_argument("--temperature", type=float, default=T_NOMINAL, help="oil temperature, degC")
    for f in ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v"):
        ap.add_argument(f"--{f.replace('_', '-')}", type=float, default=getattr(PlantParams, f))
    ap.add_argument("--png", default="bode.png")
    ap.add_argument("--json", default="bode.json")
    args = ap.parse_args(argv)
    try:
        curves = [parse_curve(c) for c in (args.curve or ["conventional", "new:0.379:0.1"])]
        a, b, n = args.w.split(":")
        w = np.geomspace(float(a), float(b), int(n))
        base = PlantParams(args.alpha, args.gamma, args.c_im, args.c_em, args.t_l, args.tau_v)
        params = params_at_temperature(args.temperature, base)
        t0 = time.perf_counter()
        data = bode(curves, w, args.v_off, args.v_amp, params)
    except ValueError as e:
        ap.error(str(e))
    seconds = time.perf_counter() - t0
    for p in (args.png, args.json):
        Path(p).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"v_off": args.v_off, "v_amp": args.v_amp,
                                           "temperature": args.temperature,
                                           "params": params.as_dict(), "curves": data},
                                          indent=1))
    plot_bode(data, args.png, f"sine dwell {args.v_off:g} + {args.v_amp:g} sin(w t*), "
                              f"{args.temperature:g} degC")
    for c in data:
        print(f"{c['label']:28s} gain {c['steady_state_gain_db']:7.3f} dB  "
              f"peak {c['peak_db']:7.3f} dB at w* {c['w_peak']:.3f}")
    print(f"wrote {args.png} and {args.json} ({seconds:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
