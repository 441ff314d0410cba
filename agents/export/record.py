"""Raw observations of the env under a run's own policy, with the actions torch gave.

:func:`record` steps ``n_envs`` envs of the run's env id and options (seeded
``seed + i``, random scenarios) for ``steps`` steps under the policy as the benchmark
runs it (``LearnedPolicy.wrap`` and ``predict``: SB3's frame stack, normalisation and
deterministic action), and keeps what a rig's controller sees and does at each step::

    obs            float32 (steps, n_envs, F)   the raw observation, before the stack
    episode_start  bool    (steps, n_envs)      obs is the first of an episode
    action         float32 (steps, n_envs, 2)   the policy's action for it

Episodes end (200 steps) and the envs reset inside the record, so a record longer
than one episode holds the reset of the stack too.  :func:`save` writes it as an
``.npz`` that numpy alone reads back.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from servo_env import TRACKING_ID
from servo_env.common.fileio import atomic_write

if TYPE_CHECKING:
    from agents.learning.rl import LearnedPolicy


class _Tap(VecEnvWrapper):
    """Passes everything through and keeps a copy of the last raw observations."""

    def reset(self):
        self.last = np.array(self.venv.reset(), dtype=np.float32)
        return self.last

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.last = np.array(obs, dtype=np.float32)
        return obs, rewards, dones, infos


def raw_env(policy: LearnedPolicy, n_envs: int):
    """A raw SB3 vector env of ``policy``'s env id and options, ``n_envs`` wide."""
    from servo_env.envs.sb3 import ServoTuningVecEnv
    from servo_env.envs.tracking.envs import ServoTrackingVecEnv

    tracking = policy.checked.info.env_id == TRACKING_ID
    cls = ServoTrackingVecEnv if tracking else ServoTuningVecEnv
    return cls(num_envs=n_envs, **policy.env_kwargs)


def record(policy: LearnedPolicy, steps: int, n_envs: int = 4, seed: int = 0) -> dict:
    """``steps`` steps of ``n_envs`` envs under ``policy`` (module docstring)."""
    if steps < 1 or n_envs < 1:
        raise ValueError(f"steps and n_envs must be >= 1; got {steps}, {n_envs}")
    venv = raw_env(policy, n_envs)
    venv.seed(seed)
    tap = _Tap(venv)
    env = policy.wrap(tap)
    obs = env.reset()
    frame = tap.last.shape[1]
    out = {
        "obs": np.zeros((steps, n_envs, frame), np.float32),
        "episode_start": np.zeros((steps, n_envs), bool),
        "action": np.zeros((steps, n_envs, 2), np.float32),
    }
    starts = np.ones(n_envs, bool)
    for t in range(steps):
        out["obs"][t], out["episode_start"][t] = tap.last, starts
        act, _ = policy.predict(obs, deterministic=True)
        out["action"][t] = act
        obs, _, starts, _ = env.step(act)
    env.close()
    return out


def save(rec: dict, path: Path) -> Path:
    """``rec`` as the ``.npz`` at ``path`` (written whole or not at all)."""
    with atomic_write(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **rec)
    return path
