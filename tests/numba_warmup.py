"""numba's kernels compiled once, in pytest's main process, before the workers start.

In a fresh clone numba's on-disk cache is empty, and every process that steps the plant
compiles the same kernels: both xdist workers at once, and each subprocess a test starts
(Ray's trials, the CLIs, ``train.py``).  :func:`warm_up` runs the code paths that compile
them, so that every process after it loads the machine code from the cache; under
``make test`` it runs beside the static checks.  Where the cache is warm it only loads it.

    python tests/numba_warmup.py [tuners|analyses]
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np


def tuners() -> None:
    """The env (with the atlas's lookup), the planner, the receding planner and the
    tracking env, each stepped once."""
    import gymnasium as gym

    from agents.benchmark.policy_specs import make_policy
    from agents.benchmark.rollout import make_eval_env, run_policy
    from agents.common.scenario_sets import load
    from servo_env import TRACKING_ID

    scenarios, _ = load("val")
    venv = make_eval_env(scenarios[:2], horizon=2)
    for name in ("fixed", "zone-planner", "zone-mpc"):
        run_policy(make_policy(name, venv), venv, 2)
    venv.close()
    env = gym.make(TRACKING_ID)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    env.close()


def analyses() -> None:
    """The analyses' batch split over two threads, and their equilibria."""
    from servo_env.analysis import frequency, periodic
    from servo_env.model.dopri5_lanes import LANES_MIN
    from servo_env.model.packing import pack_params
    from servo_env.model.params import PlantParams

    n = 2 * LANES_MIN  # the smallest batch that the integrator splits over two threads
    prm = pack_params(n, PlantParams(), config="new", x0=0.5, p_r=0.1)
    w = np.full(n, 0.5)
    frequency.sine_dwell(prm, w)
    periodic.periodic_dwell(prm[:2], w[:2], 0.15, 0.1)


def warm_up() -> None:
    """:func:`analyses` in a second process beside :func:`tuners` (two cores, two compilers)."""
    other = subprocess.Popen([sys.executable, __file__, "analyses"])
    tuners()
    if other.wait():
        raise RuntimeError(f"numba warm-up of the analyses exited with {other.returncode}")


if __name__ == "__main__":
    {"tuners": tuners, "analyses": analyses}[sys.argv[1] if len(sys.argv) > 1 else "tuners"]()
