"""Where a new run's policy starts: at zero correction, or at another run's weights.

* :func:`zero_mean_action` -- a residual run (``agents.learning.residual``) starts at its
  base's tuning: the action layer is zeroed, so the policy's mean correction is 0;
* :func:`load_policy_weights` -- ``servo-train --init-policy MODEL`` starts at MODEL's
  policy (RL fine-tuning of a trained policy, such as a DAgger student).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from agents.learning.rl import LearnedPolicy


def zero_mean_action(model) -> None:
    """A new residual run starts at its base's tuning: the policy's mean action is 0.

    The action layer's weights and bias are zeroed (``agents.learning.residual``); its
    gradients are not, so learning moves it at once.
    """
    net = getattr(model.policy, "action_net", None)
    if not isinstance(net, torch.nn.Linear):
        raise ValueError(f"residual runs need a policy with a linear action_net (PPO); got {net!r}")
    with torch.no_grad():
        net.weight.zero_()
        net.bias.zero_()


def load_policy_weights(model, source: LearnedPolicy | Path) -> None:
    """Set ``model``'s policy to the weights of ``source``'s policy, but ``log_std``.

    ``source`` is a saved model loaded by ``agents.learning.rl.LearnedPolicy.load`` (its
    env id and run checked), or its path.  Its observation space must be ``model``'s (the same
    frame stack of the same env's observations); then every parameter and buffer of
    ``model.policy`` but the exploration noise takes the saved one's value.  A
    ``ValueError`` names what does not fit: the observation shapes, or each parameter
    the two policies do not share (another network, another set of features).
    """
    if isinstance(source, Path):
        from agents.learning.rl import LearnedPolicy

        source = LearnedPolicy.load(source)  # a ServoTuning run's, or a RunError
    theirs = tuple(source.model.observation_space.shape or ())
    ours = tuple(model.observation_space.shape or ())
    if theirs != ours:
        raise ValueError(
            f"{source.checked.ms.model} reads observations of shape {theirs}, this run's "
            f"are {ours} (another frame stack, env or set of sensors)"
        )
    saved = source.model.policy.state_dict()
    own = model.policy.state_dict()
    keep = {"log_std"} & set(own)
    missing = sorted(set(own) - set(saved) - keep)
    extra = sorted(set(saved) - set(own) - keep)
    wrong = sorted(
        k for k in set(own) & set(saved) - keep if tuple(own[k].shape) != tuple(saved[k].shape)
    )
    if missing or extra or wrong:
        raise ValueError(
            f"{source.checked.ms.model}: its policy does not fit this run's (missing "
            f"{missing}, unexpected {extra}, other shapes {wrong})"
        )
    model.policy.load_state_dict({**own, **{k: v for k, v in saved.items() if k not in keep}})
