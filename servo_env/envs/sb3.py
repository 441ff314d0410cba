"""servo_env/ServoTuning-v1 as a native Stable-Baselines3 ``VecEnv`` (see ``envs/vector.py``).

Kept in its own module because importing Stable-Baselines3 imports torch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
)

from servo_env.atlas.atlas import Atlas
from servo_env.common.checks import check_actions, check_seed
from servo_env.envs.config import EnvConfig
from servo_env.envs.core import CoreInterface, EnvCore
from servo_env.envs.interface import info_dicts
from servo_env.envs.tuning_core import TuningCore
from servo_env.envs.vector import make_core


class ServoTuningVecEnv(CoreInterface, VecEnv):
    """servo_env/ServoTuning-v1 batched for Stable-Baselines3: one core, ``num_envs`` environments.

    Arguments: ``num_envs`` (default 8), ``max_episode_steps`` (default 200; the
    scenarios' ``horizon`` defaults to it), ``render_mode`` (only ``None``),
    ``atlas``, and the options of ``envs.config.EnvConfig``.

    SB3 conventions: ``step_wait`` resets finished environments in the same step
    and returns the new episode's first observation, with the last one in
    ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
    true for a time-limit end (every end, as there is no termination); rewards
    ``float32`` (the float64 rewards of the last step stay in ``last_rewards``, as the
    single env returns them).  ``seed(s)`` seeds environment ``i`` with ``s + i`` at the next
    ``reset()``, as ``DummyVecEnv`` does; ``set_options`` likewise.  Infos are the
    single environment's dicts.  Wrap in ``VecMonitor`` for episode statistics.

    Validation: ``seed`` (``None`` or an integer >= 0) and ``set_options`` (``None``,
    one dict for all or a list of ``num_envs`` dicts, with the keys and values
    ``reset(options=...)`` of the single env takes) check their argument when called
    and store nothing on a refusal, so a refused value cannot make a later
    ``reset()`` fail.  ``step_async`` checks the actions (real, finite, shape
    exactly ``(num_envs, 2)``: a transposed array is refused, not reshaped).
    ``reset()`` and ``step_wait()`` change all environments or none: a failure
    (``integrator.IntegrationError``) leaves them, and the stored seeds and options, as
    they were.
    """

    # The core and options behind it (a subclass with another task replaces both).
    core_class: type[EnvCore] = TuningCore
    config_class: type[EnvConfig] = EnvConfig

    def __init__(
        self,
        num_envs: int = 8,
        max_episode_steps: int | None = 200,
        atlas: str | Atlas | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"render_mode must be None for the vector env (render an episode "
                f"with ServoTuningEnv); got {render_mode!r}"
            )
        self._core: EnvCore = make_core(
            num_envs, max_episode_steps, atlas, options, self.core_class, self.config_class
        )
        self.config: EnvConfig = self._core.cfg
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._actions: np.ndarray | None = None
        self._all = np.arange(self._core.n)
        super().__init__(self._core.n, self._core.observation_space, self._core.action_space)

    @property
    def core(self) -> EnvCore:
        """The batched core that all the environments share."""
        return self._core

    def seed(self, seed: int | Sequence[int] | None = None) -> Sequence[int | None]:
        """Seeds ``seed + i`` for the next ``reset()`` (``None``: a random base, as SB3 does).

        A sequence gives each environment its own seed, one per environment (an evaluation
        that runs the same episodes in several blocks of envs).
        """
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(
                    f"seed must be an integer or one per environment ({self.num_envs}); "
                    f"got {len(seed)}"
                )
            self._seeds = [check_seed(s, "seed") for s in seed]
            return self._seeds
        return super().seed(check_seed(seed))

    def set_options(self, options: list[dict[str, Any]] | dict[str, Any] | None = None) -> None:
        """Options for the next ``reset()``: ``None``, one dict for all, or one per environment.

        Validated now, against this env (keys, scenario indices, initial tunings).
        """
        if options is None:
            options = {}
        if isinstance(options, dict):
            per = [options] * self.num_envs
        elif isinstance(options, (list, tuple)):
            if len(options) != self.num_envs:
                raise ValueError(
                    f"options must be None, a dict or a list of {self.num_envs} "
                    f"dicts (one per environment); got a list of {len(options)}"
                )
            per = list(options)
        else:
            raise ValueError(
                f"options must be None, a dict or a list of {self.num_envs} "
                f"dicts; got {type(options).__name__} {options!r}"
            )
        self._core.check_reset_options(self._all, per)  # raises on anything invalid
        super().set_options([dict(o) for o in per])

    def reset(self) -> np.ndarray:
        """Reset every environment (with the seeds and options set since the last reset)."""
        core = self._core
        opts = self._options if any(self._options) else None
        _, _, _, _, info = core.reset(self._all, self._seeds, opts)
        self.reset_infos = info_dicts(info)
        self._reset_seeds()
        self._reset_options()
        return core.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Check and queue ``actions`` ``(num_envs, 2)`` for :meth:`step_wait`."""
        self._actions = check_actions(actions, (self.num_envs, 2))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Step every environment with the queued actions; finished ones reset (SB3's way)."""
        # The actions are consumed by the attempt, as by a successful step: a failed
        # step_wait leaves the env as before step_async, with nothing queued.
        actions, self._actions = self._actions, None
        if actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        core = self._core
        ps = core.prepare_step(actions, checked=True)
        _, reward, term, trunc, info = ps.out
        done = term | trunc
        pr = core.prepare_reset(np.flatnonzero(done)) if done.any() else None
        core.observe(ps)  # the sensors' draws, only now that nothing can fail
        terminal = {int(b): ps.out[0][b].copy() for b in np.flatnonzero(done)}
        core.commit(ps, pr)
        obs = core.obs.copy()
        infos = info_dicts(info)
        for b in range(self.num_envs):
            infos[b]["TimeLimit.truncated"] = bool(trunc[b] and not term[b])
        if pr is not None:
            for b, t_obs in terminal.items():
                infos[b]["terminal_observation"] = t_obs
            for b, d in zip(terminal, info_dicts(pr.out[4]), strict=True):
                self.reset_infos[b] = d
        self.last_rewards = np.array(reward, dtype=np.float64)  # before SB3's float32
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        """Nothing to release: the core holds only arrays."""

    def _targets(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attributes: ``render_mode``, ``config`` fields, ``scenario`` (per environment)."""
        idx = self._targets(indices)
        if attr_name == "render_mode":
            return [self.render_mode for _ in idx]
        if attr_name == "scenario":
            return [self._core.scenarios[b] for b in idx]
        if attr_name in ("config", "atlas", "interface", "observation_space", "action_space"):
            src = self if attr_name not in ("atlas", "interface") else self._core
            return [getattr(src, attr_name) for _ in idx]
        if attr_name in EnvConfig.names():
            return [getattr(self.config, attr_name) for _ in idx]
        raise AttributeError(f"ServoTuningVecEnv has no per-environment attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Refused: the attributes are fixed at construction (``AttributeError``)."""
        raise AttributeError(
            f"ServoTuningVecEnv attributes are fixed at construction; cannot set "
            f"{attr_name!r} (make a new env with the option instead)"
        )

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Refused: there are no per-environment objects to call (``AttributeError``)."""
        raise AttributeError(f"ServoTuningVecEnv has no per-environment method {method_name!r}")

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """``False`` for each: the environments are never wrapped one by one."""
        return [False for _ in self._targets(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """``None`` for each: render an episode with the single ``ServoTuningEnv``."""
        return [None for _ in range(self.num_envs)]
