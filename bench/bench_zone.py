"""Master-graph timing: the chapter-7 zone for 10 p_r values, both boundaries.

``zone.find_zone`` at the thesis's input 0.15 + 0.1 sin, t_l 0.058, p_r 0:0.45:0.05
(conventional reference, a 14-point x0 grid per p_r, Chandrupatla refinement of
both boundaries, w_d* on them).  Median of REPEATS runs after a warm-up
(target < 10 s).

    .venv/bin/python bench/bench_zone.py
"""

from __future__ import annotations

import os
import time

import numba
import numpy as np
from _report import write_result  # noqa: I001  (bench/ is on sys.path)

from servo_env.analysis.zone import find_zone
from servo_env.cli.zone import parse_range

P_R = parse_range("0:0.45:0.05")
REPEATS = 3
TARGET_S = 10.0


def main() -> str:
    find_zone(0.15, 0.1, 0.058, P_R[:2])  # warm-up: numba cache load
    times, z = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        z = find_zone(0.15, 0.1, 0.058, P_R)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    table = "\n".join([
        "### bench_zone: master graph, 10 p_r values, 0.15 + 0.1 sin, t_l 0.058",
        "",
        "| median [s] | min [s] | max [s] | p_r with a zone | target |",
        "|---:|---:|---:|---:|---|",
        f"| {med:.2f} | {min(times):.2f} | {max(times):.2f} | {sum(z.exists)}/{len(P_R)} | "
        f"< {TARGET_S:g} s: {'met' if med < TARGET_S else 'NOT met'} |",
        "",
        f"numba threads {numba.get_num_threads()}, load average {os.getloadavg()[0]:.2f} "
        f"at the end, median of {REPEATS} runs after warm-up.",
    ])
    print(table)
    write_result("bench_zone", {"times_s": times, "median_s": med, "target_s": TARGET_S,
                                "lower": z.lower, "upper": z.upper})
    return table


if __name__ == "__main__":
    main()
