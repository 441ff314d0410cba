"""Throughput of ServoTracking-v0 beside ServoTuning-v1's, in one run, on one core.

    .venv/bin/python bench/bench_tracking.py [--envs 64] [--seconds 1.5] [--rounds 3]

Default settings of each env (0.1-s steps, 16 samples, reward included, random
scenarios and uniformly random actions, episodes of 200 steps reset as they end).
Measured in alternating rounds, so that load from other processes hits all alike
(the median round is reported), with the process pinned to one core
(``os.sched_setaffinity``):

* ``tuning_vector``: ``gymnasium.make_vec("servo_env/ServoTuning-v1", num_envs=N)``;
* ``tracking_vector``: ``gymnasium.make_vec("servo_env/ServoTracking-v0", num_envs=N)``
  (the native ``ServoTrackingVectorEnv``: the loop closed, the measured-error reward);
* ``tracking_sb3``: the native SB3 ``ServoTrackingVecEnv``, as training runs it.

Target (issue "Closed loop"): ServoTracking at least 20k env-steps/s with 64 envs
on one core.  Writes a markdown table to stdout and ``bench/results/tracking.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numba

# bench/ is on sys.path whether this runs alone or under run_all.py: bench_env's
# runner (random actions, blocks of 5 steps) times every env here the same way.
from bench_env import _vector_runner

import servo_env  # noqa: F401  (registers the env ids)
from servo_env import ENV_ID, TRACKING_ID

TARGET = 20_000.0


def main(argv: list[str] | None = None) -> str:
    """Measure, print and return the markdown table; write ``bench/results/tracking.json``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from servo_env.envs.tracking.envs import ServoTrackingVecEnv

    n = args.envs
    runners = {
        "tuning_vector": _vector_runner(lambda: gym.make_vec(ENV_ID, num_envs=n), n)[0],
        "tracking_vector": _vector_runner(lambda: gym.make_vec(TRACKING_ID, num_envs=n), n)[0],
        "tracking_sb3": _vector_runner(lambda: ServoTrackingVecEnv(num_envs=n), n, sb3=True)[0],
    }
    for run in runners.values():  # warm-up: numba's compiled kernels, caches
        run(0.2)
    rates: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(args.rounds):
        for k, run in runners.items():
            rates[k].append(run(args.seconds))
    med = {k: statistics.median(v) for k, v in rates.items()}
    rows = [
        "| env | env-steps/s (median of rounds) | rounds | target |",
        "|---|---|---|---|",
    ]
    for k, v in med.items():
        target = f">= {TARGET:.0f}" if k.startswith("tracking") else "-"
        rounds = ", ".join(f"{r:.0f}" for r in rates[k])
        rows.append(f"| {k} | {v:.0f} | {rounds} | {target} |")
    table = (
        f"### ServoTracking-v0 throughput ({n} envs, one core, "
        f"{args.rounds} rounds of {args.seconds:g} s)\n\n" + "\n".join(rows)
    )
    out = Path(__file__).resolve().parent / "results" / "tracking.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "envs": n,
                "seconds": args.seconds,
                "rounds": rates,
                "median": med,
                "target": TARGET,
                "meets_target": all(v >= TARGET for k, v in med.items() if "tracking" in k),
                "machine": {
                    "python": platform.python_version(),
                    "numba": numba.__version__,
                    "cpus": os.cpu_count(),
                    "loadavg_1min": os.getloadavg()[0],
                },
            },
            indent=1,
        )
        + "\n"
    )
    print(table)
    return table


if __name__ == "__main__":
    main()
