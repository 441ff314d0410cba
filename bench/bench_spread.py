"""What the plant spread costs a vector env's step: spread off and on, side by side.

    .venv/bin/python bench/bench_spread.py [--envs 64] [--seconds 1.5] [--rounds 5]

The native vector env (``gymnasium.make_vec``) of ServoTuning-v1 and of ServoTracking-v0,
each with ``plant_spread=None`` and ``plant_spread="rig"``, default settings otherwise
(random scenarios, uniformly random actions, episodes of 200 steps reset as they end),
pinned to one core.  The four runners take turns, ``--rounds`` times, so that load from
other processes hits all alike; the median round is reported.  The target (issue "When
the model is wrong"): at least 20,000 env-steps/s with the spread on, 64 envs, one core.
Writes a markdown table to stdout and ``bench/results/spread.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np
from _report import write_result

import servo_env  # noqa: F401  (registers the envs)

TARGET = 20_000.0
ENVS = {"tuning": "servo_env/ServoTuning-v1", "tracking": "servo_env/ServoTracking-v0"}


def runner(env_id: str, n_envs: int, spread):
    """``run(seconds) -> env-steps/s`` of one vector env under random actions."""
    env = gym.make_vec(
        env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", plant_spread=spread
    )
    env.reset(seed=0)
    acts = np.random.default_rng(1).uniform(-1, 1, (256, n_envs, 2)).astype(np.float32)
    state = {"i": 0}

    def run(seconds: float) -> float:
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(5):
                env.step(acts[state["i"] % 256])
                state["i"] += 1
                n += n_envs
        return n / (time.perf_counter() - t0)

    return run


def main(argv=None) -> dict:
    """Run the bench (module docstring); the result's payload."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    runs = {
        (task, spread): runner(env_id, args.envs, spread)
        for task, env_id in ENVS.items()
        for spread in (None, "rig")
    }
    for run in runs.values():  # compile and warm every path before timing
        run(0.2)
    got: dict = {key: [] for key in runs}
    for _ in range(args.rounds):
        for key, run in runs.items():
            got[key].append(run(args.seconds))
    rows = {}
    for (task, spread), vals in got.items():
        rows.setdefault(task, {})["on" if spread else "off"] = statistics.median(vals)
    payload = {
        "n_envs": args.envs,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "target_env_steps_per_s": TARGET,
        "env_steps_per_s": rows,
        "ratio_on_off": {t: r["on"] / r["off"] for t, r in rows.items()},
    }
    write_result("spread", payload)
    print(f"| env ({args.envs} envs, one core) | spread off | spread on | on / off |")
    print("|---|---:|---:|---:|")
    for task, r in rows.items():
        print(f"| {ENVS[task]} | {r['off']:,.0f} | {r['on']:,.0f} | {r['on'] / r['off']:.3f} |")
    return payload


if __name__ == "__main__":
    main()
