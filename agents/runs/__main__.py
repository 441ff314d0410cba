"""``python -m agents.runs``: the run-folder tools ``migrate`` and ``newest``.

    python -m agents.runs newest RUN            # the newest complete model; reads no pickle
    python -m agents.runs migrate RUN...        # a first-generation config.yml, rewritten
    python -m agents.runs migrate RUN --trust   # ... and SB3's pickled statistics made .npz

``migrate`` without ``--trust`` refuses (exit 2) a folder that still holds pickles:
converting them means unpickling them, which runs whatever they name.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.runs.errors import RunError
from agents.runs.migrate import convert_pickles, migrate_legacy, pickled_companions
from agents.runs.model_set import MIGRATE, ZOO_NAMES, newest_complete


def main(argv=None) -> int:
    """``migrate RUN...`` or ``newest RUN`` (module docstring); 0 (argparse exits on errors)."""
    ap = argparse.ArgumentParser(prog="python -m agents.runs", description="Run-folder tools.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    mig = sub.add_parser(
        "migrate",
        help="rewrite older run folders in the current format, in place",
    )
    mig.add_argument("runs", nargs="+")
    mig.add_argument(
        "--trust",
        action="store_true",
        help="convert the folders' pickled VecNormalize statistics and replay buffers to "
        ".npz: this unpickles them, which runs any code they hold; give it only for "
        "folders you trust",
    )
    show = sub.add_parser("newest", help="print the newest complete model of a run")
    show.add_argument("run")
    args = ap.parse_args(argv)
    if args.cmd == "migrate":
        for r in args.runs:
            if not any((Path(r) / d / "config.yml").is_file() for d in ("", *ZOO_NAMES)):
                ap.error(f"{r} is not a run folder (no config.yml)")
            if pickled_companions(r) and not args.trust:
                ap.error(
                    f"{r} holds pickles ({', '.join(map(str, pickled_companions(r)))}); "
                    f"converting them unpickles them, which runs any code they hold. If "
                    f"you trust the folder: {MIGRATE.format(run=r)}"
                )
        for r in args.runs:
            try:
                print(f"{r}: {'migrated' if migrate_legacy(r) else 'config.yml already current'}")
                if args.trust:
                    convert_pickles(r)
            except RunError as e:
                ap.error(str(e))
        return 0
    try:
        c = newest_complete(args.run)
    except RunError as e:
        ap.error(str(e))
    print(f"{c.ms.model} ({c.timesteps} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
