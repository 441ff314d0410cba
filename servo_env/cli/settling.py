"""``python -m servo_env.cli.settling`` (``servo-settling``): the settling-time optimiser.

Finds the new configuration's tuning of least 2 % settling time for one condition
(``--t-l``, ``--eps``, the step ``--from`` -> ``--to``) within the gain and overshoot
constraints (``analysis.settling``), and with ``--map-png``/``--map-json`` maps the
best ``x0``'s settling time against the conventional loop's over load and back
pressure.  Writes ``--json`` with the optimum and prints it.
"""

from __future__ import annotations

import argparse
import json
import time

from servo_env.analysis.settling import optimise, plot_settling_map, settling_map
from servo_env.common.fileio import atomic_write, atomic_write_text, refuse_bad_outputs
from servo_env.model.packing import EPS_MAX, EPS_MIN


def main(argv=None) -> int:
    """Optimise one condition, optionally map; write the outputs asked for; 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.settling",
        description="Least settling time of the new configuration in the closed loop.",
    )
    ap.add_argument("--t-l", type=float, default=0.058, help="load factor")
    ap.add_argument(
        "--eps", type=float, default=1.0, help=f"loop eps in [{EPS_MIN:g}, {EPS_MAX:g}]"
    )
    ap.add_argument("--from", dest="v_from", type=float, default=0.05)
    ap.add_argument("--to", dest="v_to", type=float, default=0.25)
    ap.add_argument("--overshoot-max", type=float, default=5.0, help="percent")
    ap.add_argument("--json", default=None, help="write the optimum here")
    ap.add_argument("--map-json", default=None, help="write the load x back-pressure map here")
    ap.add_argument("--map-png", default=None, help="draw the map here")
    args = ap.parse_args(argv)
    refuse_bad_outputs(
        ap,
        {"--json": args.json, "--map-json": args.map_json, "--map-png": args.map_png},
        figures=("--map-png",),
    )
    t0 = time.perf_counter()
    try:
        opt = optimise(
            args.t_l,
            args.eps,
            v_from=args.v_from,
            v_to=args.v_to,
            overshoot_max=args.overshoot_max,
        )
        smap = (
            settling_map(
                eps=args.eps,
                v_from=args.v_from,
                v_to=args.v_to,
                overshoot_max=args.overshoot_max,
            )
            if args.map_json or args.map_png
            else None
        )
    except ValueError as e:
        ap.error(str(e))
    if args.json:
        atomic_write_text(args.json, json.dumps(opt, indent=1))
    if smap is not None and args.map_json:
        atomic_write_text(args.map_json, json.dumps(smap, indent=1))
    if smap is not None and args.map_png:
        with atomic_write(args.map_png) as tmp:
            plot_settling_map(smap, str(tmp))
    c, o = opt["conventional"], opt["optimum"]
    print(
        f"conventional: t_s {c['t_s']:.3f} t*, overshoot {c['overshoot']:.2f} %, "
        f"gain {c['gain']:.4f}, w_d {c['w_d']:.3f}"
    )
    if o is None:
        print("new: no tuning of the grid meets both constraints")
    else:
        print(
            f"new: x0 {o['x0']:.3f} p_r {o['p_r']:.3f}: t_s {o['t_s']:.3f} t* "
            f"({o['speedup']:.3f}x the conventional's speed), overshoot "
            f"{o['overshoot']:.2f} %, gain {o['gain']:.4f}, w_d {o['w_d']:.3f}"
        )
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
