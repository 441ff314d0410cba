"""What a control step of each ServoTracking tuner costs, side by side, on one core.

    .venv/bin/python bench/bench_tracking_tuners.py [--rounds 3] [--steps 20] [--envs 48]

Each round runs every tuner, alternating, for ``--steps`` steps of the native
``ServoTrackingVectorEnv`` (``--envs`` test episodes, the rig's sensors and the plant
spread: ``make run``'s tracking spread setting) after one step of warm-up; the figure is
the tuner's own time per env-step (its call, without the env's step), the median of the
rounds, with the process pinned to one core.  Tuners: ``best-fixed`` (its held tuning),
``step-model`` (42 simulated intervals a step on the model), ``step-student`` (seed 1:
its frame stack and one network forward), ``ppo-tracking`` (seed 1: SB3's ``predict``
on its wrappers' observations) and ``step-oracle`` (42 previews a step from the true
state).
Writes ``bench/results/tracking_tuners.json``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from _report import write_result

from agents.common.settings import tracking_options

ROOT = Path(__file__).resolve().parent.parent
SETTING = "spread"


class PPOTracking:
    """``ppo-tracking``'s seed on the SB3 VecEnv in its run's wrappers: a step is its ``predict``.

    The wrappers' frame stack and normalisation run in the env's step, outside the timing.
    """

    def __init__(self, path: str):
        import torch

        from agents.learning.rl import LearnedPolicy
        from servo_env import TRACKING_ID

        torch.set_num_threads(1)
        self.policy = LearnedPolicy.load(path, "ppo", env_id=TRACKING_ID)

    def seconds(self, n: int, steps: int) -> float:
        """Seconds per env-step of ``predict`` on ``n`` envs (after one warm-up step)."""
        from agents.common.tracking_episodes import TEST_SEED0
        from servo_env.envs.tracking.envs import ServoTrackingVecEnv

        venv = ServoTrackingVecEnv(num_envs=n, max_episode_steps=200, **tracking_options(SETTING))
        venv.seed(TEST_SEED0)
        wrapped = self.policy.wrap(venv)
        obs = wrapped.reset()
        spent = 0.0
        for k in range(steps + 1):
            t0 = time.perf_counter()
            act, _ = self.policy.predict(obs)
            if k > 0:
                spent += time.perf_counter() - t0
            obs, _, _, _ = wrapped.step(act)
        return spent / (steps * n)


def first_run(name: str) -> str:
    """The registry's seed-1 model of the learned tuner ``name`` (relative to the repo)."""
    from agents.common import registry

    return registry.spec(name, registry.TRACKING).runs[0]


def tuners() -> dict:
    """``{name: tuner}`` of the module docstring."""
    from agents.baselines.tracking import StepOracle
    from agents.common import registry
    from agents.learning.step_student import StepStudent

    track = registry.TRACKING
    return {
        "best-fixed": registry.make("best-fixed", tracking_options(SETTING), env_id=track),
        "step-model": registry.make("step-model", env_id=registry.TRACKING),
        "step-student": StepStudent.load(ROOT / first_run("step-student")),
        "ppo-tracking": PPOTracking(str(ROOT / first_run("ppo-tracking"))),
        "step-oracle": StepOracle(),
    }


def time_tuner(tuner, n: int, steps: int) -> float:
    """Seconds per env-step of ``tuner``'s call on ``n`` envs (after one warm-up step)."""
    if isinstance(tuner, PPOTracking):
        return tuner.seconds(n, steps)
    from agents.common.tracking_episodes import TEST_SEED0
    from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

    env = ServoTrackingVectorEnv(
        n, max_episode_steps=200, autoreset_mode="Disabled", **tracking_options(SETTING)
    )
    if hasattr(tuner, "reset"):
        tuner.reset(n)
    if hasattr(tuner, "attach"):
        tuner.attach(env.core)
    obs, info = env.reset(seed=list(range(TEST_SEED0, TEST_SEED0 + n)))
    spent = 0.0
    for k in range(steps + 1):
        t0 = time.perf_counter()
        act = tuner(env.interface, obs, info)
        if k > 0:
            spent += time.perf_counter() - t0
        obs, _, _, _, info = env.step(act)
    return spent / (steps * n)


def main(argv: list[str] | None = None) -> str:
    """Measure, print and return the markdown table; write the results."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--envs", type=int, default=48)
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    table = tuners()
    for t in table.values():  # warm-up: numba's kernels, torch
        time_tuner(t, 2, 1)
    times: dict[str, list[float]] = {k: [] for k in table}
    for _ in range(args.rounds):
        for k, t in table.items():
            times[k].append(time_tuner(t, args.envs, args.steps))
    med = {k: float(np.median(v)) for k, v in times.items()}
    rows = [f"| {k} | {1e6 * v:.1f} |" for k, v in med.items()]
    text = "\n".join(
        [
            f"### bench_tracking_tuners: microseconds per env-step, {args.envs} envs, one core",
            "",
            "| tuner | us per env-step |",
            "|---|---:|",
            *rows,
        ]
    )
    write_result(
        "tracking_tuners",
        {
            "envs": args.envs,
            "steps": args.steps,
            "rounds": args.rounds,
            "setting": SETTING,
            "seconds_per_env_step": times,
            "median": med,
        },
    )
    print(text)
    return text


if __name__ == "__main__":
    main()
