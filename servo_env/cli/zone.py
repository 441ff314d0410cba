r"""``python -m servo_env.cli.zone`` (``servo-zone``): the operating zone and its master graph.

Prints the boundaries; writes the JSON and the master graph only if asked
(``--cavitation`` for the vacuum-floored model)::

    python -m servo_env.cli.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 \
        --p-r 0:0.45:0.05 --json report/zone.json --plot report/zone.png
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from servo_env.analysis.zone import X0_RANGE, find_zone, plot_zone
from servo_env.common.fileio import atomic_write, atomic_write_text, refuse_bad_outputs
from servo_env.model.oil import T_NOMINAL
from servo_env.model.options import ModelOptions
from servo_env.model.params import PlantParams

MAX_POINTS = 10_000  # a range longer than this is a typo, not a grid (and would not fit)


def parse_range(text: str, max_points: int = MAX_POINTS) -> np.ndarray:
    """``"start:stop:step"`` (stop included) or a comma list -> values.

    Refuses (``ValueError``) non-finite values, ``step <= 0``, ``stop < start`` and
    more than ``max_points`` values, before allocating anything.
    """
    try:
        parts = [float(v) for v in text.split(":" if ":" in text else ",")]
    except ValueError:
        raise ValueError(
            f"range must be start:stop:step or a,b,c of numbers; got {text!r}"
        ) from None
    if not all(np.isfinite(parts)):
        raise ValueError(f"range values must be finite; got {text!r}")
    if ":" in text:
        if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
            raise ValueError(
                f"range must be start:stop:step with step > 0 and stop >= start; got {text!r}"
            )
        start, stop, step = parts
        n = int(np.floor((stop - start) / step + 1e-9)) + 1
        if n > max_points:
            raise ValueError(f"range {text!r} has {n} points; at most {max_points}")
        return np.round(start + step * np.arange(n), 12)
    if len(parts) > max_points:
        raise ValueError(f"range has {len(parts)} points; at most {max_points}")
    return np.array(parts)


def main(argv=None) -> int:
    """Compute and print the zone and master graph (write ``--json``, ``--plot``); 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.zone",
        description="The operating zone of the new configuration and its master graph.",
    )
    ap.add_argument("--v-off", type=float, default=0.15)
    ap.add_argument("--v-amp", type=float, default=0.1)
    ap.add_argument("--t-l", type=float, default=PlantParams.t_l)
    ap.add_argument(
        "--p-r",
        default="0:0.45:0.05",
        help=f"start:stop:step (stop included) or a,b,c; at most {MAX_POINTS} values",
    )
    ap.add_argument("--temperature", type=float, default=T_NOMINAL, help="oil temperature, degC")
    ap.add_argument("--x0-range", default=f"{X0_RANGE[0]},{X0_RANGE[1]}")
    ap.add_argument(
        "--cavitation",
        action="store_true",
        help="floor the chamber pressures at vacuum (default: the thesis's equations, no floor)",
    )
    ap.add_argument("--json", default=None, help="write the zone as JSON here")
    ap.add_argument("--plot", default=None, help="write the master graph (PNG) here")
    args = ap.parse_args(argv)

    refuse_bad_outputs(ap, {"--json": args.json, "--plot": args.plot}, figures=("--plot",))
    try:
        x0_range = tuple(float(v) for v in args.x0_range.split(","))
        if len(x0_range) != 2:
            raise ValueError(f"--x0-range must be MIN,MAX; got {args.x0_range!r}")
        zone = find_zone(
            args.v_off,
            args.v_amp,
            args.t_l,
            parse_range(args.p_r),
            temperature=args.temperature,
            x0_range=x0_range,
            model=ModelOptions(cavitation=args.cavitation),
        )
    except ValueError as e:
        ap.error(str(e))
    if args.json:
        atomic_write_text(args.json, json.dumps(zone.to_json(), indent=1))
    if args.plot:
        with atomic_write(args.plot) as tmp:
            plot_zone(zone, str(tmp))
    c = zone.conventional
    print(f"model: {ModelOptions.from_dict(zone.model).label()}")
    print(
        f"conventional: G_c {c['gain_db']:.3f} dB  P_c {c['peak_db']:.3f} dB  w* {c['w_peak']:.3f}"
    )
    print(" p_r   lower   upper   w_d_lo  w_d_up  zone")
    for row in zip(
        zone.p_r, zone.lower, zone.upper, zone.w_d_lower, zone.w_d_upper, zone.exists, strict=True
    ):
        print(
            " ".join(
                f"{'-':>7}" if v is None else (f"{v!s:>5}" if isinstance(v, bool) else f"{v:7.3f}")
                for v in row
            )
        )
    wrote = [p for p in (args.json, args.plot) if p]
    print(f"{'wrote ' + ' and '.join(wrote) if wrote else 'computed'} in {zone.seconds:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
