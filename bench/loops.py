"""The loops a contributor waits for: ``make install``, ``make run`` and ``make test``.

    .venv/bin/python bench/loops.py            # all three, about 10 minutes
    .venv/bin/python bench/loops.py --skip install

``install`` runs in a fresh clone of this repository's HEAD (a new venv, the package
index's wheels), as a new user's first command does; ``run`` and ``test`` run here, with
the venv in place, one after the other.  Writes ``bench/results/loops.json`` (wall
seconds, the load average before and after each, the machine; a skipped loop keeps its
last figure), which the README's times are generated from (``docs/generate.py``).  Not
a ``bench_*.py``: ``make bench`` does not run ``make run`` and ``make test``.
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
OUT = RESULTS / "loops.json"
LOOPS = ("install", "run", "test")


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
    ap.add_argument("--skip", nargs="*", default=[], choices=LOOPS)
    args = ap.parse_args(argv)
    old = json.loads(OUT.read_text()) if OUT.is_file() else {}
    doc = {k: old[k] for k in LOOPS if k in old}
    for loop in LOOPS:
        if loop in args.skip:
            continue
        print(f"make {loop} ...", flush=True)
        if loop == "install":
            with tempfile.TemporaryDirectory() as tmp:
                clone = Path(tmp) / "clone"
                subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
                doc[loop] = timed(["make", "install"], clone)
        else:
            doc[loop] = timed(["make", loop], REPO)
        print(f"make {loop}: {doc[loop]['seconds']} s, exit {doc[loop]['returncode']}", flush=True)
    write_result("loops", doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
