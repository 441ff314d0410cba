"""This checkout against another, side by side: what a change cost the env's throughput.

    .venv/bin/python bench/bench_against.py --against DIR [--rounds 5] [--envs 64]

Each round runs, in a fresh process per checkout and alternating, the native vector
env (``gym.make_vec``, ``--envs`` environments, one core, default options, uniformly
random actions from a fixed seed, 300 steps after 50 of warm-up); the median round is
reported.  ``DIR`` is any checkout of this project, e.g. a ``git worktree`` of the
release before (its env id is read from its ``servo_env.ENV_ID``).  Without
``--against`` only this checkout is timed.  Writes ``bench/results/against.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _report import write_result

REPO = Path(__file__).resolve().parent.parent


def worker(n: int) -> float:
    """Env-steps/s of the vector env of the checkout on ``sys.path[0]``, one core."""
    import warnings

    import gymnasium as gym
    import numpy as np

    import servo_env

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    warnings.simplefilter("ignore")  # the old id's deprecation, where there is one
    env = gym.make_vec(servo_env.ENV_ID, num_envs=n)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (350, n, 2)).astype(np.float32)
    for a in acts[:50]:
        env.step(a)
    t0 = time.perf_counter()
    for a in acts[50:]:
        env.step(a)
    return 300 * n / (time.perf_counter() - t0)


def _run(root: Path, n: int) -> float:
    code = (
        f"import sys; sys.path.insert(0, {str(root)!r}); "
        f"sys.path.insert(1, {str(Path(__file__).parent)!r}); "
        f"import bench_against; print(bench_against.worker({n}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=root,
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", default=None, help="another checkout (default: none)")
    ap.add_argument("--label", default=None, help="the other checkout's name in the table")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--envs", type=int, default=64)
    args = ap.parse_args(argv)
    roots = [REPO] + ([Path(args.against).resolve()] if args.against else [])
    rates: dict[str, list[float]] = {str(r): [] for r in roots}
    for _ in range(args.rounds):
        for r in roots:
            rates[str(r)].append(_run(r, args.envs))
    med = {r: statistics.median(v) for r, v in rates.items()}
    names = {str(REPO): "this checkout"} | (
        {str(roots[1]): args.label or str(roots[1])} if args.against else {}
    )
    rows = [
        f"| {names[r]} | {m:,.0f} | {min(rates[r]):,.0f} | {max(rates[r]):,.0f} |"
        for r, m in med.items()
    ]
    table = "\n".join(
        [
            f"### bench_against: native vector env, {args.envs} envs, one core, env-steps/s",
            "",
            "| checkout | median | min | max |",
            "|---|---:|---:|---:|",
            *rows,
            "",
            f"{args.rounds} alternating rounds, a fresh process each; load average "
            f"{os.getloadavg()[0]:.2f} at the end.",
        ]
    )
    print(table)
    write_result(
        "against",
        {
            "envs": args.envs,
            "rounds": {names[r]: v for r, v in rates.items()},
            "median": {names[r]: v for r, v in med.items()},
        },
    )
    return table


if __name__ == "__main__":
    main()
