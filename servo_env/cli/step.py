r"""``python -m servo_env.cli.step`` (``servo-step``): step and square-wave responses.

Each ``--curve`` is one configuration and tuning, as in ``servo_env.cli.bode``
(``conventional`` or ``new:X0:P_R``).  ``--eps E`` closes the velocity loop (eq. 5.6;
default: open loop, the thesis's runs).  The input is a step ``--from`` -> ``--to``,
or with ``--square W`` a square wave between the two levels at ``w* = W`` (metrics
of its last rising edge).  Writes a figure of ``phi(t*)`` with each curve's final
value and 2 % band (``--png``) and the metrics (``--json``; ``analysis.step``'s
module docstring defines them).

Example, the two configurations in the loop at ``eps = 1``::

    python -m servo_env.cli.step --curve conventional --curve new:0.379:0.1 --eps 1 \
        --png report/step.png --json report/step.json
"""

from __future__ import annotations

import argparse
import json
import time

from servo_env.analysis.bode import curve_label, curve_params
from servo_env.analysis.step import STEP_METRICS, square_response, step_response
from servo_env.cli.bode import parse_curve, with_loop
from servo_env.common.fileio import atomic_write, atomic_write_text, refuse_bad_outputs
from servo_env.model.options import ModelOptions
from servo_env.model.packing import EPS_MAX, EPS_MIN
from servo_env.model.params import PlantParams
from servo_env.model.signals import W_MAX, W_MIN


def responses(curves, v_from, v_to, square, duration, params):
    """The step (or square-wave) responses of ``curves`` as one batch."""
    prm = curve_params(curves, params)
    if square is None:
        return step_response(prm, v_from, v_to, duration=duration)
    mid, half = 0.5 * (v_from + v_to), 0.5 * (v_to - v_from)
    if half <= 0:
        raise ValueError("--square needs --to above --from (the wave's two levels)")
    return square_response(prm, mid, half, w=square, cycles=3)


def plot_steps(labels, res, path: str, title: str) -> None:
    """``phi(t*)`` per curve with its final value, 2 % band and the command."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for k, lab in enumerate(labels):
        m = res.row(k)
        c = f"C{k}"
        ts = m["settling_2"]
        ax.plot(
            res.t,
            res.phi[k],
            color=c,
            label=f"{lab}: overshoot {m['overshoot']:.1f} %, "
            f"t_s(2 %) {'-' if ts is None else f'{ts:.1f}'}",
        )
        ss = m["phi_ss"]
        ax.axhspan(
            ss - 0.02 * abs(ss - res.phi_0[k]),
            ss + 0.02 * abs(ss - res.phi_0[k]),
            color=c,
            alpha=0.12,
            lw=0,
        )
    ax.set_xlabel("t* = omega_h t   (1 t* = 7.2 ms on the rig)")
    ax.set_ylabel("speed phi = omega / omega_max")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    """Compute the responses, print their metrics (write ``--png``, ``--json``); 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.step",
        description="Step or square-wave response of the servo model, open or closed loop.",
    )
    ap.add_argument("--curve", action="append", default=None, help="as servo-bode's (repeatable)")
    ap.add_argument(
        "--eps",
        type=float,
        default=None,
        help=f"close the velocity loop with this eps in [{EPS_MIN:g}, {EPS_MAX:g}] "
        "(default: open loop)",
    )
    ap.add_argument("--from", dest="v_from", type=float, default=0.05, help="first level")
    ap.add_argument("--to", dest="v_to", type=float, default=0.25, help="second level")
    ap.add_argument(
        "--square",
        type=float,
        default=None,
        help=f"square wave at this w*, in [{W_MIN:g}, {W_MAX:g}]",
    )
    ap.add_argument("--duration", type=float, default=25.0, help="a step's record, t*")
    ap.add_argument("--png", default=None, help="write the figure here")
    ap.add_argument("--json", default=None, help="write the metrics here")
    args = ap.parse_args(argv)

    refuse_bad_outputs(ap, {"--png": args.png, "--json": args.json}, figures=("--png",))
    try:
        model = ModelOptions(eps=args.eps)  # validates --eps before any work
        curves = with_loop(
            [parse_curve(c) for c in (args.curve or ["conventional", "new:0.379:0.1"])], model
        )
        if args.square is not None and not W_MIN <= args.square <= W_MAX:
            raise ValueError(
                f"--square must be a w* in [{W_MIN:g}, {W_MAX:g}] (model.signals); "
                f"got {args.square}"
            )
        t0 = time.perf_counter()
        res = responses(curves, args.v_from, args.v_to, args.square, args.duration, PlantParams())
    except ValueError as e:
        ap.error(str(e))
    seconds = time.perf_counter() - t0
    labels = [curve_label(*c[:3]) for c in curves]
    loop = "open loop" if args.eps is None else f"closed loop eps {args.eps:g}"
    kind = "step" if args.square is None else f"square wave w* {args.square:g}"
    rows = [
        {
            "label": lab,
            "config": c[0],
            "x0": c[1],
            "p_r": c[2],
            "model": c[3].as_dict(),
            **res.row(k),
        }
        for k, (lab, c) in enumerate(zip(labels, curves, strict=True))
    ]
    if args.json:
        atomic_write_text(
            args.json,
            json.dumps(
                {
                    "input": kind,
                    "from": args.v_from,
                    "to": args.v_to,
                    "eps": args.eps,
                    "curves": rows,
                },
                indent=1,
            ),
        )
    if args.png:
        with atomic_write(args.png) as tmp:
            plot_steps(
                labels,
                res,
                str(tmp),
                f"{kind} {args.v_from:g} -> {args.v_to:g}, {loop} (thesis's model)",
            )
    print(f"{kind} {args.v_from:g} -> {args.v_to:g}, {loop}")
    for r in rows:
        cells = "  ".join(
            f"{k} {'-' if r[k] is None else format(r[k], '.3g')}" for k in STEP_METRICS
        )
        print(f"{r['label']:28s} {cells}")
    wrote = [p for p in (args.png, args.json) if p]
    print(f"{'wrote ' + ' and '.join(wrote) if wrote else 'computed'} ({seconds:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
