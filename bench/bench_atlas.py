"""Atlas build: the periodic peak search against the cold-start dwell, side by side.

Default: ``--conditions`` random conditions of the coarse grid (``atlas.COARSE_GRID``),
every tuning of each (176), computed by both methods in alternating rounds
(``atlas.compute_conditions``, the atlas's own batch).  Reports seconds per pair,
the speedup, the two methods' peak differences (tunings with a resonance in range
and without), and both against a dense reference: 120 log-spaced cold dwells at
``tol`` 1e-5 over the peak search's range, for ``--dense`` plants.

``--full`` also builds whole atlases, one after the other in the same run: the coarse
grid by both methods, the default grid (with its reference grid) by the atlas's
method, and the coarse grid of the vacuum-floored model by the atlas's method
(about 20 minutes on the 2-core development machine).

    .venv/bin/python bench/bench_atlas.py [--conditions 12] [--rounds 2] [--full]
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
from _report import write_result

from servo_env.analysis.frequency import W_GRID, sine_dwell
from servo_env.atlas.build import _conditions, compute, compute_conditions
from servo_env.atlas.grid import ATLAS_METHOD, COARSE_GRID, DEFAULT_GRID
from servo_env.model.oil import params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams

METHODS = ("dwell", "periodic")


def pairs(grid: dict) -> int:
    return int(np.prod([len(v) for v in grid.values()]))


def dense_peaks(cs: np.ndarray, tunings: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Largest AR (dB) over 120 cold dwells spanning ``W_GRID``'s range, per plant."""
    ci, ti = np.divmod(rows, len(tunings))
    c = cs[ci]
    pp = params_at_temperature(c[:, 3], PlantParams().replace(t_l=c[:, 2]))
    prm = pack_params(len(rows), pp, config="new", x0=tunings[ti, 0], p_r=tunings[ti, 1])
    w = np.geomspace(W_GRID[0], W_GRID[-1], 120)
    rep = np.repeat(np.arange(len(rows)), len(w))
    d = sine_dwell(prm[rep], np.tile(w, len(rows)), c[rep, 0], c[rep, 1], tol=1e-5)
    return d.ar_db.reshape(len(rows), len(w)).max(axis=1)


def main() -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", type=int, default=12)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--dense", type=int, default=48, help="plants checked against dense dwells")
    ap.add_argument("--full", action="store_true", help="also build whole atlases (~11 min)")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    conds = _conditions(COARSE_GRID)
    cs = conds[rng.choice(len(conds), args.conditions, replace=False)]
    base, model = PlantParams(), ModelOptions()
    X0, PR = np.meshgrid(COARSE_GRID["x0"], COARSE_GRID["p_r"], indexing="ij")
    tunings = np.stack([X0.ravel(), PR.ravel()], axis=1)
    n = len(cs) * len(tunings)
    compute_conditions(cs[:1], COARSE_GRID, base, model, "periodic")  # warm-up: numba cache
    times = {m: [] for m in METHODS}
    out = {}
    for _ in range(args.rounds):
        for m in METHODS:
            t0 = time.perf_counter()
            out[m] = compute_conditions(cs, COARSE_GRID, base, model, m)
            times[m].append(time.perf_counter() - t0)
    med = {m: float(np.median(v)) for m, v in times.items()}
    peak = {m: out[m][1].ravel() for m in METHODS}
    resonant = out["periodic"][2].ravel() > W_GRID[0] * (1 + 1e-9)
    diff = np.abs(peak["periodic"] - peak["dwell"])
    rows = rng.choice(n, min(args.dense, n), replace=False)
    ref = dense_peaks(cs, tunings, rows)
    err = {m: np.abs(peak[m][rows] - ref) for m in METHODS}
    err_res = {m: err[m][resonant[rows]] for m in METHODS}
    lines = [
        f"### bench_atlas: {args.conditions} coarse-grid conditions x 176 tunings "
        f"({n} pairs), both methods",
        "",
        "| method | median [s] | ms / pair | speedup | peak vs dense: max [dB] | "
        "same, resonant only |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for m in METHODS:
        lines.append(
            f"| {m} | {med[m]:.2f} | {1e3 * med[m] / n:.3f} | "
            f"{med['dwell'] / med[m]:.2f}x | {err[m].max():.4f} | "
            f"{err_res[m].max() if err_res[m].size else float('nan'):.4f} |"
        )
    lines += [
        "",
        f"periodic vs dwell, peak: max {diff.max():.4f} dB over all {n} pairs; "
        f"{diff[resonant].max():.4f} dB where the periodic search finds a resonance in "
        f"range ({resonant.sum()} pairs), {diff[~resonant].max() if (~resonant).any() else 0:.4f}"
        f" dB where it does not.  Dense reference: {len(rows)} plants, 120 cold dwells each.",
    ]
    full = {}
    if args.full:
        # The floored model last: the 807 s (dwell) was measured with it.
        for name, m, cav in (
            ("coarse", "periodic", False),
            ("coarse", "dwell", False),
            ("default", ATLAS_METHOD, False),
            ("coarse", "periodic", True),
        ):
            grid = COARSE_GRID if name == "coarse" else None  # None: with REF_GRID
            a = compute(grid, method=m, model=ModelOptions(cavitation=cav))
            full[f"{name}/{m}/{'floor' if cav else 'thesis'}"] = a.meta["seconds"]
        lines += [
            "",
            "| whole atlas | pairs | method | model | build [s] |",
            "|---|---:|---|---|---:|",
        ]
        for key, sec in full.items():
            name, m, mod = key.split("/")
            g = COARSE_GRID if name == "coarse" else DEFAULT_GRID
            lines.append(f"| {name} | {pairs(g):,} | {m} | {mod} | {sec:.1f} |")
    lines += [
        "",
        f"numba threads {numba.get_num_threads()}, load average "
        f"{os.getloadavg()[0]:.2f} at the end, median of {args.rounds} alternating rounds.",
    ]
    table = "\n".join(lines)
    print(table)
    name = "bench_atlas_full" if args.full else "bench_atlas"  # a quick run keeps the full one
    write_result(
        name,
        {
            "pairs": n,
            "times_s": times,
            "median_s": med,
            "peak_diff_max_db": float(diff.max()),
            "peak_diff_resonant_max_db": float(diff[resonant].max()),
            "dense_err_max_db": {m: float(err[m].max()) for m in METHODS},
            "full_build_s": full,
        },
    )
    return table


if __name__ == "__main__":
    main()
