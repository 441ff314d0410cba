"""Vector environments of servo_env/ServoTuning-v1: all environments advanced in one call.

Both are thin adapters over one :class:`envs.tuning_core.TuningCore` holding
``num_envs`` environments, so every step is one ``integrator.simulate`` call and one
atlas lookup for the whole batch -- no loop over single environments:

* :class:`ServoTuningVectorEnv` -- a ``gymnasium.vector.VectorEnv``, the
  registered ``vector_entry_point`` of servo_env/ServoTuning-v1
  (``gymnasium.make_vec("servo_env/ServoTuning-v1", num_envs=64)``).  Autoreset mode
  ``NextStep`` by default (as ``SyncVectorEnv``), ``SameStep`` (``final_obs`` and
  ``final_info`` in the info) or ``Disabled`` (reset with
  ``options={"reset_mask": mask}``).
* ``ServoTuningVecEnv`` -- a native Stable-Baselines3 ``VecEnv``
  (``envs/sb3.py``, its own module so that importing this one does not import SB3
  and torch): same-step autoreset, ``terminal_observation``
  and ``TimeLimit.truncated`` in the infos.  SB3 does not wrap a ``VecEnv`` in a
  ``Monitor``: wrap it in ``VecMonitor`` to log episode returns.

Seeding follows Gymnasium's vector convention: ``reset(seed=s)`` seeds
environment ``i`` with ``s + i``; environment ``i`` then produces exactly the
trajectory of a single ``ServoTuningEnv`` reset with seed ``s + i`` and reset
without a seed after each episode (``tests/test_env.py``).  Truncation at
``max_episode_steps`` (default 200) is the only episode end.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, cast

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from servo_env.atlas.atlas import Atlas
from servo_env.common.checks import check_actions, check_int, check_options, check_seed, is_int
from servo_env.envs.config import EnvConfig
from servo_env.envs.core import CoreInterface, EnvCore
from servo_env.envs.interface import flat_keys, info_groups
from servo_env.envs.reset import RESET_OPTIONS
from servo_env.envs.tuning_core import TuningCore


def make_core(
    num_envs: int,
    max_episode_steps: int | None,
    atlas: str | Atlas | None,
    options: Mapping[str, Any],
    core_class: type[EnvCore] = TuningCore,
    config_class: type[EnvConfig] = EnvConfig,
) -> EnvCore:
    """The shared core of a vector environment; validates every argument."""
    unknown = set(options) - set(config_class.names())
    if unknown:
        raise ValueError(
            f"unknown argument(s) {sorted(unknown)}; valid: "
            f"{['num_envs', 'max_episode_steps', 'atlas', *config_class.names()]}"
        )
    if max_episode_steps is not None and not (
        is_int(max_episode_steps) and 1 <= max_episode_steps <= 10**6
    ):
        raise ValueError(
            f"max_episode_steps must be None or an integer in [1, 1000000]; "
            f"got {max_episode_steps!r}"
        )
    options = dict(options)
    options.setdefault("horizon", int(max_episode_steps) if max_episode_steps else 200)
    check_int("num_envs", num_envs, 1, 1 << 20)
    return core_class(int(num_envs), config_class(**options), atlas, max_steps=max_episode_steps)


def per_env_seeds(
    seed: int | list[int | None] | tuple[int | None, ...] | np.ndarray | None, n: int
) -> list[int | None]:
    """Gymnasium's convention: ``None``, ``s`` -> ``s + i``, or a list of ``n`` seeds.

    Every seed is ``None`` or an integer >= 0 (Python or numpy); anything else
    raises ``checks.SeedError`` (a ``ValueError``) naming the environment.
    """
    if seed is None:
        return [None] * n
    if isinstance(seed, (list, tuple, np.ndarray)):
        if len(seed) != n:
            raise ValueError(
                f"seed must be None, an integer >= 0 or a list of {n} seeds (one "
                f"per environment); got a list of {len(seed)}"
            )
        return [check_seed(s, f"seed[{i}] (environment {i})") for i, s in enumerate(seed)]
    s = cast(int, check_seed(seed))  # an int: seed is not None
    return [s + i for i in range(n)]


class ServoTuningVectorEnv(CoreInterface, VectorEnv):
    """servo_env/ServoTuning-v1 batched: a native ``gymnasium.vector.VectorEnv`` (module docstring).

    Arguments: ``num_envs`` (default 8), ``max_episode_steps`` (default 200; the
    scenarios' ``horizon`` defaults to it), ``autoreset_mode`` (``"NextStep"``,
    ``"SameStep"`` or ``"Disabled"``), ``render_mode`` (only ``None``: draw an
    episode with the single ``ServoTuningEnv``), ``atlas``, and the options of
    ``envs.config.EnvConfig``.  Spaces, reward, observation and info are those of
    ``ServoTuningEnv``, batched; info values are arrays with ``_key`` masks as
    ``SyncVectorEnv`` returns them (``condition`` and ``tuning`` nested).
    """

    # The core and options behind it (a subclass with another task replaces both).
    core_class: type[EnvCore] = TuningCore
    config_class: type[EnvConfig] = EnvConfig
    # VectorEnv declares metadata an attribute of the instance, not a ClassVar
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 8,
        max_episode_steps: int | None = 200,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        atlas: str | Atlas | None = None,
        **options: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"render_mode must be None for the vector env (render an episode "
                f"with ServoTuningEnv); got {render_mode!r}"
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            valid = [m.value for m in AutoresetMode]
            raise ValueError(
                f"autoreset_mode must be one of {valid}; got {autoreset_mode!r}"
            ) from None
        self._core = make_core(
            num_envs, max_episode_steps, atlas, options, self.core_class, self.config_class
        )
        self.config = self._core.cfg
        self.num_envs = self._core.n
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.autoreset_mode = mode
        self.metadata = {"render_modes": [], "autoreset_mode": mode}
        self.single_observation_space = self._core.observation_space
        self.single_action_space = self._core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._all = np.arange(self.num_envs)

    @property
    def core(self) -> EnvCore:
        """The batched core that all the environments share."""
        return self._core

    def _vinfo(self, parts: list[tuple[np.ndarray, dict[str, np.ndarray]]]) -> dict[str, Any]:
        """Vector info (arrays + ``_key`` masks) from ``[(idx, core_info), ...]``."""
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        for idx, _ in parts:
            mask[idx] = True
        out: dict[str, Any] = {}
        whole = len(parts) == 1 and parts[0][0] is self._all  # every step without a reset

        def fill(key: str, dtype: Any) -> np.ndarray:
            if whole:
                return np.array(parts[0][1][key], dtype=dtype)  # a copy, as below
            arr = np.zeros(n, dtype=dtype)
            for idx, info in parts:
                arr[idx] = info[key]
            return arr

        for key in flat_keys(parts[0][1]):
            out[key] = fill(key, parts[0][1][key].dtype)
            out["_" + key] = mask.copy()
        for group, keys in info_groups(parts[0][1]):
            sub: dict[str, np.ndarray] = {}
            for key in keys:
                sub[key] = fill(key, np.float64)
                sub["_" + key] = mask.copy()
            out[group] = sub
            out["_" + group] = mask.copy()
        return out

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all environments, or those of ``options["reset_mask"]``, all or nothing.

        ``seed``: ``None``, an integer >= 0 (environment ``i`` gets ``seed + i``) or a
        list of ``num_envs`` seeds (``None`` or integers >= 0).  ``options``: ``None``
        or a dict with ``"reset_mask"`` (a bool array of shape ``(num_envs,)``, at
        least one true), ``"scenario"`` and ``"initial_tuning"`` (``TuningCore``).
        Any invalid value raises ``ValueError`` and a failure (``IntegrationError``)
        propagates, both with every environment as before the call.
        """
        options = check_options(options, (*RESET_OPTIONS, "reset_mask"))
        reset_mask = options.pop("reset_mask", None)
        seeds = per_env_seeds(seed, self.num_envs)
        if reset_mask is None:
            idx = self._all
        else:
            m = np.asarray(reset_mask)
            if m.dtype != np.bool_ or m.shape != (self.num_envs,) or not m.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape "
                    f"({self.num_envs},) with at least one True; got "
                    f"{reset_mask!r}"
                )
            idx = np.flatnonzero(m)
            seeds = [seeds[i] for i in idx]
        _, _, _, _, info = self._core.reset(idx, seeds, options)
        if seed is not None and not isinstance(seed, (list, tuple, np.ndarray)):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        self._autoreset[idx] = False
        return self._core.obs.copy(), self._vinfo([(idx, info)])

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step all environments (autoresetting per ``autoreset_mode``), all or nothing.

        ``actions``: real numbers of shape exactly ``(num_envs, 2)``, finite.
        """
        actions = check_actions(actions, (self.num_envs, 2))
        core = self._core
        n = self.num_envs
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset.any():
            ridx = np.flatnonzero(self._autoreset)
            sidx = np.flatnonzero(~self._autoreset)
            reward = np.zeros(n)
            term = np.zeros(n, dtype=bool)
            trunc = np.zeros(n, dtype=bool)
            parts = []
            ps = None
            if sidx.size:
                ps = core.prepare_step(actions[sidx], sidx, checked=True)
                _, r, te, tr, sinfo = ps.out
                reward[sidx], term[sidx], trunc[sidx] = r, te, tr
                parts.append((sidx, sinfo))
            pr = core.prepare_reset(ridx)
            core.commit(ps, pr)
            parts.append((ridx, pr.out[4]))
            self._autoreset = term | trunc
            return core.obs.copy(), reward, term, trunc, self._vinfo(parts)
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(
                "autoreset_mode Disabled: reset the finished environments with "
                "reset(options={'reset_mask': mask}) before stepping"
            )
        ps = core.prepare_step(actions, checked=True)
        _, reward, term, trunc, info = ps.out
        done = term | trunc
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            didx = np.flatnonzero(done)
            kidx = np.flatnonzero(~done)
            final_info = self._vinfo([(didx, {k: v[didx] for k, v in info.items()})])
            pr = core.prepare_reset(didx)
            core.observe(ps)  # the sensors' draws, only now that nothing can fail
            final_obs = np.full(n, None, dtype=object)
            for b in didx:
                final_obs[b] = ps.out[0][b].copy()  # before the reset's commit overwrites it
            core.commit(ps, pr)
            obs = core.obs.copy()
            parts = [(didx, pr.out[4])]
            if kidx.size:
                parts.append((kidx, {k: v[kidx] for k, v in info.items()}))
            vinfo = self._vinfo(parts)
            vinfo["final_obs"], vinfo["_final_obs"] = final_obs, done.copy()
            vinfo["final_info"], vinfo["_final_info"] = final_info, done.copy()
            return obs, reward, term, trunc, vinfo
        core.commit(ps)
        self._autoreset = done
        return core.obs.copy(), reward, term, trunc, self._vinfo([(self._all, info)])

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the envs hold no outside resources."""
        pass
