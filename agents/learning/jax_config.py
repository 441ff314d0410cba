"""The hyperparameters of ``agents.learning.jax_ppo``: SB3's ``ppo`` of ``ppo.yml``, read once.

:class:`PPOConfig` is what the compiled loop (``agents.learning.jax_loop``) and the command
line share: ``ppo.yml``'s keys as ``servo-train`` resolves them, SB3's defaults for those it
leaves out read from SB3's own signatures, and a refusal of anything the loop does not
implement.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

SUPPORTED = {
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "learning_rate",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "normalize_advantage",
    "policy_kwargs",
}


def _defaults(fn) -> dict:
    return {
        k: p.default
        for k, p in inspect.signature(fn).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


def _schedule(v, key: str) -> tuple[float, float, float]:
    """``(start, end, end_fraction)`` of a constant or SB3's ``LinearSchedule``."""
    if isinstance(v, int | float) and not isinstance(v, bool):
        return (float(v), float(v), 1.0)
    if all(hasattr(v, a) for a in ("start", "end", "end_fraction")):
        return (float(v.start), float(v.end), float(v.end_fraction))
    raise ValueError(f"{key}: {v!r} is neither a number nor a linear schedule")


@dataclass(frozen=True)
class PPOConfig:
    """The run's hyperparameters (module docstring); :meth:`from_hyperparams` makes it."""

    n_envs: int
    n_timesteps: int
    n_steps: int
    batch_size: int
    n_epochs: int
    gamma: float
    gae_lambda: float
    learning_rate: tuple[float, float, float]
    clip_range: tuple[float, float, float]
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    normalize_advantage: bool
    frame_stack: int
    n_samples: int
    features_dim: int
    pi: tuple[int, ...]
    vf: tuple[int, ...]
    log_std_init: float
    clip_obs: float
    norm_epsilon: float
    rms_epsilon: float
    env_kwargs: dict = field(default_factory=dict)

    @classmethod
    def from_hyperparams(cls, path=None, **overrides: Any) -> PPOConfig:
        """The config of ``ppo.yml`` (or ``path``), ``overrides`` over its keys.

        ``ValueError`` naming a key it cannot run: another extractor than ``SignalStats``,
        another activation, SB3 options this trainer does not implement.
        """
        from stable_baselines3 import PPO
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.running_mean_std import RunningMeanStd
        from stable_baselines3.common.vec_env import VecNormalize

        from agents.learning.features import SignalStats
        from agents.learning.rl import load_hyperparams
        from agents.runs.hyperparams import resolve

        raw = {**load_hyperparams("ppo", path), **overrides}
        res = resolve(raw)
        kw = {**_defaults(PPO.__init__), **res.model_kwargs}
        extra = sorted(set(res.model_kwargs) - SUPPORTED)
        if extra or res.residual is not None or res.critic_warmup:
            raise ValueError(f"jax_ppo does not implement {extra or 'residual/critic_warmup'}")
        if kw["clip_range_vf"] is not None or kw["target_kl"] is not None:
            raise ValueError("jax_ppo does not implement clip_range_vf or target_kl")
        pk = {**_defaults(ActorCriticPolicy.__init__), **kw["policy_kwargs"]}
        if pk["features_extractor_class"] is not SignalStats or not pk["share_features_extractor"]:
            raise ValueError("policy_kwargs: jax_ppo's network is a shared SignalStats extractor")
        if pk["activation_fn"].__name__ != "Tanh" or not pk["ortho_init"] or pk["use_sde"]:
            raise ValueError("policy_kwargs: jax_ppo's network is SB3's default tanh MLP")
        fx = {**_defaults(SignalStats.__init__), **(pk["features_extractor_kwargs"] or {})}
        arch = pk["net_arch"] or {"pi": [64, 64], "vf": [64, 64]}
        arch = arch if isinstance(arch, dict) else {"pi": arch, "vf": arch}
        vn = {**_defaults(VecNormalize.__init__), **(res.normalize or {})}
        if res.normalize is None or not vn["norm_obs"] or vn["norm_reward"]:
            raise ValueError("normalize: jax_ppo normalises observations, not rewards")
        return cls(
            n_envs=res.n_envs,
            n_timesteps=res.n_timesteps,
            n_steps=int(kw["n_steps"]),
            batch_size=int(kw["batch_size"]),
            n_epochs=int(kw["n_epochs"]),
            gamma=float(kw["gamma"]),
            gae_lambda=float(kw["gae_lambda"]),
            learning_rate=_schedule(kw["learning_rate"], "learning_rate"),
            clip_range=_schedule(kw["clip_range"], "clip_range"),
            ent_coef=float(kw["ent_coef"]),
            vf_coef=float(kw["vf_coef"]),
            max_grad_norm=float(kw["max_grad_norm"]),
            normalize_advantage=bool(kw["normalize_advantage"]),
            frame_stack=res.frame_stack,
            n_samples=int(fx["n_samples"]),
            features_dim=int(fx["features_dim"]),
            pi=tuple(arch["pi"]),
            vf=tuple(arch["vf"]),
            log_std_init=float(pk["log_std_init"]),
            clip_obs=float(vn["clip_obs"]),
            norm_epsilon=float(vn["epsilon"]),
            rms_epsilon=float(_defaults(RunningMeanStd.__init__)["epsilon"]),
            env_kwargs=dict(res.env_kwargs),
        )

    @property
    def rollout(self) -> int:
        """Env steps of one update, ``n_envs n_steps``."""
        return self.n_envs * self.n_steps

    @property
    def n_updates(self) -> int:
        """Updates of the run: SB3's, rollouts until ``n_timesteps`` is reached."""
        return -(-self.n_timesteps // self.rollout)
