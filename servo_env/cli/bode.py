r"""``python -m servo_env.cli.bode`` (``servo-bode``): Bode plots of the plant by sine dwell.

Each ``--curve`` is one configuration and tuning, ``conventional`` or
``new:X0:P_R`` (e.g. ``new:0.379:0.1``); every curve shares the input
``--v-off + --v-amp sin(w t*)``, the frequencies and the plant parameters.
All curves and frequencies run as one batch.  Writes the thesis-style figure
(amplitude ratio in dB and phase against ``w*``, one line per curve) and the data
(JSON: per curve, ``w``, ``ar_db``, ``gain1_db``, ``phase_deg``, ``thd``, plus the
quasi-static steady-state gain, the refined peak and ``w_d*``).  ``--eps E`` closes
the velocity loop (eq. 5.6): the curves are then the closed-loop response
``v_i -> phi``, with the bandwidth (``AR`` 3 dB below the steady-state gain).

Example, the thesis's figure of ``x0`` at ``p_r`` = 0.1 against the conventional::

    python -m servo_env.cli.bode --curve conventional --curve new:0.166:0.1 \
        --curve new:0.379:0.1 --curve new:0.920:0.1 --png report/bode.png --json report/bode.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from servo_env.analysis.bode import MODEL_TAGS, bode, plot_bode
from servo_env.analysis.zone import X0_RANGE
from servo_env.common.fileio import atomic_write, atomic_write_text, refuse_bad_outputs
from servo_env.model.oil import T_NOMINAL, params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.packing import EPS_MAX, EPS_MIN
from servo_env.model.params import PlantParams
from servo_env.model.signals import W_MAX, W_MIN


def parse_curve(text: str) -> tuple:
    """``conventional[:MODEL]`` or ``new:X0:P_R[:MODEL]`` -> ``(config, x0, p_r[, model])``.

    ``MODEL`` is ``thesis`` (no pressure floor) or ``floor`` (vacuum floor); without
    it the curve takes the command line's ``--cavitation`` choice.
    """
    parts = text.split(":")
    model: tuple[ModelOptions, ...] = ()
    if parts[-1] in MODEL_TAGS:
        model = (MODEL_TAGS[parts.pop()],)
    if parts == ["conventional"]:
        return ("conventional", 1.0, 0.0, *model)
    if len(parts) != 3 or parts[0] != "new":
        raise ValueError(
            f"--curve must be 'conventional[:MODEL]' or 'new:X0:P_R[:MODEL]' with "
            f"MODEL one of {sorted(MODEL_TAGS)}; got {text!r}"
        )
    try:
        x0, p_r = float(parts[1]), float(parts[2])
    except ValueError:
        raise ValueError(f"--curve new:X0:P_R needs numbers; got {text!r}") from None
    lo, hi = X0_RANGE
    if not lo <= x0 <= hi:
        raise ValueError(
            f"--curve {text!r}: X0 must be in [{lo:g}, {hi:g}], the zone search's range, "
            f"in units of the servovalve's full opening (the rig's 8 turns are 0.92)"
        )
    if not 0 <= p_r < 1:
        raise ValueError(f"--curve {text!r}: P_R must be in [0, 1), a fraction of supply")
    return ("new", x0, p_r, *model)


def with_loop(curves, model: ModelOptions) -> list[tuple]:
    """``(config, x0, p_r, ModelOptions)`` curves: the loop (``eps``) is ``model``'s.

    An untagged curve takes ``model``; a curve with a ``MODEL`` tag keeps its tag's
    floor (``cavitation``) in ``model``'s loop.
    """
    return [
        (*c[:3], ModelOptions(cavitation=c[3].cavitation, eps=model.eps))
        if len(c) == 4
        else (*c, model)
        for c in curves
    ]


def parse_w(text: str, max_points: int = 10_000) -> np.ndarray:
    """``START:STOP:N`` -> ``N`` log-spaced frequencies; ``W_MIN <= START < STOP <= W_MAX``."""
    try:
        sa, sb, sn = text.split(":")
        a, b, n = float(sa), float(sb), int(sn)
    except ValueError:
        raise ValueError(
            f"--w must be START:STOP:N (numbers, N an integer); got {text!r}"
        ) from None
    if not (np.isfinite(a) and np.isfinite(b) and W_MIN <= a < b <= W_MAX):
        raise ValueError(
            f"--w needs {W_MIN:g} <= START < STOP <= {W_MAX:g} (w* = omega / omega_h; "
            f"model.signals.W_MIN, W_MAX); got {text!r}"
        )
    if not 2 <= n <= max_points:
        raise ValueError(f"--w needs N in [2, {max_points}]; got {n}")
    return np.geomspace(a, b, n)


def main(argv=None) -> int:
    """Compute the Bode curves, print their summaries (write ``--png``, ``--json``); 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.bode", description="Sine-dwell Bode plot of the servo model."
    )
    ap.add_argument(
        "--curve",
        action="append",
        default=None,
        help="'conventional[:MODEL]' or 'new:X0:P_R[:MODEL]', MODEL 'thesis' or "
        "'floor' (repeatable)",
    )
    ap.add_argument("--v-off", type=float, default=0.15)
    ap.add_argument("--v-amp", type=float, default=0.1)
    ap.add_argument(
        "--w",
        default="0.05:3:40",
        help=f"START:STOP:N, log-spaced, within [{W_MIN:g}, {W_MAX:g}]",
    )
    ap.add_argument("--temperature", type=float, default=T_NOMINAL, help="oil temperature, degC")
    ap.add_argument(
        "--cavitation",
        action="store_true",
        help="floor the chamber pressures at vacuum in curves without a MODEL tag "
        "(default: the thesis's equations, no floor)",
    )
    ap.add_argument(
        "--eps",
        type=float,
        default=None,
        help=f"close the velocity loop with this eps in [{EPS_MIN:g}, {EPS_MAX:g}] "
        "(default: open loop, the thesis's runs)",
    )
    for f in ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v"):
        ap.add_argument(f"--{f.replace('_', '-')}", type=float, default=getattr(PlantParams, f))
    ap.add_argument("--png", default=None, help="write the figure here")
    ap.add_argument("--json", default=None, help="write the data here")
    args = ap.parse_args(argv)

    refuse_bad_outputs(ap, {"--png": args.png, "--json": args.json}, figures=("--png",))
    try:
        model = ModelOptions(cavitation=args.cavitation, eps=args.eps)
        curves = with_loop(
            [parse_curve(c) for c in (args.curve or ["conventional", "new:0.379:0.1"])], model
        )
        w = parse_w(args.w)
        base = PlantParams(args.alpha, args.gamma, args.c_im, args.c_em, args.t_l, args.tau_v)
        params = params_at_temperature(args.temperature, base)
        t0 = time.perf_counter()
        data = bode(
            curves,
            w,
            args.v_off,
            args.v_amp,
            params,
            model=model,
        )
    except ValueError as e:
        ap.error(str(e))
    seconds = time.perf_counter() - t0
    if args.json:
        atomic_write_text(
            args.json,
            json.dumps(
                {
                    "v_off": args.v_off,
                    "v_amp": args.v_amp,
                    "temperature": args.temperature,
                    "params": params.as_dict(),
                    "curves": data,
                },
                indent=1,
            ),
        )
    if args.png:
        models = sorted({ModelOptions.from_dict(c["model"]).label() for c in data})
        with atomic_write(args.png) as tmp:
            plot_bode(
                data,
                str(tmp),
                f"sine dwell {args.v_off:g} + {args.v_amp:g} sin(w t*), "
                f"{args.temperature:g} degC; model: "
                f"{' vs '.join(models)}"
                f"{' (dashed: vacuum floor)' if len(models) > 1 else ''}",
            )
    for c in data:
        bw = c.get("bandwidth_w", "open")
        print(
            f"{c['label']:44s} gain {c['steady_state_gain_db']:7.3f} dB  "
            f"peak {c['peak_db']:7.3f} dB at w* {c['w_peak']:.3f}"
            + ("" if bw == "open" else f"  bandwidth w* {'-' if bw is None else f'{bw:.3f}'}")
        )
    wrote = [p for p in (args.png, args.json) if p]
    print(f"{'wrote ' + ' and '.join(wrote) if wrote else 'computed'} ({seconds:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
