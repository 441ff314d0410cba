"""Fit an on-policy run's critic to its policy before the policy is updated.

A policy that starts trained (``servo-train --init-policy``, a DAgger student) comes with
a critic that was never fitted: the student's objective trains only the actor.  PPO's
first updates would then follow advantages ``A_t = G_t^lambda - V(s_t)`` of a random
``V``, which are mostly noise, and move the actor away from where it started.  The
warm-up runs the policy as it is for a few rollouts and, after each, regresses the value
head on the rollout's TD(lambda) returns

    G_t^lambda = r_t + gamma ((1 - lambda) V(s_{t+1}) + lambda G_{t+1}^lambda)

(SB3's ``RolloutBuffer.compute_returns_and_advantage``), the actor and the shared
features untouched.  Each rollout bootstraps from the critic the previous one fitted, so
the targets converge to the policy's own lambda-return.  The env steps it takes are
experience too: :func:`warm_up_critic` returns their count, and ``train_stats.json``
records it.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

VALUE_PARTS = ("mlp_extractor.value_net", "value_net")


def value_parameters(policy) -> list[torch.nn.Parameter]:
    """The critic's own parameters: the value branch of the MLP and the value head."""
    params = [
        p
        for name, p in policy.named_parameters()
        if name.startswith(VALUE_PARTS) and p.requires_grad
    ]
    if not params:
        raise ValueError(f"{type(policy).__name__} has no value branch ({VALUE_PARTS}) to fit")
    return params


def warm_up_critic(
    model: OnPolicyAlgorithm,
    rollouts: int,
    *,
    epochs: int = 10,
    lr: float = 3e-4,
    batch_size: int | None = None,
) -> dict:
    """Fit ``model``'s critic on ``rollouts`` rollouts of its policy; the actor is not changed.

    Returns ``{"steps": env steps taken, "explained_variance": after each rollout's fit}``
    (``1 - Var(G - V) / Var(G)`` on that rollout's returns: 1 is a perfect critic, 0 one
    no better than the mean).  ``model.num_timesteps`` is left at 0, so the run's budget
    is PPO's alone.
    """
    if not isinstance(model, OnPolicyAlgorithm):
        raise ValueError(
            f"critic_warmup applies to on-policy algorithms (PPO); got {type(model).__name__}"
        )
    if rollouts < 1:
        return {"steps": 0, "explained_variance": []}
    env = model.env
    if env is None:
        raise ValueError("critic_warmup needs a model with an env to collect rollouts in")
    params = value_parameters(model.policy)
    opt = torch.optim.Adam(params, lr=lr)
    batch = batch_size or getattr(model, "batch_size", 64)
    model._setup_learn(
        total_timesteps=rollouts * model.n_steps * model.n_envs, tb_log_name="critic_warmup"
    )
    callback = CallbackList([])
    callback.init_callback(model)
    buf = model.rollout_buffer
    explained = []
    for _ in range(rollouts):
        if not model.collect_rollouts(env, callback, buf, n_rollout_steps=model.n_steps):
            break
        model.policy.set_training_mode(True)
        for _ in range(epochs):
            for data in buf.get(batch):
                values = model.policy.predict_values(data.observations).flatten()
                loss = torch.nn.functional.mse_loss(values, data.returns)
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, model.max_grad_norm)
                opt.step()
        model.policy.set_training_mode(False)
        with torch.no_grad():
            obs = torch.as_tensor(buf.observations.reshape(-1, *buf.obs_shape))
            v = model.policy.predict_values(obs).numpy().ravel()
        g = buf.returns.ravel()
        explained.append(float(1 - np.var(g - v) / max(np.var(g), 1e-12)))
        model.logger.record("warmup/explained_variance", explained[-1])
        model.logger.record("warmup/value_loss", float(np.mean((g - v) ** 2)))
        model.logger.dump(step=model.num_timesteps)
    steps = int(model.num_timesteps)
    model.num_timesteps = 0
    return {"steps": steps, "explained_variance": explained}
