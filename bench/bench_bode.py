"""Bode sweep timing: 40 frequencies of the conventional configuration in one batch.

``frequency.sine_dwell`` on 40 plants (one per frequency, w* log-spaced 0.05-3) at
the thesis's input 0.15 + 0.1 sin, each integrated from its equilibrium until its
output cycle is steady.  Median of REPEATS runs after a warm-up (target < 0.5 s).

    .venv/bin/python bench/bench_bode.py
"""

from __future__ import annotations

import os
import time

import numba
import numpy as np
from _report import write_result

from servo_env.analysis import frequency
from servo_env.model import packing

N_FREQ = 40
W = np.geomspace(0.05, 3.0, N_FREQ)
REPEATS = 5
TARGET_S = 0.5


def sweep():
    prm = packing.pack_params(N_FREQ, config="conventional")
    return frequency.sine_dwell(prm, W, v_off=0.15, v_amp=0.1)


def main() -> str:
    sweep()  # warm-up: numba compile / cache load, equilibrium code paths
    times, res = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        res = sweep()
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    k = int(np.argmax(res.ar_db))
    lines = [
        f"### bench_bode: {N_FREQ}-frequency sine-dwell sweep, conventional, w* 0.05-3",
        "",
        "| median [s] | min [s] | max [s] | cycles (total) | converged | AR peak on grid "
        "| target |",
        "|---:|---:|---:|---:|---:|---:|---|",
        f"| {med:.3f} | {min(times):.3f} | {max(times):.3f} | {int(res.cycles.sum())} | "
        f"{int(res.converged.sum())}/{N_FREQ} | {res.ar_db[k]:.2f} dB at w* {W[k]:.3f} | "
        f"< {TARGET_S} s: {'met' if med < TARGET_S else 'NOT met'} |",
        "",
        f"numba threads {numba.get_num_threads()}, cpus {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f} at the end, "
        f"median of {REPEATS} runs after warm-up.",
    ]
    table = "\n".join(lines)
    print(table)
    write_result(
        "bench_bode",
        {
            "config": {
                "n_freq": N_FREQ,
                "w_min": float(W[0]),
                "w_max": float(W[-1]),
                "v_off": 0.15,
                "v_amp": 0.1,
                "repeats": REPEATS,
            },
            "times_s": times,
            "median_s": med,
            "target_s": TARGET_S,
            "cycles_total": int(res.cycles.sum()),
            "converged": int(res.converged.sum()),
            "ar_db": res.ar_db.tolist(),
            "w": W.tolist(),
        },
    )
    return table


if __name__ == "__main__":
    main()
