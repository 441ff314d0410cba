"""What a step of each non-learned tuner costs, side by side, in both benchmark settings.

    .venv/bin/python bench/bench_tuners.py [--rounds 3] [--steps 20] [--envs 48]

Each round runs every tuner, alternating, for ``--steps`` steps of the benchmark's
vector env (the first ``--envs`` test scenarios, ``rollout.make_eval_env``) after one
step of warm-up, in the ideal and the realistic setting (``make run``'s
``REALISTIC``); the figure is the tuner's own time per env-step (its ``predict``,
without the env's step), median of the rounds.  ``zone-planner`` plans a whole
episode once, at its first step: its figure is that plan's time divided by the
episode's 200 steps.  Writes ``bench/results/bench_tuners.json``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from _report import write_result

from agents.common.settings import options

TUNERS = ("zone-adaptive", "zone-adaptive-cd", "zone-mpc", "zone-oracle", "zone-oracle-mpc")
SETTINGS = {name: options(name) for name in ("ideal", "realistic")}


def time_tuner(name: str, kw: dict, n: int, steps: int) -> float:
    """Seconds per env-step of tuner ``name``'s ``predict`` on ``n`` envs."""
    from agents.benchmark.policy_specs import make_policy
    from agents.benchmark.rollout import EVAL_SEED, make_eval_env
    from agents.common import scenario_sets

    scen, _ = scenario_sets.load("test")
    venv = make_eval_env(scen[:n], 200, kw)
    venv.seed(EVAL_SEED)
    venv.set_options([{"scenario": i} for i in range(n)])
    pol = make_policy(name, venv)
    obs = venv.reset()
    observe = getattr(pol, "observe_infos", None)
    if observe:
        observe(venv.reset_infos)
    starts = np.ones(n, bool)
    spent = 0.0
    for k in range(steps + 1):
        t0 = time.perf_counter()
        act, _ = pol.predict(obs, episode_start=starts)
        if k > 0 or name == "zone-planner":
            spent += time.perf_counter() - t0
        obs, _, starts, infos = venv.step(act)
        if observe:
            observe(infos)
        if name == "zone-planner":
            return spent / (200 * n)
    return spent / (steps * n)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--envs", type=int, default=48)
    args = ap.parse_args(argv)
    names = (*TUNERS, "zone-planner")
    times: dict = {s: {t: [] for t in names} for s in SETTINGS}
    for kw in SETTINGS.values():
        for t in names:  # warm-up: numba caches, atlas load
            time_tuner(t, kw, 2, 1)
    for _ in range(args.rounds):
        for s, kw in SETTINGS.items():
            for t in names:
                times[s][t].append(time_tuner(t, kw, args.envs, args.steps))
    med = {s: {t: float(np.median(v)) for t, v in d.items()} for s, d in times.items()}
    rows = [
        f"| {t} | {1e3 * med['ideal'][t]:.3f} | {1e3 * med['realistic'][t]:.3f} |" for t in names
    ]
    table = "\n".join(
        [
            f"### bench_tuners: ms per env-step of each tuner, {args.envs} envs",
            "",
            "| tuner | ideal [ms] | realistic [ms] |",
            "|---|---:|---:|",
            *rows,
            "",
            f"Median of {args.rounds} rounds of {args.steps} steps, tuners alternating; "
            f"load average {os.getloadavg()[0]:.2f} at the end.  zone-planner: one "
            "episode's plan over its 200 steps.",
        ]
    )
    write_result(
        "bench_tuners",
        {"envs": args.envs, "steps": args.steps, "seconds_per_env_step": times, "median": med},
    )
    print(table)
    return table


if __name__ == "__main__":
    main()
