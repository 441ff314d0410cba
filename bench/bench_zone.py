"""Master-graph timing: the chapter-7 zone for 10 p_r values, both boundaries.

``zone.find_zone`` at the thesis's input 0.15 + 0.1 sin, t_l 0.058, p_r 0:0.45:0.05
(conventional reference, a 14-point x0 grid per p_r, Chandrupatla refinement of
both boundaries, w_d* on them).  Median of REPEATS runs after a warm-up
(target < 10 s).  Then what a user waits for: the README's master-graph command
(``python -m servo_env.cli.zone ... --plot FILE``) as a whole process, PROCESS_RUNS
times after one warm-up run (the numba cache is warm), median (target <= 1.5 s).
``--against DIR`` times another checkout's command too (its ``python -m
servo_env.zone`` where that module exists), the two alternating run by run.  Between them
runs the command's floor: a process that only imports the third-party modules the command
needs (:data:`FLOOR_MODULES`: numpy, numba, scipy's root finder, matplotlib's Agg figure),
what no change inside servo_env can take off.

    .venv/bin/python bench/bench_zone.py [--against DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from _report import write_result

from servo_env.analysis.zone import find_zone
from servo_env.cli.zone import parse_range

P_R = parse_range("0:0.45:0.05")
REPEATS = 3
TARGET_S = 10.0
PROCESS_RUNS = 5
PROCESS_TARGET_S = 1.5
REPO = Path(__file__).resolve().parent.parent
FLOOR_MODULES = (
    "numpy",
    "numba",
    "scipy.optimize.elementwise",
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
)
FLOOR = "import floor"
ARGS = ["--v-off", "0.15", "--v-amp", "0.1", "--t-l", "0.058", "--p-r", "0:0.45:0.05"]


def _command(root: Path, png: Path) -> list[str]:
    old = (root / "servo_env" / "zone.py").is_file()  # a checkout from before 0.2
    module = "servo_env.zone" if old else "servo_env.cli.zone"
    return [sys.executable, "-m", module, *ARGS, "--plot", str(png)]


def process_times(roots: list[Path], runs: int = PROCESS_RUNS) -> dict[str, list[float]]:
    """Wall time of the master-graph command of each checkout in ``roots``, alternating.

    Under :data:`FLOOR` too: the process that imports :data:`FLOOR_MODULES` only.
    """
    out: dict[str, list[float]] = {str(r): [] for r in roots}
    out[FLOOR] = []
    floor = [sys.executable, "-c", "import " + ", ".join(FLOOR_MODULES)]
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs + 1):  # run 0 warms each checkout's numba cache
            t0 = time.perf_counter()
            subprocess.run(floor, check=True, capture_output=True)
            if k:
                out[FLOOR].append(time.perf_counter() - t0)
            for r in roots:
                t0 = time.perf_counter()
                subprocess.run(
                    _command(r, Path(tmp) / "zone.png"),
                    cwd=r,
                    check=True,
                    capture_output=True,
                    env={**os.environ, "PYTHONPATH": str(r)},
                )
                if k:
                    out[str(r)].append(time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", default=None, help="another checkout to time side by side")
    ap.add_argument("--label", default=None, help="the other checkout's name in the table")
    args = ap.parse_args(argv)
    find_zone(0.15, 0.1, 0.058, P_R[:2])  # warm-up: numba cache load
    times, z = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        z = find_zone(0.15, 0.1, 0.058, P_R)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    roots = [REPO] + ([Path(args.against).resolve()] if args.against else [])
    proc = process_times(roots)
    pmed = {r: float(np.median(t)) for r, t in proc.items()}
    own = pmed[str(REPO)]
    names = {str(REPO): "this checkout", FLOOR: f"{FLOOR}: import {', '.join(FLOOR_MODULES)}"}
    rows = [
        f"| {names.get(r, r)} | {m:.2f} | {min(proc[r]):.2f} | {max(proc[r]):.2f} |"
        for r, m in pmed.items()
    ]
    table = "\n".join(
        [
            "### bench_zone: master graph, 10 p_r values, 0.15 + 0.1 sin, t_l 0.058",
            "",
            "| median [s] | min [s] | max [s] | p_r with a zone | target |",
            "|---:|---:|---:|---:|---|",
            f"| {med:.2f} | {min(times):.2f} | {max(times):.2f} | {sum(z.exists)}/{len(P_R)} | "
            f"< {TARGET_S:g} s: {'met' if med < TARGET_S else 'NOT met'} |",
            "",
            f"numba threads {numba.get_num_threads()}, load average {os.getloadavg()[0]:.2f} "
            f"at the end, median of {REPEATS} runs after warm-up.",
            "",
            "The master-graph command with --plot as a whole process (median of "
            f"{PROCESS_RUNS}, warm numba cache; target <= {PROCESS_TARGET_S:g} s: "
            f"{'met' if own <= PROCESS_TARGET_S else 'NOT met'}):",
            "",
            "| checkout | median [s] | min [s] | max [s] |",
            "|---|---:|---:|---:|",
            *rows,
        ]
    )
    print(table)
    write_result(
        "bench_zone",
        {
            "times_s": times,
            "median_s": med,
            "target_s": TARGET_S,
            "lower": z.lower,
            "upper": z.upper,
            "process_times_s": proc[str(REPO)],
            "process_median_s": own,
            "process_target_s": PROCESS_TARGET_S,
            "floor_modules": list(FLOOR_MODULES),
            "floor_times_s": proc[FLOOR],
            "floor_median_s": pmed[FLOOR],
            "against": {
                (args.label or r): t for r, t in proc.items() if r not in (str(REPO), FLOOR)
            },
        },
    )
    return table


if __name__ == "__main__":
    main()
