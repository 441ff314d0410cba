"""The loops a contributor waits for: ``make install``, ``make run`` and ``make test``.

    .venv/bin/python bench/loops.py            # all three, about 12 minutes
    .venv/bin/python bench/loops.py --skip run # install and test only

In a fresh clone of this repository's HEAD, as a new user's first commands are: the
install (a new venv, the package index's wheels), then ``make run`` and ``make test``
with that venv in place and nothing else warm (numba's caches start empty).  Writes
``bench/results/loops.json`` (wall seconds, exit code, the load average before and after
each, the commit each measured, the machine), which the README's times are generated from
(``docs/generate.py``).
Not a ``bench_*.py``: ``make bench`` does not run ``make run`` and ``make test``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _report import RESULTS, write_result

REPO = Path(__file__).resolve().parent.parent
LOOPS = ("install", "run", "test")
OUT = RESULTS / "loops.json"


def timed(cmd: list[str], cwd: Path) -> dict:
    """Wall seconds and exit code of ``cmd`` in ``cwd``, with the load around it.

    Its output is shown only if it fails; the README shows no time of a failed run.
    """
    before = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode:
        print(done.stdout[-4000:], done.stderr[-4000:], sep="\n")
    return {
        "seconds": round(seconds, 1),
        "returncode": done.returncode,
        "load_before": before,
        "load_after": os.getloadavg()[0],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=("run", "test"),
        help="loops not to time again (each keeps its last figure and commit)",
    )
    args = ap.parse_args(argv)
    old = json.loads(OUT.read_text()) if OUT.is_file() else {}
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True)
    commit = head.stdout.decode().strip()
    doc = {k: old[k] for k in args.skip if k in old}
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        for loop in LOOPS:
            if loop in args.skip:
                continue
            print(f"make {loop} ...", flush=True)
            doc[loop] = {"commit": commit, **timed(["make", loop], clone)}
            print(f"make {loop}: {doc[loop]['seconds']} s, exit {doc[loop]['returncode']}")
            if doc[loop]["returncode"]:
                break
    write_result("loops", doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
