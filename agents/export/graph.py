"""A run's controller as one torch module: raw observation and frame stack in, action out.

What the evaluation stack does to a raw observation (``agents.learning.rl``: SB3's
``VecFrameStack``, ``VecNormalize`` with ``training=False`` and the policy's
``predict(deterministic=True)``), written as one function of two tensors so that it
exports as one graph::

    stack' = [stack[:, F:], obs]                                  the last k frames
    x      = clip((stack' - mean) / sqrt(var + eps), -c, c)        float64, then float32
    a      = clip(mu(x), low, high)                                PPO: the Gaussian's mean
    a      = low + (tanh(mu(x)) + 1) / 2 (high - low)              SAC: its squashed mean

``F`` is one frame's size, ``k`` the run's ``frame_stack``, ``mean``, ``var``, ``eps``
and ``c`` the run's ``VecNormalize`` statistics (``obs_rms.mean``, ``obs_rms.var``,
``epsilon``, ``clip_obs``), in float64 as ``VecNormalize.normalize_obs`` computes
before its cast to float32.  ``(low, high)`` is the action box; SB3's ``predict`` clips
PPO's actions to it and unscales SAC's.  The caller holds the stack: zeros at an
episode's start (as ``VecFrameStack`` fills it on reset), ``stack'`` fed back at the
next step.  In rl-zoo3's order (normalise each frame, then stack) ``obs`` is
normalised with one frame's statistics before the shift, and the stack holds
normalised frames: the caller's part is the same.

:func:`refusal` names what this cannot be: a recurrent policy (its state is an LSTM's,
not a stack), a residual run (its action corrects ``zone-mpc``'s or
``zone-adaptive``'s, which need the atlas and the identification), a squashed PPO.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from agents.learning.rl import LearnedPolicy


def refusal(policy: LearnedPolicy) -> str | None:
    """Why ``policy`` cannot be one graph of :class:`ControllerGraph`, or ``None``."""
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        SquashedDiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )

    where = policy.checked.ms.model
    residual = policy.checked.info.resolved.residual
    if residual is not None:
        base = residual.get("base", "zone-adaptive")
        return (
            f"{where} is a residual run: its action corrects {base}'s, which needs the atlas "
            "and the condition identification of this project at every step, which no "
            "graph holds; export a policy that acts alone (ppo, ppo-rig)"
        )
    if policy.recurrent:
        return (
            f"{where} is a recurrent policy ({type(policy.model.policy).__name__}): its "
            "state is an LSTM's, not a frame stack; only feed-forward PPO and SAC export"
        )
    dist = getattr(policy.model.policy, "action_dist", None)
    if policy.algo == "ppo":
        if not isinstance(dist, DiagGaussianDistribution | StateDependentNoiseDistribution):
            return f"{where}: PPO with a {type(dist).__name__} action distribution (not a Box)"
        if policy.model.policy.squash_output:
            return f"{where}: PPO with squash_output (gSDE's tanh) is not exported"
        return None
    if policy.algo == "sac":
        actor_dist = getattr(policy.model.policy.actor, "action_dist", None)
        squashed = SquashedDiagGaussianDistribution | StateDependentNoiseDistribution
        if not isinstance(actor_dist, squashed):
            return f"{where}: SAC with a {type(actor_dist).__name__} actor is not exported"
        return None
    return f"{where}: algorithm {policy.algo!r} is not exported (ppo and sac are)"


def _obs_rms(policy: LearnedPolicy):
    """The run's ``VecNormalize`` observation statistics, ``None`` if it normalises none.

    ``ValueError`` if they are a dict's (not this env's observations).
    """
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    stats = policy.checked.vecnormalize
    if stats is None or not stats.norm_obs:
        return None
    if not isinstance(stats.obs_rms, RunningMeanStd):
        raise ValueError(f"{policy.checked.ms.vecnormalize} normalises a dict of observations")
    return stats.obs_rms


def stacks_first(policy: LearnedPolicy, frame: int) -> bool:
    """Whether the run stacks the frames and then normalises the stack (this project's order).

    ``False`` for rl-zoo3's order: statistics of one frame with ``frame_stack > 1``
    (``LearnedPolicy.wrap`` makes the same distinction).  ``ValueError`` if the
    statistics fit neither order.
    """
    rms, k = _obs_rms(policy), policy.frame_stack
    if rms is None:
        return True
    dim = int(np.shape(rms.mean)[-1])
    if dim not in (frame, k * frame):
        raise ValueError(
            f"{policy.checked.ms.vecnormalize} normalises {dim} values; the policy reads "
            f"{k} frames of {frame}"
        )
    return k == 1 or dim != frame


class ControllerGraph(torch.nn.Module):
    """``(obs, stack) -> (action, stack')`` of a loaded run (module docstring).

    ``obs`` ``(b, F)`` and ``stack`` ``(b, k F)`` float32; ``action`` ``(b, n_act)``
    float32.  Build it with :meth:`of`.
    """

    mean: torch.Tensor  # buffers: float64 (width,), float32 (n_act,)
    std: torch.Tensor
    low: torch.Tensor
    high: torch.Tensor

    def __init__(
        self,
        actor: torch.nn.Module,
        frame: int,
        k: int,
        mean: np.ndarray | None,
        std: np.ndarray | None,
        clip_obs: float,
        stack_first: bool,
        low: np.ndarray,
        high: np.ndarray,
        squashed: bool,
    ):
        super().__init__()
        self.actor, self.frame, self.k = actor, frame, k
        self.normalise = mean is not None
        self.clip_obs, self.stack_first, self.squashed = float(clip_obs), stack_first, squashed
        width = k * frame if stack_first else frame
        for name, v, none in (("mean", mean, 0.0), ("std", std, 1.0)):
            full = np.array(np.broadcast_to(none if v is None else v, (width,)), np.float64)
            self.register_buffer(name, torch.from_numpy(full))
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    @classmethod
    def of(cls, policy: LearnedPolicy) -> ControllerGraph:
        """The graph of ``policy``; ``ValueError`` with :func:`refusal`'s reason if none."""
        why = refusal(policy)
        if why is not None:
            raise ValueError(why)
        model = policy.model
        k = policy.frame_stack
        total = int(model.observation_space.shape[0])
        frame = total // k
        stats, rms = policy.checked.vecnormalize, _obs_rms(policy)
        mean = std = None
        clip_obs = np.inf
        if stats is not None and rms is not None:
            mean = np.asarray(rms.mean, dtype=np.float64)
            std = np.sqrt(np.asarray(rms.var, dtype=np.float64) + stats.epsilon)
            clip_obs = float(stats.clip_obs)
        box = model.action_space
        actor = _Actor(model.policy, policy.algo).eval()
        return cls(
            actor,
            frame,
            k,
            mean,
            std,
            clip_obs,
            stacks_first(policy, frame),
            box.low,
            box.high,
            policy.algo == "sac",
        )

    def _normalised(self, x: torch.Tensor) -> torch.Tensor:
        if not self.normalise:
            return x
        z = (x.to(torch.float64) - self.mean) / self.std
        return torch.clamp(z, -self.clip_obs, self.clip_obs).to(torch.float32)

    def forward(self, obs: torch.Tensor, stack: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The action and the stack to feed back (module docstring)."""
        if self.stack_first:
            new = torch.cat([stack[:, self.frame :], obs], dim=1)
            x = self._normalised(new)
        else:
            new = torch.cat([stack[:, self.frame :], self._normalised(obs)], dim=1)
            x = new
        mu = self.actor(x)
        if self.squashed:
            action = self.low + 0.5 * (torch.tanh(mu) + 1.0) * (self.high - self.low)
        else:
            action = torch.maximum(torch.minimum(mu, self.high), self.low)
        return action, new


class _Actor(torch.nn.Module):
    """The deterministic head of an SB3 policy, before the box: ``mu(x)``.

    PPO (``ActorCriticPolicy``): the actor's features extractor, ``mlp_extractor``'s
    actor half and ``action_net``, the mean of its Gaussian.  SAC (its ``Actor``): its
    features extractor, ``latent_pi`` and ``mu``, the mean before ``tanh``.
    """

    def __init__(self, policy, algo: str):
        super().__init__()
        self.algo = algo
        if algo == "sac":
            self.extractor = policy.actor.features_extractor
            self.latent = policy.actor.latent_pi
            self.head = policy.actor.mu
        else:
            self.extractor = policy.pi_features_extractor
            self.latent = policy.mlp_extractor.policy_net
            self.head = policy.action_net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.latent(self.extractor(x)))
