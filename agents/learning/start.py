"""Where a new run's policy starts: at zero correction, or at another run's weights.

* :func:`zero_mean_action` -- a residual run (``agents.learning.residual``) starts at its
  base's tuning: the action layer is zeroed, so the policy's mean correction is 0;
* :func:`load_policy_weights` -- ``servo-train --init-policy MODEL`` starts at MODEL's
  policy (RL fine-tuning of a trained policy, such as a DAgger student).
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import torch

from agents.runs import model_zip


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


def load_policy_weights(model, path: Path) -> None:
    """Set ``model``'s policy to the weights of the policy saved in ``path``, but ``log_std``.

    Every parameter and buffer of ``model.policy`` but the exploration noise takes the
    saved one's value; a name or shape the two policies do not share is a ``ValueError``
    that names it (another network, another frame stack, another set of features).
    """
    # the weights only (torch.load(weights_only=True)); the zip's pickled data is not read
    saved = cast(dict[str, torch.Tensor], model_zip.policy_state(path))
    own = model.policy.state_dict()
    keep = {"log_std"} & set(own)
    missing = sorted(set(own) - set(saved) - keep)
    extra = sorted(set(saved) - set(own) - keep)
    wrong = sorted(
        k for k in set(own) & set(saved) - keep if tuple(own[k].shape) != tuple(saved[k].shape)
    )
    if missing or extra or wrong:
        raise ValueError(
            f"--init-policy {path}: its policy does not fit this run's (missing {missing}, "
            f"unexpected {extra}, other shapes {wrong})"
        )
    model.policy.load_state_dict({**own, **{k: v for k, v in saved.items() if k not in keep}})
