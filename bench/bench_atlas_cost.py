"""What the atlas costs the env: the vector env with two atlases, side by side.

64 native vector envs (``ServoTuningVectorEnv``), one core, the same 300 random
actions, alternating rounds: the shipped atlas against ``--other`` (default: the
coarse grid, ``atlas.COARSE_GRID``, built here by the periodic sweep, about 75 s;
its file is kept in ``results/`` for the next run).  Reports env-steps/s per
atlas and the difference.

    .venv/bin/python bench/bench_atlas_cost.py [--other FILE] [--rounds 4]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numba
import numpy as np
from _report import RESULTS, write_result

from servo_env.atlas.atlas import Atlas, default_path
from servo_env.atlas.build import compute
from servo_env.atlas.grid import COARSE_GRID
from servo_env.envs.vector import ServoTuningVectorEnv

STEPS = 300


def main() -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", default=None, help="atlas file to compare with the shipped one")
    ap.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args()
    other = Path(args.other) if args.other else RESULTS / "atlas_coarse.npz"
    if args.other is None and not other.exists():
        RESULTS.mkdir(exist_ok=True)
        compute(COARSE_GRID).save(other)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    numba.set_num_threads(1)
    paths = {"shipped": default_path(), "other": other}
    pairs = {
        k: int(np.prod([len(v) for v in Atlas.load(p).grid.values()])) for k, p in paths.items()
    }
    envs = {k: ServoTuningVectorEnv(64, atlas=str(p)) for k, p in paths.items()}
    acts = np.random.default_rng(0).uniform(-1, 1, (STEPS, 64, 2))
    for e in envs.values():  # warm-up: numba cache, atlas lookups
        e.reset(seed=0)
        for a in acts[:20]:
            e.step(a)
    rates = {k: [] for k in envs}
    for r in range(args.rounds):
        for k, e in envs.items():
            e.reset(seed=r)
            t0 = time.perf_counter()
            for a in acts:
                e.step(a)
            rates[k].append(64 * STEPS / (time.perf_counter() - t0))
    med = {k: float(np.median(v)) for k, v in rates.items()}
    table = "\n".join(
        [
            "### bench_atlas_cost: native vector env, 64 envs, one core, two atlases side by side",
            "",
            "| atlas | pairs | env-steps/s (median) | rounds |",
            "|---|---:|---:|---|",
            *(
                f"| {k} ({paths[k].name}) | {pairs[k]:,} | {med[k]:,.0f} | "
                f"{', '.join(f'{x:,.0f}' for x in rates[k])} |"
                for k in envs
            ),
            "",
            f"shipped / other: {med['shipped'] / med['other'] - 1:+.1%}; load average "
            f"{os.getloadavg()[0]:.2f} at the end, {args.rounds} alternating rounds of "
            f"{STEPS} steps.",
        ]
    )
    print(table)
    write_result(
        "bench_atlas_cost", {"rates": rates, "median": med, "pairs": pairs, "other": str(other)}
    )
    return table


if __name__ == "__main__":
    main()
