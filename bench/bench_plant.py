"""Plant throughput: the batched numba core against scipy's solve_ivp, one plant at a time.

Workload: N_BATCH plants of the new configuration with random tunings (x0 0.1-1.0,
p_r 0-0.4) under the thesis's input 0.15 + 0.1 sin(0.5 t*), each integrated for
DURATION t* from its static equilibrium.  The batch runs through ``integrator.simulate``;
a subset of N_SCIPY of the same plants is integrated one by one by
``scipy.integrate.solve_ivp`` on the same right-hand side (``equations.rhs``) with RK45
at the core's own tolerances (rtol 1e-7, atol 1e-9) and with LSODA, and scaled per
plant.  Figure of merit: plant-seconds of simulated time (t*) per wall second.

    .venv/bin/python bench/bench_plant.py
"""

from __future__ import annotations

import os
import time

import numba
import numpy as np
from _report import write_result
from scipy.integrate import solve_ivp

from servo_env.model import equations, equilibrium, integrator, packing, signals

N_BATCH = 1024
N_SCIPY = 8
DURATION = 100.0  # t*
N_SAMPLES = 100
REPEATS = 5


def workload(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    prm = packing.pack_params(
        n, config="new", x0=rng.uniform(0.1, 1.0, n), p_r=rng.uniform(0.0, 0.4, n)
    )
    inp = signals.pack_input(n, kind="sine", v_off=0.15, v_amp=0.1, w=0.5)
    y0 = equilibrium.equilibrium(prm, 0.15)
    return prm, inp, y0


def run_batch(prm, inp, y0):
    st = integrator.PlantState(y0)
    stats = np.zeros((len(prm), 3), dtype=np.int64)
    out = integrator.simulate(st, prm, inp, DURATION, N_SAMPLES, stats=stats)
    return out, int(stats[:, 1].sum())


def run_scipy(prm, inp, y0, method):
    t_eval = DURATION * np.arange(1, N_SAMPLES + 1) / N_SAMPLES
    outs, nfev = [], 0
    for k in range(len(prm)):
        dy = np.empty(packing.N_STATE)
        row_p, row_i = prm[k], inp[k]

        def f(t, y, row_p=row_p, row_i=row_i, dy=dy):
            equations.rhs(t, y, row_p, row_i, 1.0, dy)
            return dy.copy()

        sol = solve_ivp(
            f, (0.0, DURATION), y0[k], method=method, rtol=1e-7, atol=1e-9, t_eval=t_eval
        )
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed on plant {k}: {sol.message}")
        outs.append(sol.y.T)
        nfev += sol.nfev
    return np.stack(outs), nfev


def timed(fn, *args):
    t0 = time.perf_counter()
    result = fn(*args)
    return time.perf_counter() - t0, result


def batch_one_thread(prm, inp, y0):
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return run_batch(prm, inp, y0)
    finally:
        numba.set_num_threads(threads)


def main() -> str:
    prm, inp, y0 = workload(N_BATCH)
    sub = slice(0, N_SCIPY)
    # Warm-up: compile (or load from cache) every numba function on a small batch.
    run_batch(prm[:4], inp[:4], y0[:4])
    batch_one_thread(prm[:4], inp[:4], y0[:4])
    run_scipy(prm[:1], inp[:1], y0[:1], "RK45")

    # Rounds alternate the four measurements, so that a load change on a shared machine
    # hits all of them; each figure is the median over rounds, each speedup the median of
    # the per-round ratios.
    cases = {
        "batch": (
            f"integrator.simulate, batch of {N_BATCH} (numba DP5, parallel)",
            N_BATCH,
            lambda: run_batch(prm, inp, y0),
        ),
        "batch_1t": (
            f"integrator.simulate, batch of {N_BATCH}, 1 numba thread",
            N_BATCH,
            lambda: batch_one_thread(prm, inp, y0),
        ),
        "RK45": (
            f"scipy solve_ivp RK45, one plant at a time ({N_SCIPY} plants)",
            N_SCIPY,
            lambda: run_scipy(prm[sub], inp[sub], y0[sub], "RK45"),
        ),
        "LSODA": (
            f"scipy solve_ivp LSODA, one plant at a time ({N_SCIPY} plants)",
            N_SCIPY,
            lambda: run_scipy(prm[sub], inp[sub], y0[sub], "LSODA"),
        ),
    }
    walls = {k: [] for k in cases}
    last = {}
    for _ in range(REPEATS):
        for key, (_, _, fn) in cases.items():
            dt, last[key] = timed(fn)
            walls[key].append(dt)
    out_batch = last["batch"][0]
    thr = {k: np.array([cases[k][1] * DURATION / w for w in walls[k]]) for k in cases}
    rows = []
    for key, (label, plants, _) in cases.items():
        out, count = last[key]
        wall = float(np.median(walls[key]))
        row = {
            "method": label,
            "plants": plants,
            "wall_s": wall,
            "wall_s_rounds": walls[key],
            "wall_per_plant_ms": 1e3 * wall / plants,
            "plant_tstar_per_s": float(np.median(thr[key])),
            "speedup_of_batch": float(np.median(thr["batch"] / thr[key])),
            "max_abs_diff_vs_batch": float(np.abs(out - out_batch[:plants]).max()),
        }
        row["steps_per_plant" if key.startswith("batch") else "nfev_per_plant"] = count / plants
        rows.append(row)
    speedup_rk45 = float(np.median(thr["batch"] / thr["RK45"]))
    per_core = float(np.median(thr["batch_1t"] / thr["RK45"]))

    lines = [
        f"### bench_plant: {N_BATCH} new-config plants, {DURATION:g} t* of 0.15 + 0.1 sin(0.5 t*)",
        "",
        "| method | plants | wall [s] | per plant [ms] | plant-t* / s | parallel batch is "
        "| max abs diff vs batch |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['plants']} | {r['wall_s']:.3f} | "
            f"{r['wall_per_plant_ms']:.3f} | {r['plant_tstar_per_s']:.4g} | "
            f"{r['speedup_of_batch']:.0f}x | {r['max_abs_diff_vs_batch']:.1e} |"
        )
    lines += [
        "",
        f"Speedup over scipy RK45 at equal tolerance: {speedup_rk45:.0f}x "
        f"(target >= 300x): {'met' if speedup_rk45 >= 300 else 'NOT met'}; "
        f"per core (1 thread vs scipy's 1): {per_core:.0f}x.",
        f"numba threads {numba.get_num_threads()}, cpus {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f} at the end, "
        f"median of {REPEATS} alternating rounds after warm-up.",
    ]
    table = "\n".join(lines)
    print(table)
    write_result(
        "bench_plant",
        {
            "config": {
                "n_batch": N_BATCH,
                "n_scipy": N_SCIPY,
                "duration_tstar": DURATION,
                "n_samples": N_SAMPLES,
                "repeats": REPEATS,
                "rtol": integrator.RTOL,
                "atol": integrator.ATOL,
            },
            "rows": rows,
            "speedup_vs_rk45": speedup_rk45,
            "speedup_vs_rk45_per_core": per_core,
            "target_speedup": 300,
        },
    )
    return table


if __name__ == "__main__":
    main()
