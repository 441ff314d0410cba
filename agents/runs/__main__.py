"""``python -m agents.runs``: the run-folder tools ``migrate`` and ``newest``.

Migrate first-generation run folders (and re-save model zips that name a module moved
since, ``agents.runs.legacy.resave_renamed``), or name a run's newest complete model.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.runs.errors import RunError
from agents.runs.legacy import resave_renamed
from agents.runs.migrate import migrate_legacy
from agents.runs.model_set import newest_complete


def main(argv=None) -> int:
    """``migrate RUN...`` or ``newest RUN`` (module docstring); 0 (argparse exits on errors)."""
    ap = argparse.ArgumentParser(prog="python -m agents.runs", description="Run-folder tools.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    mig = sub.add_parser(
        "migrate",
        help="rewrite first-generation run folders, and models naming moved modules, in place",
    )
    mig.add_argument("runs", nargs="+")
    show = sub.add_parser("newest", help="print the newest complete model of a run")
    show.add_argument("run")
    args = ap.parse_args(argv)
    if args.cmd == "migrate":
        for r in args.runs:
            if not (Path(r) / "config.yml").is_file():
                ap.error(f"{r} is not a run folder (no config.yml)")
        for r in args.runs:
            print(f"{r}: {'migrated' if migrate_legacy(r) else 'already current'}")
            for model in sorted(Path(r).glob("**/*.zip")):
                if resave_renamed(model):
                    print(f"{model}: re-saved under the current module names")
        return 0
    try:
        c = newest_complete(args.run)
    except RunError as e:
        ap.error(str(e))
    print(f"{c.ms.model} ({c.timesteps} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
