"""ServoTuning-v0 as a native Stable-Baselines3 ``VecEnv`` (see ``vec_env.py``).

Kept in its own module because importing Stable-Baselines3 imports torch.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .tuning_env import EnvConfig, TuningCore, info_dicts
from .vec_env import make_core


class ServoTuningVecEnv(VecEnv):
    """ServoTuning-v0 batched for Stable-Baselines3: one core, ``num_envs`` environments.

    Arguments: ``num_envs`` (default 8), ``max_episode_steps`` (default 200; the
    scenarios' ``horizon`` defaults to it), ``render_mode`` (only ``None``),
    ``atlas``, and the options of ``tuning_env.EnvConfig``.

    SB3 conventions: ``step_wait`` resets finished environments in the same step
    and returns the new episode's first observation, with the last one in
    ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
    true for a time-limit end (every end, as there is no termination); rewards
    ``float32``.  ``seed(s)`` seeds environment ``i`` with ``s + i`` at the next
    ``reset()``, as ``DummyVecEnv`` does; ``set_options`` likewise.  Infos are the
    single environment's dicts.  Wrap in ``VecMonitor`` for episode statistics.
    """

    def __init__(self, num_envs: int = 8, max_episode_steps: int | None = 200, atlas=None,
                 render_mode=None, **options):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the vector env (render an episode "
                             f"with ServoTuningEnv); got {render_mode!r}")
        self._core: TuningCore = make_core(num_envs, max_episode_steps, atlas, options)
        self.config: EnvConfig = self._core.cfg
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._actions = None
        self._all = np.arange(self._core.n)
        super().__init__(self._core.n, self._core.observation_space, self._core.action_space)

    @property
    def core(self) -> TuningCore:
        return self._core

    def reset(self):
        core = self._core
        opts = self._options
        if all(not o for o in opts):
            _, _, _, _, info = core.reset(self._all, self._seeds)
            self.reset_infos = info_dicts(info)
        else:
            for b in range(self.num_envs):
                _, _, _, _, info = core.reset(self._all[b:b + 1], self._seeds[b:b + 1], opts[b])
                self.reset_infos[b] = info_dicts(info)[0]
        self._reset_seeds()
        self._reset_options()
        return core.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        core = self._core
        _, reward, term, trunc, info = core.step(self._actions)
        obs = core.obs.copy()
        infos = info_dicts(info)
        done = term | trunc
        for b in range(self.num_envs):
            infos[b]["TimeLimit.truncated"] = bool(trunc[b] and not term[b])
        if done.any():
            didx = np.flatnonzero(done)
            for b in didx:
                infos[b]["terminal_observation"] = obs[b].copy()
            _, _, _, _, rinfo = core.reset(didx)
            obs[didx] = core.obs[didx]
            for b, d in zip(didx, info_dicts(rinfo), strict=True):
                self.reset_infos[b] = d
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def _targets(self, indices):
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices=None) -> list:
        """Attributes: ``render_mode``, ``config`` fields, ``scenario`` (per environment)."""
        idx = self._targets(indices)
        if attr_name == "render_mode":
            return [self.render_mode for _ in idx]
        if attr_name == "scenario":
            return [self._core.scenarios[b] for b in idx]
        if attr_name in ("config", "atlas", "observation_space", "action_space"):
            src = self if attr_name != "atlas" else self._core
            return [getattr(src, attr_name) for _ in idx]
        if attr_name in EnvConfig.names():
            return [getattr(self.config, attr_name) for _ in idx]
        raise AttributeError(f"ServoTuningVecEnv has no per-environment attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        raise AttributeError(f"ServoTuningVecEnv attributes are fixed at construction; cannot set "
                             f"{attr_name!r} (make a new env with the option instead)")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        raise AttributeError(f"ServoTuningVecEnv has no per-environment method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._targets(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]
