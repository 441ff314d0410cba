"""``python -m servo_env.cli.atlas`` (``servo-atlas``): compute a zone atlas, or check one.

A check compares the atlas against direct computation.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from servo_env.atlas.atlas import Atlas, default_path
from servo_env.atlas.build import compute
from servo_env.atlas.grid import ATLAS_METHOD, COARSE_GRID, DEFAULT_GRID, QUICK_GRID
from servo_env.atlas.verify import check
from servo_env.common.cluster import require_ray
from servo_env.common.fileio import unwritable_reason
from servo_env.model.options import ModelOptions


def main(argv=None) -> int:
    """Compute the atlas into ``--out``, or with ``--check N`` print its errors; 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.atlas", description="Compute (or check) a zone atlas."
    )
    ap.add_argument("--out", required=True, help="atlas file to write (or, with --check, read)")
    ap.add_argument("--quick", action="store_true", help="coarse grid (for trying things out)")
    ap.add_argument(
        "--cavitation",
        action="store_true",
        help="the vacuum-floored model (default: the thesis's equations)",
    )
    ap.add_argument(
        "--overwrite-package",
        action="store_true",
        help="allow --out to be one of the atlases the package ships",
    )
    ap.add_argument(
        "--check",
        type=int,
        default=0,
        metavar="N",
        help="measure interpolation error at N random points of --out",
    )
    ap.add_argument(
        "--method",
        choices=("dwell", "periodic"),
        default=ATLAS_METHOD,
        help="peak search: periodic (default: the one-period map warm-started "
        "along frequency) or dwell (the analyses' cold-start sine dwells)",
    )
    ap.add_argument(
        "--coarse",
        action="store_true",
        help="the grid before the refinement (126,720 pairs; for benchmarks)",
    )
    ap.add_argument(
        "--ray",
        action="store_true",
        help="run the chunks of conditions as Ray tasks (pip install "
        "'servo-tune[cluster]'); same bits as the serial build",
    )
    ap.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="join this Ray cluster (default: start a local one)",
    )
    args = ap.parse_args(argv)

    if args.check:
        if args.check < 1 or args.check > 100_000:
            ap.error(f"--check must be in [1, 100000]; got {args.check}")
        if not Path(args.out).is_file():
            ap.error(f"--out {args.out} is not an atlas file")
        try:
            atlas = Atlas.load(args.out)
        except ValueError as e:
            ap.error(f"--out: {e}")
        print(json.dumps(check(atlas, args.check), indent=1))
        return 0
    shipped = {default_path(False).resolve(), default_path(True).resolve()}
    if Path(args.out).resolve() in shipped and not args.overwrite_package:
        ap.error(
            f"--out {args.out} is an atlas the package ships (the env reads it); pass "
            "--overwrite-package to replace it"
        )
    if why := unwritable_reason(args.out):
        ap.error(f"cannot write {args.out}: {why}")
    if args.ray_address and not args.ray:
        ap.error("--ray-address needs --ray")
    if args.ray:
        try:
            require_ray()
        except ImportError as e:
            ap.error(str(e))
    if args.quick and args.coarse:
        ap.error("--quick and --coarse are two grids: give one")
    grid = QUICK_GRID if args.quick else COARSE_GRID if args.coarse else DEFAULT_GRID
    atlas = compute(
        grid,
        model=ModelOptions(cavitation=args.cavitation),
        method=args.method,
        ray=args.ray,
        ray_address=args.ray_address,
    )
    atlas.save(args.out)
    print(f"wrote {args.out} ({atlas.meta['seconds']} s, model: {atlas.model.label()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
