"""numba's kernels compiled once, in pytest's main process, before the workers start.

In a fresh clone numba's on-disk cache is empty, and every process that steps the plant
compiles the same kernels: both xdist workers at once, and each subprocess a test starts
(the wheel's, Ray's trials, the CLIs).  :func:`warm_up` runs the code paths that compile
them, so that every process after it loads the machine code from the cache; under
``make test`` it runs beside the static checks.  Where the cache is warm it only loads it.
"""

from __future__ import annotations

import numpy as np


def warm_up() -> None:
    """Run each compiled path once: the env (the atlas's lookup), the planner and the
    receding planner, the tracking env, and the analyses' parallel batch and equilibria."""
    import gymnasium as gym

    from agents.benchmark.evaluate import make_eval_env, make_policy, run_policy
    from agents.common.scenario_sets import load
    from servo_env import TRACKING_ID
    from servo_env.analysis import frequency, periodic
    from servo_env.model.integrator import LANES_MIN
    from servo_env.model.packing import pack_params
    from servo_env.model.params import PlantParams

    scenarios, _ = load("val")
    venv = make_eval_env(scenarios[:2], horizon=2)
    for name in ("fixed", "zone-planner", "zone-mpc"):
        run_policy(make_policy(name, venv), venv, 2)
    venv.close()
    env = gym.make(TRACKING_ID)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    env.close()
    n = 2 * LANES_MIN  # the smallest batch that the integrator splits over two threads
    prm = pack_params(n, PlantParams(), config="new", x0=0.5, p_r=0.1)
    w = np.full(n, 0.5)
    frequency.sine_dwell(prm, w)
    periodic.periodic_dwell(prm[:2], w[:2], 0.15, 0.1)
